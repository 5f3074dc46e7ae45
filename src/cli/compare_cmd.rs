//! `trial compare RUN [RUN2] [--arms A,B] [--metrics ...] [--out DIR]`.

use super::Failure;
use crate::compare;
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
    let md = compare::into_dir(
        &args.run,
        args.run2.as_deref(),
        args.arms.as_deref(),
        args.metrics.as_deref(),
        args.out.as_deref(),
    )?;
    println!("{md}");
    Ok(ExitCode::SUCCESS)
}
