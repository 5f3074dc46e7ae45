//! `trial cohort generate | import | show`.

use super::{Failure, check_output_file};
use crate::cohort::{self, generate, import, summary};
use crate::error::InputError;
use anyhow::Context;
use clap::Subcommand;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Subcommand, Debug)]
pub enum CohortCommand {
    /// Draw a population with the published OHSU generator (Resalat 2019).
    Generate {
        /// Patients to keep.
        #[arg(long, default_value_t = 99)]
        n: usize,
        /// Generator seed.
        #[arg(long, default_value_t = 2019)]
        seed: u64,
        /// Output cohort CSV.
        #[arg(long)]
        out: PathBuf,
    },
    /// Convert the authors' population (.mat v5 or their CSV), or simglucose's UVA/Padova
    /// patients (vpatient_params.csv with --quest Quest.csv), to a cohort CSV.
    Import {
        /// The population file.
        file: PathBuf,
        /// simglucose's Quest.csv (CR, CF, TDI): FILE is then its vpatient_params.csv (ids are
        /// simglucose's names).
        #[arg(long, value_name = "CSV", conflicts_with = "id_prefix")]
        quest: Option<PathBuf>,
        /// Output cohort CSV.
        #[arg(long)]
        out: PathBuf,
        /// Patient ids are this prefix plus a 3-digit index.
        #[arg(long, default_value = "vpp")]
        id_prefix: String,
    },
    /// Print a per-column summary of a cohort CSV.
    Show {
        /// A cohort CSV.
        file: PathBuf,
    },
}

pub fn run(cmd: CohortCommand) -> Result<ExitCode, Failure> {
    match cmd {
        CohortCommand::Generate { n, seed, out } => {
            if n == 0 {
                return Err(InputError::arg("--n", "must be at least 1").into());
            }
            check_output_file("--out", &out)?;
            let g = generate::generate(n, seed).map_err(|e| Failure::Io(anyhow::anyhow!(e)))?;
            cohort::write_csv(&g.patients, &out)
                .with_context(|| format!("writing {}", out.display()))?;
            eprintln!(
                "scale Sc = {}; {} candidates drawn, {} kept; rejected: {:?}",
                g.scale,
                g.candidates,
                g.patients.len(),
                g.rejections
            );
            let theory = generate::theoretical_moments(g.scale);
            let cols = summary::columns(&g.patients);
            for (k, name) in ["sf1", "sf2", "sf3", "weight"].iter().enumerate() {
                let d = crate::stats::describe(&cols[[1, 2, 3, 0][k]].1);
                eprintln!(
                    "{name}: mean {:.4e} sd {:.4e} (generator before pruning: mean {:.4e} sd {:.4e})",
                    d.mean, d.sd, theory[k].0, theory[k].1
                );
            }
            println!("{}", out.display());
            Ok(ExitCode::SUCCESS)
        }
        CohortCommand::Import {
            file,
            quest,
            out,
            id_prefix,
        } => {
            check_output_file("--out", &out)?;
            for input in std::iter::once(&file).chain(&quest) {
                if same_file(input, &out) {
                    return Err(InputError::arg(
                        "--out",
                        format!(
                            "{} is an input of this import: write elsewhere",
                            out.display()
                        ),
                    )
                    .into());
                }
            }
            let patients = match &quest {
                Some(q) => cohort::uva_padova::import_simglucose(&file, q)?,
                None => import::import(&file, &id_prefix)?,
            };
            cohort::write_csv(&patients, &out)
                .with_context(|| format!("writing {}", out.display()))?;
            eprintln!(
                "imported {} patients from {}",
                patients.len(),
                file.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        CohortCommand::Show { file } => {
            let patients = cohort::load(&file)?;
            print!("{}", summary::render(&patients));
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// Do two paths name one existing file (after resolving links and `..`)?
fn same_file(a: &std::path::Path, b: &std::path::Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}
