//! The meal figure (like the paper's Figure 2, drawn by [`crate::report::plot::meal_figure`]) with
//! its numbers: per arm, every 30 minutes from an hour before the meal to six hours after,
//! the CGM at that time and the insulin, pramlintide and detector boluses of the 30 minutes
//! that follow.

use super::figure::Figure;
use crate::error::InputError;
use crate::report::plot;
use crate::run::trace_reader::{ArmTrace, Traces};
use std::collections::BTreeMap;

/// The numbers' step, minutes.
const STEP_MIN: f64 = 30.0;

/// The meal drawn when none is asked for: the first of `patients`' first meal (carbohydrate
/// that is not a rescue) at least an hour into the run that every arm's trace has, so that
/// the figure has its hour before and a curve per arm.
pub(crate) fn default_meal(traces: &Traces, patients: &[String]) -> Option<(String, f64)> {
    default_meal_of(&meal_index(traces), patients)
}

/// Per arm (in the traces' order), per patient, the minutes of its meals (see
/// [`meal_minutes`]): what the default meal is chosen from, kept when the traces' carbohydrate
/// columns are not (the report holds only the glucose of every trace).
pub(crate) type MealIndex = Vec<(String, BTreeMap<String, Vec<f64>>)>;

/// The minutes of a trace's meals: carbohydrate that is not a rescue, an hour or more into
/// the run, in order.
pub(crate) fn meal_minutes(t: &ArmTrace) -> Vec<f64> {
    (0..t.minutes.len())
        .filter(|&k| t.minutes[k] >= 60.0 && t.carbs_g[k] - t.rescue_g[k] > 0.0)
        .map(|k| t.minutes[k])
        .collect()
}

fn meal_index(traces: &Traces) -> MealIndex {
    traces
        .iter()
        .map(|(arm, by)| {
            let meals = by.iter().map(|(p, t)| (p.clone(), meal_minutes(t)));
            (arm.clone(), meals.collect())
        })
        .collect()
}

/// [`default_meal`] from the meals' minutes alone.
pub(crate) fn default_meal_of(meals: &MealIndex, patients: &[String]) -> Option<(String, f64)> {
    patients.iter().find_map(|pid| {
        let ms: Vec<&Vec<f64>> = meals
            .iter()
            .map(|(_, by)| by.get(pid))
            .collect::<Option<_>>()?;
        let first = ms.first()?;
        first
            .iter()
            .copied()
            .find(|m| ms.iter().all(|t| t.contains(m)))
            .map(|m| (pid.clone(), m))
    })
}

/// The figure of `patient`'s meal at `meal_min` under every arm of `traces`.
pub fn figure(traces: &Traces, patient: &str, meal_min: f64) -> Result<Figure, InputError> {
    let svg = plot::meal_figure(traces, patient, meal_min)?;
    let mut f = Figure::new(
        "fig-meal",
        svg,
        &format!(
            "Patient {patient}, the meal at minute {meal_min}: CGM (top), insulin and \
             pramlintide delivered and the detector's boluses under each arm, from an hour \
             before to six hours after."
        ),
    );
    let steps: Vec<f64> = (0..=14).map(|i| -60.0 + STEP_MIN * f64::from(i)).collect();
    let (mut arm, mut at, mut cgm, mut ins, mut pram, mut bolus) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for (name, by_patient) in traces {
        let t = &by_patient[patient];
        for &s in &steps {
            let from = meal_min + s;
            let window: Vec<usize> = (0..t.minutes.len())
                .filter(|&k| t.minutes[k] >= from && t.minutes[k] < from + STEP_MIN)
                .collect();
            let sum = |v: &[f64]| window.iter().map(|&k| v[k]).sum::<f64>();
            arm.push(name.clone());
            at.push(s);
            cgm.push(window.first().map_or(f64::NAN, |&k| t.cgm[k]));
            ins.push(sum(&t.insulin));
            pram.push(sum(&t.pram));
            bolus.push(sum(&t.bolus));
        }
    }
    f.text_column("arm", "arm", arm);
    f.float_column("minutes_from_meal", "min from meal", 0, at);
    f.float_column("cgm_mg_dl", "CGM, mg/dL", 1, cgm);
    f.float_column("insulin_u", "insulin next 30 min, U", 2, ins);
    f.float_column("pramlintide_mcg", "pramlintide next 30 min, mcg", 1, pram);
    f.float_column("mdd_bolus_u", "detector boluses next 30 min, U", 2, bolus);
    Ok(f)
}
