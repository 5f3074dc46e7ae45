//! `trial compare RUN [RUN2] [--arms A,B] [--metrics ...] [--out DIR]`.

use super::Failure;
use crate::atomic;
use crate::compare::{self, DEFAULT_METRICS, Run};
use crate::table::csv_out;
use anyhow::Context;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct CompareArgs {
    /// A run directory (with patients.parquet).
    pub run: PathBuf,
    /// A second run: compare its arms with the same arms of the first, patient by patient.
    pub run2: Option<PathBuf>,
    /// Arms to compare; with one run the first is the reference.
    #[arg(long, value_delimiter = ',')]
    pub arms: Option<Vec<String>>,
    /// Outcome columns to compare.
    #[arg(long, value_delimiter = ',')]
    pub metrics: Option<Vec<String>>,
    /// Where compare.md and compare.csv go (default: the first run's directory).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: CompareArgs) -> Result<ExitCode, Failure> {
    let metrics: Vec<String> = args
        .metrics
        .clone()
        .unwrap_or_else(|| DEFAULT_METRICS.iter().map(|s| s.to_string()).collect());
    compare::check_metrics(&metrics)?;
    let mut runs = vec![Run::read(&args.run, &metrics)?];
    if let Some(r2) = &args.run2 {
        runs.push(Run::read(r2, &metrics)?);
    }
    let plan = compare::plan(&runs, args.arms.as_deref(), &args.run, args.run2.as_deref())?;
    let (table, md) = compare::compare(&runs, &plan, &metrics);
    let out = args.out.unwrap_or_else(|| args.run.clone());
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    atomic::write(&out.join("compare.csv"), &csv_out::to_bytes(&table))
        .context("writing compare.csv")?;
    atomic::write(&out.join("compare.md"), md.as_bytes()).context("writing compare.md")?;
    println!("{md}");
    Ok(ExitCode::SUCCESS)
}
