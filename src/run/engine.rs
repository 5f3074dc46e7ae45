//! The fan-out: every (arm, patient) pair is one job, run in parallel with rayon, collected
//! and sorted by (arm order, patient id) so that results never depend on thread count or
//! cohort order. A failing patient (integration diverged, no start state, even a panic) is a
//! row with a status; the others finish.

use crate::closed_loop::controller::MpcSettings;
use crate::closed_loop::{LoopError, LoopResult};
use crate::metrics;
use crate::patient_result::{PatientResult, Status};
use crate::run::job::Job;
use crate::run::shared_results::SharedResults;
use crate::scenario::{ControllerConfig, FaultKind, Scenario};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use std::io::IsTerminal;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Run options that are not part of the scenario.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Keep each patient's per-step trace (for traces.parquet).
    pub keep_traces: bool,
    /// Show a progress bar (only drawn when stderr is a terminal).
    pub progress: bool,
    /// Results shared with the other scenarios of the command (`shared_results.rs`).
    pub shared: Option<Arc<SharedResults>>,
    /// Set from outside (Ctrl-C in the Python package) to start no further job; the jobs
    /// running finish and are journalled, so the run can be resumed.
    pub cancel: Option<Arc<AtomicBool>>,
}

/// Runs every arm for every patient of the scenario.
pub fn run(scenario: &Scenario, options: &RunOptions) -> Vec<PatientResult> {
    let mut results = run_jobs(scenario, &all_jobs(scenario), options, &|_: &mut _| {});
    sort(&mut results);
    results
}

/// Every (arm index, patient index) pair of the scenario.
pub(crate) fn all_jobs(scenario: &Scenario) -> Vec<(usize, usize)> {
    (0..scenario.arms.len())
        .flat_map(|a| (0..scenario.patients.len()).map(move |p| (a, p)))
        .collect()
}

/// Runs the given (arm index, patient index) jobs in parallel, calling `on_done` with each
/// result as soon as it is ready (from a worker thread; it may move the trace out of memory,
/// [`PatientResult::spill_trace`]). The order of the returned results is unspecified:
/// [`sort`] them.
pub(crate) fn run_jobs(
    scenario: &Scenario,
    jobs: &[(usize, usize)],
    options: &RunOptions,
    on_done: &(dyn Fn(&mut PatientResult) + Sync),
) -> Vec<PatientResult> {
    let bar = if options.progress && std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(Some(jobs.len() as u64), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} patient-arms  {elapsed} (eta {eta})")
            .expect("static template"),
    );
    let cancelled = || {
        options
            .cancel
            .as_ref()
            .is_some_and(|c| c.load(Ordering::Relaxed))
    };
    // Collected in job order into one vector (an indexed collect writes in place; a
    // filtered one would gather pieces and copy them, twice the results' memory at its peak),
    // then the cancelled jobs' empty slots are dropped in place.
    let results: Vec<Option<PatientResult>> = jobs
        .par_iter()
        .map(|&(a, p)| {
            if cancelled() {
                return None;
            }
            let shared = options.shared.as_deref().and_then(|s| {
                let key = s.key(&scenario.name, a, &scenario.patients[p].id)?;
                Some((s, key))
            });
            let mut r = match shared.and_then(|(s, k)| s.get(k, a, &scenario.arms[a].name)) {
                Some(r) => r,
                None => {
                    let r = run_one(scenario, a, p, options.keep_traces);
                    if let Some((s, k)) = shared {
                        s.offer(k, &r);
                    }
                    r
                }
            };
            on_done(&mut r);
            bar.inc(1);
            Some(r)
        })
        .collect();
    bar.finish_and_clear();
    #[allow(
        clippy::filter_map_identity,
        reason = "flatten() would not collect in place"
    )]
    results.into_iter().filter_map(|r| r).collect()
}

/// The one order of results: arm order of the scenario, then patient id.
pub fn sort(results: &mut [PatientResult]) {
    results.sort_by(|x, y| {
        x.arm_index
            .cmp(&y.arm_index)
            .then_with(|| x.patient_id.cmp(&y.patient_id))
    });
}

/// A patient whose controller fell back to its safe action in more than this fraction of
/// control periods is a failed row: its outcomes describe the fallback, not the controller.
/// (No patient of the committed scenarios falls back at all.)
pub(crate) const MAX_FALLBACK_FRACTION: f64 = 0.01;

fn too_many_fallbacks(result: &LoopResult) -> bool {
    f64::from(result.fallbacks) > MAX_FALLBACK_FRACTION * result.trace.cgm_mg_dl.len() as f64
}

fn run_one(
    scenario: &Scenario,
    arm_index: usize,
    patient_index: usize,
    keep_trace: bool,
) -> PatientResult {
    let arm = &scenario.arms[arm_index];
    let patient = &scenario.patients[patient_index];
    let job = Job::new(scenario, arm, patient);
    let schedule = &job.schedule;
    let fault = scenario.fault(&arm.name, &patient.id);
    let outcome = catch_unwind(AssertUnwindSafe(|| -> Result<LoopResult, LoopError> {
        let config = match (&arm.controller, fault) {
            (_, Some(FaultKind::Panic)) => panic!("injected fault (scenario [[faults]])"),
            (ControllerConfig::Mpc(s), Some(FaultKind::QpUnsolvable)) => {
                ControllerConfig::Mpc(MpcSettings {
                    fault_unsolvable_qp: true,
                    ..s.clone()
                })
            }
            (c, _) => c.clone(),
        };
        job.run(job.controller(&config).as_mut())
    }));
    let plasma_range_mg_dl = match &outcome {
        Ok(Ok(result)) => crate::plausibility::range_mg_dl(&result.trace.plasma_glucose_mg_dl),
        _ => None,
    };
    let (status, outcome, trace) = match outcome {
        Ok(Ok(result)) if too_many_fallbacks(&result) => (
            Status::Failed(format!(
                "the controller's optimisation failed in {} of {} control periods and basal \
                 was given instead; above {}% the outcomes are not the controller's",
                result.fallbacks,
                result.trace.cgm_mg_dl.len(),
                100.0 * MAX_FALLBACK_FRACTION
            )),
            None,
            None,
        ),
        Ok(Ok(result)) => (
            Status::Ok,
            Some(metrics::from_loop(
                &result,
                &schedule.events,
                scenario.settings.outcome_signal,
            )),
            keep_trace.then(|| Box::new(result.trace)),
        ),
        Ok(Err(e)) => (Status::Failed(e.to_string()), None, None),
        Err(panic) => {
            let msg = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into());
            (
                Status::Failed(format!("internal error (panic): {msg}")),
                None,
                None,
            )
        }
    };
    // An outcome outside what its quantity can be is a defect of trial, never a result.
    let (status, outcome) = match outcome.as_ref().map(crate::plausibility::check_outcome) {
        Some(Err(why)) => (Status::Failed(format!("internal error: {why}")), None),
        _ => (status, outcome),
    };
    PatientResult {
        arm_index,
        arm: arm.name.clone(),
        patient_id: patient.id.clone(),
        status,
        days: schedule.days,
        outcome,
        trace,
        spilled_trace: None,
        plasma_range_mg_dl,
    }
}
