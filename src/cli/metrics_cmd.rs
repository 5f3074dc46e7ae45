//! `trial metrics CGM.csv [--json]`: the outcome columns of any CGM record.

use super::Failure;
use crate::metrics::{self, COLUMNS, cgm_file};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct MetricsArgs {
    /// `minutes,glucose_mg_dl` CSV or a Dexcom Clarity export.
    pub file: PathBuf,
    /// Print one JSON object: the glucose columns in table order, then the counts.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: MetricsArgs) -> Result<ExitCode, Failure> {
    let record = cgm_file::read(&args.file)?;
    let outcome = metrics::from_cgm(&record.samples, cgm_file::SAMPLE_MIN);
    // A CGM record carries no doses: only the glucose columns apply.
    let glucose = COLUMNS
        .iter()
        .zip(outcome.values)
        .take(metrics::GLUCOSE_COLUMNS);
    if args.json {
        // Written by hand so that the keys keep the table's column order.
        let mut fields: Vec<String> = glucose
            .map(|(name, v)| {
                let v = v.map_or(serde_json::Value::Null, serde_json::Value::from);
                format!("{}:{v}", serde_json::Value::from(*name))
            })
            .collect();
        fields.push(format!("\"n_readings\":{}", record.readings));
        fields.push(format!(
            "\"n_samples\":{}",
            record.samples.iter().flatten().count()
        ));
        fields.push(format!(
            "\"n_missing\":{}",
            record.samples.iter().filter(|s| s.is_none()).count()
        ));
        println!("{{{}}}", fields.join(","));
    } else {
        println!(
            "{}: {} readings on {} 5-min samples ({} missing)",
            args.file.display(),
            record.readings,
            record.samples.len(),
            record.samples.iter().filter(|s| s.is_none()).count()
        );
        for (name, v) in glucose {
            match v {
                Some(x) => println!("{name:<26} {x:.4}"),
                None => println!("{name:<26} -"),
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}
