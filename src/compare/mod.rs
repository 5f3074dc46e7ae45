//! `trial compare`: paired per-patient differences between arms (same patients, same meals)
//! of one run, or between the same arms of two runs (paired by patient id and arm name), read
//! from `patients.parquet`. Per comparison and metric: n, the two means, the mean difference
//! with its 95% t interval, paired t-test and Wilcoxon signed-rank p-values, and both
//! Bonferroni-corrected over every comparison x metric reported.

pub mod paired;

use crate::error::InputError;
use crate::metrics::COLUMNS;
use crate::metrics::columns;
use crate::table::parquet::ParquetFile;
use crate::table::{ColumnData, Table, markdown};
use std::collections::BTreeMap;
use std::path::Path;

/// The outcome columns compared by default (the paper's headline rows).
pub(crate) const DEFAULT_METRICS: [&str; 8] = [
    columns::TIR,
    columns::BELOW_70,
    columns::ABOVE_180,
    columns::ABOVE_250,
    "lbgi",
    "hbgi",
    "mean_mg_dl",
    "insulin_u_per_day",
];

/// The successful rows of one run: per metric, (arm, patient) -> value; arms in file order.
pub struct Run {
    pub arms: Vec<String>,
    /// The glucose its outcome rows are on (its run.json).
    pub signal: crate::closed_loop::OutcomeSignal,
    /// The cohort file it ran, (path, SHA-256), from its run.json.
    pub cohort: Option<(String, String)>,
    values: BTreeMap<String, BTreeMap<(String, String), f64>>,
}

impl Run {
    /// Reads `DIR/patients.parquet` for the given metrics.
    pub fn read(dir: &Path, metrics: &[String]) -> Result<Run, InputError> {
        let file = ParquetFile::read(&dir.join("patients.parquet"), " (is this a run directory?)")?;
        let (arm, pid, status) = (
            file.text("arm")?,
            file.text("patient_id")?,
            file.text("status")?,
        );
        let mut arms: Vec<String> = Vec::new();
        for a in &arm {
            if !arms.contains(a) {
                arms.push(a.clone());
            }
        }
        let mut values = BTreeMap::new();
        for m in metrics {
            let mut map = BTreeMap::new();
            for (i, v) in file.numbers(m)?.into_iter().enumerate() {
                if let (Some(v), "ok") = (v, status[i].as_str()) {
                    map.insert((arm[i].clone(), pid[i].clone()), v);
                }
            }
            values.insert(m.clone(), map);
        }
        // run.json once: the signal its tables are on (CGM when it names none) and its cohort.
        let record = crate::run::record::RunRecord::read(dir);
        Ok(Run {
            arms,
            signal: record
                .as_ref()
                .map(|r| r.outcome_signal)
                .unwrap_or_default(),
            cohort: record.and_then(|r| r.input("cohort")),
            values,
        })
    }

    /// (patient, value) of `metric` in `arm`, by patient id (empty: no such metric read).
    pub fn arm_values(&self, metric: &str, arm: &str) -> Vec<(String, f64)> {
        self.values.get(metric).map_or(Vec::new(), |m| {
            m.iter()
                .filter(|((a, _), _)| a == arm)
                .map(|((_, p), v)| (p.clone(), *v))
                .collect()
        })
    }

    /// (this run's value, `other`'s value) of `metric` for every patient with a result in
    /// arm `a` here and in arm `b` of `other`, in patient order: the pairs of a paired
    /// comparison (`other` may be this run).
    pub fn paired_with(&self, a: &str, other: &Run, b: &str, metric: &str) -> Vec<(f64, f64)> {
        let (Some(va), Some(vb)) = (self.values.get(metric), other.values.get(metric)) else {
            return Vec::new();
        };
        va.iter()
            .filter(|((arm, _), _)| arm == a)
            .filter_map(|((_, pid), x)| vb.get(&(b.to_string(), pid.clone())).map(|y| (*x, *y)))
            .collect()
    }

    fn patients(&self, arm: &str) -> Vec<String> {
        let any = self.values.values().next();
        let mut ids: Vec<String> = any
            .map(|m| {
                m.keys()
                    .filter(|(a, _)| a == arm)
                    .map(|(_, p)| p.clone())
                    .collect()
            })
            .unwrap_or_default();
        ids.dedup();
        ids
    }
}

/// One comparison: `b - a`, each side an (run index, arm) pair.
#[derive(Clone, Debug)]
pub struct Comparison {
    pub label: String,
    pub a: (usize, String),
    pub b: (usize, String),
}

