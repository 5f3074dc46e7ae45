//! The mechanisms behind the pramlintide arms, each with the failure it guards against:
//! a detected meal must not cost TIR by itself (the estimator's handling of its size), the
//! dosing twin's model is a setting that acts, and the independent arm keeps to the label's
//! dose and its daily budget.

use crate::common;

use common::{root, run_scenario, stderr};
use std::collections::BTreeMap;
use std::path::Path;

/// Per arm, per patient: the value of `column` in patients.csv.
fn per_patient(run: &Path, column: &str) -> BTreeMap<String, BTreeMap<String, f64>> {
    let text = std::fs::read_to_string(run.join("patients.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (arm, id, col) = (at("arm"), at("patient_id"), at(column));
    let mut out: BTreeMap<String, BTreeMap<String, f64>> = BTreeMap::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        out.entry(f[arm].to_string())
            .or_default()
            .insert(f[id].to_string(), f[col].parse().unwrap_or(f64::NAN));
    }
    out
}

/// One run of the twin-and-independent scenario with traces, shared by the tests that read it.
fn twin_and_independent() -> &'static Path {
    static RUN: std::sync::OnceLock<tempfile::TempDir> = std::sync::OnceLock::new();
    RUN.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let o = run_scenario(
            &root().join("tests/scenarios/twin_and_independent.toml"),
            &tmp.path().join("run"),
            &["--traces"],
        );
        assert!(o.status.success(), "{}", stderr(&o));
        tmp
    })
    .path()
}

/// Mean and the lower end of the 95% confidence interval of the paired differences b - a.
fn paired(a: &BTreeMap<String, f64>, b: &BTreeMap<String, f64>) -> (f64, f64) {
    let d: Vec<f64> = a.iter().map(|(k, x)| b[k] - x).collect();
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let sd = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    (mean, mean - 1.984 * sd / n.sqrt())
}

/// Issue 10, "detections that hurt": a detector whose carbohydrate enters the MPC's model
/// but which gives no bolus, against no detector, on the whole cohort.
/// - With the data-collection controller (the one the detector was trained and scored with),
///   it does not lower TIR: the paired mean difference is not below zero beyond a
///   non-inferiority margin of 0.5 points at the lower end of its 95% CI.
/// - Taking the detected meal as certain (the estimator before the fix) costs at least 2
///   points more, with that controller and at the defaults: the mechanism the fix removes.
///
/// At the defaults (protocol A's insulin weight, 4x the data-collection one) a detected meal
/// alone still costs about 3 points: that controller under-doses a meal it knows to be
/// finite, and without the detection its integrating disturbance over-predicts the rise
/// (README, "Calibration"). The test prints that figure; it asserts the mechanism.
#[test]
fn a_detected_meal_alone_does_not_cost_tir() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let o = run_scenario(
        &root().join("tests/scenarios/detection_without_bolus.toml"),
        &out,
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let tir = per_patient(&out, "pct_70_180");
    for prefix in ["dc_", ""] {
        let none = &tir[&format!("{prefix}no_detector")];
        let (mean, lower) = paired(none, &tir[&format!("{prefix}detector_no_bolus")]);
        let (old, _) = paired(
            none,
            &tir[&format!("{prefix}detector_no_bolus_certain_meal")],
        );
        let which = if prefix.is_empty() {
            "defaults"
        } else {
            "data-collection controller"
        };
        eprintln!(
            "{which}: TIR, detector without bolus - no detector {mean:+.2} (95% CI lower end \
             {lower:+.2}); with the meal taken as certain {old:+.2}"
        );
        assert!(old < mean - 2.0, "{which}: {old:+.2} vs {mean:+.2}");
        if !prefix.is_empty() {
            assert!(lower > -0.5, "{which}: {mean:+.2}, lower end {lower:+.2}");
        }
    }
}

/// The dosing twin's model is a setting that acts: in the 6:1 pram-aware arm, the
/// insulin-only twin (which does not see the slowed gut) doses more per day than the
/// controller's own pram-aware model.
#[test]
fn the_twin_model_setting_changes_the_aware_arms_meal_doses() {
    let out = twin_and_independent().join("run");
    let u = per_patient(&out, "mdd_u_per_day");
    let mean = |arm: &str| u[arm].values().sum::<f64>() / u[arm].len() as f64;
    let (insulin_only, controller) = (
        mean("aware_twin_insulin_only"),
        mean("aware_twin_controller"),
    );
    eprintln!("MDD U/day: insulin-only twin {insulin_only:.2}, controller twin {controller:.2}");
    assert!(
        insulin_only > 1.2 * controller,
        "{insulin_only} vs {controller}"
    );
}

/// The independent arm's operating point: never more than 60 mcg in a period (the label's
/// largest type 1 dose) and never more than 6 mcg per U of TDI over any 24 h, each up to the
/// pump's carried fraction of one increment.
#[test]
fn the_independent_arm_keeps_to_its_dose_bound_and_daily_budget() {
    let out = twin_and_independent().join("run");
    let cohort = trial::cohort::load(&root().join("cohorts/smoke.csv")).unwrap();
    let traces =
        trial::table::parquet::ParquetFile::read(&out.join("traces.parquet"), "traces").unwrap();
    let (arms, ids) = (
        traces.text("arm").unwrap(),
        traces.text("patient_id").unwrap(),
    );
    let pram = traces.complete_numbers("pramlintide_mcg").unwrap();
    let increment = 0.3;
    let mut worst_day_fraction: f64 = 0.0;
    let mut total = 0.0;
    for p in &cohort {
        let doses: Vec<f64> = (0..pram.len())
            .filter(|&i| arms[i] == "independent" && ids[i] == p.id)
            .map(|i| pram[i])
            .collect();
        assert!(!doses.is_empty());
        let budget = 6.0 * p.therapy.tdir_u_per_day;
        for (k, &d) in doses.iter().enumerate() {
            assert!(d <= 60.0 + increment, "{}: {d} mcg at step {k}", p.id);
            let day: f64 = doses[k.saturating_sub(287)..=k].iter().sum();
            assert!(
                day <= budget + increment,
                "{}: {day} mcg in 24 h, budget {budget}",
                p.id
            );
            worst_day_fraction = worst_day_fraction.max(day / budget);
        }
        total += doses.iter().sum::<f64>();
    }
    eprintln!(
        "largest 24-h pramlintide: {:.2} of the budget",
        worst_day_fraction
    );
    assert!(
        total > 0.0,
        "the independent arm gave no pramlintide at all"
    );
}
