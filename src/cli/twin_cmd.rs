//! `trial twin import RECORD [--out FILE]`: a person's record read, checked and put on the
//! 5-minute grid; `trial twin fit RECORD --weight KG --out DIR`: a UVA/Padova twin fitted to
//! it, its posterior sampled (docs/twin.md).

use super::{Failure, check_output_file};
use crate::error::InputError;
use crate::twin::fit::FitOptions;
use crate::twin::{fit, fit_output, import, population, record};
use anyhow::Context;
use clap::Subcommand;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Subcommand, Debug)]
pub enum TwinCommand {
    /// Read a record (`time,cgm_mg_dl|cgm_mmol_l[,carbs_g][,bolus_u][,basal_u_per_h]`), say
    /// what it holds (span, units, gaps, duplicates, UTC offsets), and with --out write it on
    /// the 5-minute grid.
    Import {
        /// The record (docs/twin.md, "The record").
        record: PathBuf,
        /// Where the record on the 5-minute grid goes (CSV).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Fit a UVA/Padova twin to a record (it must give basal_u_per_h): MAP, then an ensemble
    /// MCMC; writes the draws as a cohort `trial run --cohort` takes, the MAP twin, the
    /// draws' parameters, the record beside the twin's band, and fit.md.
    Fit {
        /// The record (docs/twin.md, "The record").
        record: PathBuf,
        /// The person's weight, kg.
        #[arg(long = "weight")]
        weight_kg: f64,
        /// The model of the twin (only uva_padova is built).
        #[arg(long, default_value = "uva_padova")]
        model: String,
        /// A UVA/Padova cohort for the base patient and the prior (default: the 30 patients
        /// simglucose ships, built in).
        #[arg(long)]
        population: Option<PathBuf>,
        /// The base patient's id (default: the population's patient nearest in weight).
        #[arg(long)]
        base: Option<String>,
        /// Posterior draws kept (the twin cohort's patients).
        #[arg(long, default_value_t = FitOptions::DEFAULT_DRAWS)]
        draws: usize,
        #[arg(long, default_value_t = FitOptions::DEFAULT_WALKERS)]
        walkers: usize,
        #[arg(long, default_value_t = FitOptions::DEFAULT_BURN_IN)]
        burn_in: usize,
        /// Iterations kept after the burn-in.
        #[arg(long, default_value_t = FitOptions::DEFAULT_ITERATIONS)]
        iterations: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Threads (default: every core).
        #[arg(long)]
        threads: Option<usize>,
        /// The directory the fit goes to.
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn run(cmd: TwinCommand) -> Result<ExitCode, Failure> {
    match cmd {
        TwinCommand::Import { record: path, out } => {
            if let Some(out) = &out {
                check_output_file("--out", out)?;
                crate::output_guard::refuse_overwriting_inputs(
                    "--out",
                    [path.as_path()],
                    std::slice::from_ref(out),
                )?;
            }
            let r = record::read(&path)?;
            for line in import::summary(&r) {
                println!("{line}");
            }
            if let Some(out) = &out {
                crate::atomic::write(out, import::to_csv(&r).as_bytes())
                    .with_context(|| format!("writing {}", out.display()))?;
                println!("wrote {}", out.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        TwinCommand::Fit {
            record: path,
            weight_kg,
            model,
            population: population_file,
            base,
            draws,
            walkers,
            burn_in,
            iterations,
            seed,
            threads,
            out,
        } => {
            if model != "uva_padova" {
                return Err(InputError::arg(
                    "--model",
                    format!("`{model}`: only uva_padova twins are built (an OHSU twin is not yet)"),
                )
                .into());
            }
            if !(weight_kg.is_finite() && (10.0..=300.0).contains(&weight_kg)) {
                return Err(InputError::arg(
                    "--weight",
                    format!("{weight_kg} kg: a weight is 10-300 kg"),
                )
                .into());
            }
            if walkers < 8 || walkers % 2 == 1 {
                return Err(InputError::arg("--walkers", "an even number, at least 8").into());
            }
            if iterations < 20 || draws == 0 || draws > walkers * iterations {
                return Err(InputError::arg(
                    "--draws",
                    format!(
                        "at least 1 and at most walkers x iterations ({}); --iterations at least 20",
                        walkers * iterations
                    ),
                )
                .into());
            }
            crate::run::out_lock::check_out_dir("--out", &out)?;
            let r = record::read(&path)?;
            let cohort = match &population_file {
                Some(p) => crate::cohort::load(p)?,
                None => population::shipped()?,
            };
            let pop_path = population_file
                .clone()
                .unwrap_or_else(|| PathBuf::from(population::SHIPPED));
            let pop = population::params(&cohort, &pop_path)?;
            let (base_id, base_params) = population::base(&pop, base.as_deref(), weight_kg)?;
            let prior = population::Prior::of(&pop, &pop_path)?;
            let options = FitOptions {
                weight_kg,
                draws,
                walkers,
                burn_in,
                iterations,
                seed,
            };
            let pool = super::thread_pool(threads)?;
            // The files are written into a staging directory beside --out (made now, so an
            // --out that cannot be written is refused before the fit), then moved in together.
            let staging = fit_output::Staging::new(&out)
                .with_context(|| format!("preparing {}", out.display()))?;
            let started = std::time::Instant::now();
            let f = pool
                .install(|| fit::fit(&r, base_id, base_params, prior, &options))
                .map_err(|(field, why)| InputError::new(&path, field, why))?;
            let total_s = started.elapsed().as_secs_f64();
            let written = fit_output::write(staging.dir(), &f, &r, &options)
                .and_then(|w| staging.commit(&w).map(|()| w))
                .with_context(|| format!("writing {}", out.display()))?;
            println!(
                "twin of {} (base {}): MAP {}; {} draws; {:.1} s",
                path.display(),
                f.base_id,
                fit_output::summary(&f),
                f.draws.len(),
                total_s
            );
            println!("wrote {} in {}", written.join(", "), out.display());
            Ok(ExitCode::SUCCESS)
        }
    }
}
