//! `trial report RUN [--out FILE]`: the run's self-contained HTML page
//! ([`crate::report`]), written atomically (default `RUN/report.html`).

use super::Failure;
use anyhow::Context;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// A run directory (`trial run`'s output).
    pub run: PathBuf,
    /// Where the page goes (default: RUN/report.html).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run(args: ReportArgs) -> Result<ExitCode, Failure> {
    let out = args.out.unwrap_or_else(|| args.run.join("report.html"));
    super::check_output_file("--out", &out)?;
    let html = crate::report::page(&args.run)?;
    crate::atomic::write(&out, html.as_bytes())
        .with_context(|| format!("writing {}", out.display()))?;
    println!("wrote {}", out.display());
    Ok(ExitCode::SUCCESS)
}
