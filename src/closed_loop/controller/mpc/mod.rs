//! The OHSU-style MPC of Jacobs et al. 2025 (sections 2.2-2.5): every 5 minutes, estimate the
//! process model's state from CGM and delivered doses, linearise it about that estimate
//! (FOH or ZOH), predict glucose over 300 min, and choose insulin (and, for the independent
//! dual-hormone arm, pramlintide) by a condensed QP with box bounds, solved exactly by the
//! active-set method of [`box_qp`] (clarabel, [`qp`], is the reference it is checked
//! against, and a library option, `MpcSettings::qp_solver`); then a safety layer.
//!
//! Choices where the paper is open (docs/model.md, "The MPC"), each a scenario setting:
//! - reference: from the current estimate, a straight line to the 110 mg/dL target across the
//!   horizon when above it, an exponential approach with `reference_tau_min` when below;
//! - control horizon: moves held over blocks of 1, 1, 2, 4 and 52 periods (5 variables per
//!   input), the first move applied;
//! - cost: sum over the horizon of (glucose - reference)^2 (mg/dL)^2, plus `insulin_weight`
//!   x sum of block length x ((u - basal) / basal)^2; the independent arm adds
//!   `pramlintide_weight` x sum of block length x (p / 1 mcg)^2, a small regulariser;
//! - bounds: 0 <= insulin <= `max_basal_multiple` x basal per period; 0 <= pramlintide <=
//!   `max_pramlintide_mcg_per_step` (60 mcg, the label's largest single dose in type 1
//!   diabetes) and <= what is left of the daily budget, `pramlintide_budget_mcg_per_u_tdi`
//!   (6) x TDI over the last 24 h: the pramlintide a 6:1 co-formulation brings with the
//!   patient's usual daily insulin. The budget, not the weight, sets the independent arm's
//!   operating point (docs/model.md, "The independent arm");
//! - safety: no insulin at all while CGM < 70 mg/dL; with `max_iob_fraction_tdi` set,
//!   insulin above basal only while insulin on board stays below that fraction of TDI.
//!   Insulin on board is delivered minus basal, weighted by `iob_curve`: `linear_4h`
//!   (default: linearly down to 0 at 4 h) or `ohsu_2022` (Mosquera-Lopez and Jacobs 2022, the
//!   detector's curve: rising over 30 min, 1 for an hour, then exp(-0.012/min), 8 h);
//! - fallback: a QP that does not solve gives basal (0 below 70 mg/dL), counted;
//! - no reading (a sensor dropout): basal, not counted as a fallback, the estimator running
//!   on the model alone and the detector silent while its window holds the gap.
//!
//! With meal detection on (`mdd`), a detection adds the estimated meal to the model's gut and
//! a bolus ([`dosing`]: twin-chosen, or the plain ratio rule) to this period's insulin;
//! the QP then plans knowing that bolus, and the IOB limit applies to the MPC's own share.

pub mod box_qp;
mod cholesky;
mod condense;
mod covariance;
pub mod dosing;
pub mod estimator;
mod kernels;
pub mod linearize;
pub mod meal_bolus;
pub mod model;
mod predict;
pub mod qp;
pub mod settings;

pub use qp::QpCheck;
pub use settings::{
    CO_FORMULATION_MCG_PER_U, IobCurve, MddSettings, MpcSettings, PramlintidePlan, QpSolver,
};

use super::{Command, Controller, Observation};
use crate::closed_loop::meal_detector::{Detection, MealDetector, features};
use crate::units::{CONTROL_PERIOD_MIN, PG_PER_MCG};
use dosing::{DetectionDose, Twin, TwinModel, TwinStart};
use estimator::Estimator;
use linearize::{Balancing, Discrete, continuous, discretize_from};
use meal_bolus::BolusInputs;
use model::{N, ProcessModel, u_per_h_to_model};
use nalgebra::{DMatrix, DVector, SVector};
use predict::{Horizon, move_column};
use qp::compare_with_clarabel;

