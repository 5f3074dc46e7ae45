//! Meal dosing for a detected meal (docs/model.md, "Meal detection and dosing"). With
//! `DetectionDose::Twin`, a digital twin (Mosquera-Lopez et al. 2023, as used by the paper): for a
//! detected meal, candidate boluses from 0 to carbs / ICR in tenths are replayed on the MPC's
//! own personalised process model from its current estimate (so insulin and pramlintide on
//! board are accounted for), 4 h ahead, with basal insulin after the bolus and the arm's
//! pramlintide. The chosen dose minimises
//!   J = sum over 5-min steps of max(0, g - high)^2 + 10 max(0, 90 - g)^2,
//! with `high` = `target_high_mg_dl` (protocol A's best setting, calibration/README.md),
//! the smaller dose winning ties; the safety layer drops every candidate whose predicted
//! glucose goes below 70 mg/dL (0 U is always allowed).
//!
//! Two readings of the paper's one sentence ("a digital twin replays various meal doses") are
//! settings (docs/model.md, "Meal dosing readings"): where the twin starts (`TwinStart`: the
//! MPC's current estimate, or the state the patient would have on basal alone, i.e. the
//! estimate's glucose and pramlintide with insulin at basal steady state and only the
//! detected meal in the gut), and `DetectionDose::Ratio`, a plain rule without a twin:
//! carbohydrate / ICR x `ratio_fraction`, less the insulin on board above basal (the default:
//! protocol A's best setting chose it).

use super::PramlintidePlan;
use super::model::{N, ProcessModel, ix};
use crate::plant::integrator::rk4_step;
use crate::units::CONTROL_PERIOD_MIN;

/// Which model the dosing twin replays candidate boluses on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TwinModel {
    /// The MPC's process model without pramlintide: the meal detection and dosing
    /// component as a separate algorithm that knows nothing of pramlintide, as the paper's
    /// evidence suggests (its MDD doses nearly the same units per day in the pram-aware and
    /// pram-unaware arms, 4.75 and 4.92).
    InsulinOnly,
    /// The controller's own process model (pram-aware in aware arms): the twin then sees
    /// the slowed gut and doses for a slower meal.
    Controller,
}

/// Does a detection come with a bolus, and how is it chosen?
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DetectionDose {
    /// The twin chooses a meal bolus (the paper's MDD).
    Twin,
    /// carbs / ICR x `ratio_fraction`, less insulin on board (at least 0).
    Ratio,
    /// No bolus: the detected carbohydrate only informs the MPC's model.
    None,
}

/// The state the twin replays candidate doses from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TwinStart {
    /// The MPC's current estimate (insulin and meals on board included): the default.
    Estimate,
    /// The estimate's glucose and pramlintide, insulin at its basal steady state, and only
    /// the detected meal in the gut: what the patient would have on basal alone.
    Basal,
}

/// The `basal` twin start: the estimate's glucose and pramlintide, every insulin state at its
/// steady state under `basal` (mU/kg/min) with the disturbance balancing that glucose, and
/// only the detected meal's `carbs_g` in the gut.
pub(crate) fn basal_start(
    model: &ProcessModel,
    estimate: &[f64; N],
    basal: f64,
    carbs_g: f64,
) -> [f64; N] {
    let mut x = model.steady_state(ProcessModel::glucose_mg_dl(estimate), basal);
    x[ix::M1] = carbs_g;
    for i in [ix::QP1, ix::QP2, ix::QP3] {
        x[i] = estimate[i];
    }
    x
}

