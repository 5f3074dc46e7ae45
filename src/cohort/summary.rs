//! `trial cohort show`: a per-column summary of a cohort (count, mean, SD, min, median, max).

use super::{PHYSIOLOGY_COLUMNS, THERAPY_COLUMNS, VirtualPatient};
use crate::stats;

/// The cohort's numeric columns in file order, as (name, values): weight, the OHSU
/// sensitivities (for an OHSU cohort) and the therapy settings.
pub fn columns(patients: &[VirtualPatient]) -> Vec<(&'static str, Vec<f64>)> {
    let ohsu = patients.iter().all(|p| p.physiology.ohsu().is_some());
    let physiology: [fn(&VirtualPatient) -> f64; 4] = [
        |p| p.physiology.weight_kg(),
        |p| {
            p.physiology
                .ohsu()
                .map_or(f64::NAN, |o| o.sf1_per_min_per_mu_l)
        },
        |p| {
            p.physiology
                .ohsu()
                .map_or(f64::NAN, |o| o.sf2_per_min_per_mu_l)
        },
        |p| p.physiology.ohsu().map_or(f64::NAN, |o| o.sf3_per_mu_l),
    ];
    let therapy: [fn(&VirtualPatient) -> f64; 4] = [
        |p| p.therapy.tdir_u_per_day,
        |p| p.therapy.basal_u_per_h,
        |p| p.therapy.icr_g_per_u,
        |p| p.therapy.cf_mg_dl_per_u,
    ];
    let mut out: Vec<(&'static str, Vec<f64>)> = Vec::new();
    for (k, (name, get)) in PHYSIOLOGY_COLUMNS.iter().zip(physiology).enumerate() {
        if k == 0 || ohsu {
            out.push((*name, patients.iter().map(get).collect()));
        }
    }
    for (name, get) in THERAPY_COLUMNS.iter().zip(therapy) {
        out.push((*name, patients.iter().map(get).collect()));
    }
    out
}

/// A plain-text table, one row per column.
pub(crate) fn render(patients: &[VirtualPatient]) -> String {
    let mut out = format!(
        "{} patients\n{:<22} {:>12} {:>12} {:>12} {:>12} {:>12}\n",
        patients.len(),
        "column",
        "mean",
        "sd",
        "min",
        "median",
        "max"
    );
    for (name, values) in columns(patients) {
        let s = stats::describe(&values);
        out.push_str(&format!(
            "{name:<22} {:>12.5e} {:>12.5e} {:>12.5e} {:>12.5e} {:>12.5e}\n",
            s.mean, s.sd, s.min, s.median, s.max
        ));
    }
    out
}
