//! A record's own inputs given to a twin: on the 5-minute grid, the carbohydrate of each
//! bin eaten at its start and the bin's insulin (its basal for 5 minutes plus its boluses)
//! delivered across it, and the twin's CGM-site glucose read at the start of each bin, where
//! the record's reading sits (docs/twin.md, "Replay"). `trial twin replay` runs a record on
//! every patient of a twin cohort ([`replay_cohort`]) and writes the band ([`band_csv`]).

use super::record::Record;
use crate::plant::pramlintide::GutSlowing;
use crate::plant::uva_padova::{UvaPadovaParams, UvaPadovaPlant};
use crate::plant::{CarbRoute, Plant, PlantError};
use crate::units::CONTROL_PERIOD_MIN;

/// What the twin is given, per 5-minute bin.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Inputs {
    pub carbs_g: Vec<f64>,
    pub insulin_u: Vec<f64>,
    /// The record's mean basal rate, U/h: the twin's steady state holds at it (the mean,
    /// not the first rate, so that a pump's rounding of each period's basal, a temporary
    /// rate or a suspension at the start does not set it).
    pub steady_basal_u_per_h: f64,
}

impl Inputs {
    /// The record's inputs; `None` when it gives no basal rate (a twin needs one).
    pub(crate) fn of(record: &Record) -> Option<Inputs> {
        let basal = record.basal_u_per_h.as_ref()?;
        let period_h = f64::from(CONTROL_PERIOD_MIN) / 60.0;
        Some(Inputs {
            carbs_g: record.carbs_g.clone(),
            insulin_u: basal
                .iter()
                .zip(&record.bolus_u)
                .map(|(b, bolus)| b * period_h + bolus)
                .collect(),
            steady_basal_u_per_h: basal.iter().sum::<f64>() / basal.len().max(1) as f64,
        })
    }

    pub(crate) fn bins(&self) -> usize {
        self.carbs_g.len()
    }
}

/// The twin's CGM-site glucose at the start of every bin, mg/dL.
pub(crate) fn replay(params: &UvaPadovaParams, inputs: &Inputs) -> Result<Vec<f64>, PlantError> {
    let mut plant = UvaPadovaPlant::new(params.clone(), GutSlowing::Paper, 1.0);
    let mut glucose = Vec::with_capacity(inputs.bins());
    for k in 0..inputs.bins() {
        // The integrator can overshoot a glucose mass at zero by a hair; none is below 0.
        glucose.push(plant.sensed_glucose_mg_dl().max(0.0));
        if inputs.carbs_g[k] > 0.0 {
            plant.eat(inputs.carbs_g[k], CarbRoute::Meal);
        }
        plant.advance(
            k as u32 * CONTROL_PERIOD_MIN,
            CONTROL_PERIOD_MIN,
            inputs.insulin_u[k],
            0.0,
        )?;
    }
    Ok(glucose)
}

/// The record's readings as (bin, mg/dL), from bin `from_bin` on.
pub(crate) fn readings(record: &Record, from_bin: usize) -> Vec<(usize, f64)> {
    record
        .cgm_mg_dl
        .iter()
        .enumerate()
        .skip(from_bin)
        .filter_map(|(k, y)| y.map(|y| (k, y)))
        .collect()
}

/// At every bin, the 5, 50 and 95 % of the replays' glucose.
pub(crate) fn band(replays: &[Vec<f64>]) -> Vec<[f64; 3]> {
    (0..replays[0].len())
        .map(|k| {
            let mut at: Vec<f64> = replays.iter().map(|g| g[k]).collect();
            crate::stats::p05_p50_p95(&mut at)
        })
        .collect()
}

/// How far a twin's glucose is from the record's readings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Agreement {
    /// Mean absolute relative difference, %.
    pub mard_pct: f64,
    pub rmse_mg_dl: f64,
}

/// The agreement of glucose `g` (per bin) with `readings`.
pub(crate) fn agreement(readings: &[(usize, f64)], g: &[f64]) -> Agreement {
    let n = readings.len() as f64;
    Agreement {
        mard_pct: 100.0
            * readings
                .iter()
                .map(|&(k, y)| (g[k] - y).abs() / y)
                .sum::<f64>()
            / n,
        rmse_mg_dl: (readings
            .iter()
            .map(|&(k, y)| (g[k] - y).powi(2))
            .sum::<f64>()
            / n)
            .sqrt(),
    }
}

/// Every patient of a UVA/Padova cohort (a twin's draws) replayed on `inputs`; a patient of
/// another model, or one whose simulation fails, is an error naming it.
pub(crate) fn replay_cohort(
    cohort: &[crate::cohort::VirtualPatient],
    inputs: &Inputs,
) -> Result<Vec<Vec<f64>>, String> {
    use rayon::prelude::*;
    cohort
        .par_iter()
        .map(|p| match &p.physiology {
            crate::cohort::Physiology::UvaPadova(u) => {
                replay(u, inputs).map_err(|e| format!("patient {}: {e}", p.id))
            }
            crate::cohort::Physiology::Ohsu(_) => Err(format!(
                "patient {} is an OHSU patient: a twin cohort is UVA/Padova",
                p.id
            )),
        })
        .collect()
}

/// `minutes,cgm_mg_dl,twin_p05_mg_dl,twin_p50_mg_dl,twin_p95_mg_dl` per bin.
pub(crate) fn band_csv(record: &Record, band: &[[f64; 3]]) -> String {
    use std::fmt::Write as _;
    let mut s = String::from("minutes,cgm_mg_dl,twin_p05_mg_dl,twin_p50_mg_dl,twin_p95_mg_dl\n");
    for (k, b) in band.iter().enumerate() {
        let cgm = record.cgm_mg_dl[k].map_or(String::new(), |y| y.to_string());
        let _ = writeln!(
            s,
            "{},{cgm},{},{},{}",
            k as u32 * CONTROL_PERIOD_MIN,
            b[0],
            b[1],
            b[2]
        );
    }
    s
}

/// The fraction of `readings` inside the band, %.
pub(crate) fn coverage_pct(readings: &[(usize, f64)], band: &[[f64; 3]]) -> f64 {
    let inside = readings
        .iter()
        .filter(|&&(k, y)| band[k][0] <= y && y <= band[k][2])
        .count();
    100.0 * inside as f64 / readings.len() as f64
}
