//! The TOML scenario file as serde structs (`*Spec`). Unknown keys are errors. The arms'
//! tables and the scenario-wide tables hold settings of the registry (`settings`,
//! `world_settings`), checked and applied there; other range checks that concern one value
//! happen while parsing (so the error carries the value's line and column).

use super::settings::Value;
use serde::{Deserialize, Deserializer};
use std::collections::BTreeMap;
use std::path::PathBuf;
use toml::Spanned;

/// The whole scenario file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ScenarioSpec {
    /// Shown in reports and the default output directory; defaults to the file's stem.
    pub name: Option<Spanned<String>>,
    pub description: Option<String>,
    /// Sets several defaults at once to another group's conventions (`"ohsu_code"`: the
    /// OHSU code's integrator, exact pumps and rescue timing). Keys given explicitly win.
    pub preset: Option<Spanned<Preset>>,
    /// Which world the patients live in (`"free_living"`, the default since rule 6 of
    /// calibration/README.md: the variability of people in daily life, docs/model.md,
    /// "Free-living variability"; or `"plain"`: the paper's). It sets defaults only, after
    /// the preset; keys given win.
    pub world: Option<Spanned<World>>,
    /// Trial seed: the root of every random stream (default 1). `--seed` overrides it.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Cohort CSV, relative to the scenario file.
    pub cohort: Spanned<PathBuf>,
    pub meals: MealsSpec,
    /// The scenario-wide tables, each key a setting of `world_settings::WORLD_SETTINGS`.
    pub simulation: Option<SettingsTable>,
    pub sensor: Option<SettingsTable>,
    pub pumps: Option<SettingsTable>,
    pub rescue: Option<SettingsTable>,
    /// The circadian insulin-sensitivity cycle (off by default).
    pub circadian: Option<SettingsTable>,
    /// Free-living variability (off by default).
    pub variability: Option<SettingsTable>,
    /// Which glucose the outcome metrics use.
    pub outcomes: Option<SettingsTable>,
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
    /// What goes wrong (`[[hazards]]`), and how the hazards meet the arms (`[safety]`).
    #[serde(default)]
    pub hazards: Vec<Spanned<HazardSpec>>,
    pub safety: Option<Spanned<SafetySpec>>,
}

impl ScenarioSpec {
    /// The scenario-wide tables by name, in `world_settings::TABLES`' order.
    pub fn world_tables(&self) -> [(&'static str, &Option<SettingsTable>); 7] {
        [
            ("simulation", &self.simulation),
            ("sensor", &self.sensor),
            ("pumps", &self.pumps),
            ("rescue", &self.rescue),
            ("circadian", &self.circadian),
            ("variability", &self.variability),
            ("outcomes", &self.outcomes),
        ]
    }
}

/// A named set of defaults (README, "Matching the OHSU code").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum Preset {
    /// `simulation.integrator = "euler5"`, `pumps.exact = true`, `rescue.delay_min = 15`.
    OhsuCode,
}

impl Preset {
    /// The settings the preset gives, applied before the file's own keys (which win).
    pub fn settings(self) -> Vec<(&'static str, Value)> {
        match self {
            Preset::OhsuCode => vec![
                ("simulation.integrator", Value::Word("euler5".into())),
                ("pumps.exact", Value::Flag(true)),
                ("rescue.delay_min", Value::Number(15.0)),
            ],
        }
    }
}

/// The world the patients live in: a named set of `[variability]` and `[sensor]` defaults.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum World {
    /// The paper's world: each patient the same every day, meals absorbed as modelled, the
    /// sensor as `[sensor]` says (noise-free by default).
    Plain,
    /// People in daily life: every part of `[variability]` on at the published magnitudes
    /// (intraday profile, day-to-day, per-meal, per-dose, counting, bolus behaviour), EGP
    /// clipped at zero, and a Dexcom G6 sensor (docs/model.md,
    /// "Free-living variability", for each source).
    FreeLiving,
}

impl World {
    /// The world of a scenario that names none: the free-living world, which rule 6 of
    /// calibration/README.md chose (the validation suite's control arms lie nearer the
    /// published ones in it than in the plain world).
    pub const DEFAULT: World = World::FreeLiving;

    /// Every world, by its name in a scenario's `world` key.
    pub const ALL: [World; 2] = [World::Plain, World::FreeLiving];

