//! Shards: `--shard I/N` runs a deterministic subset of the cohort and leaves its results as
//! part files beside a `shard.json` manifest; [`merge`] checks that a set of shard
//! directories is one complete, consistent run and returns its results in the order an
//! unsharded run has, so the merged tables are byte-identical to it.
//!
//! Assignment rule: sort the cohort's patient ids (byte order); the patient at 0-based
//! position k belongs to shard (k mod N) + 1. Shards are balanced to within one patient and
//! the subset depends only on the ids, never on the order of the cohort file.

use crate::error::{InputError, parse_json};
use crate::patient_result::PatientResult;
use crate::run::parts;
use crate::scenario::InputFile;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub(crate) const MANIFEST: &str = "shard.json";
pub(crate) const PARTS_DIR: &str = "parts";
const FORMAT: &str = "trial-shard 1";

/// Shard I of N (1 <= I <= N).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShardSpec {
    pub index: usize,
    pub count: usize,
}

impl std::str::FromStr for ShardSpec {
    type Err = String;
    /// `I/N` (I counts from 1), `index0=I/N` (I counts from 0, as HTCondor's `$(Process)`), or
    /// `auto/N` (the index the scheduler gives the task: [`SCHEDULERS`]). See README, "Shards".
    fn from_str(s: &str) -> Result<Self, String> {
        Self::parse_with(s, &|k| std::env::var(k).ok())
    }
}

/// The task index each scheduler gives an array task, in the environment, and how it counts.
pub(crate) struct SchedulerIndex {
    pub scheduler: &'static str,
    pub variable: &'static str,
    /// The variable holding the array's first index (Slurm), subtracted; `None`: from 0.
    pub first: Option<&'static str>,
}

/// What `--shard auto/N` reads. Exactly one must be set.
pub(crate) const SCHEDULERS: [SchedulerIndex; 3] = [
    SchedulerIndex {
        scheduler: "Slurm",
        variable: "SLURM_ARRAY_TASK_ID",
        first: Some("SLURM_ARRAY_TASK_MIN"),
    },
    SchedulerIndex {
        scheduler: "PBS Pro (qsub -J 0-<N-1>)",
        variable: "PBS_ARRAY_INDEX",
        first: None,
    },
    SchedulerIndex {
        scheduler: "a Kubernetes indexed Job",
        variable: "JOB_COMPLETION_INDEX",
        first: None,
    },
];

impl ShardSpec {
    /// [`FromStr`](std::str::FromStr) with the environment given (for tests).
    pub fn parse_with(s: &str, env: &dyn Fn(&str) -> Option<String>) -> Result<Self, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("expected I/N (e.g. 2/4), auto/N or index0=I/N, got `{s}`"))?;
        let whole = |v: &str, what: &str| {
            v.trim()
                .parse::<usize>()
                .map_err(|_| format!("{what} `{v}` is not a whole number"))
        };
        let count = whole(n, "shard count")?;
        if count == 0 {
            return Err("the shard count must be at least 1".into());
        }
        let index0 = if i.trim() == "auto" {
            Self::scheduler_index(env)?
        } else if let Some(zero_based) = i.trim().strip_prefix("index0=") {
            whole(zero_based, "shard index")?
        } else {
            let index = whole(i, "shard index")?;
            if index == 0 {
                return Err(format!(
                    "need 1 <= I <= N, got 0/{count} (shards count from 1; write \
                     index0=I/N for an index that counts from 0)"
                ));
            }
            index - 1
        };
        if index0 >= count {
            return Err(format!(
                "shard {} of {count} does not exist (need 1 <= I <= N; the index counted from \
                 0 is {index0})",
                index0 + 1
            ));
        }
        Ok(ShardSpec {
            index: index0 + 1,
            count,
        })
    }

    /// The 0-based task index from the one scheduler variable that is set.
    fn scheduler_index(env: &dyn Fn(&str) -> Option<String>) -> Result<usize, String> {
        let set: Vec<&SchedulerIndex> = SCHEDULERS
            .iter()
            .filter(|s| env(s.variable).is_some())
            .collect();
        let names = || {
            SCHEDULERS
                .iter()
                .map(|s| s.variable)
                .collect::<Vec<_>>()
                .join(", ")
        };
        let s = match set.as_slice() {
            [one] => *one,
            [] => return Err(format!("--shard auto/N needs one of {} set", names())),
            many => {
                return Err(format!(
                    "--shard auto/N found more than one scheduler index set ({}): give I/N",
                    many.iter()
                        .map(|s| s.variable)
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            }
        };
        let read = |var: &str| -> Result<usize, String> {
            let v = env(var).unwrap_or_default();
            v.trim()
                .parse::<usize>()
                .map_err(|_| format!("{var} = `{v}` ({}) is not a whole number", s.scheduler))
        };
        let id = read(s.variable)?;
        let first = match s.first {
            Some(var) if env(var).is_some() => read(var)?,
            Some(var) => return Err(format!("{} is set but {var} is not", s.variable)),
            None => 0,
        };
        id.checked_sub(first).ok_or_else(|| {
            format!(
                "{} = {id} is below the array's first index {first}",
                s.variable
            )
        })
    }
}

impl ShardSpec {
    /// The ids (sorted) of the patients of this shard.
    pub fn select(&self, ids: &[String]) -> Vec<String> {
        let mut sorted = ids.to_vec();
        sorted.sort();
        sorted
            .into_iter()
            .enumerate()
            .filter(|(k, _)| k % self.count == self.index - 1)
            .map(|(_, id)| id)
            .collect()
    }
}

/// `shard.json`: what a shard ran, so that merge can check it has the whole run.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    pub format: String,
    pub scenario: String,
    pub fingerprint: String,
    pub shard: usize,
    pub shards: usize,
    pub arms: Vec<String>,
    /// The `[safety]` design's hazard arms, as run.json records them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub hazard_arms: Vec<crate::scenario::hazards::HazardArm>,
    /// Every patient of the run (all shards), sorted.
    pub cohort: Vec<String>,
    /// This shard's patients, sorted.
    pub patients: Vec<String>,
    pub traces: bool,
    /// The glucose the outcome rows are computed on (the merged summary says it).
    #[serde(default)]
    pub outcome_signal: crate::closed_loop::OutcomeSignal,
    pub inputs: Vec<ManifestInput>,
}

