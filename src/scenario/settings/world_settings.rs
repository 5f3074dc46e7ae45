//! The scenario-wide settings (`[simulation]`, `[sensor]`, `[pumps]`, `[rescue]`,
//! `[circadian]`, `[variability]`, `[outcomes]`), declared once in the same registry as the arm settings
//! ([`super::settings`]), and the checks a scenario's shared world must pass as a whole.
//!
//! Every route that sets one (the scenario file, a `--settings` fragment, a calibration
//! parameter) writes it with [`super::apply_scenario`] and then runs
//! [`check_world`], so a value is refused the same way whichever route it takes. Defaults
//! are what [`LoopSettings::default`] holds (each part states its own where it is defined).

use super::setting::{Domain, Scope, Setting, Value, flag, named, number, positive, real};
use crate::closed_loop::cgm::SensorKind;
use crate::closed_loop::pump::PumpLimits;
use crate::closed_loop::variability::SensitivityProfile;
use crate::closed_loop::{DEFAULT_START_GLUCOSE_MG_DL, LoopSettings, OutcomeSignal};
use crate::cohort::VirtualPatient;
use crate::plant::IntegratorKind;
use crate::plant::circadian::PhaseRule;
use crate::plant::pramlintide::GutSlowing;
use crate::scenario::Arm;
use std::collections::BTreeMap;
use toml::Spanned;

/// A noisy sensor's reporting range unless the scenario gives one, mg/dL.
pub(crate) const DEFAULT_CLIP_MG_DL: (f64, f64) = (40.0, 400.0);

/// The largest circadian amplitude a scenario may ask for (a 50% swing is past the
/// day-to-night changes in insulin sensitivity reported in people).
pub(crate) const MAX_CIRCADIAN_AMPLITUDE: f64 = 0.5;

/// The scenario-wide tables, in the order a scenario is read.
pub const TABLES: [&str; 7] = [
    "simulation",
    "sensor",
    "pumps",
    "rescue",
    "circadian",
    "variability",
    "outcomes",
];

/// A scenario-wide setting: no arm has it, and an arm refuses it.
const fn world(
    key: &'static str,
    domain: Domain,
    unit: &'static str,
    doc: &'static str,
    get: fn(&LoopSettings) -> Value,
    set: fn(&mut LoopSettings, &Value) -> Result<(), String>,
) -> Setting {
    Setting {
        key,
        scope: Scope::Scenario { get, set },
        domain,
        unit,
        doc,
        get: not_in_an_arm,
        set: refused_in_an_arm,
    }
}

fn not_in_an_arm(_: &Arm) -> Option<Value> {
    None
}
fn refused_in_an_arm(_: &mut Arm, _: &Value) -> Result<(), String> {
    Err(
        "a scenario-wide setting: write it in the scenario's own table (e.g. [sensor]), not in \
         an arm"
            .into(),
    )
}

/// A pump key's setter refuses exact pumps, which have no increment and no limit.
fn limits_mut(pump: &mut PumpLimits) -> Result<&mut PumpLimits, String> {
    if pump.is_exact() {
        Err(
            "the pumps are exact (pumps.exact = true, or preset = \"ohsu_code\"), with no \
             increment and no limit: set pumps.exact = false to give one"
                .into(),
        )
    } else {
        Ok(pump)
    }
}

