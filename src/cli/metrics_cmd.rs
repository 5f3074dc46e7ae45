//! `trial metrics CGM.csv [--json]`: the outcome columns of any CGM record.

use super::Failure;
use crate::metrics::{self, COLUMNS, cgm_file};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct MetricsArgs {
    /// `minutes,glucose_mg_dl` CSV or a Dexcom Clarity export.
    pub file: PathBuf,
    /// Print one JSON object keyed by column name (null where a column does not apply).
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: MetricsArgs) -> Result<ExitCode, Failure> {
    let record = cgm_file::read(&args.file)?;
    let outcome = metrics::from_cgm(&record.samples, cgm_file::SAMPLE_MIN);
    if args.json {
        let mut map = serde_json::Map::new();
        for (name, v) in COLUMNS.iter().zip(outcome.values) {
            map.insert(
                name.to_string(),
                v.map_or(serde_json::Value::Null, serde_json::Value::from),
            );
        }
        map.insert("n_readings".into(), record.readings.into());
        map.insert(
            "n_samples".into(),
            record.samples.iter().flatten().count().into(),
        );
        map.insert(
            "n_missing".into(),
            record.samples.iter().filter(|s| s.is_none()).count().into(),
        );
        println!("{}", serde_json::Value::Object(map));
    } else {
        println!(
            "{}: {} readings on {} 5-min samples ({} missing)",
            args.file.display(),
            record.readings,
            record.samples.len(),
            record.samples.iter().filter(|s| s.is_none()).count()
        );
        for (name, v) in COLUMNS.iter().zip(outcome.values) {
            match v {
                Some(x) => println!("{name:<26} {x:.4}"),
                None => println!("{name:<26} -"),
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}
