//! Meal detection and dosing (MDD): meals are never announced; a neural network sees CGM,
//! insulin and time and says "meal now, about N grams"; the dose is chosen on a digital twin;
//! a safety layer drops doses predicted to bring glucose below 70 mg/dL (model.md section 6).
//!
//! The detector fires when the network's meal probability reaches `threshold` and no
//! detection happened in the last `lockout_min` minutes (one meal, one dose). On a detection
//! the estimated carbohydrate enters the MPC's process model, so a pram-aware MPC knows the
//! meal will linger.

pub mod dosing;
pub mod features;
pub mod network;

use dosing::DosingSettings;
use network::Network;
use std::sync::Arc;

/// A detection, as logged by the device.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    pub time_min: u32,
    pub carbs_g: f64,
    /// Meal bolus chosen by the twin, U (before pump rounding).
    pub bolus_u: f64,
}

/// Which model the dosing twin replays candidate boluses on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TwinModel {
    /// The MPC's process model without pramlintide: the meal detection and dosing
    /// component as a separate algorithm that knows nothing of pramlintide, as the seed's
    /// evidence suggests (its MDD doses nearly the same units per day in the pram-aware and
    /// pram-unaware arms, 4.75 and 4.92).
    InsulinOnly,
    /// The controller's own process model (pram-aware in aware arms): the twin then sees
    /// the slowed gut and doses for a slower meal.
    Controller,
}

/// Does a detection come with a bolus?
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DetectionDose {
    /// The twin chooses a meal bolus (the seed's MDD).
    Twin,
    /// No bolus: the detected carbohydrate only informs the MPC's model.
    None,
}

#[derive(Clone, Debug, PartialEq)]
pub struct MddSettings {
    pub network: Arc<Network>,
    pub threshold: f64,
    pub lockout_min: u32,
    /// Detected carbohydrate is clamped to this range, g.
    pub carbs_range_g: (f64, f64),
    pub dosing: DosingSettings,
    pub twin_model: TwinModel,
    pub dose: DetectionDose,
}

impl MddSettings {
    /// The detector with these weights and every default (README "Calibration").
    pub fn new(network: Arc<Network>) -> Self {
        MddSettings {
            network,
            threshold: 0.65,
            lockout_min: 120,
            carbs_range_g: (5.0, 150.0),
            dosing: DosingSettings::default(),
            twin_model: TwinModel::InsulinOnly,
            dose: DetectionDose::Twin,
        }
    }
}

/// The stateful detector of one patient.
#[derive(Clone, Debug)]
pub struct MealDetector {
    settings: MddSettings,
    next_allowed_min: u32,
    pub log: Vec<Detection>,
}

impl MealDetector {
    pub fn new(settings: MddSettings) -> Self {
        MealDetector {
            settings,
            next_allowed_min: 0,
            log: Vec::new(),
        }
    }

    pub fn settings(&self) -> &MddSettings {
        &self.settings
    }

    /// The estimated carbohydrate if a meal is detected now.
    pub fn detect(&mut self, time_min: u32, x: &[f64; features::N_FEATURES]) -> Option<f64> {
        if time_min < self.next_allowed_min {
            return None;
        }
        let out = self.settings.network.forward(x);
        if out.probability() < self.settings.threshold {
            return None;
        }
        self.next_allowed_min = time_min + self.settings.lockout_min;
        let (lo, hi) = self.settings.carbs_range_g;
        Some(out.carbs_g.clamp(lo, hi))
    }
}
