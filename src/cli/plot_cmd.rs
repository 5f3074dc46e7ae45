//! `trial plot RUN --figure meal|profile|agp|tir-bars|forest|bands --out FILE.svg
//! [--numbers FILE.csv] [--arms A,B] [--patient ID --meal-min M]`: one figure as an SVG file,
//! and with `--numbers` the numbers it draws as CSV (every digit; the same table the report
//! shows under the figure).

use super::{Failure, check_output_file};
use crate::atomic;
use crate::error::InputError;
use crate::report::{self, figure::Figure as Drawn, plot};
use crate::run::trace_reader::{self, ArmTrace, Traces};
use anyhow::Context;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq)]
pub enum Figure {
    /// One patient's meal under each arm: CGM, insulin, pramlintide, detector boluses.
    Meal,
    /// CGM by time of day over every patient-day, arms overlaid: median, 25-75% and 5-95%.
    Profile,
    /// The ambulatory glucose profile of each arm, one panel per arm. RUN may also be a CGM
    /// record (`minutes,glucose_mg_dl` CSV or a Dexcom Clarity export, as `trial metrics`
    /// reads).
    Agp,
    /// The consensus time-in-ranges bar of each arm (from summary.parquet).
    TirBars,
    /// Paired differences in TIR of each arm against the first, with 95% CIs.
    Forest,
    /// A calibration's bands against the published cells: RUN is the calibration's output
    /// directory (its predictions.csv).
    Bands,
}

impl Figure {
    fn needs_traces(self) -> bool {
        matches!(self, Figure::Meal | Figure::Profile | Figure::Agp)
    }
}

#[derive(clap::Args, Debug)]
pub struct PlotArgs {
    /// A run directory (made with --traces for meal, profile and agp); for bands, a
    /// calibration's output directory.
    pub run: PathBuf,
    /// Which figure.
    #[arg(long, value_enum)]
    pub figure: Figure,
    /// meal, profile, agp: arms to draw, in this order (default: all).
    #[arg(long, value_delimiter = ',')]
    pub arms: Option<Vec<String>>,
    /// meal: the patient.
    #[arg(long)]
    pub patient: Option<String>,
    /// meal: minute of the meal (from the simulation start; default: the patient's first
    /// meal an hour or more into the run).
    #[arg(long)]
    pub meal_min: Option<f64>,
    /// The SVG file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the figure's numbers to this CSV file.
    #[arg(long, value_name = "FILE.csv")]
    pub numbers: Option<PathBuf>,
}

pub fn run(args: PlotArgs) -> Result<ExitCode, Failure> {
    check_output_file("--out", &args.out)?;
    if let Some(n) = &args.numbers {
        check_output_file("--numbers", n)?;
    }
    let outputs: Vec<PathBuf> = std::iter::once(args.out.clone())
        .chain(args.numbers.clone())
        .collect();
    if let Some(n) = &args.numbers
        && crate::output_guard::same_destination(&args.out, n)
    {
        return Err(InputError::arg(
            "--numbers",
            format!(
                "{} is also --out: give the figure and its numbers two files",
                n.display()
            ),
        )
        .into());
    }
    crate::output_guard::refuse_overwriting_dir_files("--out", &[args.run.as_path()], &outputs)?;
    if args.arms.is_some() && !args.figure.needs_traces() {
        return Err(InputError::arg(
            "--arms",
            "only the trace figures (meal, profile, agp) take --arms",
        )
        .into());
    }
    let drawn = match args.figure {
        Figure::TirBars => report::tir_bars(&args.run)?,
        Figure::Forest => report::forest::figure(&[args.run.as_path()])?,
        Figure::Bands => report::bands::figure(&args.run, 0)?,
        Figure::Meal | Figure::Profile | Figure::Agp => {
            let arms = args.arms.as_deref();
            let traces = chosen_arms(traces_of(&args.run, args.figure, arms)?, arms)?;
            trace_figure(&args, &traces)?
        }
    };
    atomic::write(&args.out, drawn.svg.as_bytes())
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!("{}", args.out.display());
    if let Some(n) = &args.numbers {
        atomic::write(n, &drawn.numbers_csv())
            .with_context(|| format!("writing {}", n.display()))?;
        println!("{}", n.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// A run's traces (of the arms `arms` names, or every arm), or (agp, profile) a CGM record
/// as one arm named after the file.
fn traces_of(path: &Path, figure: Figure, arms: Option<&[String]>) -> Result<Traces, InputError> {
    if !path.is_file() || figure == Figure::Meal {
        let wanted = |arm: &str| arms.is_none_or(|names| names.iter().any(|n| n == arm));
        return trace_reader::TraceFile::open(path)?.collect(&trace_reader::all_columns(), &wanted);
    }
    let record = crate::metrics::cgm_file::read(path)?;
    let step = crate::metrics::cgm_file::SAMPLE_MIN;
    let trace = ArmTrace {
        minutes: (0..record.samples.len())
            .map(|k| record.start_min + step * k as f64)
            .collect(),
        cgm: record
            .samples
            .iter()
            .map(|g| g.unwrap_or(f64::NAN))
            .collect(),
        ..ArmTrace::default()
    };
    let name = path
        .file_stem()
        .map_or("record".into(), |s| s.to_string_lossy().to_string());
    Ok(vec![(name.clone(), BTreeMap::from([(name, trace)]))])
}

fn chosen_arms(traces: Traces, arms: Option<&[String]>) -> Result<Traces, InputError> {
    let Some(arms) = arms else {
        return Ok(traces);
    };
    if let Some(a) = arms.iter().find(|a| !traces.iter().any(|(t, _)| t == *a)) {
        return Err(InputError::arg(
            "--arms",
            format!("the run has no arm `{a}`"),
        ));
    }
    Ok(arms
        .iter()
        .map(|a| {
            traces
                .iter()
                .find(|(t, _)| t == a)
                .cloned()
                .expect("checked")
        })
        .collect())
}

fn trace_figure(args: &PlotArgs, traces: &Traces) -> Result<Drawn, InputError> {
    Ok(match args.figure {
        Figure::Profile => {
            let mut f = Drawn::new(
                "fig-profile",
                plot::profile_figure(traces),
                "CGM by time of day, arms overlaid",
            );
            f.take_numbers_of(report::agp_figures(traces));
            f
        }
        Figure::Agp => Drawn::stacked(
            "fig-agp",
            "Ambulatory glucose profile of each arm",
            report::agp_figures(traces),
            report::agp::WIDTH,
            report::agp::HEIGHT,
        ),
        _ => {
            let patient = args
                .patient
                .as_deref()
                .ok_or_else(|| InputError::arg("--patient", "the meal figure needs a patient"))?;
            let minute = match args.meal_min {
                Some(m) => m,
                None => report::meal::default_meal(traces, &[patient.to_string()])
                    .ok_or_else(|| {
                        InputError::arg(
                            "--patient",
                            format!("no arm has a meal of patient `{patient}` an hour or more into the run"),
                        )
                    })?
                    .1,
            };
            report::meal::figure(traces, patient, minute)?
        }
    })
}