/// Per-step figures kept for the benchmark.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepStats {
    pub qp_iterations: u32,
    /// The bolus calculator's bolus this step (hybrid closed loop), U.
    pub meal_bolus_u: f64,
    pub solved: bool,
    /// With [`Mpc::profile`] on: the wall time of each part of the step.
    pub parts: StepParts,
    /// With `check_qp`: the comparison with clarabel.
    pub qp_check: Option<QpCheck>,
}

/// Where one step's time goes, seconds (all 0 unless [`Mpc::profile`] is on): `trial bench`
/// reports each part's median and share.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepParts {
    /// The estimator: the model one period forward, its covariance, the CGM update.
    pub estimate: f64,
    /// The meal detector's features and forward pass, and a detection's dose.
    pub detect: f64,
    /// The Jacobian (or frozen form) at the estimate.
    pub linearize: f64,
    /// Its exact discretisation over the period.
    pub discretize: f64,
    /// The free response and the unit step responses over the horizon.
    pub predict: f64,
    /// The condensed QP: the block step-response matrix, H and g.
    pub condense: f64,
    /// The QP solve.
    pub qp: f64,
    /// The safety layer and the rest of the step.
    pub safety: f64,
}

impl StepParts {
    /// The parts with their names, in the order of the step.
    pub fn named(&self) -> [(&'static str, f64); 8] {
        [
            ("estimate", self.estimate),
            ("detect", self.detect),
            ("linearize", self.linearize),
            ("discretize", self.discretize),
            ("predict", self.predict),
            ("condense", self.condense),
            ("qp", self.qp),
            ("safety", self.safety),
        ]
    }
}

/// A stopwatch read between the parts of a step; without profiling it never reads the clock.
struct Laps(Option<std::time::Instant>);

impl Laps {
    fn start(on: bool) -> Self {
        Laps(on.then(std::time::Instant::now))
    }

    /// Seconds since the last lap (0 when off).
    fn lap(&mut self) -> f64 {
        match &mut self.0 {
            Some(t) => {
                let now = std::time::Instant::now();
                let s = (now - *t).as_secs_f64();
                *t = now;
                s
            }
            None => 0.0,
        }
    }
}

pub struct Mpc {
    settings: MpcSettings,
    model: ProcessModel,
    /// The dosing twin's model: the process model without pramlintide, or `model` itself.
    twin_model: Option<ProcessModel>,
    estimator: Option<Estimator>,
    last: Option<Discrete>,
    /// The discretisation's balancing, kept from step to step.
    balancing: Balancing,
    /// Model units per U of insulin and per mcg of pramlintide delivered over one period.
    per_u: f64,
    per_mcg: f64,
    fallbacks: u32,
    detector: Option<MealDetector>,
    /// exp(-k Ts / reference_tau_min) for k = 1..=horizon: the reference's approach from
    /// below, the same at every step.
    approach: Vec<f64>,
    /// The optimisation's buffers, kept from step to step.
    work: Workspace,
    /// Time each part of every step (for `trial bench`)?
    profiling: bool,
    pub last_step: StepStats,
}

const PERIOD: f64 = CONTROL_PERIOD_MIN as f64;
/// Periods in 24 h: the window of the independent arm's daily pramlintide budget.
const PERIODS_PER_DAY: usize = 288;

impl Mpc {
    pub fn new(settings: MpcSettings, weight_kg: f64, basal_u_per_h: f64) -> Self {
        let model = ProcessModel::new(
            weight_kg,
            basal_u_per_h,
            settings.pram_aware,
            settings.disturbance_tau_min,
        );
        let twin_model = match settings.mdd.as_ref().map(|m| m.dosing.twin_model) {
            Some(TwinModel::InsulinOnly) if settings.pram_aware => Some(ProcessModel {
                pram_aware: false,
                ..model.clone()
            }),
            _ => None,
        };
        let approach = (1..=settings.horizon_steps)
            .map(|k| (-(k as f64) * PERIOD / settings.reference_tau_min).exp())
            .collect();
        Mpc {
            twin_model,
            per_u: u_per_h_to_model(60.0 / PERIOD, weight_kg),
            per_mcg: PG_PER_MCG / weight_kg / PERIOD,
            detector: settings
                .mdd
                .as_ref()
                .map(|m| MealDetector::new(m.detector.clone())),
            settings,
            model,
            estimator: None,
            last: None,
            balancing: Balancing::default(),
            fallbacks: 0,
            approach,
            work: Workspace::default(),
            profiling: false,
            last_step: StepStats::default(),
        }
    }