/// The plain rule's bolus: `carbs_g` / `icr_g_per_u` x `fraction` - `on_board_u`, at least 0.
pub(crate) fn ratio_dose(carbs_g: f64, icr_g_per_u: f64, fraction: f64, on_board_u: f64) -> f64 {
    (carbs_g / icr_g_per_u * fraction - on_board_u).max(0.0)
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DosingSettings {
    /// Candidates: 0, 1/steps, ..., 1 x carbs / ICR.
    pub grid_steps: usize,
    pub horizon_min: u32,
    pub floor_mg_dl: f64,
    /// Predicted glucose above this costs (mg/dL).
    pub target_high_mg_dl: f64,
    pub twin_model: TwinModel,
    pub dose: DetectionDose,
    pub twin_start: TwinStart,
    /// The plain rule's fraction of the full carbohydrate bolus.
    pub ratio_fraction: f64,
}

impl Default for DosingSettings {
    fn default() -> Self {
        DosingSettings {
            grid_steps: 10,
            horizon_min: 240,
            floor_mg_dl: 70.0,
            target_high_mg_dl: 226.0, // protocol A (calibration/results/protocol_a/best.toml)
            twin_model: TwinModel::InsulinOnly,
            // Protocol A's best reading of the paper's dosing sentence: the plain rule.
            dose: DetectionDose::Ratio,
            twin_start: TwinStart::Estimate,
            // Half the full bolus: a choice, stated (docs/model.md), free in calibrations.
            ratio_fraction: 0.5,
        }
    }
}

/// The inputs the twin needs besides its state.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Twin<'a> {
    pub model: &'a ProcessModel,
    /// Model units (mU/kg/min) per U delivered in one period, and (pg/kg/min) per mcg.
    pub per_u: f64,
    pub per_mcg: f64,
    pub basal_step_u: f64,
    pub pram: PramlintidePlan,
}

#[derive(Clone, Debug, PartialEq)]
pub(crate) struct DoseChoice {
    pub dose_u: f64,
    /// Lowest predicted glucose under the chosen dose, mg/dL.
    pub predicted_min_mg_dl: f64,
    /// Candidates the safety layer dropped.
    pub rejected: usize,
}