#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ManifestInput {
    pub role: String,
    pub path: PathBuf,
    pub sha256: String,
}

impl From<&InputFile> for ManifestInput {
    fn from(i: &InputFile) -> Self {
        ManifestInput {
            role: i.role.to_string(),
            path: i.path.clone(),
            sha256: i.sha256.clone(),
        }
    }
}

impl Manifest {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        scenario: &str,
        fingerprint: &str,
        spec: ShardSpec,
        arms: Vec<String>,
        cohort: &[String],
        traces: bool,
        inputs: &[InputFile],
    ) -> Self {
        let mut all = cohort.to_vec();
        all.sort();
        Manifest {
            format: FORMAT.into(),
            scenario: scenario.into(),
            fingerprint: fingerprint.into(),
            shard: spec.index,
            shards: spec.count,
            arms,
            hazard_arms: Vec::new(),
            patients: spec.select(cohort),
            cohort: all,
            traces,
            outcome_signal: Default::default(),
            inputs: inputs.iter().map(ManifestInput::from).collect(),
        }
    }
}

/// Reads a shard directory's manifest.
pub fn read_manifest(dir: &Path) -> Result<Manifest, InputError> {
    let path = dir.join(MANIFEST);
    if !dir.is_dir() {
        return Err(InputError::new(
            dir,
            "(directory)",
            "is not a directory (give the --out directories of `trial run --shard`)",
        ));
    }
    let text = crate::input_file::read_to_string(&path, "(file)").map_err(|mut e| {
        e.message
            .push_str(" (is this the output of `trial run --shard`?)");
        e
    })?;
    let m: Manifest = parse_json(text.as_bytes(), "(syntax)")
        .map_err(|e| InputError::new(&path, e.field, e.message).at(e.line, e.column))?;
    if m.format != FORMAT {
        return Err(InputError::new(
            &path,
            "format",
            format!("expected \"{FORMAT}\", got {:?}", m.format),
        ));
    }
    if m.shards == 0 || m.shard == 0 || m.shard > m.shards {
        return Err(InputError::new(
            &path,
            "shard",
            format!("shard {} of {} is not a valid shard", m.shard, m.shards),
        ));
    }
    Ok(m)
}

/// A complete run assembled from shard directories.
pub struct Merged {
    pub manifest: Manifest,
    pub results: Vec<PatientResult>,
    /// Source hashes of other builds whose parts were merged (only with
    /// `--allow-other-build`).
    pub other_builds: Vec<String>,
}