/// The comparisons implied by the arguments (see the module documentation).
pub fn plan(
    runs: &[Run],
    arms: Option<&[String]>,
    first: &Path,
    second: Option<&Path>,
) -> Result<Vec<Comparison>, InputError> {
    let check_arm = |r: usize, a: &str| -> Result<(), InputError> {
        if runs[r].arms.iter().any(|x| x == a) {
            Ok(())
        } else {
            Err(InputError::arg(
                "--arms",
                format!(
                    "run {} has no arm `{a}` (it has {})",
                    [first, second.unwrap_or(first)][r].display(),
                    runs[r].arms.join(", ")
                ),
            ))
        }
    };
    if let Some(list) = arms
        && let Some((i, a)) = list
            .iter()
            .enumerate()
            .find(|(i, a)| list[..*i].contains(a))
    {
        return Err(InputError::arg(
            "--arms",
            format!(
                "arm `{a}` is named twice (position {}): an arm against itself compares nothing",
                i + 1
            ),
        ));
    }
    if runs.len() == 1 {
        let chosen: Vec<String> = arms.map_or_else(|| runs[0].arms.clone(), |a| a.to_vec());
        for a in &chosen {
            check_arm(0, a)?;
        }
        if chosen.len() < 2 {
            return Err(InputError::arg(
                "--arms",
                "name at least two arms: the first is the reference",
            ));
        }
        Ok(chosen[1..]
            .iter()
            .map(|b| Comparison {
                label: format!("{b} - {}", chosen[0]),
                a: (0, chosen[0].clone()),
                b: (0, b.clone()),
            })
            .collect())
    } else {
        let common: Vec<String> = match arms {
            Some(a) => a.to_vec(),
            None => runs[0]
                .arms
                .iter()
                .filter(|a| runs[1].arms.contains(a))
                .cloned()
                .collect(),
        };
        if common.is_empty() {
            return Err(InputError::arg("RUN2", "the two runs share no arm name"));
        }
        // Patients are paired by id, so the ids must name the same patients.
        if let (Some((p0, h0)), Some((p1, h1))) = (&runs[0].cohort, &runs[1].cohort)
            && h0 != h1
        {
            return Err(InputError::arg(
                "RUN2",
                format!(
                    "the two runs used different cohort files ({p0}, sha256 {}..., and {p1}, \
                     sha256 {}...): a patient id does not name the same patient in both",
                    &h0[..12.min(h0.len())],
                    &h1[..12.min(h1.len())]
                ),
            ));
        }
        for a in &common {
            check_arm(0, a)?;
            check_arm(1, a)?;
            let (p0, p1) = (runs[0].patients(a), runs[1].patients(a));
            if p0 != p1 {
                let only = p0
                    .iter()
                    .find(|p| !p1.contains(p))
                    .or_else(|| p1.iter().find(|p| !p0.contains(p)));
                return Err(InputError::arg(
                    "RUN2",
                    format!(
                        "arm `{a}` has different patients in the two runs (e.g. `{}`): they are not the same cohort",
                        only.map_or("?", |s| s.as_str())
                    ),
                ));
            }
        }
        Ok(common
            .iter()
            .map(|a| Comparison {
                label: format!("{a}: run 2 - run 1"),
                a: (0, a.clone()),
                b: (1, a.clone()),
            })
            .collect())
    }
}

