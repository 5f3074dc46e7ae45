//! One (arm, patient) result: its status, outcomes and, when kept, its trace (in memory, or
//! in its part file once a run has journalled it). What the engine produces and every table,
//! journal, merge and shared-results cache reads.

use crate::closed_loop::Trace;
use crate::metrics::Outcome;

#[derive(Clone, Debug, PartialEq)]
pub enum Status {
    Ok,
    Failed(String),
}

/// One (arm, patient) result.
#[derive(Clone, Debug)]
pub struct PatientResult {
    pub arm_index: usize,
    pub arm: String,
    pub patient_id: String,
    pub status: Status,
    pub days: u32,
    pub outcome: Option<Outcome>,
    /// Boxed: most results hold none, and an unboxed `Option<Trace>` is ~0.4 KB each.
    pub trace: Option<Box<Trace>>,
    /// A kept trace that is not in memory but in its part file (a run with traces keeps no
    /// trace in memory once its part is written: `run::traces_file` reads it back).
    pub spilled_trace: Option<SpilledTrace>,
    /// The lowest and highest plasma glucose of the simulation, mg/dL (None for a failed
    /// one): kept with or without the trace, for the physiological-range warning
    /// ([`crate::plausibility`]).
    pub plasma_range_mg_dl: Option<(f64, f64)>,
}

/// Where a kept trace went when it left memory: its part file (`parts.rs`), with what the
/// traces table needs to know before reading it back (`parts::read_trace`).
#[derive(Clone, Debug, PartialEq)]
pub struct SpilledTrace {
    pub part: std::path::PathBuf,
    /// Control periods in the trace (rows of traces.parquet).
    pub steps: usize,
    /// Does the trace carry hazards (traces.parquet then has a `hazard` column)?
    pub hazards: bool,
}

impl PatientResult {
    /// Leaves the trace in `part` (where it was just written) instead of in memory.
    pub fn spill_trace(&mut self, part: std::path::PathBuf) {
        if let Some(t) = self.trace.take() {
            self.spilled_trace = Some(SpilledTrace {
                part,
                steps: t.cgm_mg_dl.len(),
                hazards: !t.hazards.is_empty(),
            });
        }
    }

    /// Has this result a kept trace, in memory or in its part file?
    pub fn has_trace(&self) -> bool {
        self.trace.is_some() || self.spilled_trace.is_some()
    }
}
