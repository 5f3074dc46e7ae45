//! A run of a scenario into its output directory, as `trial run` does it, as a library call:
//! the output lock, the journal of part files (resume, shards), the parallel simulation, the
//! tables and `run.json`. The command line parses arguments and prints; everything that
//! decides what is computed and written is here.

pub mod engine;
pub mod job;
pub mod journal;
pub mod out_lock;
pub mod output;
pub mod parts;
pub mod record;
pub mod shard;
pub mod shared_results;
pub mod trace_reader;
pub mod traces_file;

use crate::atomic;
use crate::error::{Failure, InputError};
use crate::patient_result::{PatientResult, Status};
use crate::scenario::{self, Scenario};
use anyhow::Context;
use engine::RunOptions;
use out_lock::{LockError, OutLock};
use record::RunRecord;
use shard::ShardSpec;
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

/// Takes the lock of an output directory, checking the path first.
pub fn lock(out: &Path) -> Result<OutLock, Failure> {
    crate::run::out_lock::check_out_dir("--out", out)?;
    OutLock::acquire(out).map_err(|e| match e {
        LockError::Held(e) => Failure::Input(e),
        LockError::Io(e) => Failure::Io(anyhow::anyhow!("locking {}: {e}", out.display())),
    })
}

/// What the command line changes in a scenario. Shared by `run`, `bench` and `mdd dataset`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Overrides<'a> {
    /// A settings fragment applied to every arm each setting acts on (`--settings`).
    pub settings: Option<&'a Path>,
    /// Another trial seed (`--seed`).
    pub seed: Option<u64>,
    /// Only these patients (`--patients`).
    pub patients: Option<&'a [String]>,
    /// Another cohort CSV (`--cohort`).
    pub cohort: Option<&'a Path>,
    /// Another world (`--world`).
    pub world: Option<scenario::spec::World>,
}

/// A scenario with the command line's additions.
pub fn load_scenario(path: &Path, o: Overrides<'_>) -> Result<Scenario, InputError> {
    let (settings, seed, patients) = (o.settings, o.seed, o.patients);
    let mut s = scenario::load_with(path, o.cohort, o.world)?;
    if let Some(f) = settings {
        scenario::arms::apply_settings_file(&mut s, f)?;
    }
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
    Ok(s)
}

/// What to do with the scenario.
#[derive(Clone, Debug)]
pub struct RunRequest {
    pub out: PathBuf,
    pub traces: bool,
    pub shard: Option<ShardSpec>,
    pub resume: bool,
    pub restart: bool,
    pub keep_parts: bool,
    pub progress: bool,
    /// Results shared with the command's other scenarios (`shared_results.rs`).
    pub shared: Option<std::sync::Arc<crate::run::shared_results::SharedResults>>,
    /// Set from outside to stop the run: no further job starts, the finished ones stay in
    /// the journal, no table is written, and the run ends in [`Failure::Io`] "interrupted"
    /// (the Python package's Ctrl-C).
    pub cancel: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
    /// Whose part files a resume keeps (`--allow-other-build`).
    pub builds: crate::build::Builds,
}

/// What a run did.
#[derive(Debug)]
pub struct RunReport {
    /// Every result, sorted. A kept trace is not among them: it went to traces.parquet by
    /// way of its part file (`spilled_trace`, which names a part removed with the journal).
    pub results: Vec<PatientResult>,
    /// The shard's manifest when the run was one shard (then no tables were written).
    pub manifest: Option<shard::Manifest>,
    pub written: Vec<String>,
    pub markdown: String,
    pub resumed: usize,
    pub threads: usize,
    pub simulate_s: f64,
    pub failed: usize,
    pub patient_days: u64,
    pub parts_dir: PathBuf,
    /// A journal that could not be written (the tables are unaffected; no resume).
    pub journal_warning: Option<String>,
    /// Damaged parts of an interrupted run that were recomputed (with --resume).
    pub recomputed: Vec<String>,
}

/// Refuses a scenario this program cannot run by itself: an arm whose controller the host
/// program was to supply (`controller = "python"`) and did not.
pub(crate) fn check_runnable(scenario: &Scenario) -> Result<(), InputError> {
    match scenario.arms.iter().find(
        |a| matches!(&a.controller, scenario::ControllerConfig::Hosted(h) if h.factory.is_none()),
    ) {
        Some(arm) => Err(InputError::new(
            &scenario.path,
            "arms.controller",
            format!(
                "arm `{}`: {}",
                arm.name,
                crate::closed_loop::controller::hosted::NOT_SUPPLIED
            ),
        )),
        None => Ok(()),
    }
}

