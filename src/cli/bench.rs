//! `trial bench`: what a simulated patient-day costs on this machine, measured on a committed
//! scenario (default `scenarios/bench.toml`: ohsu99, 12 days of generated meals, standard
//! therapy). Reports the median of `--repeat` runs:
//! - plant only, one thread: the OHSU plant driven by basal insulin and the meals, for each
//!   integrator, and the UVA/Padova plant (`scenarios/bench_uva_padova.toml`), per patient-day;
//! - closed loop: the whole engine (sensor, rescue, controller, pumps, outcomes) over every
//!   arm x patient on `--threads` threads: wall time and cost per patient-day;
//! - the MPC (default `scenarios/bench_mpc.toml`: ohsu99, 2 days, every MPC arm): the cost of
//!   one controller step (estimate + linearise + predict + QP + safety) as median and p99 over
//!   all steps of its first arm, timed as a run takes them (no clock read inside the step);
//!   then, in a second pass over the same steps with a stopwatch between the parts, the
//!   median and share of each part of the step (estimate, detect, linearise, discretise,
//!   predict, condense, QP, safety) and the step's median with those reads; the cost of one
//!   clock read; the QP iterations; and each arm's closed-loop cost per patient-day on
//!   `--threads` threads.

use super::Failure;
use crate::closed_loop::build_plant;
use crate::closed_loop::controller::mpc::StepParts;
use crate::closed_loop::controller::{Command, Controller, Mpc, Observation};
use crate::error::InputError;
use crate::plant::{CarbRoute, IntegratorKind};
use crate::rng::patient_seed;
use crate::run::engine::{self, RunOptions};
use crate::run::job::Job;
use crate::run::parts;
use crate::scenario::ControllerConfig;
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
    /// Scenario on the UVA/Padova cohort for that plant's cost.
    #[arg(long, default_value = "scenarios/bench_uva_padova.toml")]
    pub uva_padova_scenario: PathBuf,
    /// Scenario of MPC arms for the controller-step measurement.
    #[arg(long, default_value = "scenarios/bench_mpc.toml")]
    pub mpc_scenario: PathBuf,
    /// Threads for the closed-loop measurement.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Meal-detector weights for the inference and dosing measurements.
    #[arg(long, default_value = "models/mdd_insulin_only.json")]
    pub model: PathBuf,
    /// Repetitions; the median is reported.
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
    /// Print the figures as one JSON object.
    #[arg(long)]
    pub json: bool,
}

fn median(xs: Vec<f64>) -> f64 {
    quantile(xs, 0.5)
}

fn quantile(mut xs: Vec<f64>, q: f64) -> f64 {
    xs.sort_by(f64::total_cmp);
    crate::stats::quantile_sorted(&xs, q)
}

/// An MPC whose every step, and each part of it, is timed.
struct TimedMpc {
    inner: Mpc,
    step_seconds: Vec<f64>,
    parts: Vec<StepParts>,
    qp_iterations: Vec<f64>,
}

impl Controller for TimedMpc {
    fn step(&mut self, obs: &Observation<'_>) -> Command {
        let t = Instant::now();
        let c = self.inner.step(obs);
        self.step_seconds.push(t.elapsed().as_secs_f64());
        self.parts.push(self.inner.last_step.parts);
        self.qp_iterations
            .push(f64::from(self.inner.last_step.qp_iterations));
        c
    }
}

/// CPU time this process has used so far (user + system, all threads), seconds.
#[allow(unsafe_code)] // getrusage: std has no process CPU clock
fn cpu_seconds() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } != 0 {
        return f64::NAN;
    }
    let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    secs(usage.ru_utime) + secs(usage.ru_stime)
}