    /// Times the parts of every step into `last_step.parts` (off by default: the clock is
    /// then never read).
    pub fn profile(&mut self, on: bool) {
        self.profiling = on;
    }

    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }

    /// Reference trajectory for k = 1..=horizon, into `r`.
    fn reference(&self, g0: f64, r: &mut Vec<f64>) {
        let (t, np) = (self.settings.target_mg_dl, self.settings.horizon_steps);
        r.clear();
        r.resize(np, 0.0);
        // One loop per branch, which the compiler vectorises (the divisions two at a time).
        if g0 > t {
            for (k, rk) in r.iter_mut().enumerate() {
                *rk = g0 + (t - g0) * (k + 1) as f64 / np as f64;
            }
        } else {
            for (rk, a) in r.iter_mut().zip(&self.approach) {
                *rk = t - (t - g0) * a;
            }
        }
    }

    /// The most pramlintide the MPC may choose this period (independent arm): the per-period
    /// bound, and what is left of the daily budget over the last 24 h.
    fn pramlintide_room(&self, obs: &Observation<'_>) -> f64 {
        let s = &self.settings;
        // Only the independent arm chooses pramlintide; the others' room bounds a 0.
        if s.pramlintide != PramlintidePlan::Independent {
            return s.max_pramlintide_mcg_per_step;
        }
        let Some(per_u) = s.pramlintide_budget_mcg_per_u_tdi else {
            return s.max_pramlintide_mcg_per_step;
        };
        let day: f64 = obs
            .history
            .pramlintide_mcg
            .iter()
            .rev()
            .take(PERIODS_PER_DAY)
            .sum();
        let left = (per_u * obs.therapy.tdir_u_per_day - day).max(0.0);
        s.max_pramlintide_mcg_per_step.min(left)
    }

    /// Brings the estimate up to now with what the device knows.
    fn estimate(&mut self, obs: &Observation<'_>, basal_model: f64) {
        let pram_last = obs.history.pramlintide_mcg.last().copied().unwrap_or(0.0);
        let ins_last = obs.history.insulin_u.last().copied().unwrap_or(0.0);
        match (&mut self.estimator, &self.last) {
            (Some(est), Some(last)) => est.predict(
                &self.model,
                ins_last * self.per_u,
                pram_last * self.per_mcg,
                PERIOD,
                &last.ad,
            ),
            // No reading to start from (a sensor dropout from the first period).
            (None, _) if !obs.cgm_mg_dl.is_finite() => return,
            _ => {
                self.estimator = Some(Estimator::new(
                    &self.model,
                    &self.settings.estimator,
                    obs.cgm_mg_dl,
                    basal_model,
                ))
            }
        }
        let est = self.estimator.as_mut().expect("set above");
        for a in obs.announced {
            est.add_meal(a.carbs_g);
        }
        // Without a reading the estimate runs on the model alone.
        if obs.cgm_mg_dl.is_finite() {
            est.update(obs.cgm_mg_dl);
        }
    }

