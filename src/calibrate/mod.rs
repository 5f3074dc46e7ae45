//! `trial calibrate PROTOCOL.toml`: choosing the open constants in the open. A protocol
//! declares the free parameters, the published cells that may be fitted (the anchors, each
//! with a tolerance) and the search; every other published cell is a prediction.
//!
//! Phases, each journalled (resumable) and deterministic:
//! 1. screen: the grid, then a seeded Latin hypercube, then Nelder-Mead from the best screened
//!    points, each setting on an evenly spread subset of the cohort;
//! 2. confirm: the settings whose screened anchors are all within `confirm_slack` x their
//!    tolerance (at least `confirm_min`, at most `confirm_max`, best loss first) on the whole
//!    cohort. The **ensemble** is every confirmed setting whose anchors are all within
//!    `ensemble_slack` (default 1) x their tolerance; the **best** setting is the ensemble's
//!    lowest loss (the lowest loss of all confirmed settings when the ensemble is empty);
//! 3. predict: the ensemble (or `max_members` of it) on the prediction scenarios' arms, every
//!    published cell of the prediction tables as the best setting's value and [min, max] over
//!    the ensemble; the non-anchor cells are the predictions.
//!
//! Loss = sum over anchors of ((ours - published) / tolerance)^2, ours being the cohort mean,
//! as the published cells are. A setting with a failed patient has infinite loss.
//!
//! A protocol may instead declare a clinical `[objective]` and no anchors (protocol D): loss =
//! -value of the maximised cell + [`LIMIT_PENALTY`] x the excess over each limit. A setting is
//! *feasible* when every limit holds; the ensemble is every feasible confirmed setting whose
//! value is within `objective.within` of the best feasible one.

pub mod analysis;
pub mod evaluate;
mod phases;
pub mod protocol;
pub mod report;
pub mod search;
pub mod sensitivity;

use evaluate::{Evaluator, screen_patients};
use phases::Calibration;
use protocol::Protocol;
use search::Setting;

/// Loss per unit by which a limit of an objective is exceeded (in the limit cell's unit,
/// e.g. 1 percentage point of time below 70 mg/dL costs 100 points of TIR): large enough
/// that no TIR gain pays for breaking a limit, finite so Nelder-Mead can walk back.
pub(crate) const LIMIT_PENALTY: f64 = 100.0;

/// Which phase produced an evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// A grid or random setting on the prescreen's few patients (successive halving).
    Prescreen,
    Grid,
    Random,
    NelderMead,
    Confirm,
}

impl Phase {
    pub fn name(self) -> &'static str {
        match self {
            Phase::Prescreen => "prescreen",
            Phase::Grid => "grid",
            Phase::Random => "random",
            Phase::NelderMead => "nelder_mead",
            Phase::Confirm => "confirm",
        }
    }
}

/// One setting evaluated on one cohort.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// 1-based, in evaluation order.
    pub id: usize,
    pub phase: Phase,
    pub setting: Setting,
    pub patients: usize,
    /// Failed patients over every anchored arm.
    pub failed: usize,
    /// Per anchor, the cohort mean.
    pub cells: Vec<Option<f64>>,
    /// With an objective: the maximised cell's cohort mean, then each limit's.
    pub objective_cells: Vec<Option<f64>>,
    pub loss: f64,
    /// For a confirmation: the screening evaluation it confirms.
    pub confirms: Option<usize>,
}

impl Evaluation {
    /// Anchors within tolerance.
    pub fn met(&self, p: &Protocol) -> usize {
        self.within(p, 1.0)
    }

    /// Every limit of the objective holds (true without an objective).
    pub fn feasible(&self, p: &Protocol) -> bool {
        match &p.objective {
            None => true,
            Some(o) => o
                .limits
                .iter()
                .zip(&self.objective_cells[1..])
                .all(|((_, below), v)| v.is_some_and(|v| v < *below)),
        }
    }

    /// The objective's value (the maximised cell's cohort mean), if any.
    pub fn objective_value(&self) -> Option<f64> {
        self.objective_cells.first().copied().flatten()
    }

