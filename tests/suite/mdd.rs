//! Meal detection end to end through the binary: the committed weights are reproduced from
//! scratch, a malformed weights file is a clear input error, and the evaluation runs.

use crate::common;

use common::{root, trial};

fn json(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// Acceptance (issue 4): training from scratch, by the command recorded in each committed
/// weights file, reproduces its dataset hash and every weight bit for bit.
#[test]
fn committed_weights_are_reproduced_from_scratch() {
    let tmp = tempfile::tempdir().unwrap();
    for (model, scenario, arm) in [
        (
            "mdd_insulin_only",
            "scenarios/mdd/dataset.toml",
            "insulin_only",
        ),
        (
            "mdd_fixed_ratio",
            "scenarios/mdd/dataset.toml",
            "fixed_ratio_6_aware",
        ),
        (
            "mdd_uva_padova",
            "scenarios/uva_padova/mdd_dataset.toml",
            "insulin_only",
        ),
    ] {
        let data = tmp.path().join(format!("{model}.parquet"));
        let out = tmp.path().join(format!("{model}.json"));
        let o = trial(&[
            "mdd",
            "dataset",
            scenario,
            "--arm",
            arm,
            "--out",
            data.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let o = trial(&[
            "mdd",
            "train",
            data.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--seed",
            "1",
            "--epochs",
            "12",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (ours, committed) = (
            json(&out),
            json(&root().join(format!("models/{model}.json"))),
        );
        assert_eq!(
            ours["training"]["data_sha256"], committed["training"]["data_sha256"],
            "{model}: dataset differs"
        );
        assert_eq!(
            ours["layers"], committed["layers"],
            "{model}: weights differ"
        );
    }
}

#[test]
fn a_malformed_weights_file_is_an_input_error_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("bad_model.json");
    let mut m = json(&root().join("models/mdd_insulin_only.json"));
    m["layers"][0]["b"] = serde_json::json!([1.0]);
    std::fs::write(&bad, m.to_string()).unwrap();
    let scenario = tmp.path().join("s.toml");
    std::fs::write(
        &scenario,
        format!(
            "cohort = {:?}\n[meals]\nsource = \"generate\"\nmin_days = 3\nmax_days = 3\n[[arms]]\nname = \"a\"\ncontroller = \"mpc\"\n[arms.mdd]\nmodel = {:?}\n",
            root().join("cohorts/smoke.csv").to_str().unwrap(),
            bad.to_str().unwrap()
        ),
    )
    .unwrap();
    let out = tmp.path().join("out");
    let o = trial(&[
        "run",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad_model.json") && err.contains("field `layers[0]`"),
        "{err}"
    );
    assert!(!out.exists());
}

#[test]
fn evaluation_reports_the_detector_columns() {
    let o = trial(&["mdd", "eval", "scenarios/mdd/heldout.toml"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("mdd_sensitivity") && text.contains("| insulin_only |"),
        "{text}"
    );
}

/// The estimator's default size uncertainty of a detected meal is the detector's measured
/// relative RMS carbohydrate error on the held-out cohort, rounded to 0.05 (a property of
/// the detector, not a fit to any outcome).
#[test]
fn detected_meal_uncertainty_is_the_detectors_held_out_error() {
    let o = trial(&["mdd", "eval", "scenarios/mdd/heldout.toml"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    let row = text
        .lines()
        .find(|l| l.starts_with("| insulin_only |"))
        .expect("insulin_only row");
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    let rel: f64 = cells[8].split_whitespace().next().unwrap().parse().unwrap();
    let rounded = (rel / 0.05).round() * 0.05;
    let default = trial::closed_loop::controller::mpc::estimator::DETECTED_MEAL_SD_FRACTION;
    eprintln!("held-out relative RMS carbohydrate error {rel} -> {rounded}");
    assert!((rounded - default).abs() < 1e-9, "{rounded} vs {default}");
}
