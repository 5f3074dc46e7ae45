//! The MPC's settings as the controller takes them (every scenario setting of an MPC arm
//! lands here: src/scenario/settings/arm_settings.rs), with their defaults, and the two
//! per-patient choices made from the arm: its pramlintide plan and insulin-on-board curve.

use super::dosing::DosingSettings;
use super::estimator::EstimatorSettings;
use super::linearize::Linearization;
use super::meal_bolus::MealBolusSettings;
use crate::closed_loop::meal_detector::network::Network;
use crate::closed_loop::meal_detector::{DetectorSettings, features};
use std::sync::Arc;

/// Meal detection and dosing: the detector, and how the MPC doses what it detects.
#[derive(Clone, Debug, PartialEq)]
pub struct MddSettings {
    pub detector: DetectorSettings,
    pub dosing: DosingSettings,
}

impl MddSettings {
    /// Detection with these weights, every setting at its default.
    pub fn new(network: Arc<Network>) -> Self {
        MddSettings {
            detector: DetectorSettings::new(network),
            dosing: DosingSettings::default(),
        }
    }
}

/// How insulin on board weighs a past dose (module docs, "safety").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IobCurve {
    /// 1 for the dose delivered last period, falling linearly to 0 at 4 h.
    Linear4h,
    /// The OHSU curve of Mosquera-Lopez and Jacobs 2022, over 8 h.
    Ohsu2022,
}

impl IobCurve {
    /// Insulin on board above basal, U, from the delivered history (oldest first; the last
    /// entry is the period just delivered).
    pub fn on_board_u(self, history: &[f64], basal_step_u: f64) -> f64 {
        match self {
            IobCurve::Linear4h => history
                .iter()
                .rev()
                .zip(&LINEAR_4H_WEIGHTS)
                .map(|(u, w)| (u - basal_step_u) * w)
                .sum(),
            // The detector's weights by age in periods, over its 8 h.
            IobCurve::Ohsu2022 => history
                .iter()
                .rev()
                .zip(features::iob_weights_by_age())
                .map(|(u, w)| (u - basal_step_u) * w)
                .sum(),
        }
    }
}

/// Which solver the MPC's QP goes to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpSolver {
    /// The exact primal active-set method for box constraints ([`box_qp`]).
    ActiveSet,
    /// clarabel's interior-point method ([`qp`]).
    Clarabel,
}

/// The paper's co-formulation ratio, mcg of pramlintide per U of insulin.
pub const CO_FORMULATION_MCG_PER_U: f64 = 6.0;

/// How pramlintide reaches the patient in this arm, as the controller must know it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PramlintidePlan {
    /// No pramlintide.
    None,
    /// Every delivered unit of insulin carries this many mcg (a co-formulation).
    FixedRatio { mcg_per_u: f64 },
    /// A constant infusion, mcg/h.
    Basal { mcg_per_h: f64 },
    /// The MPC chooses pramlintide as a second decision variable.
    Independent,
}