    /// Anchors within `factor` x tolerance.
    pub fn within(&self, p: &Protocol, factor: f64) -> usize {
        p.anchors
            .iter()
            .zip(&self.cells)
            .filter(|(a, c)| c.is_some_and(|v| (v - a.published).abs() <= factor * a.tolerance))
            .count()
    }
}

/// One predicted published cell.
#[derive(Clone, Debug, PartialEq)]
pub struct Prediction {
    pub table: String,
    pub arm: String,
    pub cell: String,
    pub published: f64,
    pub best: Option<f64>,
    pub min: Option<f64>,
    pub max: Option<f64>,
    pub members: usize,
    /// An anchor of the protocol (reported for completeness, not a prediction).
    pub anchor: bool,
    /// The cell under each member run, in `Outcome::predicted_members` order.
    pub per_member: Vec<Option<f64>>,
}

impl Prediction {
    /// Is the published value inside [min, max]? `None` when the run has no value for the
    /// cell (an MDD cell of an arm without a detector).
    pub fn inside(&self) -> Option<bool> {
        match (self.min, self.max) {
            (Some(lo), Some(hi)) => Some(lo <= self.published && self.published <= hi),
            _ => None,
        }
    }

    /// How far the published value lies outside the band (published - nearest edge; 0 inside).
    pub fn outside_by(&self) -> Option<f64> {
        match (self.min, self.max) {
            (Some(lo), _) if self.published < lo => Some(self.published - lo),
            (_, Some(hi)) if self.published > hi => Some(self.published - hi),
            (Some(_), Some(_)) => Some(0.0),
            _ => None,
        }
    }
}

/// Everything a calibration found.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub screen: Vec<String>,
    pub evaluations: Vec<Evaluation>,
    /// Confirmation evaluations (ids) meeting every anchor, best loss first.
    pub ensemble: Vec<usize>,
    /// The best confirmation evaluation (id).
    pub best: Option<usize>,
    /// Ensemble members run for the predictions (ids).
    pub predicted_members: Vec<usize>,
    pub predictions: Vec<Prediction>,
    /// The Morris screening's effects, when the protocol asks for one.
    pub sensitivity: Vec<sensitivity::Effect>,
}

impl Outcome {
    /// The evaluation of id `id` (ids count from 1).
    pub fn evaluation(&self, id: usize) -> &Evaluation {
        &self.evaluations[id - 1]
    }

    /// The best confirmation evaluation.
    pub fn best_evaluation(&self) -> Option<&Evaluation> {
        self.best.map(|id| self.evaluation(id))
    }

    /// The ensemble's evaluations, best first.
    pub fn members(&self) -> Vec<&Evaluation> {
        self.ensemble
            .iter()
            .map(|&id| self.evaluation(id))
            .collect()
    }
}

/// What the caller wants told while it runs.
pub trait Progress {
    fn phase(&self, message: &str);
}

/// Runs a whole calibration.
pub fn run(
    protocol: &Protocol,
    evaluator: &mut Evaluator,
    progress: &dyn Progress,
) -> anyhow::Result<Outcome> {
    let mut c = Calibration {
        p: protocol,
        ev: evaluator,
        evaluations: Vec::new(),
        screen: screen_patients(&protocol.scenario, protocol.search.screen_patients),
        prescreen: protocol
            .search
            .prescreen
            .map_or(Vec::new(), |(n, _)| screen_patients(&protocol.scenario, n)),
        anchor_arms: protocol.anchor_arms(),
    };
    c.search(progress)?;
    let (ensemble, best) = ensemble_and_best(protocol, &c.evaluations);

    let (predicted_members, predictions) = match (&protocol.predict, best) {
        (Some(pr), Some(best)) => {
            let members = members_to_run(&ensemble, best, pr.max_members);
            progress.phase(&format!(
                "predict: {} settings on the arms of {}",
                members.len(),
                pr.tables.join(", ")
            ));
            let preds = c.predict(&members, best)?;
            (members, preds)
        }
        _ => (Vec::new(), Vec::new()),
    };
    let effects = match &protocol.sensitivity {
        Some(sp) => {
            progress.phase(&format!(
                "sensitivity: Morris, {} trajectories of {} settings on {} patients",
                sp.trajectories,
                1 + protocol
                    .parameters
                    .iter()
                    .filter(|q| sensitivity::movable(q))
                    .count(),
                sp.patients
            ));
            c.sensitivity(sp)?
        }
        None => Vec::new(),
    };
    let screen = c
        .screen
        .iter()
        .map(|&i| protocol.scenario.patients[i].id.clone())
        .collect();
    Ok(Outcome {
        screen,
        evaluations: c.evaluations,
        ensemble,
        best,
        predicted_members,
        predictions,
        sensitivity: effects,
    })
}

