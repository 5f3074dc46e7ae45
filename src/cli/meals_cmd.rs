//! `trial meals t1dexi`: a meal CSV for a cohort from T1DEXI's SDTM transport files.

use super::{Failure, check_output_file};
use crate::atomic;
use crate::cohort;
use crate::meals::t1dexi;
use anyhow::Context;
use clap::Subcommand;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Subcommand, Debug)]
pub enum MealsCommand {
    /// Convert T1DEXI meal logs (SAS transport v5 .xpt) into a meal CSV for a cohort: FAMLPI
    /// or FAMLPM rows with FATESTCD = DCARBT and FACAT = CONSUMED, kinds from ML.
    T1dexi {
        /// The FA dataset: FAMLPI.xpt (per food item) or FAMLPM.xpt (per meal).
        #[arg(long)]
        fa: PathBuf,
        /// The ML dataset (meal categories); without it every event is a meal.
        #[arg(long)]
        ml: Option<PathBuf>,
        /// The cohort whose patients receive the subjects' meals (sorted ids, in order).
        #[arg(long)]
        cohort: PathBuf,
        /// Which subject feeds which patient instead: a CSV `usubjid,patient_id` naming
        /// every patient of the cohort once.
        #[arg(long)]
        map: Option<PathBuf>,
        /// Output meal CSV (patient_id,minutes,carbs_g,kind).
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn run(cmd: MealsCommand) -> Result<ExitCode, Failure> {
    match cmd {
        MealsCommand::T1dexi {
            fa,
            ml,
            cohort,
            map,
            out,
        } => {
            check_output_file("--out", &out)?;
            let patients = cohort::load(&cohort)?;
            let ids: Vec<String> = patients.iter().map(|p| p.id.clone()).collect();
            let map = match &map {
                Some(path) => Some((path.as_path(), t1dexi::read_map(path, &ids)?)),
                None => None,
            };
            let imported =
                t1dexi::import(&fa, ml.as_deref(), &ids, map.as_ref().map(|(p, m)| (*p, m)))?;
            atomic::write(&out, t1dexi::to_csv(&imported).as_bytes())
                .with_context(|| format!("writing {}", out.display()))?;
            let c = &imported.counts;
            println!(
                "{} eating events for {} patients from {} carbohydrate rows; dropped: {} \
                 without a time of day, {} of 0 g, {} over 500 g, {} rescue; {} events had \
                 no ML row (kept as meals); {} subjects unused; wrote {}",
                c.events,
                imported.events.len(),
                c.carb_rows,
                c.no_time,
                c.zero,
                c.over_limit,
                c.rescue,
                c.without_ml,
                c.subjects_unused,
                out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}
