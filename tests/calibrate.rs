//! `trial calibrate` through the binary, on the seconds-long smoke protocol: the same bytes on
//! a second run and on another thread count, a resumed run after SIGKILL equal to an
//! uninterrupted one, leftovers refused without --resume, and the committed protocols' best
//! settings as the MPC's defaults.

mod common;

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
    let md = std::fs::read_to_string(a.join("calibration.md")).unwrap();
    for part in [
        "## Anchors",
        "## Free parameters",
        "## Predictions",
        "Ensemble:",
    ] {
        assert!(md.contains(part), "calibration.md lacks {part}");
    }
    // The fragment applies to a scenario as it is.
    let o = trial(&[
        "run",
        "scenarios/smoke_mpc.toml",
        "--settings",
        a.join("best.toml").to_str().unwrap(),
        "--out",
        tmp.path().join("run").to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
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

/// The MPC's and the detector's defaults are the best setting of the protocol the README
/// names (protocol A): every key of its committed best.toml reads back as the default.
#[test]
fn defaults_are_protocol_a_best_setting() {
    use trial::scenario::settings::{self, Value};
    let text =
        std::fs::read_to_string(root().join("calibration/results/protocol_a/best.toml")).unwrap();
    let parsed: toml::Table = toml::from_str(&text).unwrap();
    let defaults = trial::scenario::default_arms();
    let mut checked = 0;
    for (table, entries) in parsed["arms"].as_table().unwrap() {
        for (key, v) in entries.as_table().unwrap() {
            let s = settings::find(&format!("{table}.{key}")).unwrap();
            let want = match v {
                toml::Value::Float(x) => Value::Number(*x),
                toml::Value::Integer(i) => Value::Number(*i as f64),
                toml::Value::String(w) => Value::Word(w.clone()),
                other => panic!("{other}"),
            };
            let have = defaults.iter().find_map(|a| (s.get)(a)).unwrap();
            assert_eq!(have, want, "{table}.{key}");
            checked += 1;
        }
    }
    assert!(checked >= 5, "{checked}");
}
