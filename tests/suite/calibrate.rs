//! `trial calibrate` through the binary, on the seconds-long smoke protocol: the same bytes on
//! a second run and on another thread count, a resumed run after SIGKILL equal to an
//! uninterrupted one, leftovers refused without --resume, and the committed protocols' best
//! settings as the MPC's defaults.

use crate::common;

use common::{root, stderr, trial};
use std::path::Path;

const OUTPUTS: [&str; 7] = [
    "calibration.md",
    "evaluations.csv",
    "evaluations.parquet",
    "ensemble.csv",
    "predictions.csv",
    "predictions.parquet",
    "best.toml",
];

fn calibrate(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "calibrate",
        "calibration/smoke.toml",
        "--out",
        out.to_str().unwrap(),
        "-q",
    ];
    args.extend_from_slice(extra);
    trial(&args)
}

fn same_outputs(a: &Path, b: &Path) {
    for f in OUTPUTS {
        let (x, y) = (
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
        );
        assert!(
            x == y,
            "{f} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

/// calibration.md in `dir` has every one of `parts`; returns it.
fn has_sections(dir: &Path, parts: &[&str]) -> String {
    let md = std::fs::read_to_string(dir.join("calibration.md")).unwrap();
    for part in parts {
        assert!(md.contains(part), "calibration.md lacks {part}");
    }
    md
}

/// The calibration's best.toml applies to a scenario as it is (`trial run --settings`).
fn best_applies_to_smoke_mpc(dir: &Path, out: &Path) {
    let o = trial(&[
        "run",
        "scenarios/smoke_mpc.toml",
        "--settings",
        dir.join("best.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_calibration_writes_the_same_bytes_twice_and_on_any_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("c"),
    );
    for (dir, threads) in [(&a, "2"), (&b, "2"), (&c, "1")] {
        let o = calibrate(dir, &["--threads", threads]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    same_outputs(&a, &b);
    same_outputs(&a, &c);
    assert!(
        !a.join("parts").exists(),
        "a finished calibration removes its journal"
    );
    has_sections(
        &a,
        &[
            "## Anchors",
            "## Free parameters",
            "## Predictions",
            "Ensemble:",
        ],
    );
    best_applies_to_smoke_mpc(&a, &tmp.path().join("run"));
}

/// Protocol D's machinery (objective and limits, prescreen, no grid, a pinned scenario-wide
/// reading, Morris): the same bytes on one and two threads, every section present, the
/// pinned reading in best.toml as a scenario table, and the fragment applicable to a run.
#[test]
fn an_objective_calibration_with_sensitivity_writes_the_same_bytes_on_any_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    for (dir, threads) in [(&a, "2"), (&b, "1")] {
        let o = trial(&[
            "calibrate",
            "calibration/smoke_objective.toml",
            "--out",
            dir.to_str().unwrap(),
            "-q",
            "--threads",
            threads,
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    same_outputs(&a, &b);
    for f in ["sensitivity.csv", "sensitivity.parquet"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
    let md = has_sections(
        &a,
        &[
            "## Objective",
            "## Does pramlintide help?",
            "## Sensitivity (Morris elementary effects)",
            "Successive halving",
        ],
    );
    assert!(
        !md.contains("## Anchors"),
        "an objective protocol has no anchors"
    );
    let best = std::fs::read_to_string(a.join("best.toml")).unwrap();
    assert!(best.contains("[sensor]\nkind = \"ohsu\""), "{best}");
    let evaluations = std::fs::read_to_string(a.join("evaluations.csv")).unwrap();
    assert!(evaluations.lines().any(|l| l.contains(",prescreen,")));
    best_applies_to_smoke_mpc(&a, &tmp.path().join("run"));
}

/// Copies every file of `from` (a shard's parts directory: its journal.json and one
/// directory per setting) into `to`, keeping the layout, as `cp -r` would.
fn merge_parts(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        let target = to.join(path.file_name().unwrap());
        if path.is_dir() {
            merge_parts(&path, &target);
        } else {
            std::fs::copy(&path, target).unwrap();
        }
    }
}

/// `--shard I/N` computes a share of the batch phases; the shards' journals merged and
/// resumed give the unsharded calibration's bytes, with the batch read back, not simulated.
#[test]
fn sharded_calibrations_merge_to_the_unsharded_bytes() {
    for protocol in ["calibration/smoke.toml", "calibration/smoke_objective.toml"] {
        let tmp = tempfile::tempdir().unwrap();
        let whole = tmp.path().join("whole");
        let o = trial(&[
            "calibrate",
            protocol,
            "--out",
            whole.to_str().unwrap(),
            "-q",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        let merged = tmp.path().join("merged");
        std::fs::create_dir_all(merged.join("parts")).unwrap();
        for shard in ["1/2", "2/2"] {
            let out = tmp.path().join(shard.replace('/', "of"));
            let o = trial(&[
                "calibrate",
                protocol,
                "--out",
                out.to_str().unwrap(),
                "--shard",
                shard,
            ]);
            assert!(o.status.success(), "{}", stderr(&o));
            assert!(stderr(&o).contains("batch settings"), "{}", stderr(&o));
            assert!(
                !out.join("calibration.md").exists(),
                "a shard writes no report"
            );
            merge_parts(&out.join("parts"), &merged.join("parts"));
        }
        let o = trial(&[
            "calibrate",
            protocol,
            "--out",
            merged.to_str().unwrap(),
            "--resume",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        same_outputs(&whole, &merged);
        let run: serde_json::Value =
            serde_json::from_slice(&std::fs::read(merged.join("run.json")).unwrap()).unwrap();
        assert!(run["results_read_back"].as_u64().unwrap() > 0, "{run}");
    }
}

#[test]
fn a_killed_calibration_resumes_to_the_same_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let (whole, killed) = (tmp.path().join("whole"), tmp.path().join("killed"));
    let o = calibrate(&whole, &[]);
    assert!(o.status.success(), "{}", stderr(&o));

    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_trial"))
        .args([
            "calibrate",
            "calibration/smoke.toml",
            "--out",
            killed.to_str().unwrap(),
            "--threads",
            "1",
            "-q",
        ])
        .current_dir(root())
        .spawn()
        .unwrap();
    // Wait until some results are journalled, then kill -9.
    let parts = killed.join("parts");
    let started = std::time::Instant::now();
    loop {
        let n: usize = std::fs::read_dir(&parts)
            .map(|d| {
                d.filter_map(Result::ok)
                    .map(|e| common::count_parts(&e.path()))
                    .sum()
            })
            .unwrap_or(0);
        if n >= 20 {
            break;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the calibration finished before it could be killed"
        );
        assert!(started.elapsed().as_secs() < 120, "no part files appeared");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!killed.join("calibration.md").exists());

    // Leftovers without --resume are refused, with nothing written.
    let o = calibrate(&killed, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--resume"), "{}", stderr(&o));
    assert!(!killed.join("calibration.md").exists());

    let o = calibrate(&killed, &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    same_outputs(&whole, &killed);
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(killed.join("run.json")).unwrap()).unwrap();
    assert!(
        run["results_read_back"].as_u64().unwrap() >= 20,
        "{}",
        run["results_read_back"]
    );
}

/// The rule of calibration/README.md ("How the defaults are chosen"), computed from the
/// committed results: for protocols A, B and D, how many of protocol A's seven insulin-only
/// anchors each one's best setting meets within tolerance (from its predictions.csv, which
/// holds every Table 3 cell of the best setting); the most wins, ties to fewer free
/// constants, then to the earlier letter.
fn protocol_the_rule_picks() -> (String, Vec<(String, usize, usize)>) {
    let protocol_a: toml::Table = toml::from_str(
        &std::fs::read_to_string(root().join("calibration/protocol_a.toml")).unwrap(),
    )
    .unwrap();
    let anchors: Vec<(String, String, String, f64)> = protocol_a["anchors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| {
            let t = |k: &str| a[k].as_str().unwrap().to_string();
            (
                t("table"),
                t("arm"),
                t("cell"),
                a["tolerance"].as_float().unwrap(),
            )
        })
        .collect();
    assert_eq!(anchors.len(), 7);
    let mut scores = Vec::new();
    for name in ["protocol_a", "protocol_b", "protocol_d"] {
        let spec: toml::Table = toml::from_str(
            &std::fs::read_to_string(root().join(format!("calibration/{name}.toml"))).unwrap(),
        )
        .unwrap();
        let free = spec["parameters"].as_array().unwrap().len();
        let mut rdr = csv::Reader::from_path(
            root().join(format!("calibration/results/{name}/predictions.csv")),
        )
        .unwrap();
        let headers = rdr.headers().unwrap().clone();
        let col = |n: &str| headers.iter().position(|h| h == n).unwrap();
        let rows: Vec<csv::StringRecord> = rdr.records().map(Result::unwrap).collect();
        let met = anchors
            .iter()
            .filter(|(table, arm, cell, tol)| {
                let r = rows
                    .iter()
                    .find(|r| {
                        &r[col("table")] == table
                            && &r[col("arm")] == arm
                            && &r[col("cell")] == cell
                    })
                    .unwrap_or_else(|| panic!("{name} predicts no {table}.{arm}.{cell}"));
                let best: f64 = r[col("best")].parse().unwrap();
                let published: f64 = r[col("published")].parse().unwrap();
                (best - published).abs() <= *tol
            })
            .count();
        scores.push((name.to_string(), met, free));
    }
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| {
        scores[b]
            .1
            .cmp(&scores[a].1)
            .then(scores[a].2.cmp(&scores[b].2))
            .then(a.cmp(&b))
    });
    (scores[order[0]].0.clone(), scores)
}

/// The defaults are the best setting of the protocol the rule picks: every arm key of its
/// committed best.toml reads back as the built-in default, and every scenario-wide key as the
/// setting of the paper's scenarios (scenarios/table3.toml and table4.toml).
#[test]
fn defaults_are_the_best_setting_of_the_protocol_the_rule_picks() {
    use trial::scenario::settings::{self, Value};
    let (chosen, scores) = protocol_the_rule_picks();
    println!("anchors met (protocol, met, free constants): {scores:?}; chosen {chosen}");
    let text =
        std::fs::read_to_string(root().join(format!("calibration/results/{chosen}/best.toml")))
            .unwrap();
    let parsed: toml::Table = toml::from_str(&text).unwrap();
    let defaults = trial::scenario::default_arms();
    let papers: Vec<trial::scenario::Scenario> = ["table3", "table4"]
        .iter()
        .map(|t| trial::scenario::load(&root().join(format!("scenarios/{t}.toml"))).unwrap())
        .collect();
    let value = |v: &toml::Value| match v {
        toml::Value::Float(x) => Value::Number(*x),
        toml::Value::Integer(i) => Value::Number(*i as f64),
        toml::Value::String(w) => Value::Word(w.clone()),
        other => panic!("{other}"),
    };
    let mut checked = 0;
    for (table, entries) in &parsed {
        let arm_tables: Vec<(String, &toml::Value)> = if table == "arms" {
            entries
                .as_table()
                .unwrap()
                .iter()
                .map(|(k, v)| (k.clone(), v))
                .collect()
        } else {
            vec![(table.clone(), entries)]
        };
        for (t, entries) in arm_tables {
            for (key, v) in entries.as_table().unwrap() {
                let s = settings::find(&format!("{t}.{key}")).unwrap();
                if s.is_scenario_wide() {
                    for p in &papers {
                        let have = s.value_in(&p.settings, &p.arms).unwrap();
                        assert_eq!(have, value(v), "{t}.{key} in {}", p.name);
                    }
                } else {
                    let have = defaults.iter().find_map(|a| (s.get)(a)).unwrap();
                    assert_eq!(have, value(v), "{t}.{key}");
                }
                checked += 1;
            }
        }
    }
    assert!(checked >= 5, "{checked}");
}

/// A protocol's `world` puts every scenario it names in that world, as `trial run --world`
/// does: the smoke protocol with `world = "free_living"` loads its scenario with the
/// free-living world's settings, and without it with the scenario's own (plain) world.
#[test]
fn a_protocols_world_replaces_its_scenarios_world() {
    use trial::scenario::spec::World;
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("calibration/smoke.toml"))
        .unwrap()
        .replace("\"../", &format!("\"{}/", root().display()));
    let with_world = tmp.path().join("with_world.toml");
    std::fs::write(
        &with_world,
        text.replacen(
            "name = \"smoke\"",
            "name = \"smoke\"\nworld = \"free_living\"",
            1,
        ),
    )
    .unwrap();
    let without = tmp.path().join("without.toml");
    std::fs::write(&without, &text).unwrap();
    let scenario = root().join("scenarios/smoke_mpc.toml");
    let p = trial::calibrate::protocol::load(&with_world).unwrap();
    assert_eq!(p.world, Some(World::FreeLiving));
    let free = trial::scenario::load_with(&scenario, None, Some(World::FreeLiving)).unwrap();
    assert_eq!(p.scenario.settings, free.settings);
    let q = trial::calibrate::protocol::load(&without).unwrap();
    assert_eq!(q.world, None);
    assert_eq!(
        q.scenario.settings,
        trial::scenario::load(&scenario).unwrap().settings
    );
    assert_ne!(q.scenario.settings, free.settings);
}
