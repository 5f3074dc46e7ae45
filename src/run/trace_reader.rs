//! Reading traces.parquet (written by `run::traces_file`) without holding the file: its
//! rows are sorted by arm and patient, so each (arm, patient)'s trace is a run of rows, and
//! [`TraceFile::each`] reads the file one row group at a time (only the columns asked for),
//! hands each complete trace to its caller and keeps nothing else. `trial safety` holds the
//! baseline arms and one trace besides, whatever the run's size; [`read_traces`] collects
//! every trace, for the figures and the report of a run small enough to draw.

use crate::closed_loop::Trace;
use crate::error::InputError;
use crate::table::parquet::{ParquetFile, ParquetParts};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One arm's trace of one patient: minutes and the columns read (a column not read, or not
/// in the file, is empty).
#[derive(Clone, Debug, Default)]
pub struct ArmTrace {
    pub minutes: Vec<f64>,
    pub cgm: Vec<f64>,
    pub plasma: Vec<f64>,
    pub insulin: Vec<f64>,
    pub pram: Vec<f64>,
    /// Detector boluses, U.
    pub bolus: Vec<f64>,
    /// Exercise intensity, % VO2max (0 = none).
    pub exercise: Vec<f64>,
    /// Carbohydrate eaten in the period, g (meals and rescues).
    pub carbs_g: Vec<f64>,
    /// Of which rescue carbohydrate, g.
    pub rescue_g: Vec<f64>,
    /// The hazards in effect, joined by `+` ("" for none; docs/hazards.md).
    pub hazard: Vec<String>,
}

impl ArmTrace {
    /// The glucose the run's outcomes are on.
    pub fn glucose(&self, signal: crate::closed_loop::OutcomeSignal) -> &[f64] {
        match signal {
            crate::closed_loop::OutcomeSignal::Cgm => &self.cgm,
            crate::closed_loop::OutcomeSignal::Plasma => &self.plasma,
        }
    }
}

/// Arms in file order, each with its patients' traces.
pub type Traces = Vec<(String, BTreeMap<String, ArmTrace>)>;

/// Every column of a trace: `minutes`, the per-period series (`Trace::SERIES_COLUMNS`) and
/// `hazard`.
pub(crate) fn all_columns() -> Vec<&'static str> {
    std::iter::once("minutes")
        .chain(Trace::SERIES_COLUMNS)
        .chain(["hazard"])
        .collect()
}

/// Whether the run in `run` wrote traces.parquet: its run.json lists it among its outputs
/// (a traces.parquet of an earlier run into the same directory stays, but is not this run's;
/// docs/outputs.md). A directory without run.json is taken as it is.
pub(crate) fn has_traces(run: &Path) -> bool {
    match crate::run::record::RunRecord::read(run) {
        Some(r) => r.outputs.iter().any(|o| o == "traces.parquet"),
        None => run.join("traces.parquet").exists(),
    }
}

/// A run's traces.parquet, opened for reading trace by trace.
pub(crate) struct TraceFile {
    path: PathBuf,
    parts: ParquetParts,
}

impl TraceFile {
    /// Opens `run`/traces.parquet (refusing one an earlier run left).
    pub fn open(run: &Path) -> Result<TraceFile, InputError> {
        let path = run.join("traces.parquet");
        if !has_traces(run) && path.exists() {
            return Err(InputError::new(
                &path,
                "(file)",
                "is left from an earlier run: this run's run.json lists no traces (run with --traces)",
            ));
        }
        let parts = ParquetParts::open(&path, " (run with --traces)")?;
        for required in ["arm", "patient_id", "minutes"] {
            if !parts.has_column(required) {
                return Err(InputError::new(&path, required, "column is missing"));
            }
        }
        Ok(TraceFile { path, parts })
    }

