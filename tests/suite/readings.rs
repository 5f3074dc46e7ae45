//! The structural readings of docs/model.md (the OHSU sensor, the circadian cycle, the meal
//! dosing readings, the insulin-on-board curve, the outcome signal) through the whole pipeline:
//! written out at their defaults they change nothing, byte for byte; each other reading
//! changes the results; a scenario-wide reading is refused inside an arm.

use crate::common;

use common::{root, run_scenario, stderr};
use std::path::{Path, PathBuf};

/// A 6-patient, 3-day scenario with the meal detector on in an insulin-only and a pram-aware
/// arm; `world`, `mpc_extra` and `mdd_extra` are TOML inserted at the top level and into both
/// arms' `[arms.mpc]` and `[arms.mdd]`.
fn scenario(dir: &Path, name: &str, world: &str, mpc_extra: &str, mdd_extra: &str) -> PathBuf {
    let cohort = root().join("cohorts/smoke.csv");
    let model = root().join("models/mdd_insulin_only.json");
    let arm = |arm_name: &str, aware: bool| {
        format!(
            "[[arms]]\nname = \"{arm_name}\"\ncontroller = \"mpc\"\n[arms.announce]\nfraction = 0.0\n\
             [arms.mpc]\nmodel = \"{}\"\n{mpc_extra}\n[arms.mdd]\nmodel = {:?}\n{mdd_extra}\n{}",
            if aware { "aware" } else { "unaware" },
            model.display(),
            if aware {
                "[arms.pramlintide]\ndelivery = \"fixed_ratio\"\nmcg_per_u = 6.0\n"
            } else {
                ""
            }
        )
    };
    let text = format!(
        "name = \"{name}\"\nseed = 3\ncohort = {:?}\n\n[meals]\nsource = \"generate\"\nmin_days = 3\n\
         max_days = 3\n\n{world}\n\n{}\n{}",
        cohort.display(),
        arm("insulin_only", false),
        arm("aware", true)
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

fn patients_csv(scenario: &Path, out: &Path) -> String {
    let o = run_scenario(scenario, out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::read_to_string(out.join("patients.csv")).unwrap()
}

const NOISY: &str = "[sensor]\nkind = \"dexcom_g6\"\n";

#[test]
fn every_reading_written_at_its_default_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let base = scenario(dir.path(), "base", NOISY, "", "");
    let explicit = scenario(
        dir.path(),
        "explicit",
        &format!(
            "{NOISY}\n[circadian]\namplitude = 0.0\nphase = \"subject_number\"\n\n[outcomes]\nsignal = \"cgm\"\n"
        ),
        "iob_curve = \"linear_4h\"\n",
        "twin_start = \"estimate\"\ndose = \"ratio\"\nratio_fraction = 0.5\n",
    );
    let a = patients_csv(&base, &dir.path().join("a"));
    let b = patients_csv(&explicit, &dir.path().join("b"));
    assert_eq!(a.replace("base", ""), b.replace("explicit", ""));
}

#[test]
fn every_other_reading_changes_the_results() {
    let dir = tempfile::tempdir().unwrap();
    let base = patients_csv(
        &scenario(dir.path(), "base", NOISY, "", ""),
        &dir.path().join("base"),
    );
    let cases: [(&str, String, &str, &str); 8] = [
        ("ohsu_sensor", "[sensor]\nkind = \"ohsu\"\n".into(), "", ""),
        (
            "circadian",
            format!("{NOISY}[circadian]\namplitude = 0.2\n"),
            "",
            "",
        ),
        (
            "circadian_random",
            format!("{NOISY}[circadian]\namplitude = 0.2\nphase = \"random\"\n"),
            "",
            "",
        ),
        (
            "plasma",
            format!("{NOISY}[outcomes]\nsignal = \"plasma\"\n"),
            "",
            "",
        ),
        (
            "iob_ohsu_2022",
            NOISY.into(),
            "iob_curve = \"ohsu_2022\"\nmax_iob_fraction_tdi = 0.025\n",
            "",
        ),
        ("twin", NOISY.into(), "", "dose = \"twin\"\n"),
        (
            "twin_basal",
            NOISY.into(),
            "",
            "dose = \"twin\"\ntwin_start = \"basal\"\n",
        ),
        ("ratio_fraction", NOISY.into(), "", "ratio_fraction = 0.9\n"),
    ];
    let mut seen = vec![base.replace("base", "")];
    for (name, world, mpc, mdd) in &cases {
        let out = dir.path().join(name);
        let csv = patients_csv(&scenario(dir.path(), name, world, mpc, mdd), &out);
        let csv = csv.replace(name, "");
        assert!(!seen.contains(&csv), "{name} changed nothing");
        seen.push(csv);
        if *name == "plasma" {
            let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
            assert!(md.contains("Glucose rows on plasma glucose"), "{md}");
            let o = common::trial(&["compare", out.to_str().unwrap()]);
            assert!(o.status.success(), "{}", stderr(&o));
            let compared = String::from_utf8_lossy(&o.stdout);
            assert!(
                compared.contains("Glucose rows on plasma glucose."),
                "{compared}"
            );
        }
    }
    // With no IOB limit and the twin's doses, nothing reads the IOB curve.
    let unlimited = scenario(
        dir.path(),
        "iob_unlimited",
        NOISY,
        "iob_curve = \"ohsu_2022\"\nmax_iob_fraction_tdi = \"none\"\n",
        "dose = \"twin\"\n",
    );
    let unlimited_base = scenario(
        dir.path(),
        "iob_unlimited_base",
        NOISY,
        "max_iob_fraction_tdi = \"none\"\n",
        "dose = \"twin\"\n",
    );
    assert_eq!(
        patients_csv(&unlimited, &dir.path().join("u1")).replace("iob_unlimited", ""),
        patients_csv(&unlimited_base, &dir.path().join("u2")).replace("iob_unlimited_base", "")
    );
}

#[test]
fn scenario_wide_readings_are_refused_in_an_arm_and_the_ohsu_sensor_refuses_a_lag() {
    let dir = tempfile::tempdir().unwrap();
    let in_arm = scenario(dir.path(), "in_arm", NOISY, "", "");
    let text = std::fs::read_to_string(&in_arm).unwrap().replacen(
        "[arms.announce]",
        "[arms.sensor]\nkind = \"ohsu\"\n[arms.announce]",
        1,
    );
    std::fs::write(&in_arm, text).unwrap();
    let o = run_scenario(&in_arm, &dir.path().join("x"), &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("unknown field `sensor`"),
        "{}",
        stderr(&o)
    );
    assert!(!dir.path().join("x").exists());
    // A sweep reaches the registry, which refuses a scenario-wide key the same way.
    let swept = scenario(dir.path(), "swept", NOISY, "", "");
    let text = std::fs::read_to_string(&swept).unwrap()
        + "\n[[sweeps]]\narm = \"aware\"\nsetting = \"sensor.kind\"\nvalues = [\"ohsu\"]\n";
    std::fs::write(&swept, text).unwrap();
    let o = run_scenario(&swept, &dir.path().join("w"), &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("scenario-wide"), "{}", stderr(&o));
    assert!(!dir.path().join("w").exists());

    let lag = scenario(
        dir.path(),
        "lag",
        "[sensor]\nkind = \"ohsu\"\nlag_min = 10\n",
        "",
        "",
    );
    let o = run_scenario(&lag, &dir.path().join("y"), &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("sensor.lag_min"), "{}", stderr(&o));

    let amplitude = scenario(dir.path(), "amp", "[circadian]\namplitude = 0.7\n", "", "");
    let o = run_scenario(&amplitude, &dir.path().join("z"), &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("amp.toml:11:") && stderr(&o).contains("circadian.amplitude"),
        "{}",
        stderr(&o)
    );
}
