//! `trial twin import RECORD [--out FILE]`: a person's record read, checked and put on the
//! 5-minute grid (docs/twin.md).

use super::{Failure, check_output_file};
use crate::twin::{import, record};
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
    }
}
