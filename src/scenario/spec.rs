//! The TOML scenario file as serde structs (`*Spec`): every key, its unit and its default.
//! Unknown keys are errors. Range checks that concern one value happen while parsing (so the
//! error carries the value's line and column); checks across values are in `validate`.

use crate::closed_loop::cgm::SensorKind;
use crate::closed_loop::rescue::RescueSettings;
use crate::plant::pramlintide::GutSlowing;
use crate::plant::{IntegratorKind, PlantSettings};
use serde::{Deserialize, Deserializer};
use std::collections::BTreeMap;
use std::path::PathBuf;
use toml::Spanned;

/// The whole scenario file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    /// Shown in reports and the default output directory; defaults to the file's stem.
    pub name: Option<Spanned<String>>,
    pub description: Option<String>,
    /// Sets several defaults at once to another group's conventions (`"ohsu_code"`: the
    /// OHSU code's integrator, exact pumps and rescue timing). Keys given explicitly win.
    pub preset: Option<Spanned<Preset>>,
    /// Trial seed: the root of every random stream (default 1). `--seed` overrides it.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Cohort CSV, relative to the scenario file.
    pub cohort: Spanned<PathBuf>,
    pub meals: MealsSpec,
    #[serde(default)]
    pub simulation: SimulationSpec,
    #[serde(default)]
    pub sensor: SensorSpec,
    #[serde(default)]
    pub pumps: PumpsSpec,
    #[serde(default)]
    pub rescue: RescueSpec,
    /// The circadian insulin-sensitivity cycle (`[circadian]`; off by default).
    #[serde(default)]
    pub circadian: CircadianSpec,
    /// Which glucose the outcome metrics use (`[outcomes]`).
    #[serde(default)]
    pub outcomes: OutcomesSpec,
    /// At least one arm.
    pub arms: Spanned<Vec<ArmSpec>>,
    /// Grids over one setting of one arm, expanded into arms (`[[sweeps]]`).
    #[serde(default)]
    pub sweeps: Vec<SweepSpec>,
    /// Exercise sessions (`[[exercise]]`), for every patient or for the listed ones.
    #[serde(default)]
    pub exercise: Vec<Spanned<ExerciseSpec>>,
    /// Injected failures (`[[faults]]`), for testing how a pipeline handles them.
    #[serde(default)]
    pub faults: Vec<FaultSpec>,
}

/// A named set of defaults (README, "Matching the OHSU code").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// `simulation.integrator = "euler5"`, `pumps.exact = true`, `rescue.delay_min = 15`.
    OhsuCode,
}

/// `[[exercise]]`: one session (Resalat 2019; docs/model.md, "Exercise").
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExerciseSpec {
    /// Minute of the simulation at which the session starts (a multiple of 5).
    pub start_min: Spanned<u32>,
    /// Nominal length, minutes (a multiple of 5, 5..=600).
    pub duration_min: Spanned<u32>,
    /// Intensity, % of VO2max.
    pub intensity_pct_vo2max: Positive<100>,
    /// Fraction of the muscle mass at work.
    pub active_muscle_fraction: Positive<1>,
    /// Repeat the session at the same time every day of the simulation (default false).
    #[serde(default)]
    pub every_day: bool,
    /// Patient ids the session is for (default: every patient).
    pub patients: Option<Spanned<Vec<String>>>,
}

/// `[[faults]]`: make one patient fail on purpose, in one arm or (without `arm`) in every
/// arm the fault applies to.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    pub patient: Spanned<String>,
    pub arm: Option<Spanned<String>>,
    pub kind: Spanned<FaultKind>,
}

/// What goes wrong.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    /// Every MPC optimisation is given an empty feasible set, so the solver reports the
    /// problem infeasible and the controller falls back to basal (MPC arms only).
    QpUnsolvable,
    /// The simulation of the patient panics.
    Panic,
}

