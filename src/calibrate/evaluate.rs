//! Running settings: each setting applied to the arms it acts on, every (setting, arm,
//! patient) simulated once, in parallel, through the ordinary engine, and journalled as a
//! part file the moment it is done. The journal is also the cache: a setting evaluated before
//! (in this run, or in an interrupted one with `--resume`) is read back bit for bit, never
//! recomputed, so a resumed calibration makes the same decisions and the same bytes.
//!
//! Layout: `parts/<scenario>-<hash>/a<arm>-<patient>-<hash>.part`, one directory per
//! (scenario, setting). The directory's name and every part's fingerprint derive from the
//! scenario's inputs (`parts::fingerprint`) and the setting's text, so a part can never be
//! mistaken for another setting's.

use super::search::Setting;
use crate::closed_loop::LoopSettings;
use crate::error::InputError;
use crate::patient_result::{PatientResult, Status};
use crate::run::engine::{self, RunOptions};
use crate::run::parts;
use crate::scenario::settings::world_settings::WorldError;
use crate::scenario::settings::{self, Value};
use crate::scenario::{Arm, ArmSettingError, Scenario, sha256_hex};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The arm with every parameter of `setting` that acts on it (the others are left alone),
/// through the registry and the arm's whole-arm checks, as every route sets an arm.
pub fn apply(arm: &Arm, keys: &[String], setting: &Setting) -> Result<Arm, String> {
    let pairs = keys.iter().map(String::as_str).zip(setting);
    arm.with_settings(pairs)
        .map(|(a, _)| a)
        .map_err(|e| match e {
            ArmSettingError::Entry { index, why } => {
                format!("{} = {}: {why}", keys[index], setting[index])
            }
            ArmSettingError::Whole { why, .. } => format!(
                "arm `{}` with {}: {why}",
                arm.name,
                canonical(keys, setting).trim_end().replace('\n', ", ")
            ),
        })
}

/// The scenario's world with every scenario-wide parameter of `setting` applied, checked as
/// a whole (`world_settings::check_world`) as a scenario's own tables are.
pub(crate) fn apply_world(
    scenario: &Scenario,
    keys: &[String],
    setting: &Setting,
) -> Result<LoopSettings, String> {
    let wide: Vec<(&str, &Value)> = keys
        .iter()
        .zip(setting)
        .filter(|(k, _)| settings::find(k).is_some_and(|s| s.is_scenario_wide()))
        .map(|(k, v)| (k.as_str(), v))
        .collect();
    if wide.is_empty() {
        return Ok(scenario.settings.clone());
    }
    scenario
        .settings
        .with_settings(wide.iter().copied(), &scenario.patients)
        .map_err(|e| match e {
            WorldError::Entry { index, why } => {
                format!("{} = {}: {why}", wide[index].0, wide[index].1)
            }
            WorldError::World(f) => format!(
                "{}: {} (with {})",
                f.key_set(|k| keys.iter().any(|set| set == k)),
                f.why,
                canonical(keys, setting).trim_end().replace('\n', ", ")
            ),
        })
}

/// The setting as text: one `key = value` per line (what its hash is taken of).
pub(crate) fn canonical(keys: &[String], setting: &Setting) -> String {
    keys.iter()
        .zip(setting)
        .map(|(k, v)| format!("{k} = {}\n", v.toml()))
        .collect()
}

/// Jobs that share their scenario-wide settings: arms (one per (setting, arm)), where each
/// came from, and the (arm, patient) pairs to simulate.
struct JobGroup {
    world: LoopSettings,
    arms: Vec<Arm>,
    /// Per arm: (setting index, arm index in the scenario).
    origin: Vec<(usize, usize)>,
    jobs: Vec<(usize, usize)>,
}

/// Results of one (scenario, setting, arm) over the requested patients, in id order.
pub(crate) type ArmResults = Vec<PatientResult>;

/// Simulates settings and remembers every result.
pub struct Evaluator {
    parts_dir: PathBuf,
    keys: Vec<String>,
    /// (scenario index, setting text) -> (arm index, patient id) -> result.
    cache: BTreeMap<(usize, String), BTreeMap<(usize, String), PatientResult>>,
    /// Results read back from an interrupted run.
    pub resumed: usize,
    /// Results computed by this run.
    pub computed: usize,
    /// Damaged parts found in the journal and recomputed (for the command to report).
    pub recomputed: Vec<String>,
    progress: bool,
    /// Whose journalled results are read back (`--allow-other-build`).
    pub builds: crate::build::Builds,
}

