//! `run.json`: what a run directory holds and how it was made, written by `trial run` and
//! `trial merge` as one type and read back by `trial compare`, `trial paper` and the
//! report. Fields a command does not know (a merge has no seed, threads or timings) are
//! left out rather than written empty; a reader of an older run.json gets the defaults.

use crate::closed_loop::OutcomeSignal;
use crate::run::shard::ManifestInput;
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const FILE: &str = "run.json";

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct RunRecord {
    pub trial_version: String,
    /// The build that wrote the tables ([`crate::build::describe`]); empty in run.json of
    /// builds before it was recorded.
    #[serde(default)]
    pub build: String,
    #[serde(default)]
    pub build_source_sha256: String,
    /// Source hashes of other builds whose results were kept (`--allow-other-build`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub other_builds_kept: Vec<String>,
    pub scenario: String,
    /// The trial's random seed (absent for a merge, whose shards record theirs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// The glucose the outcome tables are on (CGM for runs before the setting existed).
    #[serde(default)]
    pub outcome_signal: OutcomeSignal,
    pub fingerprint: String,
    /// `I/N` of a shard.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<String>,
    /// The shard directories a merge read.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub merged_shards: Vec<PathBuf>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threads: Option<usize>,
    pub arms: Vec<String>,
    /// The `[safety]` design's hazard arms and their baselines (none without one).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub hazard_arms: Vec<crate::scenario::hazards::HazardArm>,
    pub patients: usize,
    #[serde(default)]
    pub patient_days: u64,
    pub failed: usize,
    #[serde(default)]
    pub resumed_results: usize,
    pub inputs: Vec<ManifestInput>,
    #[serde(default)]
    pub warnings: Vec<String>,
    pub outputs: Vec<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timings_s: Option<Timings>,
}

/// Wall-clock seconds of a run's stages.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct Timings {
    pub load: f64,
    pub simulate: f64,
    pub write: f64,
    pub total: f64,
}

impl RunRecord {
    /// The record of run directory `dir`, if it has a readable one.
    pub fn read(dir: &Path) -> Option<RunRecord> {
        Self::load(dir).ok()
    }

    /// The record of run directory `dir`, or why there is none: the directory or the file
    /// missing, or the file's first defect with its line and field.
    pub fn load(dir: &Path) -> Result<RunRecord, crate::error::InputError> {
        use crate::error::InputError;
        if let Some(why) =
            crate::input_file::why_not_readable(dir, crate::input_file::Accept::RegularFile)
                .filter(|_| !dir.is_dir())
        {
            return Err(InputError::new(dir, "(directory)", why));
        }
        let path = dir.join(FILE);
        let bytes =
            crate::input_file::read(&path, "(file)", crate::input_file::Accept::RegularFile)
                .map_err(|mut e| {
                    e.message
                        .push_str(" (not a run directory: run `trial run` first)");
                    e
                })?;
        crate::error::parse_json(&bytes, "(syntax)")
            .map_err(|e| InputError::new(&path, e.field, e.message).at(e.line, e.column))
    }

    /// Writes `dir/run.json` (atomically).
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        let json = serde_json::to_vec_pretty(self).context("encoding run.json")?;
        crate::atomic::write(&dir.join(FILE), &json).context("writing run.json")
    }

    /// The (path, SHA-256) of the input recorded in `role` (`cohort`, `scenario`, ...).
    pub fn input(&self, role: &str) -> Option<(String, String)> {
        self.inputs
            .iter()
            .find(|i| i.role == role)
            .map(|i| (i.path.display().to_string(), i.sha256.clone()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_reads_back_what_it_wrote_and_an_old_one_gets_defaults() {
        let dir = tempfile::tempdir().unwrap();
        let r = RunRecord {
            trial_version: "0".into(),
            build: String::new(),
            build_source_sha256: String::new(),
            other_builds_kept: Vec::new(),
            scenario: "s".into(),
            seed: Some(3),
            outcome_signal: OutcomeSignal::Plasma,
            fingerprint: "f".into(),
            shard: None,
            merged_shards: Vec::new(),
            threads: Some(2),
            arms: vec!["a".into()],
            hazard_arms: Vec::new(),
            patients: 1,
            patient_days: 3,
            failed: 0,
            resumed_results: 0,
            inputs: vec![ManifestInput {
                role: "cohort".into(),
                path: "c.csv".into(),
                sha256: "abc".into(),
            }],
            warnings: Vec::new(),
            outputs: vec!["summary.csv".into()],
            timings_s: None,
        };
        r.write(dir.path()).unwrap();
        assert_eq!(RunRecord::read(dir.path()).as_ref(), Some(&r));
        assert_eq!(r.input("cohort"), Some(("c.csv".into(), "abc".into())));
        let old = r#"{"trial_version":"0","scenario":"s","fingerprint":"f","arms":[],
            "patients":0,"failed":0,"inputs":[],"outputs":[]}"#;
        std::fs::write(dir.path().join(FILE), old).unwrap();
        let back = RunRecord::read(dir.path()).unwrap();
        assert_eq!(back.outcome_signal, OutcomeSignal::Cgm);
        assert_eq!(back.seed, None);
    }
}
