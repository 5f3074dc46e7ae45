//! Hazards through the whole pipeline (src/closed_loop/hazards.rs, docs/hazards.md), on
//! scenarios/safety_smoke.toml (every hazard alone on insulin-only, 6:1 aware and announced
//! pump therapy): a baseline arm is byte for byte the arm of the same scenario without
//! hazards; a hazard arm equals its baseline until its hazard first acts and then differs
//! wherever the hazard has something to act on; the bytes do not depend on threads or shards;
//! `trial safety` reports every arm and hazard and refuses runs it cannot pair.

use crate::common;
use common::{assert_refused, root, run_scenario, stderr, trial};
use std::collections::BTreeMap;
use std::path::Path;

/// Per (arm, patient): the rows of traces.csv-like columns read with pyarrow-free parsing of
/// the run's parquet through `trial::run::trace_reader::read_traces`.
fn traces(run: &Path) -> trial::run::trace_reader::Traces {
    trial::run::trace_reader::read_traces(run).unwrap()
}

/// patients.csv lines by arm (the line without its arm-index-dependent parts).
fn patient_rows(run: &Path) -> BTreeMap<String, Vec<String>> {
    let text = std::fs::read_to_string(run.join("patients.csv")).unwrap();
    let mut out: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for line in text.lines().skip(1) {
        let arm = line.split(',').next().unwrap().to_string();
        out.entry(arm).or_default().push(line.to_string());
    }
    out
}

fn safety_smoke_run(dir: &Path, name: &str, extra: &[&str]) -> std::path::PathBuf {
    let run = dir.join(name);
    let mut args = vec!["--traces"];
    args.extend_from_slice(extra);
    let o = run_scenario(&root().join("scenarios/safety_smoke.toml"), &run, &args);
    assert!(o.status.success(), "{}", stderr(&o));
    run
}

