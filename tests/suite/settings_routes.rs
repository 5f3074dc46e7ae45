//! One way in for every setting (src/scenario/settings/): a value that
//! reaches an arm or the scenario's shared world by `--settings`, `[[sweeps]]`, a calibration
//! parameter or `trial mdd eval`'s flags is checked by the registry and by the whole-arm and
//! whole-world checks exactly as in the scenario's own tables, so a scenario that cannot run
//! as written is refused (exit 2, file, line and field) instead of running wrong.

use crate::common;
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

#[test]
fn scenario_wide_tables_are_refused_the_same_way_by_every_route() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    // (scenario, fragment, what the refusal says)
    let cases: [(&str, &str, &[&str]); 6] = [
        // The ohsu_code preset's exact pumps have no increment (before: silently ignored).
        (
            "scenarios/ohsu/test_population.toml",
            "[pumps]\ninsulin_increment_u = 0.1\n",
            &["pumps.insulin_increment_u", "set pumps.exact = false"],
        ),
        // The whole-world check: the default increment 0.05 U above a new maximum, named by
        // the key the route set (not the increment it left alone).
        (
            "scenarios/smoke.toml",
            "[pumps]\ninsulin_max_per_step_u = 0.01\n",
            &[
                "pumps.insulin_max_per_step_u",
                "exceeds the maximum per step 0.01 U",
            ],
        ),
        // What the cohort's plant model refuses.
        (
            "scenarios/uva_padova_arms.toml",
            "[simulation]\nstart_glucose_mg_dl = 120\n",
            &["simulation.start_glucose_mg_dl", "a UVA/Padova cohort"],
        ),
        (
            "scenarios/smoke.toml",
            "[sensor]\nlag_min = 5\nkind = \"ohsu\"\n",
            &["sensor.lag_min", "own interstitial step"],
        ),
        (
            "scenarios/smoke.toml",
            "[rescue]\nthreshold_mg_dl = 300\n",
            &["rescue.threshold_mg_dl", "300 is outside [40, 120]"],
        ),
        (
            "scenarios/smoke.toml",
            "[rescue]\nthresold_mg_dl = 60\n",
            &[
                "unknown key `thresold_mg_dl` of [rescue]",
                "threshold_mg_dl",
            ],
        ),
    ];
    for (i, (scenario, fragment, wanted)) in cases.into_iter().enumerate() {
        let name = format!("fragment{i}.toml");
        let f = write_file(tmp.path(), &name, fragment);
        let mut all = vec![format!("{name}:2:")];
        all.extend(wanted.iter().map(|w| w.to_string()));
        let all: Vec<&str> = all.iter().map(String::as_str).collect();
        refused_with_settings(scenario, &f, &out, &all);
        // The same table in the scenario file itself is refused for the same reason (with
        // the ohsu_code preset given to the smoke scenario; the file's own [sensor] goes).
        let preset = if scenario.contains("ohsu") {
            "preset = \"ohsu_code\"\n"
        } else {
            ""
        };
        let in_file = if scenario.contains("uva_padova") {
            scenario
        } else {
            "scenarios/smoke.toml"
        };
        let s = rooted_copy(
            tmp.path(),
            in_file,
            &format!("scenario{i}.toml"),
            |t| {
                format!(
                    "{preset}{}",
                    t.replace("[sensor]\nkind = \"dexcom_g6\"\n", "")
                )
            },
            &format!("\n{fragment}"),
        );
        assert_refused(&trial_on("run", &s, &out), &all[1..]);
        assert!(!out.exists(), "partial output");
    }
    // A calibration parameter takes the same check, before any work.
    let p = with_entry(
        tmp.path(),
        "calibration/smoke.toml",
        "protocol.toml",
        "\n[[parameters]]\nsetting = \"pumps.insulin_max_per_step_u\"\nvalues = [25.0, 0.01]\n",
    );
    assert_refused(
        &trial_on("calibrate", &p, &out),
        &[
            "protocol.toml:",
            "parameters.values",
            "exceeds the maximum per step 0.01 U",
        ],
    );
    assert!(!out.exists(), "refused before any work");
}

#[test]
fn a_scenario_wide_setting_from_a_fragment_takes_effect() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |fragment: Option<&str>, out: &str| {
        let out = tmp.path().join(out);
        let mut args = vec![
            "run".to_string(),
            "scenarios/smoke.toml".into(),
            "--out".into(),
            out.to_str().unwrap().into(),
            "-q".into(),
        ];
        if let Some(text) = fragment {
            let f = write_file(tmp.path(), "rescue.toml", text);
            args.extend(["--settings".into(), f.to_str().unwrap().into()]);
        }
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = trial(&args);
        assert!(o.status.success(), "{}", common::stderr(&o));
        std::fs::read_to_string(out.join("patients.csv")).unwrap()
    };
    let base = run(None, "base");
    let same = run(Some("[rescue]\nthreshold_mg_dl = 70\n"), "same");
    let higher = run(Some("[rescue]\nthreshold_mg_dl = 110\n"), "higher");
    assert_eq!(base, same, "the default value, given, changes nothing");
    assert_ne!(base, higher, "a higher rescue threshold changed nothing");
}
