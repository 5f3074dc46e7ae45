//! `trial cohort show`: a per-column summary of a cohort (count, mean, SD, min, median, max).

use super::{PHYSIOLOGY_COLUMNS, THERAPY_COLUMNS, VirtualPatient};
use crate::stats;

/// The cohort's numeric columns in file order, as (name, values).
pub fn columns(patients: &[VirtualPatient]) -> Vec<(&'static str, Vec<f64>)> {
    let getters: [fn(&VirtualPatient) -> f64; 8] = [
        |p| p.physiology.weight_kg,
        |p| p.physiology.sf1_per_min_per_mu_l,
        |p| p.physiology.sf2_per_min_per_mu_l,
        |p| p.physiology.sf3_per_mu_l,
        |p| p.therapy.tdir_u_per_day,
        |p| p.therapy.basal_u_per_h,
        |p| p.therapy.icr_g_per_u,
        |p| p.therapy.cf_mg_dl_per_u,
    ];
    PHYSIOLOGY_COLUMNS
        .iter()
        .chain(THERAPY_COLUMNS.iter())
        .zip(getters)
        .map(|(name, get)| (*name, patients.iter().map(get).collect()))
        .collect()
}

/// A plain-text table, one row per column.
pub fn render(patients: &[VirtualPatient]) -> String {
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
