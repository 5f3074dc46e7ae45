//! `trial run SCENARIO.toml`: parse, call [`crate::run::execute`], print. Exit 1 when a
//! patient failed (its row says why).

use super::Failure;
use crate::engine::{self, Status};
use crate::run::{self, RunRequest};
use crate::shard::ShardSpec;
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
    /// Apply a settings fragment (`[arms.mpc] key = value`, e.g. a calibration's best.toml)
    /// to every arm each setting acts on.
    #[arg(long, value_name = "FILE")]
    pub settings: Option<PathBuf>,
    /// Only these patients (comma-separated ids).
    #[arg(long, value_delimiter = ',')]
    pub patients: Option<Vec<String>>,
    /// Use this cohort CSV instead of the scenario's (e.g. one made by `trial cohort import`)
    #[arg(long, value_name = "CSV")]
    pub cohort: Option<PathBuf>,
    /// Also write traces.parquet (every 5-min step of every patient).
    #[arg(long)]
    pub traces: bool,
    /// No progress bar and no summary on stdout.
    #[arg(long, short)]
    pub quiet: bool,
    /// Run only shard I of N (patients by sorted id, round robin) and leave part files for
    /// `trial merge`. I counts from 1; `auto/N` takes the index from Slurm, PBS Pro or a
    /// Kubernetes indexed Job, `index0=I/N` counts from 0 (HTCondor's $(Process)).
    #[arg(long, value_name = "I/N")]
    pub shard: Option<ShardSpec>,
    /// Continue an interrupted run in the same --out: keep its finished (arm, patient)
    /// results, compute the rest. Safe on a directory with nothing to resume.
    #[arg(long, conflicts_with = "restart")]
    pub resume: bool,
    /// Discard the part files an interrupted run left in --out and start over.
    #[arg(long)]
    pub restart: bool,
    /// Keep the part files (OUT/parts) after a complete unsharded run.
    #[arg(long)]
    pub keep_parts: bool,
}

pub fn run(args: RunArgs) -> Result<ExitCode, Failure> {
    let t0 = Instant::now();
    super::check_threads(args.threads)?;
    let scenario = run::load_scenario(
        &args.scenario,
        run::Overrides {
            settings: args.settings.as_deref(),
            seed: args.seed,
            patients: args.patients.as_deref(),
            cohort: args.cohort.as_deref(),
        },
    )?;
    for w in &scenario.warnings {
        eprintln!("warning: {w}");
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(&scenario.name));
    let pool = super::thread_pool(args.threads)?;
    let request = RunRequest {
        out: out.clone(),
        traces: args.traces,
        shard: args.shard,
        resume: args.resume,
        restart: args.restart,
        keep_parts: args.keep_parts,
        progress: !args.quiet,
    };
    let r = run::execute(scenario, &request, &pool, t0)?;
    for w in &r.recomputed {
        eprintln!("warning: {w}");
    }
    if let Some(e) = &r.journal_warning {
        eprintln!("warning: {e}; this run cannot be resumed, its tables are unaffected");
    }
    if !args.quiet {
        let (threads, simulate_s, resumed) = (r.threads, r.simulate_s, r.resumed);
        match &r.manifest {
            Some(m) => println!(
                "shard {}/{}: {} patients x {} arms ({resumed} kept from before) in \
                 {simulate_s:.2} s on {threads} threads; parts in {}; combine the shards with \
                 `trial merge`",
                m.shard,
                m.shards,
                m.patients.len(),
                m.arms.len(),
                r.parts_dir.display()
            ),
            None => {
                println!("{}", r.markdown);
                println!(
                    "{} patient-arms ({} patient-days, {resumed} kept from an interrupted run) \
                     in {simulate_s:.2} s on {threads} threads; wrote {}",
                    r.results.len(),
                    r.patient_days,
                    out.display()
                );
            }
        }
    }
    report_failures(&r.results);
    // A shard's failed patients are results like any other; `trial merge` reports them.
    Ok(if r.failed > 0 && r.manifest.is_none() {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// Tells stderr which patients failed and why.
pub(crate) fn report_failures(results: &[engine::PatientResult]) {
    for r in results {
        if let Status::Failed(m) = &r.status {
            eprintln!("patient {} in arm {} failed: {m}", r.patient_id, r.arm);
        }
    }
}
