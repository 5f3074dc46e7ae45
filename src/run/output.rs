//! The tables of a run directory, written in one place so that `trial run` and `trial merge`
//! produce the same files from the same results: patients and summary (CSV and Parquet),
//! summary.md, and traces.parquet when traces were kept (streamed: `traces_file`). Each file
//! is written atomically.

use super::traces_file;
use crate::atomic;
use crate::patient_result::PatientResult;
use crate::table::{csv_out, parquet, schema};
use anyhow::Context;
use std::path::Path;

/// Writes the tables for `results` (already sorted) and returns the file names written and
/// the Markdown summary.
pub(crate) fn write_tables(
    out: &Path,
    title: &str,
    results: &[PatientResult],
    traces: bool,
    signal: crate::closed_loop::OutcomeSignal,
) -> anyhow::Result<(Vec<String>, String)> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let patients = schema::Patients(results);
    let summary = schema::summary(results);
    let mut markdown = schema::summary_markdown(title, results, signal);
    if let Some(w) = crate::plausibility::glucose_warning(results) {
        markdown.push_str(&format!("\n**Warning:** {w}.\n"));
    }
    let mut written = Vec::new();
    // The patients table, a row per result, goes straight from the results to its files.
    for (name, parquet_file) in [("patients.csv", false), ("patients.parquet", true)] {
        let p = out.join(name);
        atomic::write_with(&p, |f| {
            let mut w = std::io::BufWriter::new(f);
            if parquet_file {
                parquet::write(&mut w, &patients).map_err(std::io::Error::other)?;
            } else {
                csv_out::write(&mut w, &patients)?;
            }
            std::io::Write::flush(&mut w)
        })
        .with_context(|| format!("writing {}", p.display()))?;
        written.push(name.to_string());
    }
    let mut write = |name: &str, bytes: Vec<u8>| -> anyhow::Result<()> {
        let p = out.join(name);
        atomic::write(&p, &bytes).with_context(|| format!("writing {}", p.display()))?;
        written.push(name.to_string());
        Ok(())
    };
    write("summary.csv", csv_out::to_bytes(&summary))?;
    write(
        "summary.parquet",
        parquet::to_bytes(&summary).context("encoding summary.parquet")?,
    )?;
    write("summary.md", markdown.clone().into_bytes())?;
    if traces {
        let p = out.join("traces.parquet");
        traces_file::write(&p, results).with_context(|| format!("writing {}", p.display()))?;
        written.push("traces.parquet".to_string());
    }
    Ok((written, markdown))
}