/// Every scenario-wide setting. Order: the README's, and the order in which a table's keys
/// are applied (`pumps.exact` before the keys it excludes, `sensor.kind` before the clip it
/// defaults).
pub(crate) static WORLD_SETTINGS: &[Setting] = &[
    world(
        "simulation.start_glucose_mg_dl",
        real(40.0, 400.0),
        "mg/dL",
        "every OHSU patient starts at its steady state for this glucose (a UVA/Padova patient \
         starts at its own basal steady state and refuses the key)",
        |s| Value::Number(s.start_glucose_mg_dl),
        |s, v| {
            s.start_glucose_mg_dl = number(v);
            Ok(())
        },
    ),
    world(
        "simulation.integrator",
        Domain::Word(&["rk4", "euler5"]),
        "",
        "`rk4` (accurate) or `euler5` (the OHSU code's forward Euler at 5 min; OHSU plant only)",
        |s| Value::Word(s.plant.integrator.name().into()),
        |s, v| {
            s.plant.integrator = named(&IntegratorKind::ALL, IntegratorKind::name, v);
            Ok(())
        },
    ),
    world(
        "simulation.rk4_substep_min",
        Domain::Choice(&[0.25, 0.5, 1.0, 2.5, 5.0]),
        "min",
        "RK4 substep (divides the 5-min control period)",
        |s| Value::Number(s.plant.rk4_substep_min),
        |s, v| {
            s.plant.rk4_substep_min = number(v);
            Ok(())
        },
    ),
    world(
        "simulation.clip_egp",
        Domain::Flag,
        "",
        "clip endogenous glucose production at zero (the OHSU code does not)",
        |s| Value::Flag(s.plant.clip_egp),
        |s, v| {
            s.plant.clip_egp = flag(v);
            Ok(())
        },
    ),
    world(
        "simulation.pramlintide_gut",
        Domain::Word(&["paper", "swapped", "none"]),
        "",
        "which pramlintide sensitivity slows which gut transfer: `paper` (SfP1 on gut -> \
         second compartment, SfP2 on second compartment -> plasma, the paper's Eqs 1-2), \
         `swapped`, or `none` (a control experiment)",
        |s| Value::Word(s.plant.gut_slowing.name().into()),
        |s, v| {
            s.plant.gut_slowing = named(&GutSlowing::ALL, GutSlowing::name, v);
            Ok(())
        },
    ),
    world(
        "sensor.kind",
        Domain::Word(&["ideal", "breton2008", "dexcom_g6", "ohsu"]),
        "",
        "the CGM: `ideal` (plasma glucose exactly, as the OHSU code), `breton2008`, \
         `dexcom_g6` (Vettoretti 2019) or `ohsu` (the OHSU simulator's: 3.78-min \
         interstitial step, 0.95 + 0.004/day gain, +6.35 mg/dL, AR(2) noise)",
        |s| Value::Word(s.sensor.kind.name().into()),
        |s, v| {
            let kind = named(&SensorKind::ALL, SensorKind::name, v);
            // A noisy sensor reports within [40, 400] mg/dL unless the scenario says.
            if kind != SensorKind::Ideal && s.sensor.clip_mg_dl.is_none() {
                s.sensor.clip_mg_dl = Some(DEFAULT_CLIP_MG_DL);
            }
            s.sensor.kind = kind;
            Ok(())
        },
    ),
    world(
        "sensor.clip_mg_dl",
        Domain::Interval {
            lo: 0.0,
            hi: 1000.0,
            word: "none",
        },
        "mg/dL",
        "reporting range: readings outside are clipped to it (a noisy kind set without one \
         reports within [40, 400])",
        |s| match s.sensor.clip_mg_dl {
            Some((lo, hi)) => Value::Pair(lo, hi),
            None => Value::Word("none".into()),
        },
        |s, v| {
            s.sensor.clip_mg_dl = match v {
                Value::Pair(lo, hi) => Some((*lo, *hi)),
                _ => None,
            };
            Ok(())
        },
    ),
    world(
        "sensor.lag_min",
        real(0.0, 60.0),
        "min",
        "blood-to-interstitial lag time constant (0: none; the ohsu kind has its own)",
        |s| Value::Number(s.sensor.lag_min),
        |s, v| {
            s.sensor.lag_min = number(v);
            Ok(())
        },
    ),
    world(
        "pumps.exact",
        Domain::Flag,
        "",
        "deliver every dose exactly as commanded, with no increment and no limit per period, \
         as the OHSU code does (excludes the four keys below); `false` restores their defaults",
        |s| Value::Flag(s.insulin_pump.is_exact() && s.pramlintide_pump.is_exact()),
        |s, v| {
            if flag(v) {
                s.insulin_pump = PumpLimits::EXACT;
                s.pramlintide_pump = PumpLimits::EXACT;
            } else if s.insulin_pump.is_exact() {
                s.insulin_pump = PumpLimits::DEFAULT_INSULIN;
                s.pramlintide_pump = PumpLimits::DEFAULT_PRAMLINTIDE;
            }
            Ok(())
        },
    ),
    world(
        "pumps.insulin_increment_u",
        positive(1.0),
        "U",
        "insulin pump increment",
        |s| Value::Number(s.insulin_pump.increment),
        |s, v| {
            limits_mut(&mut s.insulin_pump)?.increment = number(v);
            Ok(())
        },
    ),
    world(
        "pumps.insulin_max_per_step_u",
        positive(100.0),
        "U",
        "most insulin in one 5-min period (a maximum bolus)",
        |s| Value::Number(s.insulin_pump.max_per_period),
        |s, v| {
            limits_mut(&mut s.insulin_pump)?.max_per_period = number(v);
            Ok(())
        },
    ),
    world(
        "pumps.pramlintide_increment_mcg",
        positive(60.0),
        "mcg",
        "pramlintide pump increment (0.3: 0.05 U of a 6 mcg/U co-formulation)",
        |s| Value::Number(s.pramlintide_pump.increment),
        |s, v| {
            limits_mut(&mut s.pramlintide_pump)?.increment = number(v);
            Ok(())
        },
    ),
    world(
        "pumps.pramlintide_max_per_step_mcg",
        positive(1000.0),
        "mcg",
        "most pramlintide in one 5-min period (150: 25 U x 6 mcg/U)",
        |s| Value::Number(s.pramlintide_pump.max_per_period),
        |s, v| {
            limits_mut(&mut s.pramlintide_pump)?.max_per_period = number(v);
            Ok(())
        },
    ),
    world(
        "rescue.enabled",
        Domain::Flag,
        "",
        "the OHSU rescue rule: carbohydrate when the CGM reads below the threshold",
        |s| Value::Flag(s.rescue.enabled),
        |s, v| {
            s.rescue.enabled = flag(v);
            Ok(())
        },
    ),
    world(
        "rescue.threshold_mg_dl",
        real(40.0, 120.0),
        "mg/dL",
        "a CGM reading below this starts a rescue",
        |s| Value::Number(s.rescue.threshold_mg_dl),
        |s, v| {
            s.rescue.threshold_mg_dl = number(v);
            Ok(())
        },
    ),
    world(
        "rescue.carbs_g",
        real(1.0, 100.0),
        "g",
        "carbohydrate per rescue",
        |s| Value::Number(s.rescue.carbs_g),
        |s, v| {
            s.rescue.carbs_g = number(v);
            Ok(())
        },
    ),
    world(
        "rescue.delay_min",
        Domain::Whole { lo: 0, hi: 1440 },
        "min",
        "from the low reading to eating (15 under preset = \"ohsu_code\")",
        |s| Value::Number(f64::from(s.rescue.delay_min)),
        |s, v| {
            s.rescue.delay_min = number(v) as u32;
            Ok(())
        },
    ),
    world(
        "rescue.recheck_min",
        Domain::Whole { lo: 0, hi: 1440 },
        "min",
        "after a rescue is eaten, before glucose is checked again",
        |s| Value::Number(f64::from(s.rescue.recheck_min)),
        |s, v| {
            s.rescue.recheck_min = number(v) as u32;
            Ok(())
        },
    ),
    world(
        "rescue.tmax_min",
        real(1.0, 120.0),
        "min",
        "time-to-peak of rescue-carbohydrate absorption (its own gut, faster than a meal's)",
        |s| Value::Number(s.plant.rescue_tmax_min),
        |s, v| {
            s.plant.rescue_tmax_min = number(v);
            Ok(())
        },
    ),
    world(
        "circadian.amplitude",
        real(0.0, MAX_CIRCADIAN_AMPLITUDE),
        "",
        "insulin sensitivity x (1 + amplitude sin(2 pi t / 24 h + phase)): OHSU's Sf1-3, \
         UVA/Padova's Vmx and kp3 (docs/model.md); 0 = none (the OHSU code's cycle has 0.2)",
        |s| Value::Number(s.circadian.amplitude),
        |s, v| {
            s.circadian.amplitude = number(v);
            Ok(())
        },
    ),
    world(
        "circadian.phase",
        Domain::Word(&["subject_number", "random", "aligned"]),
        "",
        "each patient's phase: `subject_number` (2 pi x 0.77 x the number ending its id, the \
         OHSU code's), `random` (seeded per patient) or `aligned` (0)",
        |s| Value::Word(s.circadian.phase.name().into()),
        |s, v| {
            s.circadian.phase = named(&PhaseRule::ALL, PhaseRule::name, v);
            Ok(())
        },
    ),
    world(
        "variability.sensitivity_profile",
        Domain::Word(&["none", "visentin2015"]),
        "",
        "an intraday insulin-sensitivity profile per patient: `visentin2015` draws one of \
         Visentin et al. 2015's seven breakfast/lunch/dinner classes (levels at 04:00, 11:00, \
         17:00, low = N(0.40, 0.23) of high, day mean 1); times any circadian cycle",
        |s| Value::Word(s.variability.sensitivity_profile.name().into()),
        |s, v| {
            s.variability.sensitivity_profile =
                named(&SensitivityProfile::ALL, SensitivityProfile::name, v);
            Ok(())
        },
    ),
    world(
        "variability.therapy_follows_profile",
        Domain::Flag,
        "",
        "the pump's time-of-day basal, ICR and CF follow the profile's segments (basal / \
         level, ICR and CF x level), as a clinician programs them; `false`: one setting all \
         day, which the profile then defeats",
        |s| Value::Flag(s.variability.therapy_follows_profile),
        |s, v| {
            s.variability.therapy_follows_profile = flag(v);
            Ok(())
        },
    ),
    world(
        "variability.sensitivity_daily_cv",
        real(0.0, 0.5),
        "",
        "day-to-day insulin sensitivity: each day's factor log-normal, mean 1, this CV, within \
         [0.5, 2] (the `insulin_sensitivity_daily` hazard's draw); 0 = none",
        |s| Value::Number(s.variability.sensitivity_daily_cv),
        |s, v| {
            s.variability.sensitivity_daily_cv = number(v);
            Ok(())
        },
    ),
    world(
        "variability.meal_absorption_cv",
        real(0.0, 0.6),
        "",
        "each meal's absorption-rate factor (the meal gut's rates, as `meal_absorption_daily` \
         scales them), log-normal, mean 1, this CV, held until the next meal; 0 = none",
        |s| Value::Number(s.variability.meal_absorption_cv),
        |s, v| {
            s.variability.meal_absorption_cv = number(v);
            Ok(())
        },
    ),
    world(
        "variability.insulin_absorption_cv",
        real(0.0, 0.5),
        "",
        "each period's insulin dose reaches the body x a log-normal factor, mean 1, this CV \
         (the pump's record keeps the dose); 0 = none",
        |s| Value::Number(s.variability.insulin_absorption_cv),
        |s, v| {
            s.variability.insulin_absorption_cv = number(v);
            Ok(())
        },
    ),
    world(
        "variability.carb_count_bias",
        real(-0.5, 0.5),
        "",
        "mean relative error of each announced meal's carbohydrate count (negative: \
         under-counted); 0 = none",
        |s| Value::Number(s.variability.carb_count_bias),
        |s, v| {
            s.variability.carb_count_bias = number(v);
            Ok(())
        },
    ),
    world(
        "variability.carb_count_sd",
        real(0.0, 0.6),
        "",
        "SD of that relative error: count = truth x max(0.1, 1 + bias + sd z); 0 = none",
        |s| Value::Number(s.variability.carb_count_sd),
        |s, v| {
            s.variability.carb_count_sd = number(v);
            Ok(())
        },
    ),
    world(
        "variability.missed_bolus_fraction",
        real(0.0, 0.9),
        "",
        "each announced meal's announcement, and so its bolus, is never made with this \
         probability (a forgotten bolus; FCL arms announce nothing and are untouched); 0 = none",
        |s| Value::Number(s.variability.missed_bolus_fraction),
        |s, v| {
            s.variability.missed_bolus_fraction = number(v);
            Ok(())
        },
    ),
    world(
        "variability.late_bolus_fraction",
        real(0.0, 1.0),
        "",
        "each announcement still made comes `late_bolus_delay_min` late with this probability \
         (after the arm's own `announce.delay_min`); 0 = none",
        |s| Value::Number(s.variability.late_bolus_fraction),
        |s, v| {
            s.variability.late_bolus_fraction = number(v);
            Ok(())
        },
    ),
    world(
        "variability.late_bolus_delay_min",
        Domain::Whole { lo: 5, hi: 240 },
        "min",
        "how late a late announcement (and bolus) is",
        |s| Value::Number(f64::from(s.variability.late_bolus_delay_min)),
        |s, v| {
            s.variability.late_bolus_delay_min = number(v) as u32;
            Ok(())
        },
    ),
    world(
        "outcomes.signal",
        Domain::Word(&["cgm", "plasma"]),
        "",
        "the glucose behind every outcome row: `cgm` (the paper's \"Mean CGM\") or `plasma`; \
         summary.md and `trial paper` name it",
        |s| Value::Word(s.outcome_signal.name().into()),
        |s, v| {
            s.outcome_signal = named(&OutcomeSignal::ALL, OutcomeSignal::name, v);
            Ok(())
        },
    ),
];