    /// The bolus calculator's bolus for this period's announced meals (0 when off).
    fn meal_bolus(&self, obs: &Observation<'_>, basal_step_u: f64) -> f64 {
        let calculator = &self.settings.meal_bolus;
        let carbs_g: f64 = obs.announced.iter().map(|a| a.carbs_g).sum();
        if carbs_g <= 0.0 || calculator.rule == meal_bolus::MealBolusRule::None {
            return 0.0;
        }
        calculator.bolus_u(&BolusInputs {
            carbs_g,
            icr_g_per_u: obs.therapy.icr_g_per_u,
            cf_mg_dl_per_u: obs.therapy.cf_mg_dl_per_u,
            cgm_mg_dl: obs.cgm_mg_dl,
            on_board_u: (self.settings.iob_curve).on_board_u(&obs.history.insulin_u, basal_step_u),
        })
    }

    /// Runs the meal detector; on a detection the meal enters the model and the twin
    /// chooses its bolus (U), returned.
    fn detect_and_dose(&mut self, obs: &Observation<'_>, basal_step_u: f64) -> f64 {
        let Some(detector) = self.detector.as_mut() else {
            return 0.0;
        };
        // Within a detection's lock-out the features would not be looked at.
        if !detector.ready(obs.time_min) {
            return 0.0;
        }
        let h = &obs.history.cgm_mg_dl;
        let past = &h[h.len().saturating_sub(features::WINDOW)..];
        let mut window = [0.0; features::WINDOW + 1];
        window[..past.len()].copy_from_slice(past);
        window[past.len()] = obs.cgm_mg_dl;
        let cgm = &window[..=past.len()];
        // A window with a missing reading (a sensor dropout) detects nothing.
        if cgm.iter().any(|g| !g.is_finite()) {
            return 0.0;
        }
        let x = features::features(
            cgm,
            &obs.history.insulin_u,
            obs.minute_of_day,
            obs.therapy.tdir_u_per_day,
        );
        let Some(carbs_g) = detector.detect(obs.time_min, &x) else {
            return 0.0;
        };
        let est = self.estimator.as_mut().expect("estimated before detection");
        est.add_detected_meal(carbs_g);
        let dosing = self.settings.mdd.as_ref().expect("a detector").dosing;
        let icr = obs.therapy.icr_g_per_u;
        let bolus_u = match dosing.dose {
            DetectionDose::None => 0.0,
            DetectionDose::Ratio => {
                let iob =
                    (self.settings.iob_curve).on_board_u(&obs.history.insulin_u, basal_step_u);
                dosing::ratio_dose(carbs_g, icr, dosing.ratio_fraction, iob)
            }
            DetectionDose::Twin => {
                let model = self.twin_model.as_ref().unwrap_or(&self.model);
                let start = match dosing.twin_start {
                    TwinStart::Estimate => est.x,
                    TwinStart::Basal => {
                        dosing::basal_start(model, &est.x, basal_step_u * self.per_u, carbs_g)
                    }
                };
                let twin = Twin {
                    model,
                    per_u: self.per_u,
                    per_mcg: self.per_mcg,
                    basal_step_u,
                    pram: self.settings.pramlintide,
                };
                twin.choose(&start, carbs_g, icr, &dosing).dose_u
            }
        };
        detector.log.push(Detection {
            time_min: obs.time_min,
            carbs_g,
            bolus_u,
        });
        bolus_u
    }

    /// The effective input columns of one period: insulin's per decision (with its
    /// co-formulated pramlintide where the model knows of it), the known input's (basal
    /// pramlintide, where there is one), and pramlintide's per decision.
    fn input_columns(
        &self,
        d: &Discrete,
    ) -> (SVector<f64, N>, Option<SVector<f64, N>>, SVector<f64, N>) {
        let s = &self.settings;
        let mut b_ins = d.bd.column(0) * self.per_u;
        let mut known = None;
        if s.pram_aware {
            match s.pramlintide {
                PramlintidePlan::FixedRatio { mcg_per_u } => {
                    b_ins += d.bd.column(1) * (mcg_per_u * self.per_mcg)
                }
                PramlintidePlan::Basal { mcg_per_h } => {
                    known = Some(d.bd.column(1) * (mcg_per_h * PERIOD / 60.0 * self.per_mcg))
                }
                _ => {}
            }
        }
        (b_ins, known, d.bd.column(1) * self.per_mcg)
    }

