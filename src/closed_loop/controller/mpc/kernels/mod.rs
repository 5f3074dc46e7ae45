//! The MPC step's speed kernels, private to the MPC: SSE2 lanes of two doubles, the model's
//! sparsity pattern and its fixed products, and the sums that skip exact zeros while keeping
//! nalgebra's order (docs/performance.md says why each keeps every bit).

#[allow(unsafe_code)] // SSE2 intrinsics: the module says why each is sound
pub mod lanes;
pub mod structure;
pub mod zero_skipping;