/// The detector's forward pass and the twin's dose search, one thread.
fn detector_costs(
    model: &std::path::Path,
    report: &mut serde_json::Map<String, serde_json::Value>,
    json: bool,
) -> Result<(), Failure> {
    use crate::closed_loop::controller::PramlintidePlan;
    use crate::closed_loop::controller::mpc::dosing::{DosingSettings, Twin};
    use crate::closed_loop::controller::mpc::model::{ProcessModel, ix, u_per_h_to_model};
    use crate::closed_loop::meal_detector::features::N_FEATURES;
    use crate::closed_loop::meal_detector::network::Network;
    let net = Network::load(model)?.inference();
    let mut rng = crate::rng::Rng::from_seed(3);
    let inputs: Vec<[f64; N_FEATURES]> = (0..1000)
        .map(|_| std::array::from_fn(|_| rng.normal()))
        .collect();
    let calls = 200_000;
    let t = Instant::now();
    let mut acc = 0.0;
    for k in 0..calls {
        acc += net.forward(&inputs[k % inputs.len()]).logit;
    }
    std::hint::black_box(acc);
    let forward_ns = t.elapsed().as_secs_f64() * 1e9 / calls as f64;

    let m = ProcessModel::new(75.0, 1.0, false, 10000.0);
    let mut x = m.steady_state(150.0, u_per_h_to_model(1.0, 75.0));
    x[ix::M1] = 60.0;
    let twin = Twin {
        model: &m,
        per_u: u_per_h_to_model(12.0, 75.0),
        per_mcg: crate::units::PG_PER_MCG / 75.0 / 5.0,
        basal_step_u: 1.0 / 12.0,
        pram: PramlintidePlan::None,
    };
    let searches = 300;
    let t = Instant::now();
    for _ in 0..searches {
        std::hint::black_box(twin.choose(&x, 60.0, 12.0, &DosingSettings::default()));
    }
    let dosing_us = t.elapsed().as_secs_f64() * 1e6 / f64::from(searches);
    report.insert("mdd_forward_ns".into(), forward_ns.into());
    report.insert("mdd_dose_search_us".into(), dosing_us.into());
    if !json {
        println!(
            "meal detector forward pass: {forward_ns:.0} ns per call; dose search (11 candidates x 4 h twin): {dosing_us:.0} us"
        );
    }
    Ok(())
}

/// Per-step figures of the first MPC arm of `s`, one thread.
fn mpc_steps(s: &Scenario, report: &mut serde_json::Map<String, serde_json::Value>, json: bool) {
    let Some(arm) = s
        .arms
        .iter()
        .find(|a| matches!(a.controller, ControllerConfig::Mpc(_)))
    else {
        return;
    };
    // Each patient twice, back to back: without the parts' stopwatch, for the step's own
    // cost (each clock read costs tens to hundreds of ns on this kind of machine, and the
    // stopwatch reads it 9 times a step), then with it, for the parts. Interleaved, so that
    // a change in the machine's speed falls on both alike.
    let (mut steps, mut profiled_steps, mut parts, mut iters) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for p in &s.patients {
        let job = Job::new(s, arm, p);
        let settings = job.mpc_settings().expect("an MPC arm");
        for profile in [false, true] {
            let mut inner = Mpc::new(
                settings.clone(),
                p.physiology.weight_kg(),
                p.therapy.basal_u_per_h,
            );
            inner.profile(profile);
            let mut timed = TimedMpc {
                inner,
                step_seconds: Vec::new(),
                parts: Vec::new(),
                qp_iterations: Vec::new(),
            };
            if job.run(&mut timed).is_err() {
                break;
            }
            if profile {
                profiled_steps.extend(timed.step_seconds);
                parts.extend(timed.parts);
            } else {
                steps.extend(timed.step_seconds);
                iters.extend(timed.qp_iterations);
            }
        }
    }
    if steps.is_empty() {
        return;
    }
    let n = steps.len();
    let (med, p99) = (median(steps.clone()) * 1e6, quantile(steps, 0.99) * 1e6);
    let total: f64 = profiled_steps.iter().sum();
    let profiled_med = median(profiled_steps) * 1e6;
    let clock_ns = clock_read_ns();
    let (it_med, it_max) = (median(iters.clone()), quantile(iters, 1.0));
    for (k, v) in [
        ("mpc_step_median_us", med),
        ("mpc_step_p99_us", p99),
        ("mpc_step_profiled_median_us", profiled_med),
        ("clock_read_ns", clock_ns),
        ("mpc_qp_iterations_median", it_med),
        ("mpc_qp_iterations_max", it_max),
    ] {
        report.insert(k.into(), v.into());
    }
    if !json {
        println!(
            "MPC step ({}, {n} steps, 1 thread): median {med:.2} us, p99 {p99:.2} us (with the parts' stopwatch: median {profiled_med:.2} us; one clock read {clock_ns:.0} ns); QP {it_med} iterations (max {it_max}); by part (median, share of all step time):",
            arm.name,
        );
    }
    // Each part: its median over steps, and its share of the total step time with the
    // stopwatch on (each part includes one clock read).
    for (i, (name, _)) in StepParts::default().named().iter().enumerate() {
        let xs: Vec<f64> = parts.iter().map(|p| p.named()[i].1).collect();
        let share = xs.iter().sum::<f64>() / total;
        let med = median(xs) * 1e6;
        report.insert(format!("mpc_part_{name}_median_us"), med.into());
        report.insert(format!("mpc_part_{name}_share"), share.into());
        if !json {
            println!("  {name:<11} {med:7.3} us  {:5.1}%", 100.0 * share);
        }
    }
}

