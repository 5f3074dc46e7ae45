//! Training the meal-detection network from our own simulations (the published weights are
//! not available): [`dataset`] turns simulated days into labelled feature windows, [`train`]
//! fits the two-headed network by a small deterministic Adam trainer written here.

pub mod dataset;
pub mod train;