/// Checks that `dirs` are the N shards of one run and returns its results, sorted as an
/// unsharded run sorts them.
pub fn merge(dirs: &[PathBuf], builds: crate::build::Builds) -> Result<Merged, InputError> {
    if dirs.is_empty() {
        return Err(InputError::arg(
            "PARTS",
            "give at least one shard directory",
        ));
    }
    let manifests = dirs
        .iter()
        .map(|d| Ok((d, read_manifest(d)?)))
        .collect::<Result<Vec<_>, InputError>>()?;
    let (first_dir, first) = &manifests[0];
    let mut seen: Vec<Option<&Path>> = vec![None; first.shards];
    for (dir, m) in &manifests {
        let path = dir.join(MANIFEST);
        let differs = |field: &str, what: &str| {
            InputError::new(
                &path,
                field,
                format!(
                    "{what} differs from {}: these shards are not parts of one run",
                    first_dir.join(MANIFEST).display()
                ),
            )
        };
        if m.fingerprint != first.fingerprint {
            return Err(differs("fingerprint", "the inputs, seed or trial version"));
        }
        if m.shards != first.shards {
            return Err(differs("shards", "the shard count"));
        }
        if m.arms != first.arms {
            return Err(differs("arms", "the list of arms"));
        }
        if m.cohort != first.cohort {
            return Err(differs("cohort", "the cohort"));
        }
        if m.traces != first.traces {
            return Err(differs("traces", "whether traces were kept"));
        }
        let expected = ShardSpec {
            index: m.shard,
            count: m.shards,
        }
        .select(&m.cohort);
        if m.patients != expected {
            return Err(InputError::new(
                &path,
                "patients",
                format!(
                    "do not follow the shard rule for shard {}/{}",
                    m.shard, m.shards
                ),
            ));
        }
        if let Some(other) = seen[m.shard - 1] {
            return Err(InputError::new(
                &path,
                "shard",
                format!(
                    "shard {}/{} is given twice (also {})",
                    m.shard,
                    m.shards,
                    other.display()
                ),
            ));
        }
        seen[m.shard - 1] = Some(dir);
    }
    let missing: Vec<String> = seen
        .iter()
        .enumerate()
        .filter(|(_, s)| s.is_none())
        .map(|(i, _)| (i + 1).to_string())
        .collect();
    if !missing.is_empty() {
        return Err(InputError::arg(
            "PARTS",
            format!(
                "shard(s) {} of {} missing",
                missing.join(", "),
                first.shards
            ),
        ));
    }

    let mut results = Vec::new();
    let mut other_builds = Vec::new();
    for (dir, m) in &manifests {
        for (arm_index, arm) in m.arms.iter().enumerate() {
            for id in &m.patients {
                let path = dir.join(PARTS_DIR).join(parts::file_name(arm_index, id));
                if !path.is_file() {
                    return Err(InputError::new(
                        &path,
                        "(file)",
                        format!(
                            "missing: shard {}/{} has no result for patient `{id}` in arm \
                             `{arm}` (it did not finish; rerun it with --resume)",
                            m.shard, m.shards
                        ),
                    ));
                }
                // Its index and patient are checked against its name, which was built from
                // the manifest's.
                let part = parts::read_checked(
                    &path,
                    &m.fingerprint,
                    "differs from the shard's manifest (written by another run)",
                    builds,
                )?;
                if part.build != crate::build::SOURCE_SHA256 && !other_builds.contains(&part.build)
                {
                    other_builds.push(part.build.clone());
                }
                let wrong = |field: &str, msg: String| Err(InputError::new(&path, field, msg));
                if let Err(why) = crate::plausibility::check_result(&part.result) {
                    return wrong(
                        "outcome_bits",
                        format!("{why}: no simulation computes that (the part was edited)"),
                    );
                }
                if &part.result.arm != arm {
                    return wrong("arm", format!("is `{}`, expected `{arm}`", part.result.arm));
                }
                if m.traces && part.result.trace.is_none() {
                    return wrong(
                        "trace_steps",
                        "the shard kept traces but this part has none".into(),
                    );
                }
                let mut result = part.result;
                result.spill_trace(part.path);
                results.push(result);
            }
        }
    }
    crate::run::engine::sort(&mut results);
    Ok(Merged {
        manifest: first.clone(),
        results,
        other_builds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_cohort_whatever_its_order() {
        let ids: Vec<String> = (0..11).map(|i| format!("p{i:02}")).collect();
        let mut reversed = ids.clone();
        reversed.reverse();
        let mut all = Vec::new();
        for index in 1..=4 {
            let spec = ShardSpec { index, count: 4 };
            let part = spec.select(&ids);
            assert_eq!(part, spec.select(&reversed));
            assert!((2..=3).contains(&part.len()));
            all.extend(part);
        }
        all.sort();
        assert_eq!(all, ids);
    }

    #[test]
    fn shard_specs_are_checked() {
        assert_eq!(
            "2/4".parse::<ShardSpec>(),
            Ok(ShardSpec { index: 2, count: 4 })
        );
        for bad in ["0/4", "5/4", "1/0", "x/2", "3", "-1/2", "index0=4/4"] {
            assert!(bad.parse::<ShardSpec>().is_err(), "{bad}");
        }
        assert_eq!(
            "index0=0/4".parse::<ShardSpec>(),
            Ok(ShardSpec { index: 1, count: 4 })
        );
    }

    fn env_of(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let map: std::collections::BTreeMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| map.get(k).cloned()
    }

    #[test]
    fn auto_reads_each_schedulers_index_and_refuses_a_missing_or_bad_one() {
        let auto = |pairs: &[(&str, &str)]| ShardSpec::parse_with("auto/4", &env_of(pairs));
        let shard = |index| Ok(ShardSpec { index, count: 4 });
        // Slurm counts from the array's first index, whatever it is.
        for first in [0, 1, 7] {
            for k in 0..4 {
                let (id, min) = ((first + k).to_string(), first.to_string());
                let e = [
                    ("SLURM_ARRAY_TASK_ID", id.as_str()),
                    ("SLURM_ARRAY_TASK_MIN", &min),
                ];
                assert_eq!(auto(&e), shard(k + 1));
            }
        }
        assert_eq!(auto(&[("PBS_ARRAY_INDEX", "0")]), shard(1));
        assert_eq!(auto(&[("JOB_COMPLETION_INDEX", "3")]), shard(4));
        for bad in [
            &[][..],
            &[("JOB_COMPLETION_INDEX", "4")],
            &[("JOB_COMPLETION_INDEX", "x")],
            &[("PBS_ARRAY_INDEX", "1"), ("JOB_COMPLETION_INDEX", "1")],
            &[("SLURM_ARRAY_TASK_ID", "2")],
            &[("SLURM_ARRAY_TASK_ID", "0"), ("SLURM_ARRAY_TASK_MIN", "1")],
        ] {
            assert!(auto(bad).is_err(), "{bad:?}");
        }
    }

    /// The `--shard` argument each committed recipe passes, with the values its scheduler
    /// substitutes or sets for task k of 4, names shard k + 1: the recipes and the parser agree.
    #[test]
    fn every_committed_recipe_passes_each_task_its_own_shard() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        type Values = fn(usize) -> Vec<(&'static str, String)>;
        // (file, the argument as written, what the scheduler substitutes in it, what it
        // sets in the environment), for a 4-task array.
        let cases: [(&str, &str, Values, Values); 4] = [
            (
                "contrib/slurm/trial-array.sbatch",
                "\"$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT\"",
                |k| {
                    // submit.sh submits --array=1-N.
                    vec![
                        ("$SLURM_ARRAY_TASK_ID", (k + 1).to_string()),
                        ("$SLURM_ARRAY_TASK_COUNT", "4".into()),
                    ]
                },
                |_| vec![],
            ),
            (
                "contrib/pbs/trial-array.pbs",
                "\"auto/$TRIAL_SHARDS\"",
                |_| vec![("$TRIAL_SHARDS", "4".into())],
                |k| vec![("PBS_ARRAY_INDEX", k.to_string())],
            ),
            (
                "contrib/kubernetes/trial-indexed-job.yaml",
                "\"auto/4\"",
                |_| vec![],
                |k| vec![("JOB_COMPLETION_INDEX", k.to_string())],
            ),
            (
                "contrib/htcondor/trial.sub",
                "index0=$(Process)/$(shards)",
                |k| vec![("$(Process)", k.to_string()), ("$(shards)", "4".into())],
                |_| vec![],
            ),
        ];
        for (file, written, substituted, environment) in cases {
            let text = std::fs::read_to_string(root.join(file)).unwrap();
            assert!(
                text.contains(&format!("--shard {written}")),
                "{file} passes --shard {written}"
            );
            let mut seen = Vec::new();
            for k in 0..4 {
                let mut arg = written.trim_matches('"').to_string();
                for (from, to) in substituted(k) {
                    arg = arg.replace(from, &to);
                }
                let env = environment(k);
                let lookup = |v: &str| env.iter().find(|(a, _)| *a == v).map(|(_, b)| b.clone());
                seen.push(ShardSpec::parse_with(&arg, &lookup).unwrap().index);
            }
            assert_eq!(seen, [1, 2, 3, 4], "{file}");
        }
    }
}