impl Twin<'_> {
    /// Predicted glucose every 5 min for `bolus_u` given now, then basal.
    pub fn replay(&self, x0: &[f64; N], bolus_u: f64, horizon_min: u32) -> Vec<f64> {
        let mut x = *x0;
        let steps = horizon_min / CONTROL_PERIOD_MIN;
        (0..steps)
            .map(|k| {
                let ins_u = self.basal_step_u + if k == 0 { bolus_u } else { 0.0 };
                // The twin plans no independent pramlintide of its own.
                let pram_mcg = self.pram.mcg(ins_u, 0.0, CONTROL_PERIOD_MIN);
                let (ui, up) = (ins_u * self.per_u, pram_mcg * self.per_mcg);
                for _ in 0..CONTROL_PERIOD_MIN {
                    rk4_step(&mut x, 1.0, |s| self.model.derivatives(s, ui, up));
                }
                ProcessModel::glucose_mg_dl(&x)
            })
            .collect()
    }

    /// The dose for a detected meal of `carbs_g` (already in `x0`'s gut).
    pub fn choose(
        &self,
        x0: &[f64; N],
        carbs_g: f64,
        icr_g_per_u: f64,
        s: &DosingSettings,
    ) -> DoseChoice {
        let full = carbs_g / icr_g_per_u;
        let mut best: Option<(f64, f64, f64)> = None;
        let mut rejected = 0;
        for i in 0..=s.grid_steps {
            let dose = full * i as f64 / s.grid_steps as f64;
            let g = self.replay(x0, dose, s.horizon_min);
            let min = g.iter().copied().fold(f64::INFINITY, f64::min);
            if i > 0 && min < s.floor_mg_dl {
                rejected += 1;
                continue;
            }
            let cost: f64 = g
                .iter()
                .map(|&v| {
                    (v - s.target_high_mg_dl).max(0.0).powi(2) + 10.0 * (90.0 - v).max(0.0).powi(2)
                })
                .sum();
            if best.is_none_or(|b| cost < b.1) {
                best = Some((dose, cost, min));
            }
        }
        let (dose_u, _, predicted_min_mg_dl) = best.expect("the zero dose is always a candidate");
        DoseChoice {
            dose_u,
            predicted_min_mg_dl,
            rejected,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::model::{ix, u_per_h_to_model};
    use super::*;
    use proptest::prelude::*;

    fn twin(model: &ProcessModel, basal: f64) -> Twin<'_> {
        Twin {
            model,
            per_u: u_per_h_to_model(12.0, model.weight_kg),
            per_mcg: 1e6 / model.weight_kg / 5.0,
            basal_step_u: basal / 12.0,
            pram: PramlintidePlan::None,
        }
    }

    #[test]
    fn a_meal_at_target_gets_a_bolus_and_none_without_carbs() {
        let m = ProcessModel::new(70.0, 1.0, false, 10000.0);
        let t = twin(&m, 1.0);
        let mut x = m.steady_state(120.0, u_per_h_to_model(1.0, 70.0));
        x[ix::M1] = 60.0;
        let s = DosingSettings {
            target_high_mg_dl: 140.0,
            ..DosingSettings::default()
        };
        let c = t.choose(&x, 60.0, 10.0, &s);
        assert!(c.dose_u > 0.0 && c.dose_u <= 6.0, "{c:?}");
        let empty = m.steady_state(120.0, u_per_h_to_model(1.0, 70.0));
        assert_eq!(t.choose(&empty, 60.0, 10.0, &s).dose_u, 0.0);
    }

    #[test]
    fn the_basal_start_keeps_glucose_and_pramlintide_and_drops_what_is_on_board() {
        let m = ProcessModel::new(70.0, 1.0, true, 10000.0);
        let ub = u_per_h_to_model(1.0, 70.0);
        let mut est = m.steady_state(180.0, 3.0 * ub);
        est[ix::M1] = 40.0;
        est[ix::M2] = 25.0;
        est[ix::QP2] = 7.0;
        let x = basal_start(&m, &est, ub, 60.0);
        let on_basal = m.steady_state(180.0, ub);
        assert_eq!(
            ProcessModel::glucose_mg_dl(&x),
            ProcessModel::glucose_mg_dl(&est)
        );
        for i in [ix::XI, ix::I, ix::X, ix::D] {
            assert_eq!(x[i], on_basal[i], "state {i}");
        }
        assert_eq!((x[ix::M1], x[ix::M2], x[ix::QP2]), (60.0, 0.0, 7.0));
    }

    #[test]
    fn the_ratio_rule_is_carbs_over_icr_times_the_fraction_less_iob() {
        assert!((ratio_dose(60.0, 10.0, 0.5, 1.0) - 2.0).abs() < 1e-12);
        assert!((ratio_dose(60.0, 12.0, 1.0, 0.0) - 5.0).abs() < 1e-12);
        assert_eq!(ratio_dose(20.0, 10.0, 0.5, 3.0), 0.0);
    }

    proptest! {
        /// The safety layer never lets through a dose whose twin prediction drops below 70.
        #[test]
        fn no_dose_predicted_below_70_gets_through(
            g0 in 60.0f64..300.0, carbs in 5.0f64..150.0, icr in 3.0f64..30.0,
            weight in 40.0f64..120.0, basal in 0.3f64..3.0, on_board in 0.0f64..5.0,
        ) {
            let m = ProcessModel::new(weight, basal, false, 10000.0);
            let t = twin(&m, basal);
            let mut x = m.steady_state(g0, u_per_h_to_model(basal, weight));
            x[ix::M1] = carbs;
            x[ix::XI] += on_board * t.per_u * 5.0;
            let s = DosingSettings::default();
            let c = t.choose(&x, carbs, icr, &s);
            if c.dose_u > 0.0 {
                let g = t.replay(&x, c.dose_u, s.horizon_min);
                prop_assert!(g.iter().all(|&v| v >= 70.0), "dose {} predicts {:?}", c.dose_u, g.iter().copied().fold(f64::INFINITY, f64::min));
            }
        }
    }
}