impl PramlintidePlan {
    /// Pramlintide to deliver over one period of `period_min` minutes, mcg: the one rule every
    /// arm follows, given the insulin delivered in the period and what the controller chose
    /// (used by the independent arm only).
    pub fn mcg(self, insulin_u: f64, controller_mcg: f64, period_min: u32) -> f64 {
        match self {
            PramlintidePlan::None => 0.0,
            PramlintidePlan::FixedRatio { mcg_per_u } => mcg_per_u * insulin_u,
            PramlintidePlan::Basal { mcg_per_h } => mcg_per_h * f64::from(period_min) / 60.0,
            PramlintidePlan::Independent => controller_mcg,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct MpcSettings {
    pub pram_aware: bool,
    pub linearization: Linearization,
    pub target_mg_dl: f64,
    pub horizon_steps: usize,
    /// Periods per control move; they must add up to `horizon_steps`.
    pub blocks: Vec<usize>,
    pub reference_tau_min: f64,
    pub insulin_weight: f64,
    pub pramlintide_weight: f64,
    pub max_basal_multiple: f64,
    pub max_pramlintide_mcg_per_step: f64,
    /// Independent arm: pramlintide over any 24 h at most this x TDI (mcg per U/day);
    /// `None`: no daily budget.
    pub pramlintide_budget_mcg_per_u_tdi: Option<f64>,
    /// Insulin-on-board limit on the MPC's insulin above basal, fraction of TDI; `None`: none.
    pub max_iob_fraction_tdi: Option<f64>,
    /// The insulin-on-board curve behind that limit (and the plain dose rule).
    pub iob_curve: IobCurve,
    pub disturbance_tau_min: f64,
    pub estimator: EstimatorSettings,
    pub pramlintide: PramlintidePlan,
    /// Meal detection and dosing, if on.
    pub mdd: Option<MddSettings>,
    /// The hybrid closed loop: a bolus for each announced meal ([`meal_bolus`]).
    pub meal_bolus: MealBolusSettings,
    /// Injected fault (scenario `[[faults]]`): every QP gets an empty box, so the solver
    /// reports it infeasible and the controller falls back.
    pub fault_unsolvable_qp: bool,
    pub qp_solver: QpSolver,
    /// Also solve every QP with clarabel at reference accuracy and record the comparison in
    /// [`StepStats::qp_check`] (for tests; slow).
    pub check_qp: bool,
}

impl Default for MpcSettings {
    fn default() -> Self {
        MpcSettings {
            pram_aware: false,
            linearization: Linearization::Foh,
            target_mg_dl: 110.0,
            horizon_steps: 60,
            blocks: vec![1, 1, 2, 4, 52],
            // The values marked "protocol A" are that calibration's best setting, the one the
            // rule of calibration/README.md ("How the defaults are chosen") picks
            // (calibration/results/protocol_a/best.toml; a test checks they agree).
            reference_tau_min: 23.09, // protocol A
            insulin_weight: 9563.0,   // protocol A
            pramlintide_weight: 1.0,
            max_basal_multiple: 10.0,
            max_pramlintide_mcg_per_step: 60.0,
            pramlintide_budget_mcg_per_u_tdi: Some(CO_FORMULATION_MCG_PER_U),
            max_iob_fraction_tdi: Some(0.05), // protocol A
            iob_curve: IobCurve::Linear4h,
            disturbance_tau_min: 10000.0,
            estimator: EstimatorSettings {
                disturbance_sd: 0.003749, // protocol A
                ..EstimatorSettings::default()
            },
            pramlintide: PramlintidePlan::None,
            mdd: None,
            meal_bolus: MealBolusSettings::default(),
            fault_unsolvable_qp: false,
            qp_solver: QpSolver::ActiveSet,
            check_qp: false,
        }
    }
}

/// Insulin-on-board window, periods (4 h).
const IOB_PERIODS: usize = 48;

/// The `linear_4h` weight of a dose by its age in periods, 1 - age / 48 (the period just
/// delivered 1), each computed once, when compiling, by that expression (IEEE arithmetic
/// there too, so with its bits): the MPC weighs the history every step.
const LINEAR_4H_WEIGHTS: [f64; IOB_PERIODS] = {
    let mut weights = [0.0; IOB_PERIODS];
    let mut age = 0;
    while age < IOB_PERIODS {
        weights[age] = 1.0 - age as f64 / IOB_PERIODS as f64;
        age += 1;
    }
    weights
};

#[cfg(test)]
mod tests {
    use super::*;

    /// Both insulin-on-board curves on a hand-computed history: a 2 U bolus 30 min ago (6
    /// periods) and 1 U 3 h ago (36 periods), on a basal of 0.1 U per period.
    #[test]
    fn insulin_on_board_follows_each_curves_formula() {
        let basal = 0.1;
        let mut history = vec![basal; 100];
        let n = history.len();
        // The last entry is the period just delivered (age index 0).
        history[n - 1 - 6] = basal + 2.0;
        history[n - 1 - 36] = basal + 1.0;
        let linear = IobCurve::Linear4h.on_board_u(&history, basal);
        let want = 2.0 * (1.0 - 6.0 / 48.0) + 1.0 * (1.0 - 36.0 / 48.0);
        assert!((linear - want).abs() < 1e-12, "{linear} vs {want}");
        // OHSU 2022: age (i + 1) x 5 min; 35 min is on the plateau (1), 185 min decays as
        // exp(-0.012 (185 - 90)).
        let ohsu = IobCurve::Ohsu2022.on_board_u(&history, basal);
        let want = 2.0 + (-0.012f64 * 95.0).exp();
        assert!((ohsu - want).abs() < 1e-12, "{ohsu} vs {want}");
        // Nothing above basal: nothing on board, under either curve.
        for c in [IobCurve::Linear4h, IobCurve::Ohsu2022] {
            assert_eq!(c.on_board_u(&vec![basal; 100], basal), 0.0);
        }
        // The linear curve's table, computed when compiling, has the expression's bits.
        for (age, w) in LINEAR_4H_WEIGHTS.iter().enumerate() {
            let at_run_time = 1.0 - std::hint::black_box(age as f64) / IOB_PERIODS as f64;
            assert_eq!(w.to_bits(), at_run_time.to_bits(), "age {age}");
        }
    }
}