/// The median cost of one `Instant::now()`, ns, over 101 batches of 1,000 back-to-back
/// reads: what the step's figures include per read of the clock.
fn clock_read_ns() -> f64 {
    let batches = (0..101)
        .map(|_| {
            let t = Instant::now();
            let mut last = t;
            for _ in 0..1000 {
                last = std::hint::black_box(Instant::now());
            }
            (last - t).as_secs_f64() * 1e6
        })
        .collect();
    median(batches)
}

/// Seconds to run every patient's plant alone through its meal schedule on constant basal.
fn plant_only_seconds(s: &Scenario, integrator: IntegratorKind) -> (f64, u64, f64) {
    let mut settings = s.settings.clone();
    settings.plant.integrator = integrator;
    let schedules: Vec<_> = s
        .patients
        .iter()
        .map(|p| s.meals.schedule(&p.id, patient_seed(s.seed, &p.id)))
        .collect();
    let mut checksum = 0.0;
    let mut days = 0u64;
    let t = Instant::now();
    for (p, sched) in s.patients.iter().zip(&schedules) {
        let Ok(mut plant) = build_plant(p, &settings) else {
            continue;
        };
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

/// The cost of journaling results as part files (what makes runs resumable), per result and
/// against the closed loop's own wall time; with and without a trace.
fn journal_costs(
    s: &Scenario,
    results: &[crate::patient_result::PatientResult],
    closed_loop_wall_s: f64,
    report: &mut serde_json::Map<String, serde_json::Value>,
    json: bool,
) -> anyhow::Result<()> {
    let dir = std::env::temp_dir().join(format!("trial-bench-parts-{}", std::process::id()));
    std::fs::create_dir_all(&dir).context("creating a temporary directory")?;
    let traced = engine::run(
        s,
        &RunOptions {
            keep_traces: true,
            progress: false,
            ..Default::default()
        },
    );
    let per_result_us =
        |rs: &[crate::patient_result::PatientResult]| -> anyhow::Result<(f64, f64)> {
            let t = Instant::now();
            for r in rs {
                parts::write(&dir, r, "bench", &s.name).context("writing a part")?;
            }
            let secs = t.elapsed().as_secs_f64();
            Ok((secs * 1e6 / rs.len() as f64, secs))
        };
    let (plain_us, plain_s) = per_result_us(results)?;
    let (traced_us, _) = per_result_us(&traced)?;
    std::fs::remove_dir_all(&dir).context("removing the temporary directory")?;
    let ratio = plain_s / closed_loop_wall_s;
    report.insert("journal_us_per_result".into(), plain_us.into());
    report.insert("journal_us_per_result_with_trace".into(), traced_us.into());
    report.insert("journal_over_closed_loop".into(), ratio.into());
    if !json {
        println!(
            "journal (part files, 1 thread): {plain_us:.0} us per result, {traced_us:.0} us with \
             a trace; {:.1}% of the closed loop's wall time above",
            100.0 * ratio
        );
    }
    Ok(())
}

pub fn run(args: BenchArgs) -> Result<ExitCode, Failure> {
    super::check_threads(Some(args.threads))?;
    if args.repeat == 0 {
        return Err(InputError::arg("--repeat", "must be at least 1").into());
    }
    let s = crate::run::load_scenario(&args.scenario, Default::default())?;
    let mut report = serde_json::Map::new();
    report.insert("scenario".into(), s.name.clone().into());
    report.insert("patients".into(), s.patients.len().into());

    let uva = crate::run::load_scenario(&args.uva_padova_scenario, Default::default())?;
    for (label, scenario, integrator) in [
        ("rk4", &s, IntegratorKind::Rk4),
        ("euler5", &s, IntegratorKind::Euler5),
        ("uva_padova", &uva, IntegratorKind::Rk4),
    ] {
        let mut times = Vec::new();
        let mut days = 0;
        for _ in 0..args.repeat {
            let (secs, d, checksum) = plant_only_seconds(scenario, integrator);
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
                "plant only, {label:<10} 1 thread: {per_day_ms:.4} ms per patient-day ({days} patient-days)"
            );
        }
    }

    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .context("starting the worker threads")?;
    let mut times = Vec::new();
    let mut patient_days = 0u64;
    let mut last = Vec::new();
    for _ in 0..args.repeat {
        let t = Instant::now();
        let results = pool.install(|| engine::run(&s, &RunOptions::default()));
        times.push(t.elapsed().as_secs_f64());
        patient_days = results.iter().map(|r| u64::from(r.days)).sum();
        last = std::hint::black_box(results);
    }
    let wall = median(times);
    let per_day_ms = wall * 1e3 / patient_days as f64;
    report.insert("closed_loop_wall_s".into(), wall.into());
    report.insert("closed_loop_patient_days".into(), patient_days.into());
    report.insert("closed_loop_ms_per_patient_day".into(), per_day_ms.into());
    report.insert("closed_loop_threads".into(), args.threads.into());
    if !args.json {
        println!(
            "closed loop ({} arm(s) x {} patients, {patient_days} patient-days) on {} threads: {wall:.3} s wall, {per_day_ms:.4} ms per patient-day",
            s.arms.len(),
            s.patients.len(),
            args.threads
        );
    }

    journal_costs(&s, &last, wall, &mut report, args.json)?;
    detector_costs(&args.model, &mut report, args.json)?;
    let m = scenario::load(&args.mpc_scenario)?;
    mpc_steps(&m, &mut report, args.json);
    for (i, arm) in m.arms.iter().enumerate() {
        let mut one = m.clone();
        one.arms = vec![m.arms[i].clone()];
        let (t, cpu) = (Instant::now(), cpu_seconds());
        let results = pool.install(|| engine::run(&one, &RunOptions::default()));
        let (wall, cpu) = (t.elapsed().as_secs_f64(), cpu_seconds() - cpu);
        let days: u64 = results.iter().map(|r| u64::from(r.days)).sum();
        let per_day_ms = wall * 1e3 / days as f64;
        let cpu_per_day_ms = cpu * 1e3 / days as f64;
        report.insert(
            format!("arm_{}_ms_per_patient_day", arm.name),
            per_day_ms.into(),
        );
        report.insert(
            format!("arm_{}_cpu_ms_per_patient_day", arm.name),
            cpu_per_day_ms.into(),
        );
        if !args.json {
            println!(
                "  arm {:<24} {per_day_ms:.3} ms wall, {cpu_per_day_ms:.3} ms CPU per patient-day ({days} patient-days, {} threads)",
                arm.name, args.threads
            );
        }
    }
    if args.json {
        println!("{}", serde_json::Value::Object(report));
    }
    Ok(ExitCode::SUCCESS)
}
