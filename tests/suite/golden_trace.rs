//! The golden trace: every 5-min step of `tests/scenarios/golden_trace.toml` (six MPC arms
//! covering each path of the controller step, two patients, one day) against
//! `tests/golden/mpc_trace.csv`, which the code wrote before the MPC step was made faster
//! (docs/performance.md). Plasma glucose and CGM must lie within 1e-9 mg/dL of it, and
//! insulin, pramlintide and meal boluses within 1e-9 U (or mcg): issue 21's allowance for a
//! faster method that rounds differently (the detector's own tanh does: its meal boluses,
//! before the pump's rounding, move by about 1e-15 U). A deliberate change of the model
//! regenerates the file (`UPDATE_GOLDEN=1 cargo test --release --test suite golden_trace::`); a
//! change meant to be only faster must never need that.

use crate::common;
use common::root;

const COLUMNS: [&str; 5] = [
    "plasma_glucose_mg_dl",
    "cgm_mg_dl",
    "insulin_u",
    "pramlintide_mcg",
    "mdd_bolus_u",
];

/// Rows `arm,patient_id,minutes,<COLUMNS>` of today's code.
fn todays_rows() -> Vec<(String, String, u32, [f64; 5])> {
    let mut scenario =
        trial::scenario::load(&root().join("tests/scenarios/golden_trace.toml")).unwrap();
    scenario
        .patients
        .retain(|p| p.id == "vp001" || p.id == "vp002");
    assert_eq!(scenario.patients.len(), 2);
    let options = trial::run::engine::RunOptions {
        keep_traces: true,
        progress: false,
        ..Default::default()
    };
    let mut rows = Vec::new();
    for r in trial::run::engine::run(&scenario, &options) {
        let t = r.trace.as_ref().expect("traces kept");
        for k in 0..t.plasma_glucose_mg_dl.len() {
            rows.push((
                r.arm.clone(),
                r.patient_id.clone(),
                5 * k as u32,
                [
                    t.plasma_glucose_mg_dl[k],
                    t.cgm_mg_dl[k],
                    t.insulin_u[k],
                    t.pramlintide_mcg[k],
                    t.mdd_bolus_u[k],
                ],
            ));
        }
    }
    rows
}

/// Issue 21's allowance: mg/dL for glucose, U or mcg for the doses.
const TOLERANCE: f64 = 1e-9;

#[test]
fn the_mpc_arms_reproduce_the_golden_trace() {
    let golden = root().join("tests/golden/mpc_trace.csv");
    let rows = todays_rows();
    if std::env::var("UPDATE_GOLDEN").is_ok() {
        let mut text = format!("arm,patient_id,minutes,{}\n", COLUMNS.join(","));
        for (arm, id, minutes, v) in &rows {
            let values: Vec<String> = v.iter().map(|x| format!("{x:?}")).collect();
            text += &format!("{arm},{id},{minutes},{}\n", values.join(","));
        }
        std::fs::write(&golden, text).unwrap();
    }
    let text = std::fs::read_to_string(&golden).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        format!("arm,patient_id,minutes,{}", COLUMNS.join(","))
    );
    let want: Vec<&str> = lines.collect();
    assert_eq!(want.len(), rows.len(), "rows in {}", golden.display());
    // Every difference, so that a failure says how far today's code is and where it
    // starts to be beyond the tolerance.
    let mut worst = [0.0f64; 5];
    let mut first: Option<String> = None;
    for (line, (arm, id, minutes, got)) in want.iter().zip(&rows) {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(
            (f[0], f[1], f[2]),
            (arm.as_str(), id.as_str(), &*minutes.to_string())
        );
        for c in 0..5 {
            let old: f64 = f[3 + c].parse().unwrap();
            let d = (old - got[c]).abs();
            worst[c] = worst[c].max(d);
            if d.is_nan() || d > TOLERANCE {
                first.get_or_insert_with(|| format!("{arm} {id} minute {minutes} {}", COLUMNS[c]));
            }
        }
    }
    assert!(
        first.is_none(),
        "beyond {TOLERANCE} of the golden trace from {}; largest differences {:?} ({COLUMNS:?})",
        first.unwrap_or_default(),
        worst
    );
    // The trace exercises what it is for: detections with boluses, pramlintide delivered.
    let boluses = rows.iter().filter(|r| r.3[4] > 0.0).count();
    let pramlintide = rows.iter().filter(|r| r.3[3] > 0.0).count();
    assert!(
        boluses >= 10 && pramlintide >= 1000,
        "{boluses} boluses, {pramlintide}"
    );
}