/// A setting's loss: the sum over anchors of ((cell - published) / tolerance)^2, and with an
/// objective minus the maximised cell plus [`LIMIT_PENALTY`] x each limit's excess; infinite
/// when a patient failed or a cell is unknown.
fn loss(
    p: &Protocol,
    cells: &[Option<f64>],
    objective_cells: &[Option<f64>],
    failed: usize,
) -> f64 {
    let unknown = cells.iter().chain(objective_cells).any(Option::is_none);
    if failed > 0 || unknown {
        f64::INFINITY
    } else {
        let fit: f64 = p
            .anchors
            .iter()
            .zip(cells)
            .map(|(a, c)| ((c.expect("checked") - a.published) / a.tolerance).powi(2))
            .sum();
        let clinical = p.objective.as_ref().map_or(0.0, |o| {
            let v: Vec<f64> = objective_cells
                .iter()
                .map(|c| c.expect("checked"))
                .collect();
            let excess: f64 = o
                .limits
                .iter()
                .zip(&v[1..])
                .map(|((_, below), x)| (x - below).max(0.0))
                .sum();
            -v[0] + LIMIT_PENALTY * excess
        });
        fit + clinical
    }
}

/// The ensemble and the best setting, from the confirmations: the ensemble is every
/// confirmed setting within `ensemble_slack` tolerances of every anchor, feasible, and (with
/// an objective) within the objective's `within` of the best feasible value, by loss; the
/// best is the ensemble's first, else the confirmed setting of least finite loss. Ids.
fn ensemble_and_best(
    protocol: &Protocol,
    evaluations: &[Evaluation],
) -> (Vec<usize>, Option<usize>) {
    let confirmed: Vec<&Evaluation> = evaluations
        .iter()
        .filter(|e| e.phase == Phase::Confirm)
        .collect();
    let by_loss = |v: &mut Vec<&Evaluation>| {
        v.sort_by(|a, b| a.loss.total_cmp(&b.loss).then(a.id.cmp(&b.id)));
    };
    // With an objective: the best feasible value, which the ensemble must come within.
    let best_value = confirmed
        .iter()
        .filter(|e| e.loss.is_finite() && e.feasible(protocol))
        .filter_map(|e| e.objective_value())
        .reduce(f64::max);
    let mut ensemble: Vec<&Evaluation> = confirmed
        .iter()
        .copied()
        .filter(|e| {
            e.loss.is_finite()
                && e.within(protocol, protocol.search.ensemble_slack) == protocol.anchors.len()
                && e.feasible(protocol)
                && match (&protocol.objective, best_value, e.objective_value()) {
                    (None, _, _) => true,
                    (Some(o), Some(best), Some(v)) => v >= best - o.within,
                    _ => false,
                }
        })
        .collect();
    by_loss(&mut ensemble);
    let mut all = confirmed.clone();
    by_loss(&mut all);
    let best = ensemble
        .first()
        .or(all.first())
        .filter(|e| e.loss.is_finite())
        .map(|e| e.id);
    let ensemble: Vec<usize> = ensemble.iter().map(|e| e.id).collect();
    (ensemble, best)
}

/// The grid's settings (none with `[search] grid = false`) and the Latin hypercube's.
fn batch_settings(protocol: &Protocol) -> (Vec<Setting>, Vec<Setting>) {
    let s = &protocol.search;
    let grid = if s.grid {
        search::grid(&protocol.parameters)
    } else {
        Vec::new()
    };
    let random = search::latin_hypercube(&protocol.parameters, s.random, s.seed);
    (grid, random)
}

