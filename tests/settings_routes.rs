//! One way in for every setting (src/scenario/settings.rs): a value that reaches an arm by
//! `--settings`, `[[sweeps]]`, a calibration parameter or `trial mdd eval`'s flags is checked
//! by the registry and by the arm's whole-arm checks exactly as in `[[arms]]`, so an arm that
//! cannot run as written is refused (exit 2, file, line and field) instead of running wrong.

mod common;
use common::{assert_refused, rooted_copy, trial, trial_on, write_file};
use std::path::Path;

/// `trial run SCENARIO --settings FRAGMENT`, refused with `wanted`, and nothing written.
fn refused_with_settings(scenario: &str, fragment: &Path, out: &Path, wanted: &[&str]) {
    let o = trial(&[
        "run",
        scenario,
        "--settings",
        fragment.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert_refused(&o, wanted);
    assert!(!out.join("summary.csv").exists(), "partial output");
}

/// A sweep or parameter entry appended to a committed file.
fn with_entry(dir: &Path, rel: &str, name: &str, entry: &str) -> std::path::PathBuf {
    rooted_copy(dir, rel, name, |t| t, entry)
}

#[test]
fn basal_delivery_without_a_rate_is_refused_by_every_route() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    // --settings: every pram-aware arm would deliver no insulin (before, exit 0).
    let f = write_file(
        tmp.path(),
        "basal.toml",
        "[arms.pramlintide]\ndelivery = \"basal\"\n",
    );
    refused_with_settings(
        "scenarios/smoke_mpc.toml",
        &f,
        &out,
        &[
            "basal.toml:2:",
            "arms.pramlintide.delivery",
            "needs pramlintide.mcg_per_h_per_u_h",
        ],
    );
    let s = with_entry(
        tmp.path(),
        "scenarios/smoke_sweep.toml",
        "sweep.toml",
        "\n[[sweeps]]\narm = \"insulin_only\"\nsetting = \"pramlintide.delivery\"\nvalues = [\"basal\"]\n",
    );
    assert_refused(
        &trial_on("run", &s, &out),
        &[
            "sweep.toml:",
            "sweeps.setting",
            "needs pramlintide.mcg_per_h_per_u_h",
        ],
    );
    assert!(!out.exists(), "partial output");
    let p = with_entry(
        tmp.path(),
        "calibration/smoke.toml",
        "protocol.toml",
        "\n[[parameters]]\nsetting = \"pramlintide.delivery\"\nvalues = [\"fixed_ratio\", \"basal\"]\n",
    );
    assert_refused(
        &trial_on("calibrate", &p, &out),
        &[
            "protocol.toml:",
            "parameters.values",
            "pramlintide.delivery = basal on arm",
        ],
    );
    assert!(!out.exists(), "refused before any work");
}

#[test]
fn an_unaware_model_on_the_independent_arm_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let f = write_file(
        tmp.path(),
        "unaware.toml",
        "[arms.mpc]\nmodel = \"unaware\"\n",
    );
    refused_with_settings(
        "scenarios/smoke_mpc.toml",
        &f,
        &tmp.path().join("out"),
        &[
            "unaware.toml:2:",
            "arm `independent`",
            "needs controller = \"mpc\" with mpc.model",
        ],
    );
}

#[test]
fn a_swept_key_cannot_be_set_again_by_another_route() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let f = write_file(
        tmp.path(),
        "ratio.toml",
        "[arms.pramlintide]\nmcg_per_u = 9.0\n",
    );
    refused_with_settings(
        "scenarios/smoke_sweep.toml",
        &f,
        &out,
        &["ratio.toml:2:", "is swept on arm `fixed_ratio_aware_4`"],
    );
    // A second sweep of the same key on an expanded arm.
    let s = with_entry(
        tmp.path(),
        "scenarios/smoke_sweep.toml",
        "twice.toml",
        "\n[[sweeps]]\narm = \"fixed_ratio_aware_4\"\nsetting = \"pramlintide.mcg_per_u\"\nvalues = [5.0]\n",
    );
    assert_refused(
        &trial_on("run", &s, &out),
        &["twice.toml:", "is swept on arm `fixed_ratio_aware_4`"],
    );
    // A calibration parameter over a swept key.
    let p = rooted_copy(
        tmp.path(),
        "calibration/smoke.toml",
        "protocol.toml",
        |t| t.replace("scenarios/smoke_mpc.toml", "scenarios/smoke_sweep.toml"),
        "\n[[parameters]]\nsetting = \"pramlintide.mcg_per_u\"\nrange = [3.0, 9.0]\n",
    );
    assert_refused(
        &trial_on("calibrate", &p, &out),
        &["protocol.toml:", "parameters.setting", "is swept on arm"],
    );
}

#[test]
fn mdd_eval_flags_go_through_the_registry() {
    for (flag, value) in [("--lockout-min", "5000"), ("--threshold", "1.5")] {
        let o = trial(&["mdd", "eval", "scenarios/mdd_arms.toml", flag, value]);
        assert_refused(&o, &[flag, "outside [0, "]);
    }
}
