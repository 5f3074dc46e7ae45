//! `trial run SCENARIO.toml`: validate everything, simulate, then write the run directory.

use super::Failure;
use crate::engine::{self, RunOptions, Status};
use crate::error::InputError;
use crate::parts;
use crate::scenario::{self, Scenario};
use crate::shard::{self, ShardSpec};
use crate::table::{atomic, run_dir};
use anyhow::Context;
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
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
    /// Run only shard I of N (patients by sorted id, round robin) and leave part files for
    /// `trial merge`. I counts from 1, as Slurm array ids do with --array=1-N.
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
    let fingerprint = parts::fingerprint(&scenario);
    let parts_dir = out.join(shard::PARTS_DIR);
    let cohort_ids: Vec<String> = scenario.patients.iter().map(|p| p.id.clone()).collect();
    let manifest = args.shard.map(|spec| {
        shard::Manifest::new(
            &scenario.name,
            &fingerprint,
            spec,
            scenario.arms.iter().map(|a| a.name.clone()).collect(),
            &cohort_ids,
            args.traces,
            &scenario.inputs,
        )
    });
    if let Some(m) = &manifest {
        let mine: HashSet<&String> = m.patients.iter().collect();
        scenario.patients.retain(|p| mine.contains(&p.id));
    }
    let kept = previous_results(
        &args,
        &out,
        &parts_dir,
        &fingerprint,
        manifest.as_ref(),
        &scenario,
    )?;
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
    std::fs::create_dir_all(&parts_dir)
        .with_context(|| format!("creating {}", parts_dir.display()))?;
    if let Some(m) = &manifest {
        let json = serde_json::to_vec_pretty(m).context("encoding shard.json")?;
        atomic::write(&out.join(shard::MANIFEST), &json).context("writing shard.json")?;
    }
    let done: HashSet<(usize, &str)> = kept
        .iter()
        .map(|r| (r.arm_index, r.patient_id.as_str()))
        .collect();
    let jobs: Vec<(usize, usize)> = engine::all_jobs(&scenario)
        .into_iter()
        .filter(|&(a, p)| !done.contains(&(a, scenario.patients[p].id.as_str())))
        .collect();
    drop(done);
    let journal_error: Mutex<Option<String>> = Mutex::new(None);
    let journal = |r: &engine::PatientResult| {
        if let Err(e) = parts::write(&parts_dir, r, &fingerprint, &scenario.name) {
            let mut slot = journal_error.lock().expect("not poisoned");
            slot.get_or_insert_with(|| {
                format!("writing a part file in {}: {e}", parts_dir.display())
            });
        }
    };
    let t1 = Instant::now();
    let mut results = pool.install(|| engine::run_jobs(&scenario, &jobs, &options, &journal));
    let simulate_s = t1.elapsed().as_secs_f64();
    let resumed = kept.len();
    results.extend(kept);
    engine::sort(&mut results);
    if let Some(e) = journal_error.into_inner().expect("not poisoned") {
        if manifest.is_some() {
            return Err(Failure::Other(anyhow::anyhow!(e)));
        }
        eprintln!("warning: {e}; this run cannot be resumed, its tables are unaffected");
    }

    let t2 = Instant::now();
    let (written, markdown) = match &manifest {
        Some(_) => (Vec::new(), String::new()),
        None => run_dir::write_tables(&out, &scenario.name, &results, args.traces)?,
    };
    let write_s = t2.elapsed().as_secs_f64();

    let failed = results.iter().filter(|r| r.status != Status::Ok).count();
    let patient_days: u64 = results.iter().map(|r| u64::from(r.days)).sum();
    let run_json = serde_json::json!({
        "trial_version": env!("CARGO_PKG_VERSION"),
        "scenario": scenario.name,
        "seed": scenario.seed,
        "fingerprint": fingerprint,
        "shard": manifest.as_ref().map(|m| format!("{}/{}", m.shard, m.shards)),
        "threads": threads,
        "arms": scenario.arms.iter().map(|a| a.name.clone()).collect::<Vec<_>>(),
        "patients": scenario.patients.len(),
        "patient_days": patient_days,
        "failed": failed,
        "resumed_results": resumed,
        "inputs": scenario.inputs,
        "outputs": written,
        "timings_s": {
            "load": load_s,
            "simulate": simulate_s,
            "write": write_s,
            "total": t0.elapsed().as_secs_f64(),
        },
    });
    let json = serde_json::to_vec_pretty(&run_json).context("encoding run.json")?;
    atomic::write(&out.join("run.json"), &json).context("writing run.json")?;
    if manifest.is_none() && !args.keep_parts {
        std::fs::remove_dir_all(&parts_dir)
            .with_context(|| format!("removing {}", parts_dir.display()))?;
    }

    if !args.quiet {
        match &manifest {
            Some(m) => println!(
                "shard {}/{}: {} patients x {} arms ({resumed} kept from before) in \
                 {simulate_s:.2} s on {threads} threads; parts in {}; combine the shards with \
                 `trial merge`",
                m.shard,
                m.shards,
                m.patients.len(),
                m.arms.len(),
                parts_dir.display()
            ),
            None => {
                println!("{markdown}");
                println!(
                    "{} patient-arms ({patient_days} patient-days, {resumed} kept from an \
                     interrupted run) in {simulate_s:.2} s on {threads} threads; wrote {}",
                    results.len(),
                    out.display()
                );
            }
        }
    }
    report_failures(&results);
    // A shard's failed patients are results like any other; `trial merge` reports them.
    Ok(if failed > 0 && manifest.is_none() {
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

/// The results an interrupted run left in `parts_dir` that this run keeps (with --resume),
/// after checking they belong to the same inputs. Without --resume, leftover parts are an
/// error unless --restart discards them.
fn previous_results(
    args: &RunArgs,
    out: &Path,
    parts_dir: &Path,
    fingerprint: &str,
    manifest: Option<&shard::Manifest>,
    scenario: &Scenario,
) -> Result<Vec<engine::PatientResult>, Failure> {
    let found = parts::list(parts_dir).context("listing the part files")?;
    if args.restart {
        if parts_dir.exists() {
            std::fs::remove_dir_all(parts_dir)
                .with_context(|| format!("removing {}", parts_dir.display()))?;
        }
        return Ok(Vec::new());
    }
    if !args.resume {
        if !found.is_empty() {
            return Err(InputError::new(
                parts_dir,
                "(directory)",
                format!(
                    "holds {} results of an unfinished run; pass --resume to keep them or \
                     --restart to discard them",
                    found.len()
                ),
            )
            .into());
        }
        return Ok(Vec::new());
    }
    if let (Some(m), Ok(old)) = (manifest, shard::read_manifest(out))
        && (old.shard, old.shards) != (m.shard, m.shards)
    {
        return Err(InputError::new(
            &out.join(shard::MANIFEST),
            "shard",
            format!(
                "this directory holds shard {}/{}, not {}/{}",
                old.shard, old.shards, m.shard, m.shards
            ),
        )
        .into());
    }
    parts::remove_temporaries(parts_dir).context("removing temporary part files")?;
    let patients: HashSet<&String> = scenario.patients.iter().map(|p| &p.id).collect();
    let mut kept = Vec::new();
    for path in found {
        let part = match parts::read(&path) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("warning: {e}; recomputing it");
                std::fs::remove_file(&path)
                    .with_context(|| format!("removing {}", path.display()))?;
                continue;
            }
        };
        if part.fingerprint != fingerprint {
            return Err(InputError::new(
                &path,
                "fingerprint",
                "was written by a run with other inputs, seed or trial version; \
                 use --restart to discard the old results",
            )
            .into());
        }
        let mut r = part.result;
        let wanted = scenario
            .arms
            .get(r.arm_index)
            .is_some_and(|a| a.name == r.arm)
            && patients.contains(&r.patient_id)
            && (!args.traces || r.trace.is_some());
        if wanted {
            if !args.traces {
                r.trace = None;
            }
            kept.push(r);
        }
    }
    Ok(kept)
}