/// The batch phases' settings (the grid, then the Latin hypercube) and the patients they run
/// on first (the prescreen's, or the screen's): everything a shard of the calibration computes.
pub fn batch(protocol: &Protocol) -> (Vec<Setting>, Vec<usize>) {
    let s = &protocol.search;
    let (mut settings, random) = batch_settings(protocol);
    settings.extend(random);
    let n = s.prescreen.map_or(s.screen_patients, |(n, _)| n);
    (settings, screen_patients(&protocol.scenario, n))
}

/// One shard of a calibration (`--shard I/N`): its patients' share of the batch phases,
/// simulated into the journal. Merging every shard's journal into one directory and running
/// the protocol there with `--resume` reads them back instead of simulating them, so the
/// result is byte for byte the unsharded one. Returns (settings, results computed).
pub(crate) fn run_shard(
    protocol: &Protocol,
    evaluator: &mut Evaluator,
    shard: &crate::run::shard::ShardSpec,
) -> anyhow::Result<(usize, usize)> {
    let (settings, patients) = batch(protocol);
    let ids: Vec<String> = patients
        .iter()
        .map(|&i| protocol.scenario.patients[i].id.clone())
        .collect();
    let mine: std::collections::HashSet<String> = shard.select(&ids).into_iter().collect();
    let patients: Vec<usize> = patients
        .into_iter()
        .filter(|&i| mine.contains(&protocol.scenario.patients[i].id))
        .collect();
    let before = evaluator.computed;
    evaluator.compute(
        0,
        &protocol.scenario,
        &settings,
        &protocol.anchor_arms(),
        &patients,
    )?;
    Ok((settings.len(), evaluator.computed - before))
}

