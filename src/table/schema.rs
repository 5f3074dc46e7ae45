//! The run tables, defined once: `patients` (one row per arm x patient), `summary` (one row
//! per arm: mean and SD across the arm's successful patients) and `traces` (one row per
//! arm x patient x 5-min step). CSV and Parquet are written from the same cells ([`Cells`]).

use super::markdown;
use super::{Cell, Cells, ColumnData, Kind, Table};
use crate::metrics::COLUMNS;
use crate::patient_result::{PatientResult, Status};
use crate::stats;

/// The patients table of `results` (already sorted), read from them cell by cell when it is
/// written: a run's results are its rows, and a large run's table is never copied.
pub struct Patients<'a>(pub &'a [PatientResult]);

/// The patients table's columns before the outcome columns ([`COLUMNS`]).
const PATIENT_COLUMNS: [(&str, Kind); 5] = [
    ("arm", Kind::Text),
    ("patient_id", Kind::Text),
    ("status", Kind::Text),
    ("error", Kind::Text),
    ("days", Kind::Int),
];

impl Cells for Patients<'_> {
    fn names(&self) -> Vec<&str> {
        PATIENT_COLUMNS
            .iter()
            .map(|c| c.0)
            .chain(COLUMNS.iter().copied())
            .collect()
    }
    fn kinds(&self) -> Vec<Kind> {
        PATIENT_COLUMNS
            .iter()
            .map(|c| c.1)
            .chain(COLUMNS.iter().map(|_| Kind::Float))
            .collect()
    }
    fn rows(&self) -> usize {
        self.0.len()
    }
    fn cell(&self, row: usize, column: usize) -> Cell<'_> {
        let r = &self.0[row];
        match column {
            0 => Cell::Text(&r.arm),
            1 => Cell::Text(&r.patient_id),
            2 => Cell::Text(if r.status == Status::Ok {
                "ok"
            } else {
                "failed"
            }),
            3 => Cell::Text(match &r.status {
                Status::Ok => "",
                Status::Failed(m) => m,
            }),
            4 => Cell::Int(i64::from(r.days)),
            c => Cell::Float(
                r.outcome
                    .as_ref()
                    .and_then(|o| o.values[c - PATIENT_COLUMNS.len()]),
            ),
        }
    }
}

/// Per-arm statistics of one outcome column over the arm's successful patients.
pub(crate) struct ArmColumn {
    pub mean: f64,
    pub sd: f64,
}

/// Arms in scenario order with their results.
fn by_arm(results: &[PatientResult]) -> Vec<(&str, Vec<&PatientResult>)> {
    let mut arms: Vec<(usize, &str, Vec<&PatientResult>)> = Vec::new();
    for r in results {
        match arms.iter_mut().find(|a| a.0 == r.arm_index) {
            Some(a) => a.2.push(r),
            None => arms.push((r.arm_index, &r.arm, vec![r])),
        }
    }
    arms.sort_by_key(|a| a.0);
    arms.into_iter().map(|(_, n, rs)| (n, rs)).collect()
}

fn column_stats(rows: &[&PatientResult], col: usize) -> ArmColumn {
    let values: Vec<f64> = rows
        .iter()
        .filter_map(|r| r.outcome.as_ref().and_then(|o| o.values[col]))
        .collect();
    if values.is_empty() {
        return ArmColumn {
            mean: f64::NAN,
            sd: f64::NAN,
        };
    }
    ArmColumn {
        mean: stats::mean(&values),
        sd: stats::sd(&values),
    }
}

pub fn summary(results: &[PatientResult]) -> Table {
    let arms = by_arm(results);
    let mut t = Table::default();
    t.push(
        "arm",
        ColumnData::Text(arms.iter().map(|a| a.0.to_string()).collect()),
    );
    t.push(
        "n_patients",
        ColumnData::Int(arms.iter().map(|a| a.1.len() as i64).collect()),
    );
    t.push(
        "n_failed",
        ColumnData::Int(
            arms.iter()
                .map(|a| a.1.iter().filter(|r| r.status != Status::Ok).count() as i64)
                .collect(),
        ),
    );
    let finite = |v: f64| v.is_finite().then_some(v);
    for (i, name) in COLUMNS.iter().enumerate() {
        let s: Vec<ArmColumn> = arms.iter().map(|a| column_stats(&a.1, i)).collect();
        t.push(
            &format!("{name}_mean"),
            ColumnData::Float(s.iter().map(|c| finite(c.mean)).collect()),
        );
        t.push(
            &format!("{name}_sd"),
            ColumnData::Float(s.iter().map(|c| finite(c.sd)).collect()),
        );
    }
    t
}

/// Human labels of the outcome columns, in the paper's Table 3 wording (one table of them:
/// [`crate::metrics::columns`]).
pub use crate::metrics::columns::label;

/// summary.md: one column per arm, one row per outcome, cells `mean (SD)`.
pub(crate) fn summary_markdown(
    title: &str,
    results: &[PatientResult],
    signal: crate::closed_loop::OutcomeSignal,
) -> String {
    let arms = by_arm(results);
    let mut header = vec!["".to_string()];
    header.extend(arms.iter().map(|a| a.0.to_string()));
    let mut rows = vec![{
        let mut r = vec!["Patients (failed)".to_string()];
        r.extend(arms.iter().map(|a| {
            let failed = a.1.iter().filter(|x| x.status != Status::Ok).count();
            format!("{} ({failed})", a.1.len())
        }));
        r
    }];
    for (i, name) in COLUMNS.iter().enumerate() {
        let mut r = vec![format!("{} `{name}`", label(name))];
        r.extend(arms.iter().map(|a| {
            let s = column_stats(&a.1, i);
            markdown::mean_sd(s.mean, s.sd)
        }));
        rows.push(r);
    }
    format!(
        "# {title}\n\nMean (SD) across patients; failed patients are excluded from the statistics. Glucose rows on {} (`[outcomes] signal = \"{}\"`).\n\n{}",
        signal.label(),
        signal.name(),
        markdown::table(&header, &rows)
    )
}
