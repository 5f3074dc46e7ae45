//! `trial safety RUN [--out DIR]`: the safety table of a run with hazards ([`crate::safety`]),
//! as safety.md, safety.csv and safety.parquet (default: in RUN).

use super::Failure;
use anyhow::Context;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct SafetyArgs {
    /// A run directory of a scenario with [[hazards]] and [safety], made with --traces.
    pub run: PathBuf,
    /// Where the tables go (default: RUN).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: SafetyArgs) -> Result<ExitCode, Failure> {
    let out = args.out.clone().unwrap_or_else(|| args.run.clone());
    crate::run::out_lock::check_out_dir("--out", &out)?;
    crate::output_guard::refuse_overwriting_dir_files(
        "--out",
        &[args.run.as_path()],
        &crate::output_guard::files_in(&out, &["safety.csv", "safety.parquet", "safety.md"]),
    )?;
    let (table, md) = crate::safety::table(&args.run)?;
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let write = |name: &str, bytes: &[u8]| -> anyhow::Result<()> {
        crate::atomic::write(&out.join(name), bytes).with_context(|| format!("writing {name}"))
    };
    write("safety.csv", &crate::table::csv_out::to_bytes(&table))?;
    write(
        "safety.parquet",
        &crate::table::parquet::to_bytes(&table).context("encoding safety.parquet")?,
    )?;
    write("safety.md", md.as_bytes())?;
    println!("{md}");
    Ok(ExitCode::SUCCESS)
}