impl Evaluator {
    pub fn new(parts_dir: &Path, keys: Vec<String>, progress: bool) -> Self {
        Evaluator {
            parts_dir: parts_dir.to_path_buf(),
            keys,
            cache: BTreeMap::new(),
            resumed: 0,
            computed: 0,
            recomputed: Vec::new(),
            progress,
            builds: crate::build::Builds::ThisOnly,
        }
    }

    fn fingerprint(&self, scenario: &Scenario, text: &str) -> String {
        sha256_hex(format!("{}\n{text}", parts::fingerprint(scenario)).as_bytes())
    }

    fn dir(&self, scenario_index: usize, fingerprint: &str) -> PathBuf {
        self.parts_dir
            .join(format!("s{scenario_index}-{}", &fingerprint[..16]))
    }

    /// Reads what the journal holds for (scenario, setting), once.
    fn load(
        &mut self,
        scenario_index: usize,
        scenario: &Scenario,
        text: &str,
    ) -> Result<(), InputError> {
        let key = (scenario_index, text.to_string());
        if self.cache.contains_key(&key) {
            return Ok(());
        }
        let fingerprint = self.fingerprint(scenario, text);
        let dir = self.dir(scenario_index, &fingerprint);
        let mut found = BTreeMap::new();
        let listing = parts::list(&dir)
            .map_err(|e| InputError::new(&dir, "(directory)", format!("cannot list: {e}")))?;
        for path in listing {
            let foreign = "belongs to another setting or other inputs; use --restart to \
                           discard the old results";
            match parts::read_checked(&path, &fingerprint, foreign, self.builds) {
                Ok(part) => {
                    let r = part.result;
                    found.insert((r.arm_index, r.patient_id.clone()), r);
                    self.resumed += 1;
                }
                Err(parts::PartError::Foreign(e)) => return Err(e),
                Err(parts::PartError::Damaged(e)) => {
                    self.recomputed.push(format!("{e}; recomputing it"));
                    let _ = std::fs::remove_file(&path);
                }
            }
        }
        self.cache.insert(key, found);
        Ok(())
    }

    /// Results of every setting on every `arms` x `patients` (indices into the scenario), in
    /// setting order, then arm order; each arm's results in patient-id order. Computes only
    /// what the journal does not hold.
    pub fn run(
        &mut self,
        scenario_index: usize,
        scenario: &Scenario,
        settings: &[Setting],
        arms: &[usize],
        patients: &[usize],
    ) -> anyhow::Result<Vec<Vec<ArmResults>>> {
        let texts = self.compute(scenario_index, scenario, settings, arms, patients)?;
        let mut ids: Vec<&String> = patients.iter().map(|&p| &scenario.patients[p].id).collect();
        ids.sort();
        Ok(texts
            .iter()
            .map(|t| {
                let have = &self.cache[&(scenario_index, t.clone())];
                arms.iter()
                    .map(|&a| {
                        ids.iter()
                            .map(|id| have[&(a, (*id).clone())].clone())
                            .collect()
                    })
                    .collect()
            })
            .collect())
    }

