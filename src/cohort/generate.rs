//! `trial cohort generate`: the published OHSU population generator (Resalat et al. 2019;
//! docs/model.md, "The cohort"), implemented from its description with our own seeded RNG.
//!
//! 1. A population scale Sc in 0.05..=2.0 (step 0.05) is chosen so that TDIR at 76.3 kg with
//!    the nominal Hovorka sensitivities times Sc is closest to 42.3 U/day (it comes out 0.4).
//! 2. Per candidate, z ~ N(0,1) and v ~ U(0,1), shared by the three sensitivities:
//!    Sf2 = Sc (0.00082 + 0.00032 z); Sf1 = Sc (0.00512 + 0.00144 (z - 0.25 + 0.5 v));
//!    Sf3 = Sc (0.052 + 0.01375 (z - 0.75 + 1.5 v)); BW ~ N(76.3, 15.9^2) kg.
//!    Candidates with any Sf <= 0 (or BW <= 0) are dropped.
//! 3. Pruning, over 1000 5-min steps from the 160 mg/dL steady state:
//!    (a) with no insulin, glucose must end >= 300 mg/dL (a type 1 patient);
//!    (b) with 15 U/h, glucose must fall to <= 100 mg/dL (insulin works).
//!    We integrate with the accurate RK4 plant and test (b) on the lowest glucose reached:
//!    under 15 U/h, x1 reaches ~0.4 /min, so the OHSU code's forward Euler at h = 5 min
//!    (h x1 ~ 2) is unstable and its end value is meaningless (it blows up to +1e129 for the
//!    nominal patient here).

use super::{OhsuPhysiology, Physiology, VirtualPatient, therapy};
use crate::plant::steady_state::steady_state;
use crate::plant::{OhsuParams, OhsuPlant, Plant, PlantSettings};
use crate::rng::{Rng, Stream};
use crate::units::MU_PER_U;

/// Nominal Hovorka sensitivities (Sf1 /min per mU/L, Sf2 /min per mU/L, Sf3 per mU/L).
pub(crate) const NOMINAL_SF: [f64; 3] = [51.2e-4, 8.2e-4, 520e-4];
pub(crate) const REFERENCE_WEIGHT_KG: f64 = 76.3;
pub(crate) const WEIGHT_SD_KG: f64 = 15.9;
pub(crate) const REFERENCE_TDIR_U_PER_DAY: f64 = 42.3;
const PRUNE_STEPS: usize = 1000;
const PRUNE_START_MG_DL: f64 = 160.0;

/// Why a candidate was not kept.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Rejections {
    pub nonpositive: usize,
    pub not_hyperglycaemic_without_insulin: usize,
    pub not_responsive_to_insulin: usize,
    pub no_steady_state: usize,
}

#[derive(Clone, Debug)]
pub struct GeneratedCohort {
    pub scale: f64,
    pub patients: Vec<VirtualPatient>,
    pub candidates: usize,
    pub rejections: Rejections,
}

/// TDIR of a patient with nominal sensitivities times `scale` at the reference weight.
fn reference_tdir(scale: f64) -> Option<f64> {
    therapy::tdir_u_per_day(&OhsuPhysiology {
        weight_kg: REFERENCE_WEIGHT_KG,
        sf1_per_min_per_mu_l: scale * NOMINAL_SF[0],
        sf2_per_min_per_mu_l: scale * NOMINAL_SF[1],
        sf3_per_mu_l: scale * NOMINAL_SF[2],
    })
    .ok()
}

/// Step 1: the population scale.
pub(crate) fn population_scale() -> f64 {
    (1..=40)
        .map(|k| f64::from(k) * 0.05)
        .filter_map(|sc| reference_tdir(sc).map(|t| (sc, (t - REFERENCE_TDIR_U_PER_DAY).abs())))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(sc, _)| sc)
        .expect("the scale grid always has a feasible value")
}

/// Step 2: one candidate's physiology from the generator's random draws.
pub(crate) fn candidate(scale: f64, rng: &mut Rng) -> OhsuPhysiology {
    let z = rng.normal();
    let v = rng.uniform();
    let weight = rng.normal_with(REFERENCE_WEIGHT_KG, WEIGHT_SD_KG);
    OhsuPhysiology {
        weight_kg: weight,
        sf1_per_min_per_mu_l: scale * (0.00512 + 0.00144 * (z - 0.25 + 0.5 * v)),
        sf2_per_min_per_mu_l: scale * (0.00082 + 0.00032 * z),
        sf3_per_mu_l: scale * (0.052 + 0.01375 * (z - 0.75 + 1.5 * v)),
    }
}

/// (final, lowest) glucose in mg/dL over 1000 5-min steps at a constant insulin rate from the
/// 160 mg/dL steady state; `None` if the state stops being finite.
fn glucose_course(params: &OhsuParams, insulin_u_per_h: f64) -> Option<(f64, f64)> {
    let ss = steady_state(params, PRUNE_START_MG_DL).ok()?;
    let mut plant = OhsuPlant::new(params.clone(), PlantSettings::default(), ss.state);
    let u = insulin_u_per_h * MU_PER_U / params.weight_kg / 60.0;
    let mut lowest = plant.glucose_mg_dl();
    for _ in 0..PRUNE_STEPS {
        plant.advance_rates(5.0, u, 0.0);
        lowest = lowest.min(plant.glucose_mg_dl());
    }
    let g = plant.glucose_mg_dl();
    g.is_finite().then_some((g, lowest))
}

