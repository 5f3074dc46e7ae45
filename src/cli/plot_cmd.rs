//! `trial plot RUN --figure meal|profile [--arms A,B] [--patient ID --meal-min M] --out FILE.svg`.

use super::{Failure, check_output_file};
use crate::atomic;
use crate::error::InputError;
use crate::plot;
use anyhow::Context;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum Figure {
    /// One patient's meal under each arm: CGM, insulin, pramlintide, detector boluses.
    Meal,
    /// CGM by time of day over every patient-day: median, 25-75% and 5-95%.
    Profile,
}

#[derive(clap::Args, Debug)]
pub struct PlotArgs {
    /// A run directory made with --traces.
    pub run: PathBuf,
    /// Which figure.
    #[arg(long, value_enum)]
    pub figure: Figure,
    /// Arms to draw, in this order (default: all).
    #[arg(long, value_delimiter = ',')]
    pub arms: Option<Vec<String>>,
    /// meal: the patient.
    #[arg(long)]
    pub patient: Option<String>,
    /// meal: minute of the meal (from the simulation start).
    #[arg(long)]
    pub meal_min: Option<f64>,
    /// The SVG file to write.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: PlotArgs) -> Result<ExitCode, Failure> {
    check_output_file("--out", &args.out)?;
    let mut traces = plot::read_traces(&args.run)?;
    if let Some(arms) = &args.arms {
        if let Some(a) = arms.iter().find(|a| !traces.iter().any(|(t, _)| t == *a)) {
            return Err(InputError::arg("--arms", format!("the run has no arm `{a}`")).into());
        }
        traces = arms
            .iter()
            .map(|a| {
                traces
                    .iter()
                    .find(|(t, _)| t == a)
                    .cloned()
                    .expect("checked")
            })
            .collect();
    }
    let svg = match args.figure {
        Figure::Profile => plot::profile_figure(&traces),
        Figure::Meal => {
            let patient = args
                .patient
                .as_deref()
                .ok_or_else(|| InputError::arg("--patient", "the meal figure needs a patient"))?;
            let minute = args.meal_min.ok_or_else(|| {
                InputError::arg("--meal-min", "the meal figure needs the meal's minute")
            })?;
            plot::meal_figure(&traces, patient, minute)?
        }
    };
    atomic::write(&args.out, svg.as_bytes())
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!("{}", args.out.display());
    Ok(ExitCode::SUCCESS)
}