/// Computes every comparison x metric; returns the CSV table and the Markdown report.
pub fn compare(runs: &[Run], comparisons: &[Comparison], metrics: &[String]) -> (Table, String) {
    struct Row {
        label: String,
        metric: String,
        mean_a: f64,
        mean_b: f64,
        p: paired::Paired,
    }
    let mut rows = Vec::new();
    for c in comparisons {
        for m in metrics {
            let pairs = runs[c.a.0].paired_with(&c.a.1, &runs[c.b.0], &c.b.1, m);
            let a_vals: Vec<f64> = pairs.iter().map(|p| p.0).collect();
            let b_vals: Vec<f64> = pairs.iter().map(|p| p.1).collect();
            let diffs: Vec<f64> = pairs.iter().map(|(x, y)| y - x).collect();
            rows.push(Row {
                label: c.label.clone(),
                metric: m.clone(),
                mean_a: crate::stats::mean(&a_vals),
                mean_b: crate::stats::mean(&b_vals),
                p: paired::paired(&diffs),
            });
        }
    }
    let k = rows.len() as f64;
    let bonf = |p: f64| (p * k).min(1.0);
    let mut t = Table::default();
    t.push(
        "comparison",
        ColumnData::Text(rows.iter().map(|r| r.label.clone()).collect()),
    );
    t.push(
        "metric",
        ColumnData::Text(rows.iter().map(|r| r.metric.clone()).collect()),
    );
    t.push(
        "n",
        ColumnData::Int(rows.iter().map(|r| r.p.n as i64).collect()),
    );
    let f = |g: &dyn Fn(&Row) -> f64| {
        ColumnData::Float(
            rows.iter()
                .map(|r| Some(g(r)).filter(|v| v.is_finite()))
                .collect(),
        )
    };
    t.push("mean_a", f(&|r| r.mean_a));
    t.push("mean_b", f(&|r| r.mean_b));
    t.push("mean_diff", f(&|r| r.p.mean_diff));
    t.push("ci95_low", f(&|r| r.p.ci95.0));
    t.push("ci95_high", f(&|r| r.p.ci95.1));
    t.push("t_p", f(&|r| r.p.t_p));
    t.push("wilcoxon_p", f(&|r| r.p.wilcoxon_p));
    t.push("t_p_bonferroni", f(&|r| bonf(r.p.t_p)));
    t.push("wilcoxon_p_bonferroni", f(&|r| bonf(r.p.wilcoxon_p)));
    let header: Vec<String> = [
        "comparison",
        "metric",
        "n",
        "mean a",
        "mean b",
        "difference (95% CI)",
        "t p (Bonf.)",
        "Wilcoxon p (Bonf.)",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let fmt_p = |p: f64| {
        if p < 1e-4 {
            format!("{p:.1e}")
        } else {
            format!("{p:.4}")
        }
    };
    let md_rows: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            vec![
                r.label.clone(),
                format!("`{}`", r.metric),
                r.p.n.to_string(),
                format!("{:.2}", r.mean_a),
                format!("{:.2}", r.mean_b),
                format!(
                    "{:+.2} ({:+.2}, {:+.2})",
                    r.p.mean_diff, r.p.ci95.0, r.p.ci95.1
                ),
                format!("{} ({})", fmt_p(r.p.t_p), fmt_p(bonf(r.p.t_p))),
                format!(
                    "{} ({})",
                    fmt_p(r.p.wilcoxon_p),
                    fmt_p(bonf(r.p.wilcoxon_p))
                ),
            ]
        })
        .collect();
    let signals: Vec<&str> = runs.iter().map(|r| r.signal.label()).collect();
    let on = if signals.windows(2).all(|w| w[0] == w[1]) {
        format!("Glucose rows on {}.", signals[0])
    } else {
        format!(
            "Glucose rows on {} in the first run and {} in the second: **not comparable**.",
            signals[0], signals[1]
        )
    };
    let md = format!(
        "# Paired comparisons\n\nDifferences are b - a over patients that succeeded in both; Bonferroni over {} tests. {on}\n\n{}",
        rows.len(),
        markdown::table(&header, &md_rows)
    );
    (t, md)
}

/// Checks metric names against the outcome columns.
pub(crate) fn check_metrics(metrics: &[String]) -> Result<(), InputError> {
    match metrics.iter().find(|m| !COLUMNS.contains(&m.as_str())) {
        Some(m) => Err(InputError::arg(
            "--metrics",
            format!("`{m}` is not an outcome column ({})", COLUMNS.join(", ")),
        )),
        None => Ok(()),
    }
}

/// `trial compare` as a library call: reads the runs, compares the planned arms on
/// `metrics` (default [`DEFAULT_METRICS`]), writes compare.csv and compare.md into `out`
/// (default: the first run's directory) and returns the Markdown.
pub fn into_dir(
    first: &Path,
    second: Option<&Path>,
    arms: Option<&[String]>,
    metrics: Option<&[String]>,
    out: Option<&Path>,
) -> Result<String, crate::error::Failure> {
    use anyhow::Context;
    let metrics: Vec<String> = metrics.map_or_else(
        || DEFAULT_METRICS.iter().map(|s| s.to_string()).collect(),
        <[String]>::to_vec,
    );
    check_metrics(&metrics)?;
    let target = out.unwrap_or(first);
    crate::run::out_lock::check_out_dir("--out", target)?;
    let read: Vec<&Path> = std::iter::once(first).chain(second).collect();
    crate::output_guard::refuse_overwriting_dir_files(
        "--out",
        &read,
        &crate::output_guard::files_in(target, &["compare.csv", "compare.md"]),
    )?;
    let mut runs = vec![Run::read(first, &metrics)?];
    if let Some(r2) = second {
        runs.push(Run::read(r2, &metrics)?);
    }
    let plan = plan(&runs, arms, first, second)?;
    let (table, md) = compare(&runs, &plan, &metrics);
    let out = out.unwrap_or(first);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    crate::atomic::write(
        &out.join("compare.csv"),
        &crate::table::csv_out::to_bytes(&table),
    )
    .context("writing compare.csv")?;
    crate::atomic::write(&out.join("compare.md"), md.as_bytes()).context("writing compare.md")?;
    Ok(md)
}