/// Step 3: the pruning tests; a rejection is counted by reason.
pub(crate) fn prune(p: &OhsuPhysiology, rejections: &mut Rejections) -> bool {
    let params = OhsuParams::from_physiology(p);
    if steady_state(&params, PRUNE_START_MG_DL).is_err() {
        rejections.no_steady_state += 1;
        return false;
    }
    match glucose_course(&params, 0.0) {
        Some((g, _)) if g >= 300.0 => {}
        _ => {
            rejections.not_hyperglycaemic_without_insulin += 1;
            return false;
        }
    }
    match glucose_course(&params, 15.0) {
        Some((_, lowest)) if lowest <= 100.0 => true,
        _ => {
            rejections.not_responsive_to_insulin += 1;
            false
        }
    }
}

/// Draws candidates until `n` pass, or gives up after `100 n` candidates.
pub fn generate(n: usize, seed: u64) -> Result<GeneratedCohort, String> {
    let scale = population_scale();
    let mut rng = Rng::stream(seed, Stream::CohortGenerator);
    let mut patients = Vec::with_capacity(n);
    let mut rejections = Rejections::default();
    let mut candidates = 0;
    while patients.len() < n {
        if candidates >= 100 * n.max(1) {
            return Err(format!(
                "only {} of {n} candidates passed after {candidates} draws",
                patients.len()
            ));
        }
        candidates += 1;
        let p = candidate(scale, &mut rng);
        let positive = p.weight_kg > 0.0
            && p.sf1_per_min_per_mu_l > 0.0
            && p.sf2_per_min_per_mu_l > 0.0
            && p.sf3_per_mu_l > 0.0;
        if !positive {
            rejections.nonpositive += 1;
            continue;
        }
        if !prune(&p, &mut rejections) {
            continue;
        }
        let Ok(therapy) = therapy::derive(&p) else {
            rejections.no_steady_state += 1;
            continue;
        };
        patients.push(VirtualPatient {
            id: format!("vp{:03}", patients.len() + 1),
            physiology: Physiology::Ohsu(p),
            therapy,
        });
    }
    Ok(GeneratedCohort {
        scale,
        patients,
        candidates,
        rejections,
    })
}

/// Mean and SD of the generator's distributions before pruning (Sf1, Sf2, Sf3, BW), from the
/// formulas of step 2 with the scale `sc`: Var(z - a + b v) = 1 + b^2/12.
pub fn theoretical_moments(sc: f64) -> [(f64, f64); 4] {
    [
        (sc * 0.00512, sc * 0.00144 * (1.0f64 + 0.25 / 12.0).sqrt()),
        (sc * 0.00082, sc * 0.00032),
        (sc * 0.052, sc * 0.01375 * (1.0f64 + 2.25 / 12.0).sqrt()),
        (REFERENCE_WEIGHT_KG, WEIGHT_SD_KG),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn moments(xs: &[f64]) -> (f64, f64) {
        let n = xs.len() as f64;
        let m = xs.iter().sum::<f64>() / n;
        let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
        (m, v.sqrt())
    }

    fn columns(ps: &[OhsuPhysiology]) -> [Vec<f64>; 4] {
        [
            ps.iter().map(|p| p.sf1_per_min_per_mu_l).collect(),
            ps.iter().map(|p| p.sf2_per_min_per_mu_l).collect(),
            ps.iter().map(|p| p.sf3_per_mu_l).collect(),
            ps.iter().map(|p| p.weight_kg).collect(),
        ]
    }

    #[test]
    fn scale_comes_out_0_4() {
        assert!((population_scale() - 0.4).abs() < 1e-12);
    }

    #[test]
    fn candidate_draws_follow_the_published_distributions() {
        // 20 000 raw candidates: sample moments within 4 standard errors of the formulas.
        let mut rng = Rng::from_seed(11);
        let ps: Vec<OhsuPhysiology> = (0..20_000).map(|_| candidate(0.4, &mut rng)).collect();
        let n = ps.len() as f64;
        for (col, (mu, sd)) in columns(&ps).iter().zip(theoretical_moments(0.4)) {
            let (m, s) = moments(col);
            assert!((m - mu).abs() < 4.0 * sd / n.sqrt(), "mean {m} vs {mu}");
            assert!(
                (s - sd).abs() < 4.0 * sd / (2.0 * n).sqrt(),
                "sd {s} vs {sd}"
            );
        }
    }

    #[test]
    fn pruning_rejects_non_diabetic_and_insulin_resistant_candidates() {
        let mut r = Rejections::default();
        let nominal = OhsuPhysiology {
            weight_kg: 76.3,
            sf1_per_min_per_mu_l: 0.4 * NOMINAL_SF[0],
            sf2_per_min_per_mu_l: 0.4 * NOMINAL_SF[1],
            sf3_per_mu_l: 0.4 * NOMINAL_SF[2],
        };
        assert!(prune(&nominal, &mut r));
        // Barely any insulin action: 15 U/h cannot bring glucose to 100.
        let resistant = OhsuPhysiology {
            sf1_per_min_per_mu_l: 1e-7,
            sf2_per_min_per_mu_l: 1e-8,
            sf3_per_mu_l: 1e-6,
            ..nominal.clone()
        };
        assert!(!prune(&resistant, &mut r));
        assert_eq!(r.not_responsive_to_insulin, 1);
    }

    #[test]
    fn generation_is_reproducible_from_its_seed() {
        let a = generate(5, 3).unwrap();
        let b = generate(5, 3).unwrap();
        let c = generate(5, 4).unwrap();
        assert_eq!(a.patients, b.patients);
        assert_ne!(a.patients, c.patients);
    }
}
