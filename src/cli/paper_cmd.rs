//! `trial paper RUN --table table3 [--published FILE] [--calibration DIR]...`: writes
//! RUN/<table>.md, our cells beside the paper's and, per calibration, its prediction bands.

use super::Failure;
use crate::atomic;
use crate::paper;
use anyhow::Context;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct PaperArgs {
    /// A run directory (summary.csv) whose arms are named as in the published table.
    pub run: PathBuf,
    #[arg(long, default_value = "scenarios/published/jacobs2025.toml")]
    pub published: PathBuf,
    /// Which published table (e.g. table3, table4).
    #[arg(long)]
    pub table: String,
    /// A calibration's output directory (its predictions.csv): adds that protocol's bands
    /// for the table. Repeatable.
    #[arg(long, value_name = "DIR")]
    pub calibration: Vec<PathBuf>,
}

pub fn run(args: PaperArgs) -> Result<ExitCode, Failure> {
    let published = paper::load_published(&args.published)?;
    let mut md = paper::report(&args.run, &published, &args.table)?;
    for c in &args.calibration {
        md.push_str(&paper::bands_section(c, &published, &args.table)?);
    }
    let out = args.run.join(format!("{}.md", args.table));
    atomic::write(&out, md.as_bytes()).with_context(|| format!("writing {}", out.display()))?;
    println!("{md}");
    Ok(ExitCode::SUCCESS)
}
