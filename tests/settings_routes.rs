//! One way in for every setting (src/scenario/settings.rs): a value that reaches an arm by
//! `--settings`, `[[sweeps]]`, a calibration parameter or `trial mdd eval`'s flags is checked
//! by the registry and by the arm's whole-arm checks exactly as in `[[arms]]`, so an arm that
//! cannot run as written is refused (exit 2, file, line and field) instead of running wrong.

mod common;
use common::{root, stderr, trial};
use std::path::{Path, PathBuf};

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Exit 2, every `wanted` fragment in the message, and no output directory written.
fn refused(args: &[&str], wanted: &[&str], out: Option<&Path>) {
    let o = trial(args);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    for w in wanted {
        assert!(stderr(&o).contains(w), "no `{w}` in: {}", stderr(&o));
    }
    if let Some(out) = out {
        assert!(!out.join("summary.csv").exists(), "partial output");
    }
}

fn run_with_settings(scenario: &str, fragment: &Path, out: &Path) -> Vec<String> {
    [
        "run",
        scenario,
        "--settings",
        fragment.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]
    .map(String::from)
    .to_vec()
}

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

#[test]
fn basal_delivery_without_a_rate_is_refused_by_every_route() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    // --settings: every pram-aware arm would deliver no insulin (before, exit 0).
    let f = write(
        tmp.path(),
        "basal.toml",
        "[arms.pramlintide]\ndelivery = \"basal\"\n",
    );
    let args = run_with_settings("scenarios/smoke_mpc.toml", &f, &out);
    refused(
        &strs(&args),
        &[
            "basal.toml:2:",
            "arms.pramlintide.delivery",
            "needs pramlintide.mcg_per_h_per_u_h",
        ],
        Some(&out),
    );
    // [[sweeps]]
    let text = std::fs::read_to_string(root().join("scenarios/smoke_sweep.toml"))
        .unwrap()
        .replace("\"../", &format!("\"{}/", root().display()))
        + "\n[[sweeps]]\narm = \"insulin_only\"\nsetting = \"pramlintide.delivery\"\nvalues = [\"basal\"]\n";
    let s = write(tmp.path(), "sweep.toml", &text);
    refused(
        &[
            "run",
            s.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "-q",
        ],
        &[
            "sweep.toml:",
            "sweeps.setting",
            "needs pramlintide.mcg_per_h_per_u_h",
        ],
        Some(&out),
    );
    // A calibration parameter.
    let protocol = std::fs::read_to_string(root().join("calibration/smoke.toml"))
        .unwrap()
        .replace("../scenarios/", &format!("{}/scenarios/", root().display()))
        + "\n[[parameters]]\nsetting = \"pramlintide.delivery\"\nvalues = [\"fixed_ratio\", \"basal\"]\n";
    let p = write(tmp.path(), "protocol.toml", &protocol);
    refused(
        &[
            "calibrate",
            p.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "-q",
        ],
        &[
            "protocol.toml:",
            "parameters.values",
            "pramlintide.delivery = basal on arm",
        ],
        None,
    );
    assert!(!out.join("parts").exists(), "refused before any work");
}

#[test]
fn an_unaware_model_on_the_independent_arm_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let f = write(
        tmp.path(),
        "unaware.toml",
        "[arms.mpc]\nmodel = \"unaware\"\n",
    );
    let args = run_with_settings("scenarios/smoke_mpc.toml", &f, &out);
    refused(
        &strs(&args),
        &[
            "unaware.toml:2:",
            "arm `independent`",
            "needs controller = \"mpc\" with mpc.model",
        ],
        Some(&out),
    );
}

#[test]
fn a_swept_key_cannot_be_set_again_by_another_route() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let f = write(
        tmp.path(),
        "ratio.toml",
        "[arms.pramlintide]\nmcg_per_u = 9.0\n",
    );
    let args = run_with_settings("scenarios/smoke_sweep.toml", &f, &out);
    refused(
        &strs(&args),
        &["ratio.toml:2:", "is swept on arm `fixed_ratio_aware_4`"],
        Some(&out),
    );
    // A second sweep of the same key on an expanded arm.
    let text = std::fs::read_to_string(root().join("scenarios/smoke_sweep.toml"))
        .unwrap()
        .replace("\"../", &format!("\"{}/", root().display()))
        + "\n[[sweeps]]\narm = \"fixed_ratio_aware_4\"\nsetting = \"pramlintide.mcg_per_u\"\nvalues = [5.0]\n";
    let s = write(tmp.path(), "twice.toml", &text);
    refused(
        &[
            "run",
            s.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "-q",
        ],
        &["twice.toml:", "is swept on arm `fixed_ratio_aware_4`"],
        Some(&out),
    );
    // A calibration parameter over a swept key.
    let protocol = std::fs::read_to_string(root().join("calibration/smoke.toml"))
        .unwrap()
        .replace(
            "../scenarios/smoke_mpc.toml",
            &format!("{}/scenarios/smoke_sweep.toml", root().display()),
        )
        .replace("../scenarios/", &format!("{}/scenarios/", root().display()))
        + "\n[[parameters]]\nsetting = \"pramlintide.mcg_per_u\"\nrange = [3.0, 9.0]\n";
    let p = write(tmp.path(), "protocol.toml", &protocol);
    refused(
        &[
            "calibrate",
            p.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "-q",
        ],
        &["protocol.toml:", "parameters.setting", "is swept on arm"],
        None,
    );
}

#[test]
fn mdd_eval_flags_go_through_the_registry() {
    for (flag, value, wanted) in [
        ("--lockout-min", "5000", "--lockout-min"),
        ("--threshold", "1.5", "--threshold"),
    ] {
        refused(
            &["mdd", "eval", "scenarios/mdd_arms.toml", flag, value],
            &[wanted, "outside [0, "],
            None,
        );
    }
}
