//! `trial calibrate PROTOCOL.toml`: the search, the ensemble and the prediction bands of a
//! calibration protocol (`crate::calibrate`), written to one directory.

use super::Failure;
use crate::atomic;
use crate::calibrate::{self, evaluate::Evaluator, protocol, report};
use crate::run::journal;
use crate::table::{csv_out, parquet};
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// The calibration protocol (TOML; see calibration/README.md).
    pub protocol: PathBuf,
    /// Output directory (default: runs/calibration/<protocol name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Continue an interrupted calibration in the same --out: every result it journalled is
    /// read back instead of simulated again.
    #[arg(long, conflicts_with = "restart")]
    pub resume: bool,
    /// Discard what an interrupted calibration left in --out and start over.
    #[arg(long)]
    pub restart: bool,
    /// Keep the journal (OUT/parts) after a finished calibration.
    #[arg(long)]
    pub keep_parts: bool,
    /// Keep results (part files) written by another build of trial, when resuming or
    /// merging (by default they are refused; run.json lists the builds kept).
    #[arg(long)]
    pub allow_other_build: bool,
    /// Compute only shard I of N of the batch phases (grid and Latin hypercube) into
    /// OUT/parts and stop; merge every shard's parts directory into one --out and run the
    /// protocol there with --resume (calibration/README.md, "Shards"). `auto/N` and
    /// `index0=I/N` as for `trial run --shard`.
    #[arg(long, conflicts_with_all = ["resume", "keep_parts"])]
    pub shard: Option<crate::run::shard::ShardSpec>,
    /// No progress and no report on stdout.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Prints each phase as it starts, and remembers when, for run.json's phase timings.
struct Stderr {
    quiet: bool,
    started: std::sync::Mutex<Vec<(String, Instant)>>,
}

impl calibrate::Progress for Stderr {
    fn phase(&self, message: &str) {
        if !self.quiet {
            eprintln!("calibrate: {message}");
        }
        let name = message.split(':').next().unwrap_or(message).to_string();
        self.started
            .lock()
            .expect("not poisoned")
            .push((name, Instant::now()));
    }
}

impl Stderr {
    /// Seconds from each phase's start to the next one's (the last: to `end`).
    fn phase_seconds(&self, end: Instant) -> serde_json::Map<String, serde_json::Value> {
        let started = self.started.lock().expect("not poisoned");
        let mut out = serde_json::Map::new();
        for (i, (name, t)) in started.iter().enumerate() {
            let next = started.get(i + 1).map_or(end, |(_, n)| *n);
            out.insert(
                name.clone(),
                serde_json::json!(next.duration_since(*t).as_secs_f64()),
            );
        }
        out
    }
}