/// The members run for predictions: the whole ensemble, or `max` of it spread evenly over its
/// loss order (the best always first); just the best when the ensemble is empty.
fn members_to_run(ensemble: &[usize], best: usize, max: Option<usize>) -> Vec<usize> {
    if ensemble.is_empty() {
        return vec![best];
    }
    match max {
        Some(m) if m < ensemble.len() => {
            if m == 1 {
                return vec![ensemble[0]];
            }
            let mut out: Vec<usize> = (0..m)
                .map(|i| ensemble[i * (ensemble.len() - 1) / (m - 1)])
                .collect();
            out.dedup();
            out
        }
        _ => ensemble.to_vec(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn protocol(name: &str) -> Protocol {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
        protocol::load(&root.join("calibration").join(name)).unwrap()
    }

    /// Cells `k` tolerances from each anchor's published value.
    fn cells_off_by(p: &Protocol, k: f64) -> Vec<Option<f64>> {
        p.anchors
            .iter()
            .map(|a| Some(a.published + k * a.tolerance))
            .collect()
    }

    fn confirmed(
        id: usize,
        p: &Protocol,
        cells: Vec<Option<f64>>,
        objective: Vec<f64>,
    ) -> Evaluation {
        let objective_cells: Vec<Option<f64>> = objective.into_iter().map(Some).collect();
        Evaluation {
            id,
            phase: Phase::Confirm,
            setting: Vec::new(),
            patients: 99,
            failed: 0,
            loss: loss(p, &cells, &objective_cells, 0),
            cells,
            objective_cells,
            confirms: None,
        }
    }

    #[test]
    fn the_loss_is_squared_tolerances_and_infinite_for_a_failure_or_an_unknown_cell() {
        let p = protocol("smoke.toml");
        let n = p.anchors.len() as f64;
        assert_eq!(loss(&p, &cells_off_by(&p, 0.0), &[], 0), 0.0);
        assert!((loss(&p, &cells_off_by(&p, 1.0), &[], 0) - n).abs() < 1e-9);
        assert!((loss(&p, &cells_off_by(&p, -2.0), &[], 0) - 4.0 * n).abs() < 1e-9);
        assert_eq!(loss(&p, &cells_off_by(&p, 0.0), &[], 1), f64::INFINITY);
        let mut unknown = cells_off_by(&p, 0.0);
        unknown[0] = None;
        assert_eq!(loss(&p, &unknown, &[], 0), f64::INFINITY);
    }

    #[test]
    fn an_objective_is_maximised_and_a_limit_above_its_bound_costs_its_penalty() {
        let p = protocol("smoke_objective.toml");
        let o = p.objective.as_ref().unwrap();
        let bound = o.limits[0].1;
        assert_eq!(loss(&p, &[], &[Some(80.0), Some(bound)], 0), -80.0);
        let over = loss(&p, &[], &[Some(80.0), Some(bound + 0.5)], 0);
        assert!(
            (over - (-80.0 + 0.5 * LIMIT_PENALTY)).abs() < 1e-9,
            "{over}"
        );
    }

    #[test]
    fn the_ensemble_holds_the_confirmed_settings_within_the_slack_and_the_best_leads_it() {
        let p = protocol("smoke.toml");
        let slack = p.search.ensemble_slack;
        let mut screened = confirmed(1, &p, cells_off_by(&p, 0.0), vec![]);
        screened.phase = Phase::Grid; // not a confirmation: never in the ensemble
        let evaluations = vec![
            screened,
            confirmed(2, &p, cells_off_by(&p, 0.5 * slack), vec![]),
            confirmed(3, &p, cells_off_by(&p, 0.1 * slack), vec![]),
            confirmed(4, &p, cells_off_by(&p, 1.5 * slack), vec![]),
        ];
        assert_eq!(ensemble_and_best(&p, &evaluations), (vec![3, 2], Some(3)));
        // None within the slack: no ensemble, and the best is the least loss confirmed.
        let outside = vec![
            confirmed(1, &p, cells_off_by(&p, 3.0 * slack), vec![]),
            confirmed(2, &p, cells_off_by(&p, 2.0 * slack), vec![]),
        ];
        assert_eq!(ensemble_and_best(&p, &outside), (vec![], Some(2)));
        // Only failures: no best.
        let mut failed = confirmed(1, &p, cells_off_by(&p, 0.0), vec![]);
        failed.loss = f64::INFINITY;
        assert_eq!(ensemble_and_best(&p, &[failed]), (vec![], None));
    }

    #[test]
    fn with_an_objective_the_ensemble_is_feasible_and_near_the_best_value() {
        let p = protocol("smoke_objective.toml");
        let o = p.objective.as_ref().unwrap();
        let (bound, within) = (o.limits[0].1, o.within);
        let evaluations = vec![
            confirmed(1, &p, vec![], vec![80.0, bound - 0.5]),
            // At the bound: a limit is `below`, so not feasible.
            confirmed(5, &p, vec![], vec![81.0, bound]),
            confirmed(2, &p, vec![], vec![80.0 - 0.5 * within, bound - 1.0]),
            confirmed(3, &p, vec![], vec![80.0 - 2.0 * within, bound - 1.0]),
            // The highest value, but over its limit: infeasible, so not the best value.
            confirmed(4, &p, vec![], vec![95.0, bound + 1.0]),
        ];
        assert_eq!(ensemble_and_best(&p, &evaluations), (vec![1, 2], Some(1)));
    }

    #[test]
    fn predictions_run_the_ensemble_spread_over_its_loss_order() {
        let ensemble: Vec<usize> = (10..20).collect();
        assert_eq!(members_to_run(&ensemble, 10, None), ensemble);
        assert_eq!(members_to_run(&ensemble, 10, Some(20)), ensemble);
        assert_eq!(members_to_run(&ensemble, 10, Some(3)), vec![10, 14, 19]);
        assert_eq!(members_to_run(&ensemble, 10, Some(1)), vec![10]);
        assert_eq!(members_to_run(&[], 7, Some(3)), vec![7]);
    }

    #[test]
    fn the_batch_is_the_grid_then_the_random_draws_on_the_prescreen_or_screen() {
        let p = protocol("smoke.toml");
        let (grid, random) = batch_settings(&p);
        assert_eq!(random.len(), p.search.random);
        let (all, patients) = batch(&p);
        assert_eq!(all.len(), grid.len() + random.len());
        assert_eq!(&all[..grid.len()], &grid[..]);
        let n = p
            .search
            .prescreen
            .map_or(p.search.screen_patients, |(n, _)| n);
        assert_eq!(patients.len(), n);
    }
}
