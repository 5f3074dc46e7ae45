//! Therapy settings by the OHSU rules (docs/model.md, "Steady state and therapy"): the basal that holds 115 mg/dL at
//! steady state, TDIR = 24 x 1.78 x basal, ICR = 1700 / TDIR / 3, and a correction factor by
//! the "1700 rule", CF = 1700 / TDIR (the source leaves CF open; this is the common clinical
//! rule of thumb and our documented choice).

use super::{OhsuPhysiology, Therapy};
use crate::plant::OhsuParams;
use crate::plant::steady_state::{SteadyStateError, steady_state};

/// Glucose at which the OHSU code computes the basal rate, mg/dL.
pub(crate) const BASAL_GLUCOSE_MG_DL: f64 = 115.0;
/// TDIR / (24 x basal): basal is 1/1.78 = 56.18% of the daily requirement (OHSU `TDIR_Basal_Rate`).
pub(crate) const TDIR_PER_BASAL_DAY: f64 = 1.78;
/// The "1700 rule" numerator, mg/dL x U.
pub(crate) const RULE_1700: f64 = 1700.0;

/// TDIR (U/day) from physiology: 24 x 1.78 x the steady-state basal at 115 mg/dL.
pub fn tdir_u_per_day(p: &OhsuPhysiology) -> Result<f64, SteadyStateError> {
    let ss = steady_state(&OhsuParams::from_physiology(p), BASAL_GLUCOSE_MG_DL)?;
    Ok(24.0 * TDIR_PER_BASAL_DAY * ss.basal_u_per_h)
}

/// Fills in the settings not `given` (order: TDIR, basal, ICR, CF), each derived from TDIR.
pub(crate) fn complete(
    p: &OhsuPhysiology,
    given: [Option<f64>; 4],
) -> Result<Therapy, SteadyStateError> {
    let tdir = match given[0] {
        Some(t) => t,
        None => tdir_u_per_day(p)?,
    };
    Ok(Therapy {
        tdir_u_per_day: tdir,
        basal_u_per_h: given[1].unwrap_or(tdir / TDIR_PER_BASAL_DAY / 24.0),
        icr_g_per_u: given[2].unwrap_or(RULE_1700 / tdir / 3.0),
        cf_mg_dl_per_u: given[3].unwrap_or(RULE_1700 / tdir),
    })
}

/// All four settings derived from physiology.
pub fn derive(p: &OhsuPhysiology) -> Result<Therapy, SteadyStateError> {
    complete(p, [None; 4])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_are_consistent() {
        let p = OhsuPhysiology {
            weight_kg: 76.3,
            sf1_per_min_per_mu_l: 0.4 * 51.2e-4,
            sf2_per_min_per_mu_l: 0.4 * 8.2e-4,
            sf3_per_mu_l: 0.4 * 520e-4,
        };
        let t = derive(&p).unwrap();
        let ss = steady_state(&OhsuParams::from_physiology(&p), 115.0).unwrap();
        assert!((t.basal_u_per_h - ss.basal_u_per_h).abs() < 1e-12);
        assert!((t.icr_g_per_u * t.tdir_u_per_day * 3.0 - 1700.0).abs() < 1e-9);
        assert!((t.cf_mg_dl_per_u * t.tdir_u_per_day - 1700.0).abs() < 1e-9);
        // A given setting wins; the others follow the given TDIR.
        let g = complete(&p, [Some(40.0), None, Some(9.0), None]).unwrap();
        assert_eq!(g.icr_g_per_u, 9.0);
        assert!((g.basal_u_per_h - 40.0 / 1.78 / 24.0).abs() < 1e-12);
    }
}
