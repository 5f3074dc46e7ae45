//! Closed-form steady state of the OHSU plant for a target glucose, and the basal insulin
//! that holds it (docs/model.md, "Steady state and therapy").
//!
//! With glucose fixed, dQ2 = 0 gives Q2 = x1 Q1 / (k12 + x2); dxi = 0 gives xi = Sfi I; and
//! dQ1 = 0 becomes a quadratic in plasma insulin I:
//!   -(Sf1 Sf2 Q1 + EGP0 Sf3 Sf2) I^2 + (C Sf2 - EGP0 Sf3 k12) I + C k12 = 0,
//!   C = EGP0 - F01c(G) - FR(G).
//! Its one positive root gives u = ke VI I, S1 = S2 = u tmaxI.

use super::ohsu::{N_STATES, OhsuParams, idx};
use crate::units::{MG_DL_PER_MMOL_L, MU_PER_U};

/// A steady state and the constant insulin infusion that holds it.
#[derive(Clone, Debug, PartialEq)]
pub struct SteadyState {
    pub state: [f64; N_STATES],
    /// Insulin infusion, mU/kg/min.
    pub insulin_mu_per_kg_min: f64,
    /// The same infusion for this patient's weight, U/h.
    pub basal_u_per_h: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SteadyStateError {
    #[error(
        "no steady state at {glucose_mg_dl} mg/dL with non-negative insulin \
         (glucose uptake without insulin already exceeds endogenous production)"
    )]
    Unreachable { glucose_mg_dl: f64 },
    #[error("target glucose must be positive and finite, got {0}")]
    BadTarget(f64),
}

/// The steady state at `glucose_mg_dl` (no meal, no pramlintide).
pub fn steady_state(p: &OhsuParams, glucose_mg_dl: f64) -> Result<SteadyState, SteadyStateError> {
    if !(glucose_mg_dl.is_finite() && glucose_mg_dl > 0.0) {
        return Err(SteadyStateError::BadTarget(glucose_mg_dl));
    }
    let g = glucose_mg_dl / MG_DL_PER_MMOL_L;
    let q1 = g * p.vg;
    let c = p.egp0 - p.f01c(g) - p.renal(g);
    if c <= 0.0 {
        return Err(SteadyStateError::Unreachable { glucose_mg_dl });
    }
    let a = -(p.sf1 * p.sf2 * q1 + p.egp0 * p.sf3 * p.sf2);
    let b = c * p.sf2 - p.egp0 * p.sf3 * p.k12;
    let cc = c * p.k12;
    // a < 0 < cc: the roots have opposite signs and the positive one is (-b - sqrt(disc)) / 2a.
    let disc = b * b - 4.0 * a * cc;
    let i = (-b - disc.sqrt()) / (2.0 * a);
    let u = p.ke * p.vi * i;
    let (x1, x2, x3) = (p.sf1 * i, p.sf2 * i, p.sf3 * i);
    let mut state = [0.0; N_STATES];
    state[idx::Q1] = q1;
    state[idx::Q2] = x1 * q1 / (p.k12 + x2);
    state[idx::S1] = u * p.tmax_i_min;
    state[idx::S2] = u * p.tmax_i_min;
    state[idx::I] = i;
    state[idx::X1] = x1;
    state[idx::X2] = x2;
    state[idx::X3] = x3;
    Ok(SteadyState {
        state,
        insulin_mu_per_kg_min: u,
        basal_u_per_h: u * p.weight_kg * 60.0 / MU_PER_U,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cohort::OhsuPhysiology;
    use crate::plant::{OhsuPlant, PlantSettings};

    fn params() -> OhsuParams {
        OhsuParams::from_physiology(&OhsuPhysiology {
            weight_kg: 76.3,
            sf1_per_min_per_mu_l: 0.0021,
            sf2_per_min_per_mu_l: 0.00035,
            sf3_per_mu_l: 0.021,
        })
    }

    #[test]
    fn derivatives_vanish_at_the_steady_state() {
        let p = params();
        for g in [60.0, 80.0, 115.0, 160.0, 200.0, 350.0] {
            let ss = steady_state(&p, g).unwrap();
            let mut plant = OhsuPlant::new(p.clone(), PlantSettings::default(), ss.state);
            let before = *plant.state();
            plant.advance_rates(60.0, ss.insulin_mu_per_kg_min, 0.0);
            for (k, (after, before)) in plant.state().iter().zip(before).enumerate() {
                let scale = before.abs().max(1e-6);
                assert!(
                    (after - before).abs() < 1e-9 * scale,
                    "{g} mg/dL, state {k}"
                );
            }
        }
    }

    #[test]
    fn more_insulin_for_lower_targets() {
        let p = params();
        let hi = steady_state(&p, 160.0).unwrap().basal_u_per_h;
        let lo = steady_state(&p, 115.0).unwrap().basal_u_per_h;
        assert!(lo > hi && hi > 0.0);
    }

    #[test]
    fn unreachable_and_bad_targets_are_errors() {
        let p = params();
        assert!(matches!(
            steady_state(&p, 450.0),
            Err(SteadyStateError::Unreachable { .. })
        ));
        assert!(matches!(
            steady_state(&p, f64::NAN),
            Err(SteadyStateError::BadTarget(_))
        ));
    }
}