    /// Calls `f(arm, patient, trace)` for each trace of an arm `wanted` accepts, in file
    /// order, with the columns `columns` (names as in traces.parquet; `minutes` always).
    /// Reads one row group at a time.
    pub fn each(
        &self,
        columns: &[&str],
        wanted: &dyn Fn(&str) -> bool,
        f: &mut dyn FnMut(&str, &str, ArmTrace) -> Result<(), InputError>,
    ) -> Result<(), InputError> {
        let mut read: Vec<&str> = vec!["arm", "patient_id", "minutes"];
        for c in columns {
            if !read.contains(c) {
                read.push(c);
            }
        }
        // The trace being gathered (it may span row groups): its arm, patient and rows.
        let mut open: Option<(String, String, ArmTrace)> = None;
        let mut offset = 0;
        for rows in self.parts.row_groups() {
            let group = self.parts.rows(&read, offset, rows)?;
            offset += rows;
            let (arm, pid) = (group.text("arm")?, group.text("patient_id")?);
            let cols = Columns::read(&group, columns, arm.len())?;
            let mut start = 0;
            while start < arm.len() {
                let end = (start..arm.len())
                    .find(|&i| arm[i] != arm[start] || pid[i] != pid[start])
                    .unwrap_or(arm.len());
                let same = open
                    .as_ref()
                    .is_some_and(|(a, p, _)| *a == arm[start] && *p == pid[start]);
                if !same {
                    if let Some((a, p, t)) = open.take() {
                        f(&a, &p, t)?;
                    }
                    if wanted(&arm[start]) {
                        open = Some((arm[start].clone(), pid[start].clone(), ArmTrace::default()));
                    }
                }
                if let Some((_, _, t)) = open.as_mut() {
                    cols.append(t, start..end);
                }
                start = end;
            }
        }
        if let Some((a, p, t)) = open.take() {
            f(&a, &p, t)?;
        }
        Ok(())
    }

    /// Every trace of the arms `wanted` accepts, arms in file order.
    pub fn collect(
        &self,
        columns: &[&str],
        wanted: &dyn Fn(&str) -> bool,
    ) -> Result<Traces, InputError> {
        let mut out: Traces = Vec::new();
        self.each(columns, wanted, &mut |arm, patient, t| {
            if out.last().is_none_or(|(a, _)| a != arm) {
                out.push((arm.to_string(), BTreeMap::new()));
            }
            out.last_mut()
                .expect("pushed")
                .1
                .insert(patient.to_string(), t);
            Ok(())
        })?;
        Ok(out)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// One row group's columns, as the trace keeps them.
struct Columns {
    numbers: Vec<(&'static str, Vec<f64>)>,
    hazard: Option<Vec<String>>,
}

impl Columns {
    fn read(group: &ParquetFile, columns: &[&str], rows: usize) -> Result<Columns, InputError> {
        let mut numbers = Vec::new();
        for name in all_columns() {
            let asked = name == "minutes" || columns.contains(&name);
            if !asked || name == "hazard" {
                continue;
            }
            // A column the file lacks (traces written before it existed): zeros.
            let values = match group.numbers(name) {
                Ok(v) => v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect(),
                Err(_) if !["minutes", "cgm_mg_dl", "plasma_glucose_mg_dl"].contains(&name) => {
                    vec![0.0; rows]
                }
                Err(e) => return Err(e),
            };
            numbers.push((name, values));
        }
        let hazard = columns.contains(&"hazard").then(|| {
            group
                .text("hazard")
                .unwrap_or_else(|_| vec![String::new(); rows])
        });
        Ok(Columns { numbers, hazard })
    }

    fn append(&self, t: &mut ArmTrace, rows: std::ops::Range<usize>) {
        for (name, values) in &self.numbers {
            let into = match *name {
                "minutes" => &mut t.minutes,
                "cgm_mg_dl" => &mut t.cgm,
                "plasma_glucose_mg_dl" => &mut t.plasma,
                "insulin_u" => &mut t.insulin,
                "pramlintide_mcg" => &mut t.pram,
                "mdd_bolus_u" => &mut t.bolus,
                "exercise_pct_vo2max" => &mut t.exercise,
                "carbs_g" => &mut t.carbs_g,
                "rescue_g" => &mut t.rescue_g,
                other => unreachable!("column {other} is not a trace's"),
            };
            into.extend_from_slice(&values[rows.clone()]);
        }
        if let Some(h) = &self.hazard {
            t.hazard.extend_from_slice(&h[rows]);
        }
    }
}

/// Every trace of the run in `run`, every column.
pub fn read_traces(run: &Path) -> Result<Traces, InputError> {
    TraceFile::open(run)?.collect(&all_columns(), &|_| true)
}