/// Runs `scenario` into `req.out` on `pool`; `t0` is when the command started (run.json).
pub fn execute(
    mut scenario: Scenario,
    req: &RunRequest,
    pool: &rayon::ThreadPool,
    t0: Instant,
) -> Result<RunReport, Failure> {
    let out = &req.out;
    check_runnable(&scenario)?;
    crate::output_guard::refuse_overwriting_inputs(
        "--out",
        scenario.inputs.iter().map(|i| i.path.as_path()),
        &crate::output_guard::files_in(out, crate::output_guard::RUN_OUTPUTS),
    )?;
    let _lock = lock(out)?;
    let fingerprint = parts::fingerprint(&scenario);
    let parts_dir = out.join(shard::PARTS_DIR);
    let manifest = shard_manifest(&scenario, &fingerprint, req);
    if let Some(m) = &manifest {
        let mine: HashSet<&String> = m.patients.iter().collect();
        scenario.patients.retain(|p| mine.contains(&p.id));
    }
    let (kept, recomputed, other_builds) = previous_results(
        req,
        out,
        &parts_dir,
        &fingerprint,
        manifest.as_ref(),
        &scenario,
    )?;
    let load_s = t0.elapsed().as_secs_f64();

    let threads = pool.current_num_threads();
    let options = RunOptions {
        keep_traces: req.traces,
        progress: req.progress,
        shared: req.shared.clone(),
        cancel: req.cancel.clone(),
    };
    if let Some(m) = &manifest {
        let json = serde_json::to_vec_pretty(m).context("encoding shard.json")?;
        atomic::write(&out.join(shard::MANIFEST), &json).context("writing shard.json")?;
    }
    let jobs = remaining_jobs(&scenario, &kept);
    let journal_error: Mutex<Option<String>> = Mutex::new(None);
    let t1 = Instant::now();
    let mut results = pool.install(|| {
        let journal = open_journal(&parts_dir, &fingerprint, &scenario.name, &journal_error);
        engine::run_jobs(&scenario, &jobs, &options, &journal)
    });
    let simulate_s = t1.elapsed().as_secs_f64();
    if let Some(e) = interrupted(
        req,
        results.len() + kept.len(),
        jobs.len() + kept.len(),
        &parts_dir,
    ) {
        return Err(e);
    }
    let resumed = kept.len();
    results.extend(kept);
    engine::sort(&mut results);
    let journal_warning = journal_error.into_inner().expect("not poisoned");
    if let (Some(e), Some(_)) = (&journal_warning, &manifest) {
        // A shard is nothing but its journal.
        return Err(Failure::Io(anyhow::anyhow!("{e}")));
    }

    let t2 = Instant::now();
    let (written, markdown) = match &manifest {
        Some(_) => (Vec::new(), String::new()),
        None => output::write_tables(
            out,
            &scenario.name,
            &results,
            req.traces,
            scenario.settings.outcome_signal,
        )?,
    };
    let write_s = t2.elapsed().as_secs_f64();

    let failed = results.iter().filter(|r| r.status != Status::Ok).count();
    let patient_days: u64 = results.iter().map(|r| u64::from(r.days)).sum();
    RunRecord {
        trial_version: env!("CARGO_PKG_VERSION").into(),
        build: crate::build::describe(),
        build_source_sha256: crate::build::SOURCE_SHA256.into(),
        other_builds_kept: other_builds,
        scenario: scenario.name.clone(),
        seed: Some(scenario.seed),
        outcome_signal: scenario.settings.outcome_signal,
        fingerprint: fingerprint.clone(),
        shard: manifest
            .as_ref()
            .map(|m| format!("{}/{}", m.shard, m.shards)),
        merged_shards: Vec::new(),
        threads: Some(threads),
        arms: scenario.arms.iter().map(|a| a.name.clone()).collect(),
        hazard_arms: crate::scenario::hazards::hazard_arms(&scenario.arms),
        patients: scenario.patients.len(),
        patient_days,
        failed,
        resumed_results: resumed,
        inputs: scenario
            .inputs
            .iter()
            .map(shard::ManifestInput::from)
            .collect(),
        warnings: scenario
            .warnings
            .iter()
            .cloned()
            .chain(crate::plausibility::glucose_warning(&results))
            .collect(),
        outputs: written.clone(),
        timings_s: Some(record::Timings {
            load: load_s,
            simulate: simulate_s,
            write: write_s,
            total: t0.elapsed().as_secs_f64(),
        }),
    }
    .write(out)?;
    if manifest.is_none() && !req.keep_parts {
        journal::remove(&parts_dir).with_context(|| format!("removing {}", parts_dir.display()))?;
    }
    Ok(RunReport {
        results,
        manifest,
        written,
        markdown,
        resumed,
        threads,
        simulate_s,
        failed,
        patient_days,
        parts_dir,
        journal_warning,
        recomputed,
    })
}

/// The journal of a run: each finished result goes to its part file at once, and its trace
/// then lives there only (the traces table is written from the parts, `run::traces_file`),
/// so a run holds no more traces in memory than its workers are simulating. A part that
/// cannot be written keeps its trace in memory, and the first such failure is kept in `error`.
fn open_journal<'a>(
    parts_dir: &'a Path,
    fingerprint: &'a str,
    scenario: &'a str,
    error: &'a Mutex<Option<String>>,
) -> impl Fn(&mut PatientResult) + Sync + 'a {
    move |r: &mut PatientResult| match parts::write(parts_dir, r, fingerprint, scenario) {
        Ok(part) => r.spill_trace(part),
        Err(e) => {
            let mut slot = error.lock().expect("not poisoned");
            slot.get_or_insert_with(|| {
                format!("writing a part file in {}: {e}", parts_dir.display())
            });
        }
    }
}

