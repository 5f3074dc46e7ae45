//! `trial run SCENARIO.toml...`: parse every scenario, call [`crate::run::execute`] for each
//! in turn (sharing equal jobs' results, `shared_results.rs`), print. Exit 1 when a patient
//! failed (its row says why).

use super::Failure;
use crate::error::InputError;
use crate::patient_result::{PatientResult, Status};
use crate::run::shard::ShardSpec;
use crate::run::shared_results::SharedResults;
use crate::run::{self, RunRequest};
use crate::scenario::spec::World;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The scenario file (TOML); several run one after the other, each into
    /// runs/<its name>, and a job equal to one of an earlier scenario in everything that
    /// determines its result takes that result (e.g. Tables 3 and 4's insulin-only arm).
    #[arg(required = true, num_args = 1..)]
    pub scenarios: Vec<PathBuf>,
    /// Output directory (default: runs/<scenario name>); only with one scenario.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The directory each scenario's run goes under, as RUNS/<its name> (default: runs).
    #[arg(long, value_name = "RUNS", conflicts_with = "out")]
    pub runs: Option<PathBuf>,
    /// Run every scenario in this world instead of the one it names (`plain`,
    /// `free_living`; docs/model.md, "Free-living variability").
    #[arg(long, value_parser = super::parse_world)]
    pub world: Option<World>,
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
    /// Keep results (part files) written by another build of trial, when resuming or
    /// merging (by default they are refused; run.json lists the builds kept).
    #[arg(long)]
    pub allow_other_build: bool,
}

pub fn run(args: RunArgs) -> Result<ExitCode, Failure> {
    let t0 = Instant::now();
    super::check_threads(args.threads)?;
    if args.scenarios.len() > 1 && args.out.is_some() {
        return Err(InputError::arg(
            "--out",
            "takes one scenario; with several, each writes runs/<its name>",
        )
        .into());
    }
    // Every scenario is read and checked before any runs, so that a bad one leaves no
    // output behind.
    let mut scenarios = Vec::new();
    for path in &args.scenarios {
        let scenario = run::load_scenario(
            path,
            run::Overrides {
                settings: args.settings.as_deref(),
                seed: args.seed,
                patients: args.patients.as_deref(),
                cohort: args.cohort.as_deref(),
                world: args.world,
            },
        )?;
        run::check_runnable(&scenario)?;
        for w in &scenario.warnings {
            eprintln!("warning: {w}");
        }
        scenarios.push(scenario);
    }
    let outs: Vec<PathBuf> = scenarios
        .iter()
        .map(|s| {
            args.out.clone().unwrap_or_else(|| {
                args.runs
                    .as_deref()
                    .unwrap_or(Path::new("runs"))
                    .join(&s.name)
            })
        })
        .collect();
    if let Some((i, _)) = outs
        .iter()
        .enumerate()
        .find(|(i, o)| outs[..*i].contains(o))
    {
        return Err(InputError::new(
            &args.scenarios[i],
            "name",
            format!(
                "`{}` is the name of an earlier scenario of this command, whose \
                 output directory it would overwrite",
                scenarios[i].name
            ),
        )
        .into());
    }
    let shared =
        (scenarios.len() > 1).then(|| Arc::new(SharedResults::across(&scenarios, args.traces)));
    let pool = super::thread_pool(args.threads)?;
    let mut any_failed = false;
    for (i, (scenario, out)) in scenarios.into_iter().zip(outs).enumerate() {
        // run.json's times: the first run's from the command's start (every scenario's
        // loading included), each later one's from its own.
        let started = if i == 0 { t0 } else { Instant::now() };
        let request = RunRequest {
            out: out.clone(),
            traces: args.traces,
            shard: args.shard,
            resume: args.resume,
            restart: args.restart,
            keep_parts: args.keep_parts,
            progress: !args.quiet,
            shared: shared.clone(),
            cancel: None,
            builds: crate::build::Builds::from_flag(args.allow_other_build),
        };
        let before = shared.as_ref().map_or(0, |s| s.reused());
        let r = run::execute(scenario, &request, &pool, started)?;
        let reused = shared.as_ref().map_or(0, |s| s.reused()) - before;
        report(&args, &out, &r, reused);
        any_failed |= r.failed > 0 && r.manifest.is_none();
    }
    Ok(if any_failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// What one scenario's run did, on stdout (unless quiet) and its failures on stderr.
fn report(args: &RunArgs, out: &Path, r: &run::RunReport, reused: usize) {
    for w in &r.recomputed {
        eprintln!("warning: {w}");
    }
    if let Some(e) = &r.journal_warning {
        eprintln!("warning: {e}; this run cannot be resumed, its tables are unaffected");
    }
    if !args.quiet {
        let (threads, simulate_s, resumed) = (r.threads, r.simulate_s, r.resumed);
        let shared = if reused > 0 {
            format!(", {reused} taken from an earlier scenario of this command")
        } else {
            String::new()
        };
        match &r.manifest {
            Some(m) => println!(
                "shard {}/{}: {} patients x {} arms ({resumed} kept from before{shared}) in \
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
                    "{} patient-arms ({} patient-days, {resumed} kept from an interrupted run\
                     {shared}) in {simulate_s:.2} s on {threads} threads; wrote {}",
                    r.results.len(),
                    r.patient_days,
                    out.display()
                );
            }
        }
    }
    report_failures(&r.results);
}

/// Tells stderr which patients failed and why.
pub(crate) fn report_failures(results: &[PatientResult]) {
    for r in results {
        if let Status::Failed(m) = &r.status {
            eprintln!("patient {} in arm {} failed: {m}", r.patient_id, r.arm);
        }
    }
}
