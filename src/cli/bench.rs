//! `trial bench`: what a simulated patient-day costs on this machine, measured on a committed
//! scenario (default `scenarios/bench.toml`: ohsu99, 12 days of generated meals, standard
//! therapy). Reports the median of `--repeat` runs:
//! - plant only, one thread: the OHSU plant driven by basal insulin and the meals, for each
//!   integrator, per patient-day;
//! - closed loop: the whole engine (sensor, rescue, controller, pumps, outcomes) over every
//!   arm x patient on `--threads` threads: wall time and cost per patient-day.

use super::Failure;
use super::run_cmd::apply_overrides;
use crate::closed_loop::plant::steady_state::steady_state;
use crate::closed_loop::plant::{CarbRoute, IntegratorKind, OhsuParams, OhsuPlant, Plant};
use crate::engine::{self, RunOptions};
use crate::error::InputError;
use crate::rng::patient_seed;
use crate::scenario::{self, Scenario};
use crate::units::CONTROL_PERIOD_MIN;
use anyhow::Context;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    #[arg(long, default_value = "scenarios/bench.toml")]
    pub scenario: PathBuf,
    /// Threads for the closed-loop measurement.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Repetitions; the median is reported.
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
    /// Print the figures as one JSON object.
    #[arg(long)]
    pub json: bool,
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

/// Seconds to run every patient's plant alone through its meal schedule on constant basal.
fn plant_only_seconds(s: &Scenario, integrator: IntegratorKind) -> (f64, u64, f64) {
    let mut settings = s.settings.plant;
    settings.integrator = integrator;
    let schedules: Vec<_> = s
        .patients
        .iter()
        .map(|p| s.meals.schedule(&p.id, patient_seed(s.seed, &p.id)))
        .collect();
    let mut checksum = 0.0;
    let mut days = 0u64;
    let t = Instant::now();
    for (p, sched) in s.patients.iter().zip(&schedules) {
        let params = OhsuParams::from_physiology(&p.physiology);
        let Ok(start) = steady_state(&params, s.settings.start_glucose_mg_dl) else {
            continue;
        };
        let mut plant = OhsuPlant::new(params, settings, start.state);
        let basal = p.therapy.basal_u_per_h * f64::from(CONTROL_PERIOD_MIN) / 60.0;
        let mut next = 0;
        let steps = sched.duration_min() / CONTROL_PERIOD_MIN;
        for k in 0..steps {
            let now = k * CONTROL_PERIOD_MIN;
            while next < sched.events.len() && sched.events[next].minutes < now + CONTROL_PERIOD_MIN
            {
                plant.eat(sched.events[next].carbs_g, CarbRoute::Meal);
                next += 1;
            }
            if plant.advance(now, CONTROL_PERIOD_MIN, basal, 0.0).is_err() {
                break;
            }
        }
        checksum += plant.glucose_mg_dl();
        days += u64::from(sched.days);
    }
    (t.elapsed().as_secs_f64(), days, checksum)
}

pub fn run(args: BenchArgs) -> Result<ExitCode, Failure> {
    if args.threads == 0 || args.repeat == 0 {
        return Err(InputError::arg("--threads/--repeat", "must be at least 1").into());
    }
    let mut s = scenario::load(&args.scenario)?;
    apply_overrides(&mut s, None, None)?;
    let mut report = serde_json::Map::new();
    report.insert("scenario".into(), s.name.clone().into());
    report.insert("patients".into(), s.patients.len().into());

    for (label, integrator) in [
        ("rk4", IntegratorKind::Rk4),
        ("euler5", IntegratorKind::Euler5),
    ] {
        let mut times = Vec::new();
        let mut days = 0;
        for _ in 0..args.repeat {
            let (secs, d, checksum) = plant_only_seconds(&s, integrator);
            std::hint::black_box(checksum);
            times.push(secs);
            days = d;
        }
        let per_day_ms = median(times) * 1e3 / days as f64;
        report.insert(
            format!("plant_only_{label}_ms_per_patient_day"),
            per_day_ms.into(),
        );
        if !args.json {
            println!(
                "plant only, {label:<6} 1 thread: {per_day_ms:.4} ms per patient-day ({days} patient-days)"
            );
        }
    }

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .context("starting the worker threads")?;
    let mut times = Vec::new();
    let mut patient_days = 0u64;
    for _ in 0..args.repeat {
        let t = Instant::now();
        let results = pool.install(|| engine::run(&s, &RunOptions::default()));
        times.push(t.elapsed().as_secs_f64());
        patient_days = results.iter().map(|r| u64::from(r.days)).sum();
        std::hint::black_box(results);
    }
    let wall = median(times);
    let per_day_ms = wall * 1e3 / patient_days as f64;
    report.insert("closed_loop_wall_s".into(), wall.into());
    report.insert("closed_loop_patient_days".into(), patient_days.into());
    report.insert("closed_loop_ms_per_patient_day".into(), per_day_ms.into());
    report.insert("closed_loop_threads".into(), args.threads.into());
    if args.json {
        println!("{}", serde_json::Value::Object(report));
    } else {
        println!(
            "closed loop ({} arm(s) x {} patients, {patient_days} patient-days) on {} threads: {wall:.3} s wall, {per_day_ms:.4} ms per patient-day",
            s.arms.len(),
            s.patients.len(),
            args.threads
        );
    }
    Ok(ExitCode::SUCCESS)
}