/// The (arm, patient) jobs of `scenario` that `kept` (an interrupted run's results) lacks.
fn remaining_jobs(scenario: &Scenario, kept: &[PatientResult]) -> Vec<(usize, usize)> {
    let done: HashSet<(usize, &str)> = kept
        .iter()
        .map(|r| (r.arm_index, r.patient_id.as_str()))
        .collect();
    engine::all_jobs(scenario)
        .into_iter()
        .filter(|&(a, p)| !done.contains(&(a, scenario.patients[p].id.as_str())))
        .collect()
}

/// The manifest of the shard `req` asks for (None for an unsharded run).
fn shard_manifest(
    scenario: &Scenario,
    fingerprint: &str,
    req: &RunRequest,
) -> Option<shard::Manifest> {
    let cohort_ids: Vec<String> = scenario.patients.iter().map(|p| p.id.clone()).collect();
    req.shard.map(|spec| shard::Manifest {
        outcome_signal: scenario.settings.outcome_signal,
        hazard_arms: crate::scenario::hazards::hazard_arms(&scenario.arms),
        ..shard::Manifest::new(
            &scenario.name,
            fingerprint,
            spec,
            scenario.arms.iter().map(|a| a.name.clone()).collect(),
            &cohort_ids,
            req.traces,
            &scenario.inputs,
        )
    })
}

/// The end of a run stopped from outside (`req.cancel`), with `done` of `total` results
/// journalled; None when it was not stopped.
fn interrupted(req: &RunRequest, done: usize, total: usize, parts_dir: &Path) -> Option<Failure> {
    let stopped = req
        .cancel
        .as_ref()
        .is_some_and(|c| c.load(std::sync::atomic::Ordering::Relaxed));
    stopped.then(|| {
        Failure::Io(anyhow::anyhow!(
            "interrupted: {done} of {total} results are journalled in {}; resume to finish the run",
            parts_dir.display()
        ))
    })
}

/// What an interrupted run left that this one keeps: its results, the damaged parts
/// recomputed, and the other builds whose results were kept (`--allow-other-build`).
type Previous = (Vec<PatientResult>, Vec<String>, Vec<String>);

/// Opens `parts_dir` as this run's journal ([`journal::open`]: a journal of other work or
/// files no journal claims are refused) and returns the results an interrupted run left there
/// that this run keeps (with --resume), after checking they belong to the same inputs.
/// Without --resume, leftover parts are an error unless --restart discards them.
fn previous_results(
    req: &RunRequest,
    out: &Path,
    parts_dir: &Path,
    fingerprint: &str,
    manifest: Option<&shard::Manifest>,
    scenario: &Scenario,
) -> Result<Previous, Failure> {
    let mode = journal::Mode::from_flags(req.resume, req.restart);
    let owner = journal::Owner::new("run", &scenario.name, &scenario.path, fingerprint);
    journal::open(parts_dir, out, &owner, mode)?;
    if mode != journal::Mode::Resume {
        return Ok((Vec::new(), Vec::new(), Vec::new()));
    }
    let found = parts::list(parts_dir).context("listing the part files")?;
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
    let (mut kept, mut recomputed, mut other_builds) = (Vec::new(), Vec::new(), Vec::new());
    for path in found {
        let foreign = "was written by a run with other inputs, seed or trial version; use \
                       --restart to discard the old results";
        let part = match parts::read_checked(&path, fingerprint, foreign, req.builds) {
            Ok(p) => p,
            Err(parts::PartError::Damaged(e)) => {
                recomputed.push(format!("{e}; recomputing it"));
                std::fs::remove_file(&path)
                    .with_context(|| format!("removing {}", path.display()))?;
                continue;
            }
            Err(parts::PartError::Foreign(e)) => return Err(e.into()),
        };
        if let Err(why) = crate::plausibility::check_result(&part.result) {
            recomputed.push(format!(
                "{}: {why}, which no simulation computes (the part was edited); recomputing it",
                path.display()
            ));
            std::fs::remove_file(&path).with_context(|| format!("removing {}", path.display()))?;
            continue;
        }
        if part.build != crate::build::SOURCE_SHA256 && !other_builds.contains(&part.build) {
            other_builds.push(part.build.clone());
        }
        let mut r = part.result;
        let wanted = scenario
            .arms
            .get(r.arm_index)
            .is_some_and(|a| a.name == r.arm)
            && patients.contains(&r.patient_id)
            && (!req.traces || r.trace.is_some());
        if wanted {
            if req.traces {
                r.spill_trace(path);
            } else {
                r.trace = None;
            }
            kept.push(r);
        }
    }
    Ok((kept, recomputed, other_builds))
}

/// The outcome signal a run directory recorded in its run.json (CGM when it names none: runs
/// before the setting existed were on CGM).
pub(crate) fn recorded_outcome_signal(dir: &Path) -> crate::closed_loop::OutcomeSignal {
    RunRecord::read(dir)
        .map(|r| r.outcome_signal)
        .unwrap_or_default()
}
