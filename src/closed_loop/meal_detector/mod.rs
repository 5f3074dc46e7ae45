//! Meal detection (the D of MDD): meals are never announced; a neural network sees CGM,
//! insulin and time and says "meal now, about N grams" (docs/model.md, "Meal detection and
//! dosing"). Dosing for a detected meal is the MPC's (`controller::mpc::dosing`): this module
//! knows nothing of controllers.
//!
//! The detector fires when the network's meal probability reaches `threshold` and no
//! detection happened in the last `lockout_min` minutes (one meal, one dose). On a detection
//! the estimated carbohydrate enters the MPC's process model, so a pram-aware MPC knows the
//! meal will linger.

pub mod features;
pub mod network;
pub mod tanh;

use network::{Inference, Network};
use std::sync::Arc;

/// A detection, as logged by the device.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    pub time_min: u32,
    pub carbs_g: f64,
    /// Meal bolus chosen by the twin, U (before pump rounding).
    pub bolus_u: f64,
}

/// The detector's settings: its weights, when it fires, what it may estimate.
#[derive(Clone, Debug, PartialEq)]
pub struct DetectorSettings {
    pub network: Arc<Network>,
    pub threshold: f64,
    pub lockout_min: u32,
    /// Detected carbohydrate is clamped to this range, g.
    pub carbs_range_g: (f64, f64),
}

impl DetectorSettings {
    /// The detector with these weights and every default; the threshold is protocol A's best
    /// setting (calibration/results/protocol_a/best.toml).
    pub fn new(network: Arc<Network>) -> Self {
        DetectorSettings {
            network,
            threshold: 0.6044,
            lockout_min: 120,
            carbs_range_g: (5.0, 150.0),
        }
    }
}

/// The stateful detector of one patient.
#[derive(Clone, Debug)]
pub(crate) struct MealDetector {
    settings: DetectorSettings,
    /// The settings' network laid out for the in-loop pass.
    inference: Inference,
    next_allowed_min: u32,
    pub log: Vec<Detection>,
}

impl MealDetector {
    pub fn new(settings: DetectorSettings) -> Self {
        MealDetector {
            inference: settings.network.inference(),
            settings,
            next_allowed_min: 0,
            log: Vec::new(),
        }
    }

    /// Can a meal be detected at `time_min` (not within the lock-out of the last)? When
    /// not, `detect` says no without looking at the features.
    pub fn ready(&self, time_min: u32) -> bool {
        time_min >= self.next_allowed_min
    }

    /// The estimated carbohydrate if a meal is detected now.
    pub fn detect(&mut self, time_min: u32, x: &[f64; features::N_FEATURES]) -> Option<f64> {
        if !self.ready(time_min) {
            return None;
        }
        let out = self.inference.forward(x);
        if out.probability() < self.settings.threshold {
            return None;
        }
        self.next_allowed_min = time_min + self.settings.lockout_min;
        let (lo, hi) = self.settings.carbs_range_g;
        Some(out.carbs_g.clamp(lo, hi))
    }
}
