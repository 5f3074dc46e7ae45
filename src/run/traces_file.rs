//! traces.parquet, written as a stream: every kept trace of a run, one (arm, patient) after
//! the other in the results' order, each taken from memory or read back from its part file
//! (`patient_result::SpilledTrace`), so that writing holds one row group in memory, not the run.
//!
//! Columns: `arm`, `patient_id`, `minutes` (Int64, 5 x step), the eight per-step series
//! (Float64, non-finite values as nulls), and `hazard` (the hazards in effect joined by `+`)
//! when any kept trace has hazards (docs/hazards.md).
//!
//! The row groups are cut where polars cuts a whole one-chunk table written at once
//! (`ParquetWriter::finish` with its default of 512 x 512 rows: a table of n rows becomes
//! n / 262 144 groups, at least one, of n / groups rows each, the last taking the remainder),
//! and each group is one chunk written with `parquet::writer`'s settings, so the file is byte
//! for byte the one the in-memory writer wrote before (a test below compares the two on
//! tables of one and of several row groups).

use crate::closed_loop::Trace;
use crate::patient_result::PatientResult;
use crate::table::{ColumnData, Table, parquet};
use crate::units::CONTROL_PERIOD_MIN;
use std::borrow::Cow;
use std::io::Write;
use std::path::Path;

/// polars' default row-group size of `ParquetWriter::finish`.
const ROW_GROUP_ROWS: usize = 512 * 512;

/// The row-group lengths polars' `finish` gives a one-chunk table of `rows` rows.
fn row_groups(rows: usize) -> Vec<usize> {
    let groups = rows / ROW_GROUP_ROWS;
    if groups <= 1 {
        return vec![rows];
    }
    let size = rows / groups;
    let mut lengths = vec![size; groups - 1];
    lengths.push(rows - size * (groups - 1));
    lengths
}

/// The rows of one row group, being filled.
struct Rows {
    arm: Vec<String>,
    patient_id: Vec<String>,
    minutes: Vec<i64>,
    series: [Vec<Option<f64>>; Trace::SERIES],
    /// `None` when the file has no hazard column.
    hazard: Option<Vec<String>>,
}

impl Rows {
    fn new(hazards: bool) -> Rows {
        Rows {
            arm: Vec::new(),
            patient_id: Vec::new(),
            minutes: Vec::new(),
            series: Default::default(),
            hazard: hazards.then(Vec::new),
        }
    }

    fn len(&self) -> usize {
        self.minutes.len()
    }

    /// Appends steps `steps` of `r`'s trace `t`.
    fn push(&mut self, r: &PatientResult, t: &Trace, steps: std::ops::Range<usize>) {
        let n = steps.len();
        self.arm.extend(std::iter::repeat_n(r.arm.clone(), n));
        self.patient_id
            .extend(std::iter::repeat_n(r.patient_id.clone(), n));
        self.minutes.extend(
            steps
                .clone()
                .map(|k| (k as i64) * i64::from(CONTROL_PERIOD_MIN)),
        );
        for (column, values) in self.series.iter_mut().zip(t.series()) {
            column.extend(
                values[steps.clone()]
                    .iter()
                    .map(|&v| v.is_finite().then_some(v)),
            );
        }
        if let Some(h) = &mut self.hazard {
            h.extend(steps.map(|k| t.hazard_label(k)));
        }
    }

    /// The rows as a table, leaving `self` empty.
    fn take(&mut self) -> Table {
        let mut t = Table::default();
        t.push("arm", ColumnData::Text(std::mem::take(&mut self.arm)));
        t.push(
            "patient_id",
            ColumnData::Text(std::mem::take(&mut self.patient_id)),
        );
        t.push(
            "minutes",
            ColumnData::Int(std::mem::take(&mut self.minutes)),
        );
        for (name, column) in Trace::SERIES_COLUMNS
            .into_iter()
            .zip(self.series.iter_mut())
        {
            t.push(name, ColumnData::Float(std::mem::take(column)));
        }
        if let Some(h) = &mut self.hazard {
            t.push("hazard", ColumnData::Text(std::mem::take(h)));
        }
        t
    }
}

/// A kept trace's length and whether it has hazards, without reading a spilled one.
fn shape(r: &PatientResult) -> Option<(usize, bool)> {
    match (&r.trace, &r.spilled_trace) {
        (Some(t), _) => Some((t.cgm_mg_dl.len(), !t.hazards.is_empty())),
        (None, Some(s)) => Some((s.steps, s.hazards)),
        (None, None) => None,
    }
}

/// The trace of `r`, from memory or from its part file.
fn trace_of(r: &PatientResult) -> std::io::Result<Cow<'_, Trace>> {
    match (&r.trace, &r.spilled_trace) {
        (Some(t), _) => Ok(Cow::Borrowed(t)),
        (None, Some(s)) => crate::run::parts::read_trace(s)
            .map(Cow::Owned)
            .map_err(|e| std::io::Error::other(format!("reading a trace back: {e}"))),
        (None, None) => unreachable!("only results with a trace are written"),
    }
}

/// Every step of every kept trace of `results` (sorted), in memory: the whole table.
pub fn table(results: &[PatientResult]) -> std::io::Result<Table> {
    let hazards = results.iter().filter_map(shape).any(|(_, h)| h);
    let mut rows = Rows::new(hazards);
    for r in results.iter().filter(|r| r.has_trace()) {
        let t = trace_of(r)?;
        rows.push(r, &t, 0..t.cgm_mg_dl.len());
    }
    Ok(rows.take())
}