/// One entry of a scenario-wide table: the value as written, with its place in the file.
pub(crate) type Entry = Spanned<toml::Value>;

/// Why a table's entry was refused: the entry, the field (`table.key`) and the reason.
pub(crate) type EntryError<'a> = (&'a Entry, String, String);

/// One scenario-wide table (`[sensor]`, ...) of a scenario or a settings fragment as
/// settings: each key with its value and entry, in the registry's order (the order they are
/// applied in). Unknown keys and values that are no setting's value are refused here; the
/// values are checked against their domains when applied ([`LoopSettings::with_settings`]).
pub(crate) fn table_entries<'a>(
    table: &str,
    entries: &'a BTreeMap<String, Entry>,
) -> Result<Vec<(&'static str, Value, &'a Entry)>, EntryError<'a>> {
    let keys: Vec<&'static Setting> = WORLD_SETTINGS
        .iter()
        .filter(|s| s.table() == table)
        .collect();
    if let Some((name, entry)) = entries
        .iter()
        .find(|(name, _)| keys.iter().all(|s| s.name() != name.as_str()))
    {
        let known: Vec<&str> = keys.iter().map(|s| s.name()).collect();
        return Err((
            entry,
            format!("{table}.{name}"),
            format!(
                "unknown key `{name}` of [{table}]; its keys: {}",
                known.join(", ")
            ),
        ));
    }
    keys.into_iter()
        .filter_map(|s| entries.get(s.name()).map(|entry| (s, entry)))
        .map(|(s, entry)| {
            Value::from_toml(entry.get_ref())
                .map(|v| (s.key, v, entry))
                .map_err(|why| (entry, s.key.to_string(), why))
        })
        .collect()
}