/// `[[sweeps]]`: the arm named `arm` is replaced by one arm per value of `setting`, named
/// `<arm>_<value>`, in place. `setting` is an arm key (`mpc.insulin_weight`, ...; see
/// `settings::SETTINGS`); values are numbers or words (`"none"`, `"aware"`, ...).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    pub arm: Spanned<String>,
    pub setting: Spanned<String>,
    pub values: Spanned<Vec<toml::Value>>,
}

/// An arm's `[arms.<table>]`: keys and values, checked against `settings::SETTINGS` when the
/// arm is built (so one declaration serves the parser, sweeps and calibration).
pub type SettingsTable = Spanned<BTreeMap<String, Spanned<toml::Value>>>;

fn default_seed() -> u64 {
    1
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MealSource {
    /// The T1DEXI-like generator.
    Generate,
    /// A meal log (`path`).
    Csv,
}

/// `[meals]`
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MealsSpec {
    pub source: MealSource,
    /// generate: fewest days per patient (default 3).
    #[serde(default = "default_min_days")]
    pub min_days: Spanned<Days>,
    /// generate: most days per patient (default 12).
    #[serde(default = "default_max_days")]
    pub max_days: Spanned<Days>,
    /// csv: the meal log, relative to the scenario file.
    pub path: Option<Spanned<PathBuf>>,
    /// csv: days to simulate for every patient (default: through each patient's last logged day).
    pub days: Option<Spanned<Days>>,
}

fn default_min_days() -> Spanned<Days> {
    Spanned::new(0..0, Days(3))
}
fn default_max_days() -> Spanned<Days> {
    Spanned::new(0..0, Days(12))
}

/// `[simulation]`
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSpec {
    /// Every patient starts at its steady state for this glucose, mg/dL (default 160, as OHSU).
    /// Optional keys here and below are those a preset or a cohort's model has a say in: the
    /// defaults are applied in `devices`, knowing whether the file gave the key, and where.
    pub start_glucose_mg_dl: Option<Spanned<Bounded<40, 400>>>,
    /// `rk4` (default; accurate) or `euler5` (the OHSU code's forward Euler at 5 min).
    pub integrator: Option<Spanned<IntegratorKind>>,
    /// RK4 substep, minutes: 0.25, 0.5, 1, 2.5 or 5 (default 1).
    #[serde(default = "default_substep")]
    pub rk4_substep_min: Substep,
    /// Clip endogenous glucose production at zero (default false, as OHSU).
    #[serde(default = "default_clip_egp")]
    pub clip_egp: bool,
    /// Which pramlintide sensitivity slows which gut transfer: `seed` (default), `swapped`, `none`.
    #[serde(default = "default_gut_slowing")]
    pub pramlintide_gut: GutSlowing,
}

impl Default for SimulationSpec {
    fn default() -> Self {
        SimulationSpec {
            start_glucose_mg_dl: None,
            integrator: None,
            rk4_substep_min: default_substep(),
            clip_egp: default_clip_egp(),
            pramlintide_gut: default_gut_slowing(),
        }
    }
}

/// Default of `simulation.start_glucose_mg_dl`, mg/dL.
pub const DEFAULT_START_GLUCOSE_MG_DL: f64 = 160.0;
// The plant's own defaults (`PlantSettings::default()`, stated there once).
fn default_substep() -> Substep {
    Substep(PlantSettings::default().rk4_substep_min)
}
fn default_clip_egp() -> bool {
    PlantSettings::default().clip_egp
}
fn default_gut_slowing() -> GutSlowing {
    PlantSettings::default().gut_slowing
}

/// `[sensor]`
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    /// `ideal` (default, OHSU-faithful), `breton2008`, `dexcom_g6` or `ohsu` (the OHSU
    /// group's simulator's CGM).
    #[serde(default = "default_sensor")]
    pub kind: SensorKind,
    /// Reporting range [low, high], mg/dL. Default: none for `ideal`, [40, 400] otherwise.
    pub clip_mg_dl: Option<Spanned<[f64; 2]>>,
    /// Blood-to-interstitial lag time constant, minutes (default 0: none).
    #[serde(default = "default_lag")]
    pub lag_min: Bounded<0, 60>,
}