    /// Solves the MPC problem, knowing that `bolus_u` is also delivered this period; returns
    /// (insulin U beyond the bolus, pramlintide mcg) for this period.
    fn optimise(
        &mut self,
        basal_step_u: f64,
        d: &Discrete,
        x0: &[f64; N],
        bolus_u: f64,
        max_pram_mcg: f64,
        laps: &mut Laps,
    ) -> Option<(f64, f64)> {
        let s = &self.settings;
        let np = s.horizon_steps;
        let mut independent = s.pramlintide == PramlintidePlan::Independent && s.pram_aware;
        let (b_ins, known, b_pram) = self.input_columns(d);
        let c_row = 1.0 / model::VDG_DL_PER_KG;

        // Free response (no decision inputs) and unit step responses of each channel; the
        // pramlintide channel only where the MPC chooses pramlintide.
        let mut work = std::mem::take(&mut self.work);
        let Workspace {
            free,
            step_i,
            step_p,
            reference: r,
            gamma,
            pairs,
            err,
            lo,
            hi,
            h: qp_h,
            g: qp_g,
            qp: qp_work,
        } = &mut work;
        // (Of the step responses, `run` writes every entry but the first, 0, which stays;
        // the pramlintide step's only where it is used.)
        for v in [&mut *step_i, &mut *step_p] {
            if v.len() != np + 1 {
                v.clear();
                v.resize(np + 1, 0.0);
            }
        }
        let h = Horizon {
            x0: *x0,
            cd: d.cd.into(),
            known: known.map(Into::into),
            bolus: (b_ins * bolus_u).into(),
            b_ins: b_ins.into(),
            b_pram: independent.then(|| b_pram.into()),
            c_row,
        };
        h.respond(
            &d.ad,
            &b_ins,
            np,
            (&mut *free, &mut step_i[..], &mut step_p[..]),
        );
        // Pramlintide acts on predicted glucose only through a meal in the model's gut: with
        // none there, its decisions have no effect and their optimum is exactly 0.
        if independent && step_p.iter().all(|&v| v == 0.0) {
            independent = false;
        }
        let g0 = x0[0] * c_row;
        self.reference(g0, r);
        let predict = laps.lap();

        let nb = s.blocks.len();
        let nv = if independent { 2 * nb } else { nb };
        // Gamma (np x nv, row k - 1 the glucose at step k per unit of each block's move),
        // column by column.
        // (`move_column` writes every entry.)
        gamma.resize(np * nv, 0.0);
        let mut start = 0;
        for (j, &len) in s.blocks.iter().enumerate() {
            let end = start + len;
            move_column(&mut gamma[j * np..(j + 1) * np], step_i, start, end);
            if independent {
                move_column(
                    &mut gamma[(nb + j) * np..(nb + j + 1) * np],
                    step_p,
                    start,
                    end,
                );
            }
            start = end;
        }
        condense::condense(gamma, free, r, pairs, err, qp_h, qp_g);
        let (h, g) = (qp_h, qp_g);
        let wi = s.insulin_weight / (basal_step_u * basal_step_u);
        for (j, &len) in s.blocks.iter().enumerate() {
            h[(j, j)] += 2.0 * wi * len as f64;
            g[j] -= 2.0 * wi * len as f64 * basal_step_u;
            if independent {
                h[(nb + j, nb + j)] += 2.0 * s.pramlintide_weight * len as f64;
            }
        }
        let hi_u = s.max_basal_multiple * basal_step_u;
        lo.clear();
        lo.resize(nv, 0.0);
        hi.clear();
        hi.resize(nv, hi_u);
        if independent {
            for v in nb..nv {
                lo[v] = 0.0;
                hi[v] = max_pram_mcg;
            }
        }
        if s.fault_unsolvable_qp {
            lo.iter_mut().zip(hi.iter()).for_each(|(l, h)| *l = h + 1.0);
        }
        let condense = laps.lap();
        let solution = match s.qp_solver {
            QpSolver::ActiveSet => box_qp::solve_in(h, g, lo, hi, qp_work)
                .map(|iterations| (&qp_work.u[..], iterations))
                .ok(),
            QpSolver::Clarabel => qp::solve_box(h, g, lo, hi)
                .map(|q| {
                    qp_work.u = q.u;
                    (&qp_work.u[..], q.iterations)
                })
                .ok(),
        };
        let qp = laps.lap();
        let qp_check =
            (s.check_qp && solution.is_some()).then(|| compare_with_clarabel(h, g, lo, hi));
        self.last_step.qp_iterations = solution.as_ref().map_or(0, |x| x.1);
        self.last_step.solved = solution.is_some();
        self.last_step.qp_check = qp_check;
        let parts = &mut self.last_step.parts;
        (parts.predict, parts.condense, parts.qp) = (predict, condense, qp);
        let moves = solution.map(|(u, _)| (u[0], if independent { u[nb] } else { 0.0 }));
        self.work = work;
        moves
    }
}

