//! `trial safety RUN`: what each hazard does to each arm, patient by patient, against the same
//! arm without hazards (docs/hazards.md, "The safety table"). The run must come from a
//! scenario with `[safety]` (so that arm `A+H` has its baseline `A`) and `--traces`.
//!
//! Every measure is on plasma glucose, whatever the run's outcome signal: a sensor hazard
//! changes the CGM, and safety is what happens to the body. Per patient:
//! - `pct_below_54`, `pct_below_70`: % of the run's periods;
//! - `severe_events`: episodes below 54 mg/dL lasting 15 minutes or more;
//! - `lowest_mg_dl`: the lowest glucose;
//! - `recovery_min`: after each occurrence of the hazard ends, the minutes until glucose is in
//!   70-180 mg/dL (0 when it is already), averaged over the occurrences that recover before
//!   the run ends (none for a hazard spanning the run); the baseline's is measured from the
//!   same moments;
//! - `rescues`: rescue treatments taken.
//!
//! Each row gives the mean with and without the hazard, the mean paired difference and its
//! 95% CI (t), over the patients that succeeded in both arms.

use crate::compare::paired;
use crate::error::InputError;
use crate::metrics::columns::{BELOW_54, BELOW_70, OUTCOME_COLUMNS};
use crate::run::trace_reader::{ArmTrace, TraceFile};
use crate::scenario::hazards::ALL_HAZARDS;
use crate::table::{ColumnData, Table, markdown};
use crate::units::CONTROL_PERIOD_MIN;
use std::fmt::Write;
use std::path::Path;

/// The measures, in table order, with their labels (the two outcome columns' are their short
/// labels, [`crate::metrics::columns`]).
pub(crate) const MEASURES: [(&str, &str); 6] = [
    (BELOW_54, OUTCOME_COLUMNS[0].short),
    (BELOW_70, OUTCOME_COLUMNS[1].short),
    ("severe_events", "severe events (< 54 for 15 min)"),
    ("lowest_mg_dl", "lowest, mg/dL"),
    ("recovery_min", "recovery into 70-180, min"),
    ("rescues", "rescues"),
];

/// Periods below 54 mg/dL that make a severe event (15 minutes).
const SEVERE_PERIODS: usize = (15 / CONTROL_PERIOD_MIN) as usize;

/// Is hazard `name` (or, for [`ALL_HAZARDS`], any) in effect under `label`?
fn in_effect(label: &str, name: &str) -> bool {
    !label.is_empty() && (name == ALL_HAZARDS || label.split('+').any(|n| n == name))
}

/// The first period after each occurrence of `name` in `t`.
fn occurrence_ends(t: &ArmTrace, name: &str) -> Vec<usize> {
    (1..t.hazard.len())
        .filter(|&k| in_effect(&t.hazard[k - 1], name) && !in_effect(&t.hazard[k], name))
        .collect()
}

/// The measures of one patient's trace; recovery from the periods `ends`.
fn measures(t: &ArmTrace, ends: &[usize]) -> [f64; 6] {
    let g = &t.plasma;
    let n = g.len() as f64;
    let pct = |limit: f64| 100.0 * g.iter().filter(|&&v| v < limit).count() as f64 / n;
    let mut severe = 0;
    let mut run = 0;
    for &v in g {
        run = if v < 54.0 { run + 1 } else { 0 };
        if run == SEVERE_PERIODS {
            severe += 1;
        }
    }
    let recoveries: Vec<f64> = ends
        .iter()
        .filter_map(|&e| {
            (e..g.len())
                .find(|&k| (70.0..=180.0).contains(&g[k]))
                .map(|k| ((k - e) as u32 * CONTROL_PERIOD_MIN) as f64)
        })
        .collect();
    [
        pct(54.0),
        pct(70.0),
        f64::from(severe),
        g.iter().copied().fold(f64::INFINITY, f64::min),
        if recoveries.is_empty() {
            f64::NAN
        } else {
            crate::stats::mean(&recoveries)
        },
        t.rescue_g.iter().filter(|&&r| r > 0.0).count() as f64,
    ]
}