pub fn run(args: CalibrateArgs) -> Result<ExitCode, Failure> {
    let t0 = Instant::now();
    let protocol = protocol::load(&args.protocol)?;
    super::check_threads(args.threads)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs/calibration").join(&protocol.name));
    let inputs = [protocol.path.as_path(), protocol.published_path.as_path()]
        .into_iter()
        .chain(protocol.scenario.inputs.iter().map(|i| i.path.as_path()));
    crate::output_guard::refuse_overwriting_inputs(
        "--out",
        inputs,
        &crate::output_guard::files_in(&out, crate::output_guard::CALIBRATION_OUTPUTS),
    )?;
    let _lock = crate::run::lock(&out)?;
    let parts_dir = out.join(crate::run::shard::PARTS_DIR);
    let mode = journal::Mode::from_flags(args.resume, args.restart);
    let owner = journal::Owner::new(
        "calibrate",
        &protocol.name,
        &args.protocol,
        &protocol.sha256,
    );
    journal::open(&parts_dir, &out, &owner, mode)?;
    let pool = super::thread_pool(args.threads)?;
    let keys: Vec<String> = protocol
        .parameters
        .iter()
        .map(|p| p.setting.clone())
        .collect();
    let mut evaluator = Evaluator::new(&parts_dir, keys, !args.quiet);
    evaluator.builds = crate::build::Builds::from_flag(args.allow_other_build);
    if let Some(shard) = &args.shard {
        let (settings, computed) =
            pool.install(|| calibrate::run_shard(&protocol, &mut evaluator, shard))?;
        for w in &evaluator.recomputed {
            eprintln!("warning: {w}");
        }
        if !args.quiet {
            eprintln!(
                "calibrate: shard {}/{}: {settings} batch settings, {computed} results in {}; \
                 merge every shard's parts/ into one --out and run again there with --resume",
                shard.index,
                shard.count,
                parts_dir.display()
            );
        }
        return Ok(ExitCode::SUCCESS);
    }
    let progress = Stderr {
        quiet: args.quiet,
        started: Default::default(),
    };
    let t1 = Instant::now();
    let outcome = pool.install(|| calibrate::run(&protocol, &mut evaluator, &progress))?;
    for w in &evaluator.recomputed {
        eprintln!("warning: {w}");
    }
    let simulate_s = t1.elapsed().as_secs_f64();
    let phases_s = progress.phase_seconds(Instant::now());

    let shown = args.protocol.display().to_string();
    let md = report::markdown_report(&protocol, &outcome, &shown);
    let mut written = Vec::new();
    let mut write = |name: &str, bytes: Vec<u8>| -> anyhow::Result<()> {
        let path = out.join(name);
        atomic::write(&path, &bytes).with_context(|| format!("writing {}", path.display()))?;
        written.push(name.to_string());
        Ok(())
    };
    // A table as CSV and Parquet, under one stem.
    let mut write_table = |stem: &str, table: &crate::table::Table| -> anyhow::Result<()> {
        write(&format!("{stem}.csv"), csv_out::to_bytes(table))?;
        let parquet_bytes =
            parquet::to_bytes(table).with_context(|| format!("encoding {stem}.parquet"))?;
        write(&format!("{stem}.parquet"), parquet_bytes)
    };
    write_table("evaluations", &report::evaluations(&protocol, &outcome))?;
    if protocol.predict.is_some() {
        write_table("predictions", &report::predictions(&outcome))?;
        write_table("gains", &report::gains(&outcome))?;
    }
    if protocol.sensitivity.is_some() {
        write_table("sensitivity", &report::sensitivity(&outcome))?;
    }
    write(
        "ensemble.csv",
        csv_out::to_bytes(&report::ensemble(&protocol, &outcome)),
    )?;
    write(
        "best.toml",
        report::best_toml(&protocol, &outcome).into_bytes(),
    )?;
    write("calibration.md", md.clone().into_bytes())?;
    let run_json = serde_json::json!({
        "trial_version": env!("CARGO_PKG_VERSION"),
        "build": crate::build::describe(),
        "build_source_sha256": crate::build::SOURCE_SHA256,
        "other_builds_allowed": args.allow_other_build,
        "protocol": shown,
        "protocol_sha256": protocol.sha256,
        "threads": pool.current_num_threads(),
        "evaluations": outcome.evaluations.len(),
        "ensemble": outcome.ensemble.len(),
        "results_simulated": evaluator.computed,
        "results_read_back": evaluator.resumed,
        "outputs": written,
        "timings_s": {
            "simulate": simulate_s,
            "phases": phases_s,
            "total": t0.elapsed().as_secs_f64(),
        },
    });
    let json = serde_json::to_vec_pretty(&run_json).context("encoding run.json")?;
    atomic::write(&out.join("run.json"), &json).context("writing run.json")?;
    if !args.keep_parts {
        journal::remove(&parts_dir).with_context(|| format!("removing {}", parts_dir.display()))?;
    }
    if !args.quiet {
        println!("{md}");
        println!(
            "{} evaluations ({} results simulated, {} read back) in {simulate_s:.1} s; wrote {}",
            outcome.evaluations.len(),
            evaluator.computed,
            evaluator.resumed,
            out.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}
