//! What every arm of a scenario shares: the plant's integration, the sensor, the pumps, the
//! rescue rule and the exercise sessions, with the `ohsu_code` preset applied and the rules of
//! a UVA/Padova cohort checked.

use super::spec::{
    DEFAULT_PUMPS, DEFAULT_RESCUE_DELAY_MIN, DEFAULT_START_GLUCOSE_MG_DL, Positive, Preset,
    ScenarioSpec,
};
use super::{at, exercise};
use crate::closed_loop::LoopSettings;
use crate::closed_loop::cgm::{SensorKind, SensorSettings};
use crate::closed_loop::pump::PumpLimits;
use crate::closed_loop::rescue::RescueSettings;
use crate::cohort::VirtualPatient;
use crate::error::InputError;
use crate::plant::circadian::Circadian;
use crate::plant::{IntegratorKind, PlantSettings};
use crate::toml_input::error_at;
use std::ops::Range;
use std::path::Path;
use toml::Spanned;

/// The loop settings of `spec`; `days` is the longest simulation of any patient.
pub fn loop_settings(
    path: &Path,
    text: &str,
    spec: &ScenarioSpec,
    patients: &[VirtualPatient],
    days: u32,
) -> Result<LoopSettings, InputError> {
    let sim = &spec.simulation;
    let clip = match &spec.sensor.clip_mg_dl {
        Some(c) => {
            let [lo, hi] = *c.get_ref();
            if !(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo < hi) {
                return Err(at(
                    path,
                    text,
                    c,
                    "sensor.clip_mg_dl",
                    format!("[{lo}, {hi}] is not a range 0 < low < high"),
                ));
            }
            Some((lo, hi))
        }
        None if spec.sensor.kind == SensorKind::Ideal => None,
        None => Some(super::settings::DEFAULT_CLIP_MG_DL),
    };
    // A preset changes defaults only: keys the file gives keep their values.
    let ohsu_code = spec
        .preset
        .as_ref()
        .is_some_and(|p| *p.get_ref() == Preset::OhsuCode);
    let integrator = match &sim.integrator {
        Some(i) => *i.get_ref(),
        None if ohsu_code => IntegratorKind::Euler5,
        None => IntegratorKind::Rk4,
    };
    let p = &spec.pumps;
    let exact = p.exact.unwrap_or(ohsu_code);
    let rescue_delay = match spec.rescue.delay_min {
        Some(d) => d.0,
        None if ohsu_code => 15,
        None => DEFAULT_RESCUE_DELAY_MIN,
    };
    // Each pump key as (name, given value and where).
    let pump_keys = [
        ("pumps.insulin_increment_u", given(&p.insulin_increment_u)),
        (
            "pumps.insulin_max_per_step_u",
            given(&p.insulin_max_per_step_u),
        ),
        (
            "pumps.pramlintide_increment_mcg",
            given(&p.pramlintide_increment_mcg),
        ),
        (
            "pumps.pramlintide_max_per_step_mcg",
            given(&p.pramlintide_max_per_step_mcg),
        ),
    ];
    if exact && let Some((key, Some((_, span)))) = pump_keys.iter().find(|(_, v)| v.is_some()) {
        return Err(error_at(
            path,
            text,
            span.clone(),
            key,
            "exact pumps (pumps.exact or preset = \"ohsu_code\") have no increment and no \
             limit: remove this key or set pumps.exact = false"
                .into(),
        ));
    }
    let pump = |k: usize| pump_keys[k].1.as_ref().map_or(DEFAULT_PUMPS[k], |v| v.0);
    let limits = |increment: usize, max: usize| -> Result<PumpLimits, InputError> {
        if exact {
            return Ok(PumpLimits::EXACT);
        }
        let (inc, most) = (pump(increment), pump(max));
        if inc > most {
            return Err(InputError::new(
                path,
                pump_keys[increment].0,
                format!("increment {inc} exceeds the maximum per step {most}"),
            ));
        }
        Ok(PumpLimits {
            increment: inc,
            max_per_period: most,
        })
    };
    let (insulin_pump, pramlintide_pump) = (limits(0, 1)?, limits(2, 3)?);
    let r = &spec.rescue;
    if spec.sensor.kind == SensorKind::Ohsu && spec.sensor.lag_min.0 > 0.0 {
        return Err(InputError::new(
            path,
            "sensor.lag_min",
            "the ohsu sensor has its own interstitial step (tau 3.78 min): remove lag_min",
        ));
    }
    let circadian = circadian(path, text, spec, patients)?;
    let settings = LoopSettings {
        start_glucose_mg_dl: sim
            .start_glucose_mg_dl
            .as_ref()
            .map_or(DEFAULT_START_GLUCOSE_MG_DL, |g| g.get_ref().0),
        plant: PlantSettings {
            integrator,
            rk4_substep_min: sim.rk4_substep_min.0,
            clip_egp: sim.clip_egp,
            gut_slowing: sim.pramlintide_gut,
            rescue_tmax_min: r.tmax_min.0,
        },
        sensor: SensorSettings {
            kind: spec.sensor.kind,
            clip_mg_dl: clip,
            lag_min: spec.sensor.lag_min.0,
        },
        insulin_pump,
        pramlintide_pump,
        rescue: RescueSettings {
            enabled: r.enabled,
            threshold_mg_dl: r.threshold_mg_dl.0,
            carbs_g: r.carbs_g.0,
            delay_min: rescue_delay,
            recheck_min: r.recheck_min.0,
        },
        exercise: exercise::plan(path, text, &spec.exercise, patients, days)?,
        circadian,
        outcome_signal: spec.outcomes.signal,
    };

    plant_refusals(path, text, spec, patients, &settings)?;
    Ok(settings)
}