    /// The name a scenario's `world` key gives it.
    pub fn name(self) -> &'static str {
        match self {
            World::Plain => "plain",
            World::FreeLiving => "free_living",
        }
    }

    /// The world of that name.
    pub fn from_name(name: &str) -> Option<World> {
        World::ALL.into_iter().find(|w| w.name() == name)
    }

    /// The settings the world gives, applied after the preset's and before the file's own
    /// keys (which win).
    pub fn settings(self) -> Vec<(&'static str, Value)> {
        match self {
            World::Plain => Vec::new(),
            World::FreeLiving => vec![
                // Each magnitude is a measurement in people, none a fit (docs/model.md,
                // "Free-living variability", where each source is read).
                // Visentin et al. 2015's intraday sensitivity classes, the pump's time-of-day
                // settings following them.
                (
                    "variability.sensitivity_profile",
                    Value::Word("visentin2015".into()),
                ),
                // Day-to-day CV of total daily insulin on a closed loop (Ruan et al. 2016):
                // it mixes sensitivity with intake, so an upper bound for sensitivity alone.
                ("variability.sensitivity_daily_cv", Value::Number(0.17)),
                // Between an identical meal's gastric emptying from test to test (CV 20-24%)
                // and the CGM peak time of free-living meals (87 +- 29 min, CV 33%).
                ("variability.meal_absorption_cv", Value::Number(0.30)),
                // Within-subject CV of a subcutaneous dose's effect, 15-25% (Heinemann 2002).
                ("variability.insulin_absorption_cv", Value::Number(0.16)),
                // Adults' carbohydrate counts (Brazeau et al. 2013, as we read it second hand):
                // about 63% of meals under-counted, mean absolute error about 21%.
                ("variability.carb_count_bias", Value::Number(-0.10)),
                ("variability.carb_count_sd", Value::Number(0.24)),
                // Adults' forgotten meal boluses, about a tenth of main meals (Ampudia-Blasco
                // et al. 2024, 7.5-12.2%), and late ones, 60-120 min after the meal, about
                // 0.32 a day (Adolfsson et al.'s cohort): a tenth of the rest, 90 min late.
                ("variability.missed_bolus_fraction", Value::Number(0.10)),
                ("variability.late_bolus_fraction", Value::Number(0.10)),
                ("variability.late_bolus_delay_min", Value::Number(90.0)),
                // The liver's glucose production stops at zero rather than turning into an
                // uptake without bound, as the UVA/Padova model's does by its own equation
                // (docs/model.md, "Free-living variability", says why it is in the world).
                ("simulation.clip_egp", Value::Flag(true)),
                ("sensor.kind", Value::Word("dexcom_g6".into())),
            ],
        }
    }
}

/// `[[exercise]]`: one session (Resalat 2019; docs/model.md, "Exercise").
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ExerciseSpec {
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

/// `[[hazards]]`: one thing that goes wrong (docs/hazards.md): its kind, when (one of
/// `start_min`, `daily_at_min`, `rate_per_day`), how long, how much, and for whom.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HazardSpec {
    pub name: Option<Spanned<String>>,
    pub kind: Spanned<String>,
    pub start_min: Option<Spanned<u32>>,
    pub daily_at_min: Option<Spanned<u32>>,
    pub rate_per_day: Option<Spanned<f64>>,
    pub duration_min: Option<Spanned<u32>>,
    pub magnitude: Option<Spanned<f64>>,
    pub offset_mg_dl: Option<Spanned<f64>>,
    pub alarm_after_u: Option<Spanned<f64>>,
    pub patients: Option<Spanned<Vec<String>>>,
}

/// `[safety]`: how the hazards meet the arms: `each` (every arm without hazards, and once
/// with each hazard alone) or `together` (every arm without, and with all of them).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SafetySpec {
    pub design: Spanned<SafetyDesign>,
}

/// How `[safety]` meets the hazards with the arms (docs/hazards.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum SafetyDesign {
    /// Each arm `A` without hazards and a copy `A+all` with all of them.
    Together,
    /// Each arm `A` without hazards and a copy `A+<name>` per hazard.
    Each,
}

/// `[[faults]]`: make one patient fail on purpose, in one arm or (without `arm`) in every
/// arm the fault applies to.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct FaultSpec {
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
pub(crate) struct SweepSpec {
    pub arm: Spanned<String>,
    pub setting: Spanned<String>,
    pub values: Spanned<Vec<toml::Value>>,
}

/// An arm's `[arms.<table>]`: keys and values, checked against `settings::SETTINGS` when the
/// arm is built (so one declaration serves the parser, sweeps and calibration).
pub(crate) type SettingsTable = Spanned<BTreeMap<String, Spanned<toml::Value>>>;

fn default_seed() -> u64 {
    1
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum MealSource {
    /// The T1DEXI-like generator.
    Generate,
    /// A meal log (`path`).
    Csv,
}

/// `[meals]`
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct MealsSpec {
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

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum ControllerKind {
    /// Basal + meal boluses by ICR for announced meals.
    StandardTherapy,
    /// The model predictive controller of Jacobs et al. 2025 (`[arms.mpc]`).
    Mpc,
    /// A program of the user's, in any language (`[arms.external]`).
    External,
    /// An object of the user's, supplied by the Python package at run time.
    Python,
}

/// `[[arms]]`
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ArmSpec {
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
    /// The program of `controller = "external"`.
    pub external: Option<Spanned<ExternalSpec>>,
}

/// `[arms.external]`: the program and how long to wait for each of its replies
/// (docs/external_controllers.md).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ExternalSpec {
    /// Program and arguments, run in the scenario file's directory.
    pub command: Spanned<Vec<String>>,
    /// Seconds (default `external::DEFAULT_TIMEOUT_S`).
    pub timeout_s: Option<Spanned<f64>>,
}

/// A number checked to lie in (0, HI] while parsing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Positive<const HI: i64>(pub f64);

impl<'de, const HI: i64> Deserialize<'de> for Positive<HI> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = f64::deserialize(d)?;
        if v.is_finite() && v > 0.0 && v <= HI as f64 {
            Ok(Positive(v))
        } else {
            Err(serde::de::Error::custom(format!(
                "{} is outside (0, {HI}]",
                crate::error::number(v)
            )))
        }
    }
}

/// A whole number of days, 1..=365.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Days(pub u32);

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
