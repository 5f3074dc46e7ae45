//! Meal detection end to end through the binary: the committed weights are reproduced from
//! scratch, a malformed weights file is a clear input error, and the evaluation runs.

mod common;

use common::{root, trial};

fn json(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// Acceptance (issue 4): training from scratch, by the command recorded in each committed
/// weights file, reproduces its dataset hash and every weight bit for bit.
#[test]
fn committed_weights_are_reproduced_from_scratch() {
    let tmp = tempfile::tempdir().unwrap();
    for (model, arm) in [
        ("mdd_insulin_only", "insulin_only"),
        ("mdd_fixed_ratio", "fixed_ratio_6_aware"),
    ] {
        let data = tmp.path().join(format!("{model}.parquet"));
        let out = tmp.path().join(format!("{model}.json"));
        let o = trial(&[
            "mdd",
            "dataset",
            "scenarios/mdd/dataset.toml",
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

/// Parses the insulin-only row of `trial mdd eval`: (sensitivity, FP/day) means.
fn eval_row(args: &[&str]) -> (f64, f64) {
    let o = trial(args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    let row = text
        .lines()
        .find(|l| l.starts_with("| insulin_only |"))
        .expect("insulin_only row");
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    let mean = |c: &str| c.split_whitespace().next().unwrap().parse::<f64>().unwrap();
    (mean(cells[3]), mean(cells[4]))
}

/// Calibration step 3 (README "Calibration"): on the held-out cohort's insulin-only arm, the
/// default threshold and lock-out are the grid point nearest the seed's sensitivity 0.51 and
/// 0.81 false positives a day (relative distance |s - 0.51|/0.51 + |fp - 0.81|/0.81).
#[test]
fn default_threshold_and_lockout_are_the_calibrated_grid_point() {
    let mut best = (f64::INFINITY, 0.0, 0);
    for lockout in [30, 60, 120] {
        for threshold in [0.45, 0.55, 0.65, 0.75] {
            let (t, l) = (threshold.to_string(), lockout.to_string());
            let (s, fp) = eval_row(&[
                "mdd",
                "eval",
                "scenarios/mdd/heldout.toml",
                "--threshold",
                &t,
                "--lockout-min",
                &l,
            ]);
            let d = (s - 0.51).abs() / 0.51 + (fp - 0.81).abs() / 0.81;
            eprintln!(
                "threshold {threshold} lock-out {lockout}: sensitivity {s}, FP/day {fp}, distance {d:.3}"
            );
            if d < best.0 {
                best = (d, threshold, lockout);
            }
        }
    }
    // The scenario's arm sets neither, so eval runs the defaults.
    let defaults = eval_row(&["mdd", "eval", "scenarios/mdd/heldout.toml"]);
    let chosen = eval_row(&[
        "mdd",
        "eval",
        "scenarios/mdd/heldout.toml",
        "--threshold",
        &best.1.to_string(),
        "--lockout-min",
        &best.2.to_string(),
    ]);
    assert_eq!(
        defaults, chosen,
        "defaults are not the calibrated point {best:?}"
    );
}

/// Calibration step 4: with detection on, the dosing objective's upper glucose default is the
/// grid value whose insulin-only TIR on ohsu99 is nearest the seed's 64.1%.
#[test]
fn default_dose_target_is_the_calibrated_grid_value() {
    let scenario = "scenarios/calibration/insulin_only_mdd_dosing.toml";
    let (best, tir) = common::nearest_grid_value(scenario, "dose_high_", 64.1);
    eprintln!("nearest to 64.1%: dose target {best} with TIR {tir:.2}%");
    let default =
        trial::closed_loop::meal_detector::dosing::DosingSettings::default().target_high_mg_dl;
    assert_eq!(best, default);
}