/// The optimisation's buffers, reused from step to step so that the step allocates only
/// the QP's own few vectors.
#[derive(Clone, Debug, Default)]
struct Workspace {
    free: Vec<f64>,
    step_i: Vec<f64>,
    step_p: Vec<f64>,
    reference: Vec<f64>,
    gamma: Vec<f64>,
    pairs: Vec<(usize, usize)>,
    err: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// The QP's H and g.
    h: DMatrix<f64>,
    g: DVector<f64>,
    /// The QP solver's buffers, and its solution.
    qp: box_qp::BoxWork,
}

impl Controller for Mpc {
    fn step(&mut self, obs: &Observation<'_>) -> Command {
        let basal_step_u = obs.therapy.basal_u_per_h * PERIOD / 60.0;
        let basal_model = basal_step_u * self.per_u;
        let mut laps = Laps::start(self.profiling);
        self.last_step = StepStats::default();
        self.estimate(obs, basal_model);
        self.last_step.parts.estimate = laps.lap();
        let meal_bolus = self.meal_bolus(obs, basal_step_u);
        self.last_step.meal_bolus_u = meal_bolus;
        // No reading (a sensor dropout, docs/hazards.md): basal, as commercial systems give
        // when the sensor is silent, while the estimate runs on the model; the user's own
        // meal bolus still goes in.
        if !obs.cgm_mg_dl.is_finite() || self.estimator.is_none() {
            return Command {
                insulin_u: basal_step_u + meal_bolus,
                pramlintide_mcg: 0.0,
            };
        }
        let detected = self.detect_and_dose(obs, basal_step_u);
        // The QP plans knowing both boluses.
        let bolus = detected + meal_bolus;
        self.last_step.parts.detect = laps.lap();
        let x0 = self.estimator.as_ref().expect("estimated").x;
        let (a, c) = continuous(&self.model, &x0, self.settings.linearization);
        self.last_step.parts.linearize = laps.lap();
        let d = discretize_from(&self.model, &a, &c, PERIOD, &mut self.balancing);
        self.last_step.parts.discretize = laps.lap();
        let max_pram = self.pramlintide_room(obs);
        let decision = self.optimise(basal_step_u, &d, &x0, bolus, max_pram, &mut laps);
        self.last = Some(d);

        let (mut insulin, pram) = match decision {
            Some(v) => v,
            None => {
                self.fallbacks += 1;
                (basal_step_u, 0.0)
            }
        };
        // Safety layer: the MPC's share obeys the insulin-on-board limit; a meal bolus has
        // passed its own (the twin's 70 mg/dL floor); nothing at all below 70 mg/dL.
        if let Some(fraction) = self.settings.max_iob_fraction_tdi
            && insulin > basal_step_u
        {
            let iob = (self.settings.iob_curve).on_board_u(&obs.history.insulin_u, basal_step_u);
            let room = (fraction * obs.therapy.tdir_u_per_day - iob).max(0.0);
            insulin = insulin.min(basal_step_u + room);
        }
        insulin += detected;
        if obs.cgm_mg_dl < 70.0 {
            insulin = 0.0;
        }
        // The user's bolus is theirs: the calculator's correction has already lowered it.
        insulin += meal_bolus;
        self.last_step.parts.safety = laps.lap();
        Command {
            insulin_u: insulin.max(0.0),
            pramlintide_mcg: pram.clamp(0.0, max_pram),
        }
    }

