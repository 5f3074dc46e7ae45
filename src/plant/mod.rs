//! The virtual patient's body: a [`Plant`] takes delivered doses and eaten carbohydrate and
//! returns plasma glucose. It knows nothing of controllers, sensors or pumps; cohorts use its
//! steady state to derive therapy settings, the closed loop simulates it.
//!
//! Doses cross this boundary in device units (U of insulin, mcg of pramlintide, g of
//! carbohydrate); each plant converts them to its own per-kg units internally.

pub mod circadian;
pub mod exercise;
pub mod integrator;
pub mod ohsu;
pub mod pramlintide;
pub mod steady_state;
pub mod uva_padova;

pub use ohsu::{OhsuParams, OhsuPlant};
use pramlintide::GutSlowing;

/// A scenario setting a plant model cannot take: the key (as the scenario names it), and why.
/// Each model lists its own ([`uva_padova::SCENARIO_REFUSALS`]); the scenario reader refuses
/// a scenario that sets one, naming the key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Refusal {
    /// `simulation.integrator` (refused when it is `euler5`, the OHSU code's scheme),
    /// `simulation.start_glucose_mg_dl` or `exercise`.
    pub key: &'static str,
    pub why: &'static str,
}

/// Integration method of the plant.
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum IntegratorKind {
    /// The OHSU code's scheme (for comparison with their numbers): forward Euler with h = 5
    /// min on the glucose, insulin and pramlintide states, the meal and rescue guts advanced
    /// exactly over each step (their rates frozen at its start), so that the appearance
    /// entering glucose is the closed form sampled every 5 min, as the authors compute it.
    Euler5,
    /// Classical RK4 on substeps of `rk4_substep_min` (default 1 min): the accurate default.
    Rk4,
}

impl IntegratorKind {
    pub const ALL: [IntegratorKind; 2] = [IntegratorKind::Rk4, IntegratorKind::Euler5];

    /// The name as a scenario writes it.
    pub fn name(self) -> &'static str {
        match self {
            IntegratorKind::Rk4 => "rk4",
            IntegratorKind::Euler5 => "euler5",
        }
    }
}

/// Plant options that a scenario may set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantSettings {
    pub integrator: IntegratorKind,
    /// RK4 substep, minutes; must divide the 5-min control period.
    pub rk4_substep_min: f64,
    /// Clip endogenous production EGP0*(1 - x3) at zero (the OHSU code does not).
    pub clip_egp: bool,
    pub gut_slowing: GutSlowing,
    /// Time-to-peak of the rescue-carbohydrate gut, minutes (OHSU: 20).
    pub rescue_tmax_min: f64,
}

impl Default for PlantSettings {
    fn default() -> Self {
        PlantSettings {
            integrator: IntegratorKind::Rk4,
            rk4_substep_min: 1.0,
            clip_egp: false,
            gut_slowing: GutSlowing::Paper,
            rescue_tmax_min: 20.0,
        }
    }
}

/// Where eaten carbohydrate is absorbed from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CarbRoute {
    /// A meal or snack (gut time constant tmaxG).
    Meal,
    /// Rescue carbohydrate (its own, faster gut).
    Rescue,
}

/// A failure of the simulation of one patient, recorded as that patient's status.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    #[error("integration diverged at minute {time_min}: state {state} = {value}")]
    Diverged {
        time_min: u32,
        state: &'static str,
        value: f64,
    },
}

/// Doses delivered evenly over `minutes` as rates per kg of `weight_kg`: insulin in `per_u`
/// of the model's units per U (mU, pmol) per kg per minute, pramlintide in pg/kg/min.
pub(crate) fn rates_per_kg(
    insulin_u: f64,
    pramlintide_mcg: f64,
    minutes: f64,
    weight_kg: f64,
    per_u: f64,
) -> (f64, f64) {
    (
        insulin_u * per_u / weight_kg / minutes,
        pramlintide_mcg * crate::units::PG_PER_MCG / weight_kg / minutes,
    )
}

/// `Ok` when every state is finite and the first `positive` of them (masses that must stay
/// above zero) are; otherwise the first offender, at `time_min`.
pub(crate) fn check_state(
    state: &[f64],
    names: &[&'static str],
    positive: usize,
    time_min: u32,
) -> Result<(), PlantError> {
    match state
        .iter()
        .enumerate()
        .find(|&(i, &v)| !v.is_finite() || (i < positive && v <= 0.0))
    {
        Some((i, &value)) => Err(PlantError::Diverged {
            time_min,
            state: names[i],
            value,
        }),
        None => Ok(()),
    }
}

/// A body that can be dosed, fed and advanced in time.
pub trait Plant: Send {
    /// Plasma glucose now, mg/dL.
    fn glucose_mg_dl(&self) -> f64;
    /// The glucose a sensor sees now, mg/dL: plasma glucose unless the model has an
    /// interstitial compartment of its own.
    fn sensed_glucose_mg_dl(&self) -> f64 {
        self.glucose_mg_dl()
    }
    /// Exercise's effect from now on, until changed (held across periods).
    fn exercise(&mut self, m: exercise::Multipliers);
    /// Insulin sensitivity x `factor` from now on, until changed (the circadian cycle;
    /// 1 = the patient's own). Which parameters it scales is the model's (docs/model.md).
    fn insulin_sensitivity(&mut self, factor: f64);
    /// The meal gut's transfer rates x `factor` from now on, until changed (day-to-day
    /// variability of absorption; 1 = the patient's own). Which rates it scales is the
    /// model's (docs/hazards.md).
    fn meal_absorption(&mut self, factor: f64);
    /// Carbohydrate eaten now (an impulse into the chosen gut), grams.
    fn eat(&mut self, carbs_g: f64, route: CarbRoute);
    /// Advances `period_min` minutes, with `insulin_u` and `pramlintide_mcg` delivered at a
    /// constant rate across the period. `now_min` is the time at the start (for errors).
    fn advance(
        &mut self,
        now_min: u32,
        period_min: u32,
        insulin_u: f64,
        pramlintide_mcg: f64,
    ) -> Result<(), PlantError>;
}
