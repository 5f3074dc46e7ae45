//! The command line: clap definitions and dispatch. Exit codes ([`EXIT_CODES`]): 0 done; 1
//! finished but some patients failed (their rows say why); 2 bad input or usage, with nothing
//! written; 3 an I/O or environment failure (an unwritable output, a full disk, no threads).

mod bench;
mod calibrate_cmd;
mod cohort_cmd;
mod compare_cmd;
mod mdd_cmd;
mod meals_cmd;
mod merge_cmd;
mod metrics_cmd;
mod paper_cmd;
mod plot_cmd;
mod report_cmd;
mod run_cmd;
mod safety_cmd;
mod settings_cmd;
pub mod twin_cmd;
mod validate_cmd;

pub use crate::error::Failure;
use crate::error::InputError;
use crate::scenario::spec::World;
use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// What each exit code means (shown by `--help`).
pub const EXIT_CODES: &str = "Exit codes: 0 done; 1 finished, but some patients failed (their rows \
say why); 2 bad input or usage (the message names the file, line and field; nothing is \
written); 3 an I/O or environment failure (an unwritable output, a full disk, no threads).";

#[derive(Parser, Debug)]
#[command(
    name = "trial",
    version,
    about = "In-silico clinical trials of insulin and pramlintide delivery in type 1 diabetes",
    after_help = EXIT_CODES
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run a scenario: every arm for every patient, outcomes as CSV, Parquet and Markdown.
    Run(run_cmd::RunArgs),
    /// Combine the part files of `run --shard` into the tables of one run.
    Merge(merge_cmd::MergeArgs),
    /// Make, import and inspect cohorts of virtual patients.
    #[command(subcommand)]
    Cohort(cohort_cmd::CohortCommand),
    /// Import meal logs (T1DEXI SDTM transport files).
    #[command(subcommand)]
    Meals(meals_cmd::MealsCommand),
    /// Outcome metrics of a CGM file (`minutes,glucose_mg_dl` or a Dexcom Clarity export).
    Metrics(metrics_cmd::MetricsArgs),
    /// Measure simulation cost per patient-day (plant alone and closed loop).
    Bench(bench::BenchArgs),
    /// Fit open constants to declared published cells (anchors); predict the others with bands.
    Calibrate(calibrate_cmd::CalibrateArgs),
    /// Every arm setting: key, values, unit, default, meaning (the README's table).
    Settings(settings_cmd::SettingsArgs),
    /// Paired per-patient comparisons between arms or runs (t-test, Wilcoxon, Bonferroni).
    Compare(compare_cmd::CompareArgs),
    /// A run beside the paper's published table (ours, paper, difference, ordering verdicts).
    Paper(paper_cmd::PaperArgs),
    /// Figures (SVG) from a run made with --traces: one meal under each arm, or glucose profiles.
    Plot(plot_cmd::PlotArgs),
    /// One self-contained HTML page of a run: time in ranges, outcomes, paired differences, AGP.
    Report(report_cmd::ReportArgs),
    /// What each hazard does to each arm against the same arm without hazards (paired).
    Safety(safety_cmd::SafetyArgs),
    /// The clinical validation suite's runs beside the published trials (validation/).
    Validate(validate_cmd::ValidateArgs),
    /// Meal detection: training data, training, evaluation.
    #[command(subcommand)]
    Mdd(mdd_cmd::MddCommand),
    /// A person's own record: read, checked and put on the 5-minute grid (the twin's input).
    #[command(subcommand)]
    Twin(twin_cmd::TwinCommand),
}

/// Parses the arguments, runs the command and returns the exit code.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(a) => run_cmd::run(a),
        Command::Merge(a) => merge_cmd::run(a),
        Command::Cohort(c) => cohort_cmd::run(c),
        Command::Metrics(a) => metrics_cmd::run(a),
        Command::Meals(c) => meals_cmd::run(c),
        Command::Bench(a) => bench::run(a),
        Command::Mdd(c) => mdd_cmd::run(c),
        Command::Calibrate(a) => calibrate_cmd::run(a),
        Command::Settings(a) => settings_cmd::run(a),
        Command::Compare(a) => compare_cmd::run(a),
        Command::Paper(a) => paper_cmd::run(a),
        Command::Plot(a) => plot_cmd::run(a),
        Command::Report(a) => report_cmd::run(a),
        Command::Safety(a) => safety_cmd::run(a),
        Command::Validate(a) => validate_cmd::run(a),
        Command::Twin(c) => twin_cmd::run(c),
    };
    match result {
        Ok(code) => code,
        Err(Failure::Input(e)) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
        Err(Failure::Io(e)) => {
            eprintln!("error: {e:#}");
            ExitCode::from(3)
        }
    }
}

/// The most worker threads `--threads` accepts: far beyond any useful count (each thread
/// needs a stack; 100 000 of them exhaust the machine).
pub(crate) const MAX_THREADS: usize = 1024;

/// `--world NAME`: a world by its scenario-file name.
pub(crate) fn parse_world(name: &str) -> Result<World, String> {
    World::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = World::ALL.iter().map(|w| w.name()).collect();
        format!(
            "unknown world `{name}`; the worlds are {}",
            names.join(", ")
        )
    })
}

/// Checks `--threads N` before anything is done.
pub(crate) fn check_threads(threads: Option<usize>) -> Result<(), InputError> {
    match threads {
        Some(n) if !(1..=MAX_THREADS).contains(&n) => Err(InputError::arg(
            "--threads",
            format!("{n} is outside [1, {MAX_THREADS}]"),
        )),
        _ => Ok(()),
    }
}

/// The worker pool of `--threads N` (default: all cores).
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, Failure> {
    check_threads(threads)?;
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        b = b.num_threads(n);
    }
    b.build()
        .map_err(|e| Failure::Io(anyhow::anyhow!("starting the worker threads: {e}")))
}

/// Makes sure an output file can be written, before any work is done.
pub(crate) fn check_output_file(flag: &str, path: &std::path::Path) -> Result<(), InputError> {
    if !path.exists() && path.symlink_metadata().is_ok() {
        return Err(InputError::arg(
            flag,
            format!("{} is a symbolic link to nothing", path.display()),
        ));
    }
    if path.is_dir() {
        return Err(InputError::arg(
            flag,
            format!("{} is a directory", path.display()),
        ));
    }
    if path.as_os_str().as_encoded_bytes().ends_with(b"/") {
        return Err(InputError::arg(
            flag,
            format!("{} ends with `/`: name a file", path.display()),
        ));
    }
    // The file is replaced by renaming a finished one onto its name: a link would be
    // replaced, not written through, and a device or pipe would become a plain file.
    if let Ok(meta) = path.symlink_metadata() {
        let why = if meta.file_type().is_symlink() {
            Some(
                "is a symbolic link (the output would replace the link, not the file it names): give the file itself",
            )
        } else if !meta.is_file() {
            Some("is not a regular file (a device, pipe or socket): name a file")
        } else if meta.permissions().readonly() {
            Some("is read-only")
        } else {
            None
        };
        if let Some(why) = why {
            return Err(InputError::arg(flag, format!("{} {why}", path.display())));
        }
    }
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty())
        && !parent.is_dir()
    {
        return Err(InputError::arg(
            flag,
            format!("directory {} does not exist", parent.display()),
        ));
    }
    Ok(())
}
