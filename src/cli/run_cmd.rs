//! `trial run SCENARIO.toml`: validate everything, simulate, then write the run directory.

use super::Failure;
use crate::engine::{self, RunOptions, Status};
use crate::error::InputError;
use crate::scenario::{self, Scenario};
use crate::table::{atomic, csv_out, parquet, schema};
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The scenario file (TOML).
    pub scenario: PathBuf,
    /// Output directory (default: runs/<scenario name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Override the scenario's trial seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Only these patients (comma-separated ids).
    #[arg(long, value_delimiter = ',')]
    pub patients: Option<Vec<String>>,
    /// Also write traces.parquet (every 5-min step of every patient).
    #[arg(long)]
    pub traces: bool,
    /// No progress bar and no summary on stdout.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Applies the command-line overrides to a loaded scenario.
pub fn apply_overrides(
    s: &mut Scenario,
    seed: Option<u64>,
    patients: Option<&[String]>,
) -> Result<(), InputError> {
    if let Some(seed) = seed {
        s.seed = seed;
    }
    if let Some(ids) = patients {
        if let Some(unknown) = ids
            .iter()
            .find(|id| !s.patients.iter().any(|p| &p.id == *id))
        {
            return Err(InputError::arg(
                "--patients",
                format!("patient `{unknown}` is not in the cohort"),
            ));
        }
        s.patients.retain(|p| ids.contains(&p.id));
    }
    Ok(())
}

pub fn run(args: RunArgs) -> Result<ExitCode, Failure> {
    let t0 = Instant::now();
    let mut scenario = scenario::load(&args.scenario)?;
    apply_overrides(&mut scenario, args.seed, args.patients.as_deref())?;
    if args.threads == Some(0) {
        return Err(InputError::arg("--threads", "must be at least 1").into());
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(&scenario.name));
    if out.exists() && !out.is_dir() {
        return Err(InputError::arg(
            "--out",
            format!("{} exists and is not a directory", out.display()),
        )
        .into());
    }
    let load_s = t0.elapsed().as_secs_f64();

    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(n) = args.threads {
            b = b.num_threads(n);
        }
        b.build().context("starting the worker threads")?
    };
    let threads = pool.current_num_threads();
    let options = RunOptions {
        keep_traces: args.traces,
        progress: !args.quiet,
    };
    let t1 = Instant::now();
    let results = pool.install(|| engine::run(&scenario, &options));
    let simulate_s = t1.elapsed().as_secs_f64();

    let t2 = Instant::now();
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let patients = schema::patients(&results);
    let summary = schema::summary(&results);
    let markdown = schema::summary_markdown(&scenario.name, &results);
    let mut written = Vec::new();
    let mut write = |name: &str, bytes: Vec<u8>| -> anyhow::Result<()> {
        let p = out.join(name);
        atomic::write(&p, &bytes).with_context(|| format!("writing {}", p.display()))?;
        written.push(name.to_string());
        Ok(())
    };
    write("patients.csv", csv_out::to_bytes(&patients))?;
    write(
        "patients.parquet",
        parquet::to_bytes(&patients).context("encoding patients.parquet")?,
    )?;
    write("summary.csv", csv_out::to_bytes(&summary))?;
    write(
        "summary.parquet",
        parquet::to_bytes(&summary).context("encoding summary.parquet")?,
    )?;
    write("summary.md", markdown.clone().into_bytes())?;
    if args.traces {
        let traces = schema::traces(&results);
        write(
            "traces.parquet",
            parquet::to_bytes(&traces).context("encoding traces.parquet")?,
        )?;
    }
    let write_s = t2.elapsed().as_secs_f64();

    let failed = results.iter().filter(|r| r.status != Status::Ok).count();
    let patient_days: u64 = results.iter().map(|r| u64::from(r.days)).sum();
    let manifest = serde_json::json!({
        "trial_version": env!("CARGO_PKG_VERSION"),
        "scenario": scenario.name,
        "seed": scenario.seed,
        "threads": threads,
        "arms": scenario.arms.iter().map(|a| a.name.clone()).collect::<Vec<_>>(),
        "patients": scenario.patients.len(),
        "patient_days": patient_days,
        "failed": failed,
        "inputs": scenario.inputs,
        "outputs": written,
        "timings_s": {
            "load": load_s,
            "simulate": simulate_s,
            "write": write_s,
            "total": t0.elapsed().as_secs_f64(),
        },
    });
    let json = serde_json::to_vec_pretty(&manifest).context("encoding run.json")?;
    atomic::write(&out.join("run.json"), &json).context("writing run.json")?;

    if !args.quiet {
        println!("{markdown}");
        println!(
            "{} patient-arms ({patient_days} patient-days) in {simulate_s:.2} s on {threads} threads; wrote {}",
            results.len(),
            out.display()
        );
    }
    for r in results.iter().filter(|r| r.status != Status::Ok) {
        if let Status::Failed(m) = &r.status {
            eprintln!("patient {} in arm {} failed: {m}", r.patient_id, r.arm);
        }
    }
    Ok(if failed > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