/// Why a world was refused: one of the values given (`index` into them) or the world as a
/// whole once every value was written.
#[derive(Debug, PartialEq)]
pub enum WorldError {
    Entry { index: usize, why: String },
    World(WorldFault),
}

/// Why a scenario's world is refused as a whole: the keys at fault (the first is the field
/// an error names; a route points at the first of them it set) and the reason.
#[derive(Debug, PartialEq)]
pub struct WorldFault {
    pub keys: Vec<&'static str>,
    pub why: String,
}

impl WorldFault {
    /// The key an error names: the first of the fault's keys that the route set (`set`), so
    /// that a file setting only `insulin_max_per_step_u` is told about that key; the first key
    /// when the route set none of them.
    pub fn key_set(&self, set: impl Fn(&str) -> bool) -> &'static str {
        self.keys
            .iter()
            .copied()
            .find(|k| set(k))
            .unwrap_or(self.keys[0])
    }
}

/// What the shared world must satisfy once every route has set its values: pump increments
/// within their limits, the ohsu sensor without an added lag, a circadian phase for every
/// patient, and nothing the cohort's plant model refuses ([`crate::plant::Refusal`]).
pub(crate) fn check_world(
    world: &LoopSettings,
    patients: &[VirtualPatient],
) -> Result<(), WorldFault> {
    let fault = |keys: Vec<&'static str>, why: String| Err(WorldFault { keys, why });
    let pumps = [
        (
            &world.insulin_pump,
            "pumps.insulin_increment_u",
            "pumps.insulin_max_per_step_u",
            "U",
        ),
        (
            &world.pramlintide_pump,
            "pumps.pramlintide_increment_mcg",
            "pumps.pramlintide_max_per_step_mcg",
            "mcg",
        ),
    ];
    for (pump, increment, max, unit) in pumps {
        if pump.increment > pump.max_per_period {
            return fault(
                vec![increment, max],
                format!(
                    "increment {} {unit} exceeds the maximum per step {} {unit}",
                    crate::error::number(pump.increment),
                    crate::error::number(pump.max_per_period)
                ),
            );
        }
    }
    if world.sensor.kind == SensorKind::Ohsu && world.sensor.lag_min > 0.0 {
        return fault(
            vec!["sensor.lag_min", "sensor.kind"],
            "the ohsu sensor has its own interstitial step (tau 3.78 min): sensor.lag_min \
             must be 0"
                .into(),
        );
    }
    if world.circadian.is_on() {
        for patient in patients {
            if let Err(why) = world.circadian.phase_rad(&patient.id, 0) {
                return fault(vec!["circadian.phase", "circadian.amplitude"], why);
            }
        }
    }
    let Some(first) = patients.first() else {
        return Ok(());
    };
    let model = first.physiology.model_name();
    for r in first.physiology.scenario_refusals() {
        if is_set(world, r.key) {
            return fault(vec![r.key], format!("a {model} cohort: {}", r.why));
        }
    }
    Ok(())
}

