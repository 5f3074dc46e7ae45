//! `trial validate [TRIALS] [--runs DIR] [--out DIR]`: the clinical validation suite's runs
//! beside the published trials ([`crate::validate`]), as validation.md, validation.csv and
//! validation.parquet. The runs come first: `trial run validation/*.toml --out ...` or
//! `make validate`, which does both.

use super::Failure;
use anyhow::Context;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct ValidateArgs {
    /// The trials file: each published comparison, its numbers and its scenario.
    #[arg(default_value = "validation/trials.toml")]
    pub trials: PathBuf,
    /// Where the scenarios' runs are: RUNS/<scenario stem> (`trial run` several scenarios
    /// writes runs/<name>).
    #[arg(long, default_value = "runs")]
    pub runs: PathBuf,
    /// Where the tables go (default: RUNS).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: ValidateArgs) -> Result<ExitCode, Failure> {
    let trials = crate::validate::load(&args.trials)?;
    let out = args.out.clone().unwrap_or_else(|| args.runs.clone());
    crate::run::out_lock::check_out_dir("--out", &out)?;
    let (table, md) = crate::validate::validate(&trials, &args.runs)?;
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let write = |name: &str, bytes: &[u8]| -> anyhow::Result<()> {
        crate::atomic::write(&out.join(name), bytes).with_context(|| format!("writing {name}"))
    };
    write("validation.csv", &crate::table::csv_out::to_bytes(&table))?;
    write(
        "validation.parquet",
        &crate::table::parquet::to_bytes(&table).context("encoding validation.parquet")?,
    )?;
    write("validation.md", md.as_bytes())?;
    println!("{md}");
    Ok(ExitCode::SUCCESS)
}
