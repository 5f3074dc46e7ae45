//! Controllers decide insulin (and pramlintide) every control period from an [`Observation`]:
//! exactly what a real device knows. The type has no field for plant states, plant parameters
//! or true meals, so the compiler keeps controllers honest.

pub mod external;
pub mod hosted;
pub mod mpc;
pub mod protocol;
pub mod standard_therapy;

pub use mpc::{Mpc, MpcSettings, PramlintidePlan};
pub use standard_therapy::{StandardTherapy, StandardTherapySettings};

use crate::cohort::Therapy;

/// A meal as the user announced it to the device.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Announcement {
    /// When the user says the meal starts, minutes from the simulation start.
    pub meal_time_min: u32,
    pub carbs_g: f64,
}

/// What the device has recorded so far, one entry per past control period (oldest first).
#[derive(Clone, Debug, Default)]
pub struct DeviceHistory {
    pub cgm_mg_dl: Vec<f64>,
    pub insulin_u: Vec<f64>,
    pub pramlintide_mcg: Vec<f64>,
}

/// Everything a controller may see at one control period.
#[derive(Clone, Copy, Debug)]
pub struct Observation<'a> {
    /// Start of this control period, minutes from the simulation start.
    pub time_min: u32,
    /// Minute of the day (0-1439) at `time_min`: the device's clock.
    pub minute_of_day: u32,
    /// The CGM reading at `time_min`, mg/dL.
    pub cgm_mg_dl: f64,
    /// Past readings and the doses the pumps actually delivered.
    pub history: &'a DeviceHistory,
    /// The patient's programmed therapy settings.
    pub therapy: &'a Therapy,
    /// The patient's body weight, kg (known to the clinic).
    pub weight_kg: f64,
    /// Meals announced during this period (empty when announcements are off).
    pub announced: &'a [Announcement],
}

/// Doses requested for this control period; the pumps round and limit them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Command {
    pub insulin_u: f64,
    pub pramlintide_mcg: f64,
}

/// A dosing algorithm, run once per control period per patient.
pub trait Controller: Send {
    fn step(&mut self, obs: &Observation<'_>) -> Command;
    /// Periods in which the algorithm failed and a safe fallback was delivered instead.
    fn fallbacks(&self) -> u32 {
        0
    }
    /// The meal detector's log, if this controller has one.
    fn detections(&self) -> Option<&[crate::closed_loop::meal_detector::Detection]> {
        None
    }
    /// Why the controller cannot go on (an external controller that died, hung or answered
    /// garbage): the loop stops and the patient fails with this reason.
    fn failure(&self) -> Option<String> {
        None
    }
}
