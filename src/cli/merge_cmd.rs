//! `trial merge SHARD_DIR... --out DIR`: the tables of one run from the part files of its
//! shards, byte-identical to an unsharded run of the same scenario.

use super::Failure;
use super::run_cmd::report_failures;
use crate::patient_result::Status;
use crate::run::output;
use crate::run::shard;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// The --out directories of `trial run --shard I/N`, one per shard, in any order.
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
    /// Where to write the merged tables.
    #[arg(long)]
    pub out: PathBuf,
    /// No summary on stdout.
    #[arg(long, short)]
    pub quiet: bool,
    /// Merge part files written by another build of trial than this one (refused by
    /// default; run.json lists the builds merged).
    #[arg(long)]
    pub allow_other_build: bool,
}

pub fn run(args: MergeArgs) -> Result<ExitCode, Failure> {
    crate::run::out_lock::check_out_dir("--out", &args.out)?;
    let read: Vec<&std::path::Path> = args.parts.iter().map(PathBuf::as_path).collect();
    crate::output_guard::refuse_overwriting_dir_files(
        "--out",
        &read,
        &crate::output_guard::files_in(&args.out, crate::output_guard::RUN_OUTPUTS),
    )?;
    let merged = shard::merge(
        &args.parts,
        crate::build::Builds::from_flag(args.allow_other_build),
    )?;
    let _lock = crate::run::lock(&args.out)?;
    let m = &merged.manifest;
    let (written, markdown) = output::write_tables(
        &args.out,
        &m.scenario,
        &merged.results,
        m.traces,
        m.outcome_signal,
    )?;
    let failed = merged
        .results
        .iter()
        .filter(|r| r.status != Status::Ok)
        .count();
    crate::run::record::RunRecord {
        trial_version: env!("CARGO_PKG_VERSION").into(),
        build: crate::build::describe(),
        build_source_sha256: crate::build::SOURCE_SHA256.into(),
        other_builds_kept: merged.other_builds.clone(),
        scenario: m.scenario.clone(),
        seed: None,
        outcome_signal: m.outcome_signal,
        fingerprint: m.fingerprint.clone(),
        shard: None,
        merged_shards: args.parts.clone(),
        threads: None,
        arms: m.arms.clone(),
        hazard_arms: m.hazard_arms.clone(),
        patients: m.cohort.len(),
        patient_days: merged.results.iter().map(|r| u64::from(r.days)).sum(),
        failed,
        resumed_results: 0,
        inputs: m.inputs.clone(),
        warnings: crate::plausibility::glucose_warning(&merged.results)
            .into_iter()
            .collect(),
        outputs: written,
        timings_s: None,
    }
    .write(&args.out)?;
    if !args.quiet {
        println!("{markdown}");
        println!(
            "merged {} shards: {} patient-arms; wrote {}",
            m.shards,
            merged.results.len(),
            args.out.display()
        );
    }
    report_failures(&merged.results);
    Ok(if failed > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
