//! The fan-out: every (arm, patient) pair is one job, run in parallel with rayon, collected
//! and sorted by (arm order, patient id) so that results never depend on thread count or
//! cohort order. A failing patient (integration diverged, no start state, even a panic) is a
//! row with a status; the others finish.

use crate::closed_loop::{LoopError, LoopResult, Trace, run_patient};
use crate::metrics::{self, Outcome};
use crate::rng::patient_seed;
use crate::scenario::Scenario;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use std::io::IsTerminal;
use std::panic::{AssertUnwindSafe, catch_unwind};

/// Run options that are not part of the scenario.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Keep each patient's per-step trace (for traces.parquet).
    pub keep_traces: bool,
    /// Show a progress bar (only drawn when stderr is a terminal).
    pub progress: bool,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Status {
    Ok,
    Failed(String),
}

/// One (arm, patient) result.
#[derive(Clone, Debug)]
pub struct PatientResult {
    pub arm_index: usize,
    pub arm: String,
    pub patient_id: String,
    pub status: Status,
    pub days: u32,
    pub outcome: Option<Outcome>,
    pub trace: Option<Trace>,
}

/// Runs every arm for every patient of the scenario.
pub fn run(scenario: &Scenario, options: &RunOptions) -> Vec<PatientResult> {
    let jobs: Vec<(usize, usize)> = (0..scenario.arms.len())
        .flat_map(|a| (0..scenario.patients.len()).map(move |p| (a, p)))
        .collect();
    let bar = if options.progress && std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(Some(jobs.len() as u64), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} patient-arms  {elapsed} (eta {eta})")
            .expect("static template"),
    );
    let mut results: Vec<PatientResult> = jobs
        .par_iter()
        .map(|&(a, p)| {
            let r = run_one(scenario, a, p, options.keep_traces);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    results.sort_by(|x, y| {
        x.arm_index
            .cmp(&y.arm_index)
            .then_with(|| x.patient_id.cmp(&y.patient_id))
    });
    results
}

fn run_one(
    scenario: &Scenario,
    arm_index: usize,
    patient_index: usize,
    keep_trace: bool,
) -> PatientResult {
    let arm = &scenario.arms[arm_index];
    let patient = &scenario.patients[patient_index];
    let seed = patient_seed(scenario.seed, &patient.id);
    let schedule = scenario.meals.schedule(&patient.id, seed);
    let outcome = catch_unwind(AssertUnwindSafe(|| -> Result<LoopResult, LoopError> {
        let plan = arm.pramlintide.plan(patient);
        let mut controller = arm.controller.build(patient, plan);
        run_patient(
            patient,
            &schedule,
            &scenario.settings,
            arm.announce,
            plan,
            controller.as_mut(),
            seed,
        )
    }));
    let (status, outcome, trace) = match outcome {
        Ok(Ok(result)) => (
            Status::Ok,
            Some(metrics::from_loop(&result, &schedule.events)),
            keep_trace.then_some(result.trace),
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
    PatientResult {
        arm_index,
        arm: arm.name.clone(),
        patient_id: patient.id.clone(),
        status,
        days: schedule.days,
        outcome,
        trace,
    }
}