impl Default for SensorSpec {
    fn default() -> Self {
        SensorSpec {
            kind: default_sensor(),
            clip_mg_dl: None,
            lag_min: default_lag(),
        }
    }
}

// The defaults of a scenario that says nothing (`settings::default_loop_settings`).
fn default_sensor() -> SensorKind {
    super::settings::default_loop_settings().sensor.kind
}
fn default_lag() -> Bounded<0, 60> {
    Bounded(super::settings::default_loop_settings().sensor.lag_min)
}

/// `[circadian]`: insulin sensitivity x (1 + amplitude sin(2 pi t / 24 h + phase)).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CircadianSpec {
    /// Relative amplitude in [0, 0.5] (default 0: no cycle; the OHSU code's is 0.2).
    pub amplitude: Option<Spanned<f64>>,
    /// `subject_number` (default, the OHSU code's rule), `random` or `aligned`.
    pub phase: Option<Spanned<crate::plant::circadian::PhaseRule>>,
}

/// `[outcomes]`
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutcomesSpec {
    /// `cgm` (default: the paper's "Mean CGM") or `plasma`.
    #[serde(default)]
    pub signal: crate::closed_loop::OutcomeSignal,
}

/// `[pumps]`
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PumpsSpec {
    /// Insulin increment, U (default 0.05).
    pub insulin_increment_u: Option<Spanned<Positive<1>>>,
    /// Most insulin in one 5-min period, U (default 25: a maximum bolus).
    pub insulin_max_per_step_u: Option<Spanned<Positive<100>>>,
    /// Pramlintide increment, mcg (default 0.3: 0.05 U of a 6 mcg/U co-formulation).
    pub pramlintide_increment_mcg: Option<Spanned<Positive<60>>>,
    /// Most pramlintide in one 5-min period, mcg (default 150: 25 U x 6 mcg/U).
    pub pramlintide_max_per_step_mcg: Option<Spanned<Positive<1000>>>,
    /// Deliver every dose exactly as commanded: no increments, no limit per period, as the
    /// OHSU code does (default false, true under the `ohsu_code` preset). Excludes the four
    /// keys above.
    pub exact: Option<bool>,
}

/// Defaults of the pump keys: insulin increment and most per period (U), pramlintide
/// increment and most per period (mcg).
pub const DEFAULT_PUMPS: [f64; 4] = [0.05, 25.0, 0.3, 150.0];

/// `[rescue]` (the OHSU rule; on by default). Every default is `RescueSettings::default()`'s
/// (src/closed_loop/rescue.rs), stated there once.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RescueSpec {
    #[serde(default = "default_true")]
    pub enabled: bool,
    /// CGM below this triggers a rescue, mg/dL.
    #[serde(default = "default_rescue_threshold")]
    pub threshold_mg_dl: Bounded<40, 120>,
    /// Carbohydrate per rescue, g.
    #[serde(default = "default_rescue_carbs")]
    pub carbs_g: Bounded<1, 100>,
    /// Minutes from the low reading to eating (15 under the `ohsu_code` preset).
    pub delay_min: Option<Minutes>,
    /// Minutes after a rescue is eaten before glucose is checked again.
    #[serde(default = "default_rescue_recheck")]
    pub recheck_min: Minutes,
    /// Time-to-peak of rescue absorption, min (default 20).
    #[serde(default = "default_rescue_tmax")]
    pub tmax_min: Bounded<1, 120>,
}

impl Default for RescueSpec {
    fn default() -> Self {
        RescueSpec {
            enabled: true,
            threshold_mg_dl: default_rescue_threshold(),
            carbs_g: default_rescue_carbs(),
            delay_min: None,
            recheck_min: default_rescue_recheck(),
            tmax_min: default_rescue_tmax(),
        }
    }
}