/// Refuses what the cohort's plant model declares it cannot take
/// ([`crate::plant::Refusal`]), naming the key at fault (or the `[[exercise]]` table).
fn plant_refusals(
    path: &Path,
    text: &str,
    spec: &ScenarioSpec,
    patients: &[VirtualPatient],
    settings: &LoopSettings,
) -> Result<(), InputError> {
    let Some(first) = patients.first() else {
        return Ok(());
    };
    let model = first.physiology.model_name();
    for r in first.physiology.scenario_refusals() {
        // Where the scenario sets the key, if it does.
        let span = match r.key {
            "simulation.integrator" if settings.plant.integrator == IntegratorKind::Euler5 => {
                match (&spec.simulation.integrator, &spec.preset) {
                    (Some(i), _) => Some(i.span()),
                    (None, Some(p)) => Some(p.span()),
                    (None, None) => unreachable!("euler5 comes from the file or the preset"),
                }
            }
            "simulation.integrator" => None,
            "exercise" => spec.exercise.first().map(|e| e.span()),
            "simulation.start_glucose_mg_dl" => spec
                .simulation
                .start_glucose_mg_dl
                .as_ref()
                .map(|g| g.span()),
            other => unreachable!("a plant refuses `{other}`, which the reader does not know"),
        };
        if let Some(span) = span {
            return Err(error_at(
                path,
                text,
                span,
                r.key,
                format!("a {model} cohort: {}", r.why),
            ));
        }
    }
    Ok(())
}

/// The `[circadian]` cycle, checked: amplitude in [0, 0.5] (a 50% swing is past the
/// day-to-night changes in sensitivity reported in people), and a phase every patient has.
fn circadian(
    path: &Path,
    text: &str,
    spec: &ScenarioSpec,
    patients: &[VirtualPatient],
) -> Result<Circadian, InputError> {
    let c = &spec.circadian;
    let mut out = Circadian::default();
    if let Some(a) = &c.amplitude {
        let v = *a.get_ref();
        if !(v.is_finite() && (0.0..=MAX_CIRCADIAN_AMPLITUDE).contains(&v)) {
            return Err(at(
                path,
                text,
                a,
                "circadian.amplitude",
                format!("{v} is outside [0, {MAX_CIRCADIAN_AMPLITUDE}]"),
            ));
        }
        out.amplitude = v;
    }
    if let Some(p) = &c.phase {
        out.phase = *p.get_ref();
    }
    if out.is_on() {
        for patient in patients {
            if let Err(m) = out.phase_rad(&patient.id, 0) {
                let span = c.phase.as_ref().map_or(0..0, |p| p.span());
                return Err(error_at(path, text, span, "circadian.phase", m));
            }
        }
    }
    Ok(out)
}

/// The largest circadian amplitude a scenario may ask for.
pub const MAX_CIRCADIAN_AMPLITUDE: f64 = 0.5;

/// A pump key's value and its place in the file, if the file gives it.
fn given<const HI: i64>(v: &Option<Spanned<Positive<HI>>>) -> Option<(f64, Range<usize>)> {
    v.as_ref().map(|v| (v.get_ref().0, v.span()))
}