/// One row: an arm, a hazard, a measure.
struct Row {
    arm: String,
    hazard: String,
    measure: &'static str,
    with: Vec<f64>,
    without: Vec<f64>,
    /// The paired differences over the patients with both values.
    diff: paired::Paired,
}

/// The safety table of the run in `run`, and its Markdown.
pub fn table(run: &Path) -> Result<(Table, String), InputError> {
    let record = crate::run::record::RunRecord::load(run)?;
    if !crate::run::trace_reader::has_traces(run) {
        return Err(InputError::new(
            &run.join("traces.parquet"),
            "(file)",
            "trial safety measures traces: run the scenario with --traces",
        ));
    }
    // The measures need plasma glucose and the rescues, and in a hazard arm the hazards in
    // effect. The baseline arms' traces are read first and held (without the hazard column:
    // a baseline has none); then each hazard arm's trace is measured against its baseline as
    // it is read, and dropped: memory is the baselines and one trace.
    const COLUMNS: [&str; 3] = ["plasma_glucose_mg_dl", "hazard", "rescue_g"];
    let file = TraceFile::open(run)?;
    let baselines: Vec<&str> = record
        .hazard_arms
        .iter()
        .map(|h| h.baseline.as_str())
        .collect();
    let baseline_columns = ["plasma_glucose_mg_dl", "rescue_g"];
    let held = file.collect(&baseline_columns, &|arm| baselines.contains(&arm))?;
    let baseline = |arm: &str| held.iter().find(|(a, _)| a == arm).map(|(_, t)| t);
    // Per hazard arm (run.json's order) and measure: the values with and without.
    type Pairs = Vec<(Vec<f64>, Vec<f64>)>;
    let mut per_arm: Vec<Pairs> =
        vec![vec![(vec![], vec![]); MEASURES.len()]; record.hazard_arms.len()];
    let mut seen = vec![false; record.hazard_arms.len()];
    let hazard_arms: Vec<&str> = record.hazard_arms.iter().map(|h| h.arm.as_str()).collect();
    file.each(
        &COLUMNS,
        &|arm| hazard_arms.contains(&arm),
        &mut |arm, pid, t| {
            for (i, h) in record
                .hazard_arms
                .iter()
                .enumerate()
                .filter(|(_, h)| h.arm == arm)
            {
                seen[i] = true;
                let Some(b) = baseline(&h.baseline).and_then(|by_patient| by_patient.get(pid))
                else {
                    continue;
                };
                let ends = occurrence_ends(&t, &h.hazard);
                let (with, without) = (measures(&t, &ends), measures(b, &ends));
                for (m, slot) in per_arm[i].iter_mut().enumerate() {
                    slot.0.push(with[m]);
                    slot.1.push(without[m]);
                }
            }
            Ok(())
        },
    )?;
    let mut rows: Vec<Row> = Vec::new();
    for ((h, per_measure), seen) in record.hazard_arms.iter().zip(per_arm).zip(seen) {
        let base = h.baseline.as_str();
        if !seen || baseline(base).is_none() {
            return Err(InputError::new(
                file.path(),
                "arm",
                format!(
                    "run.json names hazard arm `{}` and its baseline `{base}`, but the traces \
                     lack one of them",
                    h.arm
                ),
            ));
        }
        for ((measure, _), (with, without)) in MEASURES.iter().zip(per_measure) {
            let diff = differences(&with, &without);
            rows.push(Row {
                arm: base.to_string(),
                hazard: h.hazard.clone(),
                measure,
                with,
                without,
                diff,
            });
        }
    }
    if rows.is_empty() {
        return Err(InputError::new(
            &run.join("run.json"),
            "hazard_arms",
            "no hazard arm (`A+hazard`) in the run: run a scenario with [[hazards]] and [safety] \
             design = \"each\" or \"together\" (docs/hazards.md); a run made before run.json \
             recorded its hazard arms needs running again",
        ));
    }
    Ok((to_table(&rows), to_markdown(run, &rows)))
}

/// The mean of the finite values.
fn finite_mean(xs: &[f64]) -> f64 {
    let f: Vec<f64> = xs.iter().copied().filter(|v| v.is_finite()).collect();
    if f.is_empty() {
        f64::NAN
    } else {
        crate::stats::mean(&f)
    }
}