#[test]
fn hazards_act_where_they_should_and_nowhere_else() {
    let tmp = tempfile::tempdir().unwrap();
    let run = safety_smoke_run(tmp.path(), "run", &[]);
    // The same scenario without hazards: its arms are the baselines, byte for byte.
    let text = std::fs::read_to_string(root().join("scenarios/safety_smoke.toml")).unwrap();
    let plain_text = text[..text.find("\n[safety]").unwrap()]
        .replace("../cohorts/", &format!("{}/cohorts/", root().display()))
        .replace("../models/", &format!("{}/models/", root().display()));
    let plain_scenario = tmp.path().join("plain.toml");
    std::fs::write(&plain_scenario, plain_text).unwrap();
    let plain = tmp.path().join("plain");
    let o = run_scenario(&plain_scenario, &plain, &["--traces"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (with, without) = (patient_rows(&run), patient_rows(&plain));
    assert_eq!(without.len(), 3);
    for (arm, rows) in &without {
        assert_eq!(&with[arm], rows, "baseline arm {arm}");
    }
    // Without hazards the traces have no hazard column.
    let plain_traces = traces(&plain);
    assert!(
        plain_traces
            .iter()
            .all(|(_, p)| p.values().all(|t| t.hazard.iter().all(String::is_empty)))
    );

    let all = traces(&run);
    let arm = |name: &str| &all.iter().find(|(a, _)| a == name).unwrap().1;
    // Hazards that have nothing to act on in an arm leave it as its baseline: announcement
    // hazards in the unannounced arms, the pramlintide pump's in arms without pramlintide.
    let inert = |arm: &str, hazard: &str| match hazard {
        "bolus_missed" | "bolus_doubled" | "carbs_misestimated" => arm != "pump_therapy",
        "pramlintide_pump_failure" => arm != "fixed_ratio_6_aware",
        _ => false,
    };
    let mut checked = 0;
    for (name, by_patient) in &all {
        let Some((base, hazard)) = name.split_once('+') else {
            continue;
        };
        let baseline = arm(base);
        let mut changed = false;
        for (pid, t) in by_patient {
            let b = &baseline[pid];
            let first = t.hazard.iter().position(|h| !h.is_empty());
            let first = first.unwrap_or(t.minutes.len());
            // Causality: nothing differs before the hazard first acts.
            assert_eq!(t.cgm[..first], b.cgm[..first], "{name} {pid}");
            assert_eq!(t.plasma[..first], b.plasma[..first], "{name} {pid}");
            assert!(t.hazard.iter().all(|h| h.is_empty() || h == hazard));
            changed |= t.cgm != b.cgm || t.plasma != b.plasma || t.insulin != b.insulin;
        }
        let expect_change = !inert(base, hazard);
        assert_eq!(changed, expect_change, "{name}: changed {changed}");
        checked += 1;
    }
    assert_eq!(checked, 3 * 17);

    // Sensor hazards change the CGM, not the body, until the controller responds: in the
    // hazard's first period the plasma is the baseline's, and the CGM differs then
    // (compression, calibration) or later in the window (a drift starts at 0, a stuck sensor
    // holds its first reading).
    for hazard in [
        "sensor_compression_low",
        "sensor_drift",
        "sensor_calibration",
        "sensor_stuck",
    ] {
        let name = format!("insulin_only+{hazard}");
        let t = &arm(&name)["vp001"];
        let b = &arm("insulin_only")["vp001"];
        let k = t.hazard.iter().position(|h| !h.is_empty()).unwrap();
        assert_eq!(t.plasma[k], b.plasma[k], "{hazard}");
        let at_once = t.cgm[k] != b.cgm[k];
        assert_eq!(
            at_once,
            matches!(hazard, "sensor_compression_low" | "sensor_calibration"),
            "{hazard}"
        );
        assert!((k..k + 12).any(|j| t.cgm[j] != b.cgm[j]), "{hazard}");
    }
    // A pump hazard leaves the pump's record as the controller commanded and changes the body.
    let t = &arm("pump_therapy+pump_partial_delivery")["vp001"];
    let b = &arm("pump_therapy")["vp001"];
    let k = t.hazard.iter().position(|h| !h.is_empty()).unwrap();
    assert_eq!(t.insulin[k], b.insulin[k]);
    assert!(
        t.plasma[k + 12..]
            .iter()
            .zip(&b.plasma[k + 12..])
            .any(|(x, y)| x > y)
    );

    // The safety table: every arm x hazard x measure.
    let o = trial(&["safety", run.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(run.join("safety.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 3 * 17 * 6);
    assert!(run.join("safety.parquet").is_file() && run.join("safety.md").is_file());
    // A doubled bolus lowers the announced arm's lowest glucose.
    let row = csv
        .lines()
        .find(|l| l.starts_with("pump_therapy,bolus_doubled,lowest_mg_dl,"))
        .unwrap();
    let diff: f64 = row.split(',').nth(6).unwrap().parse().unwrap();
    assert!(diff < 0.0, "{row}");
}

#[test]
fn hazards_give_the_same_bytes_for_any_threads_and_shards() {
    let tmp = tempfile::tempdir().unwrap();
    // One hazard for one patient only: the others' traces in that arm carry an empty mask.
    let text = std::fs::read_to_string(root().join("scenarios/safety_smoke.toml")).unwrap();
    let one_patient = text
        .replacen(
            "magnitude = 40\n",
            "magnitude = 40\npatients = [\"vp002\"]\n",
            1,
        )
        .replace("../cohorts/", &format!("{}/cohorts/", root().display()))
        .replace("../models/", &format!("{}/models/", root().display()));
    assert_ne!(one_patient, text);
    let scenario = tmp.path().join("s.toml");
    std::fs::write(&scenario, one_patient).unwrap();
    let run = |name: &str, extra: &[&str]| {
        let out = tmp.path().join(name);
        let mut args = vec!["--traces"];
        args.extend_from_slice(extra);
        let o = run_scenario(&scenario, &out, &args);
        assert!(o.status.success(), "{}", stderr(&o));
        out
    };
    let one = run("one", &["--threads", "1"]);
    let two = run("two", &["--threads", "2"]);
    let mut shards = Vec::new();
    for i in 1..=3 {
        let shard = format!("{i}/3");
        shards.push(run(
            &format!("shard{i}"),
            &["--shard", &shard, "--threads", "2"],
        ));
    }
    let merged = tmp.path().join("merged");
    let mut args = vec!["merge"];
    args.extend(shards.iter().map(|s| s.to_str().unwrap()));
    args.extend(["--out", merged.to_str().unwrap()]);
    let o = trial(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    for file in ["patients.csv", "summary.csv", "traces.parquet"] {
        let a = std::fs::read(one.join(file)).unwrap();
        assert_eq!(a, std::fs::read(two.join(file)).unwrap(), "{file}: threads");
        assert_eq!(
            a,
            std::fs::read(merged.join(file)).unwrap(),
            "{file}: shards"
        );
    }
    // run.json names each hazard arm and its baseline, and a merge carries them on, so
    // `trial safety` pairs the merged run as it pairs the unsharded one.
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(merged.join("run.json")).unwrap()).unwrap();
    let pairs = record["hazard_arms"]
        .as_array()
        .expect("hazard_arms in run.json");
    assert!(!pairs.is_empty());
    for p in pairs {
        let (arm, base, hazard) = (
            p["arm"].as_str(),
            p["baseline"].as_str(),
            p["hazard"].as_str(),
        );
        assert_eq!(
            arm.unwrap(),
            format!("{}+{}", base.unwrap(), hazard.unwrap())
        );
    }
    for dir in [&one, &merged] {
        let o = trial(&["safety", dir.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    assert_eq!(
        std::fs::read(one.join("safety.csv")).unwrap(),
        std::fs::read(merged.join("safety.csv")).unwrap()
    );
}

#[test]
fn safety_refuses_runs_it_cannot_pair() {
    let tmp = tempfile::tempdir().unwrap();
    // No traces.
    let bare = tmp.path().join("bare");
    let o = run_scenario(&root().join("scenarios/safety_smoke.toml"), &bare, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_refused(&trial(&["safety", bare.to_str().unwrap()]), &["--traces"]);
    // No hazard arms.
    let smoke = tmp.path().join("smoke");
    let o = run_scenario(&root().join("scenarios/smoke.toml"), &smoke, &["--traces"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_refused(&trial(&["safety", smoke.to_str().unwrap()]), &["[safety]"]);
    assert!(!smoke.join("safety.csv").exists());
}
