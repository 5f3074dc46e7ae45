//! The messages between the loop and a controller outside the library, version
//! [`PROTOCOL_VERSION`]: the same for a child process (`controller = "external"`) and for a
//! Python object (`controller = "python"`, the Python package). docs/external_controllers.md
//! documents every field.

use super::{Command, Observation, PramlintidePlan};
use crate::cohort::VirtualPatient;

/// The protocol's version, sent in the first message.
pub const PROTOCOL_VERSION: u32 = 1;

/// The first message: who the patient is (what a clinic knows) and how pramlintide reaches
/// them.
#[derive(serde::Serialize)]
struct Reset<'a> {
    protocol: u32,
    r#type: &'static str,
    patient: PatientInfo<'a>,
    pramlintide: PlanInfo,
}

#[derive(serde::Serialize)]
struct PatientInfo<'a> {
    id: &'a str,
    weight_kg: f64,
    basal_u_per_h: f64,
    icr_g_per_u: f64,
    cf_mg_dl_per_u: f64,
    tdi_u_per_day: f64,
}

#[derive(serde::Serialize)]
struct PlanInfo {
    /// `none`, `fixed_ratio`, `basal` or `independent` (only then is the reply's
    /// pramlintide delivered).
    delivery: &'static str,
    mcg_per_u: Option<f64>,
    mcg_per_h: Option<f64>,
}

/// One period's message.
#[derive(serde::Serialize)]
struct Step {
    r#type: &'static str,
    time_min: u32,
    minute_of_day: u32,
    /// None (`null`) when there is no reading (a sensor dropout).
    cgm_mg_dl: Option<f64>,
    announced: Vec<Meal>,
    /// What the pumps delivered in the previous period (0 in the first).
    last_insulin_u: f64,
    last_pramlintide_mcg: f64,
}

#[derive(serde::Serialize)]
struct Meal {
    meal_time_min: u32,
    carbs_g: f64,
}

/// The first message, as one line of JSON.
pub fn reset_message(patient: &VirtualPatient, plan: PramlintidePlan) -> String {
    let t = &patient.therapy;
    let (delivery, mcg_per_u, mcg_per_h) = match plan {
        PramlintidePlan::None => ("none", None, None),
        PramlintidePlan::FixedRatio { mcg_per_u } => ("fixed_ratio", Some(mcg_per_u), None),
        PramlintidePlan::Basal { mcg_per_h } => ("basal", None, Some(mcg_per_h)),
        PramlintidePlan::Independent => ("independent", None, None),
    };
    let reset = Reset {
        protocol: PROTOCOL_VERSION,
        r#type: "reset",
        patient: PatientInfo {
            id: &patient.id,
            weight_kg: patient.physiology.weight_kg(),
            basal_u_per_h: t.basal_u_per_h,
            icr_g_per_u: t.icr_g_per_u,
            cf_mg_dl_per_u: t.cf_mg_dl_per_u,
            tdi_u_per_day: t.tdir_u_per_day,
        },
        pramlintide: PlanInfo {
            delivery,
            mcg_per_u,
            mcg_per_h,
        },
    };
    serde_json::to_string(&reset).expect("serialisable")
}

/// One period's observation, as one line of JSON (numbers written so that they read back
/// exactly).
pub fn step_message(obs: &Observation<'_>) -> String {
    let h = obs.history;
    let step = Step {
        r#type: "step",
        time_min: obs.time_min,
        minute_of_day: obs.minute_of_day,
        cgm_mg_dl: obs.cgm_mg_dl.is_finite().then_some(obs.cgm_mg_dl),
        announced: obs
            .announced
            .iter()
            .map(|a| Meal {
                meal_time_min: a.meal_time_min,
                carbs_g: a.carbs_g,
            })
            .collect(),
        last_insulin_u: h.insulin_u.last().copied().unwrap_or(0.0),
        last_pramlintide_mcg: h.pramlintide_mcg.last().copied().unwrap_or(0.0),
    };
    serde_json::to_string(&step).expect("serialisable")
}

/// A controller's doses for the period at `time_min`, refused unless finite and >= 0.
pub fn checked_command(
    insulin_u: f64,
    pramlintide_mcg: f64,
    time_min: u32,
) -> Result<Command, String> {
    for (name, v) in [
        ("insulin_u", insulin_u),
        ("pramlintide_mcg", pramlintide_mcg),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(format!(
                "its reply at minute {time_min} has {name} = {v}: doses are finite and >= 0"
            ));
        }
    }
    Ok(Command {
        insulin_u,
        pramlintide_mcg,
    })
}
