//! What every arm of a scenario shares: the plant's integration, the sensor, the pumps, the
//! rescue rule and the exercise sessions, with the `ohsu_code` preset applied and the rules of
//! a UVA/Padova cohort checked.

use super::spec::{Preset, ScenarioSpec};
use super::{at, exercise};
use crate::closed_loop::LoopSettings;
use crate::closed_loop::cgm::{SensorKind, SensorSettings};
use crate::closed_loop::pump::PumpLimits;
use crate::closed_loop::rescue::RescueSettings;
use crate::cohort::{self, VirtualPatient};
use crate::error::InputError;
use crate::plant::{IntegratorKind, PlantSettings};
use std::path::Path;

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
        None => Some((40.0, 400.0)),
    };
    let raw: toml::Table = toml::from_str(text).unwrap_or_default();
    let given = |table: &str, key: &str| {
        raw.get(table)
            .and_then(|t| t.as_table())
            .is_some_and(|t| t.contains_key(key))
    };
    // A preset changes defaults only: keys the file gives keep their values.
    let (mut integrator, mut exact, mut rescue_delay) =
        (sim.integrator, spec.pumps.exact, spec.rescue.delay_min.0);
    if spec.preset == Some(Preset::OhsuCode) {
        if !given("simulation", "integrator") {
            integrator = IntegratorKind::Euler5;
        }
        if !given("pumps", "exact") {
            exact = true;
        }
        if !given("rescue", "delay_min") {
            rescue_delay = 15;
        }
    }
    let p = &spec.pumps;
    if exact {
        for key in [
            "insulin_increment_u",
            "insulin_max_per_step_u",
            "pramlintide_increment_mcg",
            "pramlintide_max_per_step_mcg",
        ] {
            if given("pumps", key) {
                let e = InputError::new(
                    path,
                    format!("pumps.{key}"),
                    "exact pumps (pumps.exact or preset = \"ohsu_code\") have no increment \
                     and no limit: remove this key or set pumps.exact = false",
                );
                return Err(at_key(e, text, key));
            }
        }
    }
    for (name, inc, max) in [
        (
            "pumps.insulin_increment_u",
            p.insulin_increment_u.0,
            p.insulin_max_per_step_u.0,
        ),
        (
            "pumps.pramlintide_increment_mcg",
            p.pramlintide_increment_mcg.0,
            p.pramlintide_max_per_step_mcg.0,
        ),
    ] {
        if inc > max {
            return Err(InputError::new(
                path,
                name,
                format!("increment {inc} exceeds the maximum per step {max}"),
            ));
        }
    }
    let r = &spec.rescue;
    let settings = LoopSettings {
        start_glucose_mg_dl: sim.start_glucose_mg_dl.0,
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
        insulin_pump: if exact {
            PumpLimits::EXACT
        } else {
            PumpLimits {
                increment: p.insulin_increment_u.0,
                max_per_period: p.insulin_max_per_step_u.0,
            }
        },
        pramlintide_pump: if exact {
            PumpLimits::EXACT
        } else {
            PumpLimits {
                increment: p.pramlintide_increment_mcg.0,
                max_per_period: p.pramlintide_max_per_step_mcg.0,
            }
        },
        rescue: RescueSettings {
            enabled: r.enabled,
            threshold_mg_dl: r.threshold_mg_dl.0,
            carbs_g: r.carbs_g.0,
            delay_min: rescue_delay,
            recheck_min: r.recheck_min.0,
        },
        exercise: exercise::plan(path, text, &spec.exercise, patients, days)?,
    };

    uva_padova_conventions(path, text, spec, patients, &settings, &given)?;
    Ok(settings)
}

/// `e` at the first line that sets `key` (`key = ...`) or is `key` (a table header), for
/// values whose parse keeps no position.
fn at_key(e: InputError, text: &str, key: &str) -> InputError {
    let line = text.lines().position(|l| {
        let l = l.trim_start();
        l == key
            || l.strip_prefix(key)
                .is_some_and(|r| r.trim_start().starts_with('='))
    });
    match line {
        Some(l) => e.at_line(l + 1),
        None => e,
    }
}

/// What a UVA/Padova cohort cannot take: the OHSU code's integrator, exercise (not part of the
/// model) and a start glucose (each patient starts at its own published steady state).
fn uva_padova_conventions(
    path: &Path,
    text: &str,
    spec: &ScenarioSpec,
    patients: &[VirtualPatient],
    settings: &LoopSettings,
    given: &dyn Fn(&str, &str) -> bool,
) -> Result<(), InputError> {
    if !matches!(
        patients.first().map(|p| &p.physiology),
        Some(cohort::Physiology::UvaPadova(_))
    ) {
        return Ok(());
    }
    // Each refusal names the line of the key at fault.
    let refuse = |field: &str, key: &str, why: &str| {
        at_key(
            InputError::new(path, field, format!("a UVA/Padova cohort: {why}")),
            text,
            key,
        )
    };
    if settings.plant.integrator == IntegratorKind::Euler5 {
        let key = if given("simulation", "integrator") {
            "integrator"
        } else {
            "preset"
        };
        return Err(refuse(
            "simulation.integrator",
            key,
            "its plant integrates by RK4 on (at most) 1-min substeps; euler5 (and the \
             ohsu_code preset) are the OHSU code's scheme",
        ));
    }
    if !spec.exercise.is_empty() {
        return Err(refuse(
            "exercise",
            "[[exercise]]",
            "the UVA/Padova 2008 model has no exercise; [[exercise]] needs the OHSU plant",
        ));
    }
    if given("simulation", "start_glucose_mg_dl") {
        return Err(refuse(
            "simulation.start_glucose_mg_dl",
            "start_glucose_mg_dl",
            "every patient starts at its own basal steady state (its Gb); remove the key",
        ));
    }
    Ok(())
}