/// Does the world use what a plant refusal names?
fn is_set(world: &LoopSettings, key: &str) -> bool {
    match key {
        "simulation.integrator" => world.plant.integrator == IntegratorKind::Euler5,
        "simulation.start_glucose_mg_dl" => {
            world.start_glucose_mg_dl != DEFAULT_START_GLUCOSE_MG_DL
        }
        "exercise" => !world.exercise.sessions.is_empty(),
        other => unreachable!("a plant refuses `{other}`, which the world does not know"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::settings::{self, apply, find};

    /// A value inside each domain, away from the default `now`.
    fn some_value(d: Domain, now: &Value) -> Value {
        match d {
            Domain::Real { lo, hi, .. } => Value::Number(lo + 0.37 * (hi - lo)),
            Domain::Whole { lo, hi } => Value::Number(((lo + hi) / 2) as f64),
            Domain::Word(w) => Value::Word(w[w.len() - 1].into()),
            Domain::Flag => Value::Flag(*now != Value::Flag(true)),
            Domain::Choice(xs) => Value::Number(xs[xs.len() - 1]),
            Domain::Interval { lo, hi, .. } => Value::Pair(lo + 1.0, hi - 1.0),
            Domain::RealOr { .. } | Domain::Path => unreachable!(),
        }
    }

    #[test]
    fn every_scenario_wide_setting_reads_back_what_it_writes_and_no_arm_takes_it() {
        let mut arm = crate::scenario::default_arms().remove(1);
        for s in WORLD_SETTINGS {
            assert!(TABLES.contains(&s.table()), "{}", s.key);
            let mut w = LoopSettings::default();
            if s.table() == "pumps" && s.key != "pumps.exact" {
                // The default pumps are not exact, so their keys apply.
                assert!(!w.insulin_pump.is_exact());
            }
            let v = some_value(s.domain, &s.value_in(&w, &[]).unwrap());
            settings::apply_scenario(&mut w, s.key, &v).unwrap_or_else(|e| panic!("{e}"));
            assert_ne!(w, LoopSettings::default(), "{} changed nothing", s.key);
            assert_eq!(s.value_in(&w, &[]), Some(v.clone()), "{}", s.key);
            assert!((s.get)(&arm).is_none() && s.acts_on(&arm), "{}", s.key);
            let e = apply(&mut arm, s.key, &v).unwrap_err();
            assert!(e.contains("scenario-wide"), "{e}");
        }
        // A noisy sensor chosen this way reports in [40, 400] mg/dL, as in a scenario.
        let mut w = LoopSettings::default();
        let kind = find("sensor.kind").unwrap();
        kind.set_scenario(&mut w, &Value::Word("ohsu".into()))
            .unwrap();
        assert_eq!(w.sensor.clip_mg_dl, Some(DEFAULT_CLIP_MG_DL));
        // An arm setting is not written into the scenario.
        let weight = find("mpc.insulin_weight").unwrap();
        assert!(weight.set_scenario(&mut w, &Value::Number(1.0)).is_err());
    }

    #[test]
    fn exact_pumps_refuse_their_keys_until_made_inexact() {
        let mut w = LoopSettings::default();
        let exact = |w: &mut LoopSettings, on| {
            settings::apply_scenario(w, "pumps.exact", &Value::Flag(on)).unwrap()
        };
        exact(&mut w, true);
        let e = settings::apply_scenario(&mut w, "pumps.insulin_increment_u", &Value::Number(0.1))
            .unwrap_err();
        assert!(e.contains("set pumps.exact = false"), "{e}");
        exact(&mut w, false);
        assert_eq!(w.insulin_pump, PumpLimits::DEFAULT_INSULIN);
        settings::apply_scenario(&mut w, "pumps.insulin_increment_u", &Value::Number(0.1)).unwrap();
        // Inexact pumps keep their limits when told again that they are inexact.
        exact(&mut w, false);
        assert_eq!(w.insulin_pump.increment, 0.1);
    }

    #[test]
    fn the_world_check_names_the_keys_at_fault() {
        let mut w = LoopSettings::default();
        assert_eq!(check_world(&w, &[]), Ok(()));
        w.insulin_pump.increment = 30.0;
        let f = check_world(&w, &[]).unwrap_err();
        assert_eq!(f.keys[0], "pumps.insulin_increment_u");
        assert!(
            f.why.contains("exceeds the maximum per step 25 U"),
            "{}",
            f.why
        );

        let mut w = LoopSettings::default();
        w.sensor.lag_min = 5.0;
        assert_eq!(check_world(&w, &[]), Ok(()));
        w.sensor.kind = SensorKind::Ohsu;
        assert_eq!(check_world(&w, &[]).unwrap_err().keys[0], "sensor.lag_min");
    }

    #[test]
    fn a_table_is_applied_in_the_registrys_order_and_refuses_unknown_keys() {
        let table: BTreeMap<String, Entry> =
            toml::from_str("insulin_increment_u = 0.1\nexact = false\n").unwrap();
        let mut w = LoopSettings::default();
        exact_then(&mut w);
        let set = table_entries("pumps", &table).unwrap();
        // `exact` first, whatever the file's order: the increment then applies.
        assert_eq!(
            set.iter().map(|(k, _, _)| *k).collect::<Vec<_>>(),
            ["pumps.exact", "pumps.insulin_increment_u"]
        );
        let w = w
            .with_settings(set.iter().map(|(k, v, _)| (*k, v)), &[])
            .unwrap();
        assert_eq!(w.insulin_pump.increment, 0.1);
        // In the file's order the increment would meet exact pumps: refused, at that entry.
        let backwards = [
            ("pumps.insulin_increment_u", Value::Number(0.1)),
            ("pumps.exact", Value::Flag(false)),
        ];
        let mut exact = LoopSettings::default();
        exact_then(&mut exact);
        match exact.with_settings(backwards.iter().map(|(k, v)| (*k, v)), &[]) {
            Err(WorldError::Entry { index: 0, why }) => assert!(why.contains("exact"), "{why}"),
            other => panic!("{other:?}"),
        }

        let table: BTreeMap<String, Entry> = toml::from_str("thresold_mg_dl = 60\n").unwrap();
        let (_, field, why) = table_entries("rescue", &table).unwrap_err();
        assert_eq!(field, "rescue.thresold_mg_dl");
        assert!(why.contains("threshold_mg_dl"), "{why}");
    }

    #[test]
    fn with_settings_checks_the_world_whole_after_every_value() {
        let small_maximum = [("pumps.insulin_max_per_step_u", Value::Number(0.01))];
        let w = LoopSettings::default();
        match w.with_settings(small_maximum.iter().map(|(k, v)| (*k, v)), &[]) {
            Err(WorldError::World(f)) => assert_eq!(f.keys[0], "pumps.insulin_increment_u"),
            other => panic!("{other:?}"),
        }
        let out_of_domain = [("rescue.carbs_g", Value::Number(0.0))];
        assert!(matches!(
            w.with_settings(out_of_domain.iter().map(|(k, v)| (*k, v)), &[]),
            Err(WorldError::Entry { index: 0, .. })
        ));
    }

    fn exact_then(w: &mut LoopSettings) {
        settings::apply_scenario(w, "pumps.exact", &Value::Flag(true)).unwrap();
    }
}