fn default_true() -> bool {
    true
}
fn default_rescue_threshold() -> Bounded<40, 120> {
    Bounded(RescueSettings::default().threshold_mg_dl)
}
fn default_rescue_carbs() -> Bounded<1, 100> {
    Bounded(RescueSettings::default().carbs_g)
}
/// Default of `rescue.delay_min`, minutes.
pub const DEFAULT_RESCUE_DELAY_MIN: u32 = RescueSettings::DEFAULT_DELAY_MIN;
fn default_rescue_recheck() -> Minutes {
    Minutes(RescueSettings::default().recheck_min)
}
fn default_rescue_tmax() -> Bounded<1, 120> {
    Bounded(PlantSettings::default().rescue_tmax_min)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// Basal + meal boluses by ICR for announced meals.
    StandardTherapy,
    /// The model predictive controller of Jacobs et al. 2025 (`[arms.mpc]`).
    Mpc,
}

/// `[[arms]]`
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmSpec {
    /// Unique; letters, digits, `_`, `-`, `.`, starting with a letter or digit.
    pub name: Spanned<String>,
    pub controller: ControllerKind,
    pub announce: Option<SettingsTable>,
    /// Options of `controller = "standard_therapy"`.
    pub standard_therapy: Option<SettingsTable>,
    /// Options of `controller = "mpc"`.
    pub mpc: Option<SettingsTable>,
    /// How pramlintide is delivered (default: none).
    pub pramlintide: Option<SettingsTable>,
    /// Meal detection and dosing for `controller = "mpc"` (default: off).
    pub mdd: Option<SettingsTable>,
}

/// A number checked against [LO, HI] while parsing, so errors carry its location.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Bounded<const LO: i64, const HI: i64>(pub f64);

impl<'de, const LO: i64, const HI: i64> Deserialize<'de> for Bounded<LO, HI> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = f64::deserialize(d)?;
        if v.is_finite() && (LO as f64..=HI as f64).contains(&v) {
            Ok(Bounded(v))
        } else {
            Err(serde::de::Error::custom(format!(
                "{v} is outside [{LO}, {HI}]"
            )))
        }
    }
}

/// A number checked to lie in (0, HI] while parsing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Positive<const HI: i64>(pub f64);

impl<'de, const HI: i64> Deserialize<'de> for Positive<HI> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = f64::deserialize(d)?;
        if v.is_finite() && v > 0.0 && v <= HI as f64 {
            Ok(Positive(v))
        } else {
            Err(serde::de::Error::custom(format!(
                "{v} is outside (0, {HI}]"
            )))
        }
    }
}

/// A whole number of days, 1..=365.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Days(pub u32);

impl<'de> Deserialize<'de> for Days {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = i64::deserialize(d)?;
        if (1..=365).contains(&v) {
            Ok(Days(v as u32))
        } else {
            Err(serde::de::Error::custom(format!(
                "{v} days is outside [1, 365]"
            )))
        }
    }
}

/// A whole number of minutes, 0..=1440.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Minutes(pub u32);

impl<'de> Deserialize<'de> for Minutes {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = i64::deserialize(d)?;
        if (0..=1440).contains(&v) {
            Ok(Minutes(v as u32))
        } else {
            Err(serde::de::Error::custom(format!(
                "{v} minutes is outside [0, 1440]"
            )))
        }
    }
}

/// An RK4 substep that divides the 5-min control period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Substep(pub f64);

impl<'de> Deserialize<'de> for Substep {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = f64::deserialize(d)?;
        if [0.25, 0.5, 1.0, 2.5, 5.0].contains(&v) {
            Ok(Substep(v))
        } else {
            Err(serde::de::Error::custom(format!(
                "{v} is not one of 0.25, 0.5, 1, 2.5, 5 (min)"
            )))
        }
    }
}