/// The paired differences over patients with both values.
fn differences(with: &[f64], without: &[f64]) -> paired::Paired {
    let d: Vec<f64> = with
        .iter()
        .zip(without)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| a - b)
        .collect();
    paired::paired(&d)
}

fn to_table(rows: &[Row]) -> Table {
    let mut t = Table::default();
    let text = |f: &dyn Fn(&Row) -> String| ColumnData::Text(rows.iter().map(f).collect());
    let num = |f: &dyn Fn(&Row) -> f64| {
        ColumnData::Float(
            rows.iter()
                .map(|r| Some(f(r)).filter(|v| v.is_finite()))
                .collect(),
        )
    };
    t.push("arm", text(&|r| r.arm.clone()));
    t.push("hazard", text(&|r| r.hazard.clone()));
    t.push("measure", text(&|r| r.measure.to_string()));
    t.push(
        "patients",
        ColumnData::Int(rows.iter().map(|r| r.diff.n as i64).collect()),
    );
    t.push("with_hazard", num(&|r| finite_mean(&r.with)));
    t.push("without", num(&|r| finite_mean(&r.without)));
    t.push("mean_diff", num(&|r| r.diff.mean_diff));
    t.push("ci95_low", num(&|r| r.diff.ci95.0));
    t.push("ci95_high", num(&|r| r.diff.ci95.1));
    t
}

fn to_markdown(run: &Path, rows: &[Row]) -> String {
    let mut header = vec!["arm".to_string(), "hazard".to_string()];
    header.extend(MEASURES.iter().map(|(_, label)| label.to_string()));
    let mut table_rows = Vec::new();
    for chunk in rows.chunks(MEASURES.len()) {
        let mut r = vec![chunk[0].arm.clone(), format!("`{}`", chunk[0].hazard)];
        for row in chunk {
            let p = &row.diff;
            r.push(if p.n == 0 {
                "-".into()
            } else {
                format!(
                    "{:.2} ({:+.2} [{:.2}, {:.2}])",
                    finite_mean(&row.with),
                    p.mean_diff,
                    p.ci95.0,
                    p.ci95.1
                )
            });
        }
        table_rows.push(r);
    }
    let mut md = String::new();
    let _ = write!(
        md,
        "# Safety: {}\n\nEach cell: the mean with the hazard, then (the mean paired difference \
         against the same arm without hazards [95% CI]), over the patients of both arms. On \
         plasma glucose; severe events are episodes < 54 mg/dL of 15 minutes or more; recovery \
         is the time from a hazard's end to 70-180 mg/dL (docs/hazards.md).\n\n{}",
        run.display(),
        markdown::table(&header, &table_rows)
    );
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace(plasma: &[f64], hazard: &[&str]) -> ArmTrace {
        ArmTrace {
            plasma: plasma.to_vec(),
            rescue_g: vec![0.0; plasma.len()],
            hazard: hazard.iter().map(|h| h.to_string()).collect(),
            ..ArmTrace::default()
        }
    }

    #[test]
    fn severe_events_lows_and_recovery_are_counted_as_defined() {
        let g = [100.0, 50.0, 50.0, 50.0, 60.0, 50.0, 50.0, 65.0, 72.0, 100.0];
        let h = ["", "a", "a", "a+b", "a", "", "", "", "", ""];
        let t = trace(&g, &h);
        assert_eq!(occurrence_ends(&t, "a"), vec![5]);
        assert_eq!(occurrence_ends(&t, "b"), vec![4]);
        assert_eq!(occurrence_ends(&t, ALL_HAZARDS), vec![5]);
        let m = measures(&t, &[5]);
        // One run of 3 periods < 54 (the second run has 2).
        assert_eq!(m[2], 1.0);
        assert_eq!(m[0], 50.0);
        assert_eq!(m[1], 70.0);
        assert_eq!(m[3], 50.0);
        // From period 5, glucose enters 70-180 at period 8: 15 minutes.
        assert_eq!(m[4], 15.0);
        // An occurrence that never recovers counts for nothing.
        assert!(measures(&trace(&[100.0, 50.0], &["a", ""]), &[1])[4].is_nan());
    }
}
