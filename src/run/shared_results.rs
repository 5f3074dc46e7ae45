//! Results shared between the scenarios of one `trial run A.toml B.toml ...`: an (arm,
//! patient) job of a later scenario that equals one of an earlier scenario in everything
//! that determines its result takes that result instead of simulating it again.
//!
//! What determines a result (`engine::run_one`): the trial seed, the patient, the meals,
//! the loop's settings as the arm sees them (sensor, plant, rescue, hazards, outcome
//! signal), the arm's controller, pramlintide and announcement settings, the fault injected
//! into that (arm, patient), and whether the trace is kept. A job's key is the SHA-256 of
//! all of these as `Debug` prints them: every field, floats to their last bit, the meal
//! detector's weights included. The arm's name is not in it (it labels the result and picks
//! the fault, which is). Jobs whose controller lives outside the program (`external`,
//! `python`) have no key and always run. Simulation is a pure function of these inputs, so
//! a shared result is the one the job would have computed, bit for bit; a test checks the
//! tables of a shared run against those of separate runs.
//!
//! The Makefile's `paper` target runs Tables 3 and 4 so: both have the insulin-only arm,
//! with the same settings.

use crate::patient_result::PatientResult;
use crate::scenario::{ControllerConfig, Scenario};
use sha2::{Digest, Sha256};
use std::collections::{HashMap, HashSet};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The SHA-256 of what determines one job's result.
pub(crate) type JobKey = [u8; 32];

/// The hash of everything arm `a` of `scenario` shares across its patients' jobs (None for
/// a controller outside the program, whose jobs have no key).
fn arm_hasher(scenario: &Scenario, a: usize, keep_traces: bool) -> Option<Sha256> {
    let arm = &scenario.arms[a];
    if matches!(
        arm.controller,
        ControllerConfig::External(_) | ControllerConfig::Hosted(_)
    ) {
        return None;
    }
    let mut arm_hash = Sha256::new();
    arm_hash.update(
        format!(
            "seed {}\nmeals {:?}\ntraces {keep_traces}\n",
            scenario.seed, scenario.meals
        )
        .as_bytes(),
    );
    arm_hash.update(
        format!(
            "settings {:?}\ncontroller {:?}\npramlintide {:?}\nannounce {:?}\n",
            scenario.settings_of(arm),
            arm.controller,
            arm.pramlintide,
            arm.announce
        )
        .as_bytes(),
    );
    Some(arm_hash)
}

/// Do arm `a` of scenario `x` and arm `b` of scenario `y` give every patient the same result
/// (the same seed, meals, world and arm; faults aside)? False when either has no key.
pub(crate) fn same_arm(x: &Scenario, a: usize, y: &Scenario, b: usize) -> bool {
    match (arm_hasher(x, a, false), arm_hasher(y, b, false)) {
        (Some(p), Some(q)) => p.finalize() == q.finalize(),
        _ => false,
    }
}

/// Every job's key, by (arm index, patient id); jobs without a key are absent.
fn job_keys(scenario: &Scenario, keep_traces: bool) -> HashMap<(usize, String), JobKey> {
    let mut keys = HashMap::new();
    for (a, arm) in scenario.arms.iter().enumerate() {
        let Some(arm_hash) = arm_hasher(scenario, a, keep_traces) else {
            continue;
        };
        for patient in &scenario.patients {
            let mut h = arm_hash.clone();
            h.update(
                format!(
                    "patient {patient:?}\nfault {:?}\n",
                    scenario.fault(&arm.name, &patient.id)
                )
                .as_bytes(),
            );
            keys.insert((a, patient.id.clone()), h.finalize().into());
        }
    }
    keys
}

/// The results one command's scenarios share, filled as they run.
#[derive(Debug, Default)]
pub struct SharedResults {
    /// Each scenario's jobs' keys, by scenario name (unique within a command).
    keys: HashMap<String, HashMap<(usize, String), JobKey>>,
    /// Keys that more than one job of the command has: only those results are kept.
    wanted: HashSet<JobKey>,
    done: Mutex<HashMap<JobKey, PatientResult>>,
    reused: AtomicUsize,
}

impl SharedResults {
    /// For the scenarios of one command (names distinct), traces kept or not.
    pub fn across(scenarios: &[Scenario], keep_traces: bool) -> Self {
        let keys: HashMap<_, _> = scenarios
            .iter()
            .map(|s| (s.name.clone(), job_keys(s, keep_traces)))
            .collect();
        let mut seen = HashSet::new();
        let mut wanted = HashSet::new();
        for k in keys.values().flat_map(|k| k.values()) {
            if !seen.insert(*k) {
                wanted.insert(*k);
            }
        }
        SharedResults {
            keys,
            wanted,
            ..Default::default()
        }
    }

    /// The key of scenario `scenario`'s job (arm `arm_index`, patient `patient_id`), if it
    /// has one.
    pub fn key(&self, scenario: &str, arm_index: usize, patient_id: &str) -> Option<&JobKey> {
        self.keys
            .get(scenario)?
            .get(&(arm_index, patient_id.to_string()))
    }

    /// The result of an equal job already run, relabelled for arm `arm_index`, `arm`.
    pub fn get(&self, key: &JobKey, arm_index: usize, arm: &str) -> Option<PatientResult> {
        let done = self.done.lock().expect("not poisoned");
        let r = done.get(key)?;
        self.reused.fetch_add(1, Ordering::Relaxed);
        Some(PatientResult {
            arm_index,
            arm: arm.to_string(),
            ..r.clone()
        })
    }

    /// Keeps `result` if a later job wants it.
    pub fn offer(&self, key: &JobKey, result: &PatientResult) {
        if self.wanted.contains(key) {
            let mut done = self.done.lock().expect("not poisoned");
            done.entry(*key).or_insert_with(|| result.clone());
        }
    }

    /// How many jobs took an earlier job's result.
    pub fn reused(&self) -> usize {
        self.reused.load(Ordering::Relaxed)
    }
}