    fn fallbacks(&self) -> u32 {
        self.fallbacks
    }

    fn detections(&self) -> Option<&[Detection]> {
        self.detector.as_ref().map(|d| d.log.as_slice())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use meal_bolus::MealBolusSettings;

    /// The hybrid closed loop: an announced meal brings carbs / ICR + correction - insulin on
    /// board, and the QP, knowing that bolus, gives less of its own than the same MPC that
    /// only takes the meal into its model.
    #[test]
    fn an_announced_meal_brings_the_calculator_bolus_and_the_qp_plans_with_it() {
        use crate::closed_loop::controller::{Announcement, DeviceHistory};
        use crate::cohort::Therapy;
        let therapy = Therapy {
            tdir_u_per_day: 40.0,
            basal_u_per_h: 1.2,
            icr_g_per_u: 10.0,
            cf_mg_dl_per_u: 40.0,
        };
        let basal_step_u = 0.1;
        let hybrid = MpcSettings {
            meal_bolus: MealBolusSettings {
                rule: meal_bolus::MealBolusRule::Calculator,
                ..MealBolusSettings::default()
            },
            ..MpcSettings::default()
        };
        let mut runs = Vec::new();
        for settings in [hybrid, MpcSettings::default()] {
            let mut mpc = Mpc::new(settings, 70.0, therapy.basal_u_per_h);
            let mut history = DeviceHistory::default();
            let mut command = Command::default();
            for k in 0..40u32 {
                // A 2 U bolus 30 minutes before the meal (period 33), basal otherwise.
                let meal = (k == 39).then_some(Announcement {
                    meal_time_min: k * 5,
                    carbs_g: 54.0,
                });
                let announced: Vec<Announcement> = meal.into_iter().collect();
                let obs = Observation {
                    time_min: k * 5,
                    minute_of_day: k * 5,
                    cgm_mg_dl: 150.0,
                    history: &history,
                    therapy: &therapy,
                    weight_kg: 70.0,
                    announced: &announced,
                };
                command = mpc.step(&obs);
                let given = if k == 33 {
                    basal_step_u + 2.0
                } else {
                    basal_step_u
                };
                history.cgm_mg_dl.push(150.0);
                history.insulin_u.push(given);
                history.pramlintide_mcg.push(0.0);
            }
            runs.push((command, mpc.last_step.meal_bolus_u));
        }
        // The bolus at the meal (period 39): the 2 U are 6 periods old there.
        let on_board = 2.0 * (1.0 - 5.0 / 48.0);
        let want = 54.0 / 10.0 + (150.0 - 110.0) / 40.0 - on_board;
        let (hybrid_cmd, bolus) = runs[0];
        assert!((bolus - want).abs() < 1e-12, "{bolus} vs {want}");
        let (plain_cmd, plain_bolus) = runs[1];
        assert_eq!(plain_bolus, 0.0);
        let own_share = hybrid_cmd.insulin_u - bolus;
        assert!(
            own_share < plain_cmd.insulin_u,
            "the QP gave {own_share} U beside the bolus, {} U without it",
            plain_cmd.insulin_u
        );
    }
}