    /// Simulates (and journals) what the journal does not hold yet of every setting on every
    /// `arms` x `patients`; returns the settings' texts.
    pub fn compute(
        &mut self,
        scenario_index: usize,
        scenario: &Scenario,
        settings: &[Setting],
        arms: &[usize],
        patients: &[usize],
    ) -> anyhow::Result<Vec<String>> {
        let texts: Vec<String> = settings.iter().map(|s| canonical(&self.keys, s)).collect();
        for t in &texts {
            self.load(scenario_index, scenario, t)?;
        }
        // The jobs still to do, as arms of one synthetic scenario per distinct set of
        // scenario-wide settings (one in all when no parameter is scenario-wide).
        let mut groups: Vec<JobGroup> = Vec::new();
        for (si, (setting, text)) in settings.iter().zip(&texts).enumerate() {
            // A setting listed twice (Morris trajectories can share points) is simulated once.
            if texts[..si].contains(text) {
                continue;
            }
            let have = &self.cache[&(scenario_index, text.clone())];
            let world = apply_world(scenario, &self.keys, setting)
                .map_err(|e| anyhow::anyhow!("applying a setting: {e}"))?;
            for &a in arms {
                let todo: Vec<usize> = patients
                    .iter()
                    .copied()
                    .filter(|&p| !have.contains_key(&(a, scenario.patients[p].id.clone())))
                    .collect();
                if todo.is_empty() {
                    continue;
                }
                let arm = apply(&scenario.arms[a], &self.keys, setting)
                    .map_err(|e| anyhow::anyhow!("applying a setting: {e}"))?;
                let g = match groups.iter().position(|g| g.world == world) {
                    Some(g) => g,
                    None => {
                        groups.push(JobGroup {
                            world: world.clone(),
                            arms: Vec::new(),
                            origin: Vec::new(),
                            jobs: Vec::new(),
                        });
                        groups.len() - 1
                    }
                };
                let group = &mut groups[g];
                group.arms.push(arm);
                group.origin.push((si, a));
                let j = group.arms.len() - 1;
                group.jobs.extend(todo.into_iter().map(|p| (j, p)));
            }
        }
        let fingerprints: Vec<String> = texts
            .iter()
            .map(|t| self.fingerprint(scenario, t))
            .collect();
        for group in groups {
            self.run_group(scenario_index, scenario, &texts, &fingerprints, group)?;
        }
        Ok(texts)
    }
}

impl Evaluator {
    /// Simulates one group's jobs, journalling each result as it is done.
    fn run_group(
        &mut self,
        scenario_index: usize,
        scenario: &Scenario,
        texts: &[String],
        fingerprints: &[String],
        group: JobGroup,
    ) -> anyhow::Result<()> {
        let JobGroup {
            world,
            arms,
            origin,
            jobs,
        } = group;
        for (si, _) in origin.iter().copied() {
            std::fs::create_dir_all(self.dir(scenario_index, &fingerprints[si]))?;
        }
        let synthetic = Scenario {
            arms,
            settings: world,
            ..scenario.clone()
        };
        let journal_error: Mutex<Option<String>> = Mutex::new(None);
        let journal = |r: &mut PatientResult| {
            let (si, a) = origin[r.arm_index];
            let mut part = r.clone();
            part.arm_index = a;
            part.arm = scenario.arms[a].name.clone();
            let dir = self.dir(scenario_index, &fingerprints[si]);
            if let Err(e) = parts::write(&dir, &part, &fingerprints[si], &scenario.name) {
                journal_error
                    .lock()
                    .expect("not poisoned")
                    .get_or_insert_with(|| format!("writing a part in {}: {e}", dir.display()));
            }
        };
        let options = RunOptions {
            keep_traces: false,
            progress: self.progress,
            ..Default::default()
        };
        let results = engine::run_jobs(&synthetic, &jobs, &options, &journal);
        if let Some(e) = journal_error.into_inner().expect("not poisoned") {
            anyhow::bail!(e);
        }
        self.computed += results.len();
        for mut r in results {
            let (si, a) = origin[r.arm_index];
            r.arm_index = a;
            r.arm = scenario.arms[a].name.clone();
            self.cache
                .get_mut(&(scenario_index, texts[si].clone()))
                .expect("loaded above")
                .insert((a, r.patient_id.clone()), r);
        }
        Ok(())
    }
}

/// The cohort mean of an outcome column over one arm's results; `None` when a patient failed
/// or the column is empty.
pub(crate) fn cell_mean(results: &[PatientResult], column: &str) -> Option<f64> {
    let mut values = Vec::with_capacity(results.len());
    for r in results {
        if r.status != Status::Ok {
            return None;
        }
        values.push(r.outcome.as_ref()?.get(column)?);
    }
    (!values.is_empty()).then(|| crate::stats::mean(&values))
}

/// Failed patients among results.
pub fn failures(results: &[PatientResult]) -> usize {
    results.iter().filter(|r| r.status != Status::Ok).count()
}

/// The screening subset: `n` patients spread evenly over the id-sorted cohort (positions
/// floor(i N / n)), as indices into the scenario's patients.
pub(crate) fn screen_patients(scenario: &Scenario, n: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..scenario.patients.len()).collect();
    order.sort_by(|&a, &b| scenario.patients[a].id.cmp(&scenario.patients[b].id));
    let total = order.len();
    let n = n.min(total);
    (0..n).map(|i| order[i * total / n]).collect()
}
