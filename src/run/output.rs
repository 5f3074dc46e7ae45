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
    let patients = schema::patients(results);
    let summary = schema::summary(results);
    let mut markdown = schema::summary_markdown(title, results, signal);
    if let Some(w) = crate::plausibility::glucose_warning(results) {
        markdown.push_str(&format!("\n**Warning:** {w}.\n"));
    }
    let mut written = Vec::new();
    let mut write = |name: &str, bytes: Vec<u8>| -> anyhow::Result<()> {
        let p = out.join(name);
        atomic::write(&p, &bytes).with_context(|| format!("writing {}", p.display()))?;
        written.push(name.to_string());
        Ok(())
    };
    write("patients.csv", csv_out::to_bytes(&patients))?;
    write(
        "patients.parquet",
        parquet::to_bytes(&patients).context("encoding patients.parquet")?,
    )?;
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