/// Writes traces.parquet at `path` (atomically) from `results` (sorted), one row group at a
/// time.
pub fn write(path: &Path, results: &[PatientResult]) -> std::io::Result<()> {
    let shapes: Vec<(usize, bool)> = results.iter().filter_map(shape).collect();
    let total: usize = shapes.iter().map(|(n, _)| n).sum();
    if total == 0 {
        // No step to stream: the empty table, as polars writes it.
        let bytes = parquet::to_bytes(&table(results)?).map_err(std::io::Error::other)?;
        return crate::atomic::write(path, &bytes);
    }
    let hazards = shapes.iter().any(|(_, h)| *h);
    let lengths = row_groups(total);
    crate::atomic::write_with(path, |file| {
        let mut out = std::io::BufWriter::new(file);
        let io = std::io::Error::other;
        // The schema of an empty table of the same columns is every row group's.
        let empty = parquet::frame(&Rows::new(hazards).take()).map_err(io)?;
        let mut writer = parquet::writer(&mut out, &empty)
            .batched(empty.schema())
            .map_err(io)?;
        let mut rows = Rows::new(hazards);
        let mut group = 0;
        for r in results.iter().filter(|r| r.has_trace()) {
            let t = trace_of(r)?;
            let steps = t.cgm_mg_dl.len();
            let mut k = 0;
            while k < steps {
                let take = (lengths[group] - rows.len()).min(steps - k);
                rows.push(r, &t, k..k + take);
                k += take;
                if rows.len() == lengths[group] {
                    let df = parquet::frame(&rows.take()).map_err(io)?;
                    writer.write_batch(&df).map_err(io)?;
                    group += 1;
                }
            }
        }
        writer.finish().map_err(io)?;
        drop(writer);
        out.flush()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::patient_result::Status;

    /// A result with a synthetic trace of `steps` steps (values varying, some non-finite,
    /// hazards on every third result) and, when `spill_to` is given, that trace in a part file.
    fn result(i: usize, steps: usize, spill_to: Option<&Path>) -> PatientResult {
        let f = |s: f64| -> Vec<f64> {
            (0..steps)
                .map(|k| {
                    if k % 97 == 13 {
                        f64::NAN
                    } else {
                        s + (k * (i + 3)) as f64 * 0.37
                    }
                })
                .collect()
        };
        let hazards: Vec<String> = if i % 3 == 0 {
            vec!["occlusion".into(), "sensor_drift".into()]
        } else {
            Vec::new()
        };
        let trace = Trace {
            cgm_mg_dl: f(100.0),
            plasma_glucose_mg_dl: f(90.0),
            insulin_u: f(0.1),
            pramlintide_mcg: f(0.0),
            carbs_g: f(1.0),
            rescue_g: f(2.0),
            mdd_bolus_u: f(3.0),
            exercise_pct_vo2max: f(4.0),
            hazard_mask: if hazards.is_empty() {
                Vec::new()
            } else {
                (0..steps as u64).map(|k| k % 4).collect()
            },
            hazards,
        };
        let mut r = PatientResult {
            arm_index: i % 2,
            arm: format!("arm{}", i % 2),
            patient_id: format!("vp{i:03}"),
            status: Status::Ok,
            days: 1,
            outcome: Some(crate::metrics::Outcome {
                values: [Some(1.0); crate::metrics::COLUMNS.len()],
            }),
            trace: Some(Box::new(trace)),
            spilled_trace: None,
            plasma_range_mg_dl: None,
        };
        if let Some(dir) = spill_to {
            let part = crate::run::parts::write(dir, &r, "f", "s").unwrap();
            r.spill_trace(part);
        }
        r
    }

    #[test]
    fn row_groups_are_cut_where_polars_cuts_them() {
        assert_eq!(row_groups(10), vec![10]);
        assert_eq!(
            row_groups(ROW_GROUP_ROWS * 2 - 1),
            vec![ROW_GROUP_ROWS * 2 - 1]
        );
        assert_eq!(row_groups(ROW_GROUP_ROWS * 2), vec![ROW_GROUP_ROWS; 2]);
        let n = ROW_GROUP_ROWS * 3 + 1000;
        let g = row_groups(n);
        assert_eq!(g.len(), 3);
        assert_eq!(g.iter().sum::<usize>(), n);
        assert_eq!(g[0], n / 3);
    }

    /// The streamed file is the in-memory writer's, byte for byte: one row group, several
    /// (traces straddling their boundaries), spilled traces mixed with traces in memory,
    /// hazards or none.
    #[test]
    fn the_streamed_file_is_the_whole_tables_file() {
        let dir = tempfile::tempdir().unwrap();
        let parts = dir.path().join("parts");
        std::fs::create_dir(&parts).unwrap();
        for (count, steps) in [(3, 100), (7, 1 + 2 * ROW_GROUP_ROWS / 5)] {
            for with_hazards in [false, true] {
                let keep = |i: usize| with_hazards || i % 3 != 0;
                let in_memory: Vec<PatientResult> = (0..count)
                    .filter(|&i| keep(i))
                    .map(|i| result(i, steps + i, None))
                    .collect();
                let mixed: Vec<PatientResult> = (0..count)
                    .filter(|&i| keep(i))
                    .map(|i| result(i, steps + i, (i % 2 == 1).then_some(parts.as_path())))
                    .collect();
                assert!(mixed.iter().any(|r| r.spilled_trace.is_some()));
                let whole = parquet::to_bytes(&table(&in_memory).unwrap()).unwrap();
                let path = dir.path().join("traces.parquet");
                write(&path, &mixed).unwrap();
                let streamed = std::fs::read(&path).unwrap();
                assert!(
                    whole == streamed,
                    "{count} traces of about {steps} steps, hazards {with_hazards}: {} against {} bytes",
                    whole.len(),
                    streamed.len()
                );
            }
        }
    }
}
