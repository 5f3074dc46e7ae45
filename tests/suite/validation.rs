//! `trial validate` on a committed validation scenario run for a few patients: every number
//! of its table is recomputed here from the run's patients.csv and the published values, by
//! other code than the command's; and a bad trials file is refused with its line.

use crate::common;

use common::{root, stderr, trial};
use std::collections::BTreeMap;

/// patients.csv as (arm, patient) -> column -> value.
fn patients(path: &std::path::Path) -> BTreeMap<(String, String), BTreeMap<String, f64>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    let mut rows = BTreeMap::new();
    for rec in r.records() {
        let rec = rec.unwrap();
        let values = header
            .iter()
            .zip(rec.iter())
            .filter_map(|(h, v)| v.parse::<f64>().ok().map(|x| (h.clone(), x)))
            .collect();
        rows.insert((rec[0].to_string(), rec[1].to_string()), values);
    }
    rows
}

#[test]
fn validate_sets_our_arms_and_paired_effect_beside_the_published_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let runs = dir.path().join("runs");
    let scenario = root().join("validation/haidar2020.toml");
    let o = trial(&[
        "run",
        scenario.to_str().unwrap(),
        "--patients",
        "vp001,vp002,vp003,vp004,vp005",
        "--out",
        runs.join("haidar2020").to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let trials = dir.path().join("trials.toml");
    std::fs::write(
        &trials,
        format!(
            "[[trials]]\nname = \"h\"\nsource = \"test\"\nscenario = \"{}\"\n\
             [[trials.arms]]\narm = \"insulin_alone\"\nlabel = \"A\"\nrole = \"control\"\n\
             n = 28\ntir = [74, 18]\n\
             [[trials.arms]]\narm = \"insulin_pramlintide_6\"\nlabel = \"B\"\n\
             role = \"treatment\"\nn = 28\ntir = [84, 13]\n\
             [[trials.effects]]\narm = \"insulin_pramlintide_6\"\nversus = \"insulin_alone\"\n\
             tir = 10\nci95 = [5, 15]\n",
            scenario.display()
        ),
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = trial(&[
        "validate",
        trials.to_str().unwrap(),
        "--runs",
        runs.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["validation.md", "validation.csv", "validation.parquet"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let rows = patients(&runs.join("haidar2020/patients.csv"));
    let tir = |arm: &str| -> Vec<f64> {
        rows.iter()
            .filter(|((a, _), _)| a == arm)
            .map(|(_, v)| v["pct_70_180"])
            .collect()
    };
    let mean = |xs: &[f64]| xs.iter().sum::<f64>() / xs.len() as f64;
    let (a, b) = (tir("insulin_alone"), tir("insulin_pramlintide_6"));
    assert_eq!((a.len(), b.len()), (5, 5));
    let diffs: Vec<f64> = b.iter().zip(&a).map(|(x, y)| x - y).collect();

    let mut table = csv::Reader::from_path(out.join("validation.csv")).unwrap();
    let header: Vec<String> = table.headers().unwrap().iter().map(String::from).collect();
    let col = |rec: &csv::StringRecord, name: &str| -> String {
        rec[header.iter().position(|h| h == name).unwrap()].to_string()
    };
    let num = |rec: &csv::StringRecord, name: &str| col(rec, name).parse::<f64>().unwrap();
    let recs: Vec<csv::StringRecord> = table.records().map(Result::unwrap).collect();
    assert_eq!(recs.len(), 3);
    // The control arm: published interval 74 +- 1.96 x 18 / sqrt 28; ours the plain mean.
    let half = 1.96 * 18.0 / 28f64.sqrt();
    assert!((num(&recs[0], "published_ci_low") - (74.0 - half)).abs() < 1e-9);
    assert!((num(&recs[0], "ours_tir") - mean(&a)).abs() < 1e-9);
    assert_eq!(num(&recs[0], "ours_n"), 5.0);
    let inside = (74.0 - half..=74.0 + half).contains(&mean(&a));
    assert_eq!(
        col(&recs[0], "verdict"),
        if inside { "inside" } else { "outside" }
    );
    assert!((num(&recs[1], "ours_tir") - mean(&b)).abs() < 1e-9);
    // The effect: the mean of the paired differences, with a t interval around it
    // (t(0.975, 4) = 2.776).
    let d = mean(&diffs);
    assert_eq!(col(&recs[2], "kind"), "effect");
    assert!((num(&recs[2], "ours_tir") - d).abs() < 1e-9);
    let sd = (diffs.iter().map(|x| (x - d).powi(2)).sum::<f64>() / 4.0).sqrt();
    let t_half = 2.776_445 * sd / 5f64.sqrt();
    assert!((num(&recs[2], "ours_ci_high") - (d + t_half)).abs() < 1e-4);
    let sign = if d > 0.0 {
        "same sign"
    } else {
        "opposite sign"
    };
    let within = if (5.0..=15.0).contains(&d) {
        "inside"
    } else {
        "outside"
    };
    assert_eq!(col(&recs[2], "verdict"), format!("{sign}, {within}"));
}

#[test]
fn a_trials_file_naming_an_unknown_field_is_refused_at_its_line() {
    let dir = tempfile::tempdir().unwrap();
    let trials = dir.path().join("trials.toml");
    std::fs::write(
        &trials,
        "[[trials]]\nname = \"x\"\nsource = \"s\"\nscenario = \"x.toml\"\narms = []\nsize = 3\n",
    )
    .unwrap();
    let o = trial(&["validate", trials.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("trials.toml:6") && e.contains("size"), "{e}");
}

/// The realism ladder's free-living rung is `world = "free_living"`: the ladder scenario (in
/// the plain world) with the rung's fragment and in the free-living world (as `--world
/// free_living` puts it) give the same shared settings (so the ladder's
/// table and the world's runs describe one world).
#[test]
fn the_ladders_free_living_rung_is_the_free_living_world() {
    let ladder = root().join("validation/ladder");
    let mut with_rung = trial::scenario::load(&ladder.join("ladder.toml")).unwrap();
    trial::scenario::arms::apply_settings_file(
        &mut with_rung,
        &ladder.join("8_intraday_profile.toml"),
    )
    .unwrap();
    let with_world = trial::scenario::load_with(
        &ladder.join("ladder.toml"),
        None,
        Some(trial::scenario::spec::World::FreeLiving),
    )
    .unwrap();
    assert_eq!(with_rung.settings, with_world.settings);
    // And the world is not today's.
    let plain = trial::scenario::load(&ladder.join("ladder.toml")).unwrap();
    assert_ne!(plain.settings, with_world.settings);
}

/// Protocol W's published cells (`validation/published/tir.toml`) are the validation suite's
/// (`validation/trials.toml`): every trial a table, every arm its [mean, SD], nothing else.
#[test]
fn protocol_ws_published_cells_are_the_validation_trials() {
    let read = |p: &str| -> toml::Table {
        toml::from_str(&std::fs::read_to_string(root().join(p)).unwrap()).unwrap()
    };
    let trials = read("validation/trials.toml");
    let published = read("validation/published/tir.toml");
    let trials = trials["trials"].as_array().unwrap();
    assert_eq!(
        published.len() - 1,
        trials.len(),
        "one table per trial, and `source`"
    );
    for t in trials {
        let name = t["name"].as_str().unwrap();
        let table = published[name]
            .as_table()
            .unwrap_or_else(|| panic!("no table {name}"));
        let arms: Vec<&str> = table["arms"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a.as_str().unwrap())
            .collect();
        let cells = table["cells"]["pct_70_180"].as_array().unwrap();
        let ours: Vec<(&str, f64, f64)> = t["arms"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| {
                let tir = a["tir"].as_array().unwrap();
                let num = |v: &toml::Value| v.as_float().or(v.as_integer().map(|i| i as f64));
                (
                    a["arm"].as_str().unwrap(),
                    num(&tir[0]).unwrap(),
                    num(&tir[1]).unwrap(),
                )
            })
            .collect();
        assert_eq!(arms, ours.iter().map(|o| o.0).collect::<Vec<_>>(), "{name}");
        for ((_, mean, sd), cell) in ours.iter().zip(cells) {
            let cell = cell.as_array().unwrap();
            assert_eq!(cell[0].as_float().unwrap(), *mean, "{name}");
            assert_eq!(cell[1].as_float().unwrap(), *sd, "{name}");
        }
    }
}

/// A calibration takes each predicted arm from the first prediction scenario with its name,
/// so two scenarios with different arms of one name are refused (Boughton's fully closed arm
/// was once named as Garcia-Tirado's, and took its results).
#[test]
fn a_calibration_refuses_two_different_prediction_arms_of_one_name() {
    let dir = tempfile::tempdir().unwrap();
    let here = format!("{}/", root().display());
    let absolute = |text: String| text.replace("\"../", &format!("\"{here}"));
    let boughton = absolute(
        std::fs::read_to_string(root().join("validation/boughton2023.toml"))
            .unwrap()
            .replace("\"fcl_home\"", "\"fcl\""),
    );
    let renamed = dir.path().join("boughton_fcl.toml");
    std::fs::write(&renamed, boughton).unwrap();
    let protocol =
        absolute(std::fs::read_to_string(root().join("calibration/protocol_w.toml")).unwrap())
            .replace(
                &format!("\"{here}validation/boughton2023.toml\""),
                &format!("\"{}\"", renamed.display()),
            );
    assert!(protocol.contains("boughton_fcl.toml"));
    let path = dir.path().join("w.toml");
    std::fs::write(&path, protocol).unwrap();
    let o = trial(&[
        "calibrate",
        path.to_str().unwrap(),
        "--out",
        dir.path().join("out").to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("w.toml:") && e.contains("both have an arm `fcl`"),
        "{e}"
    );
    assert!(!dir.path().join("out").exists());
}

/// Rule 6 of calibration/README.md ("Which world the defaults use"), recomputed from the
/// committed validation tables of both worlds (`make validate`, `make validate-plain`) by this
/// file's own reading of them: over the control arms only, the sum of ((ours - published) /
/// the published 95% CI's half-width)^2; the smaller score's world is the default, a tie
/// keeps the plain world.
#[test]
fn the_default_world_is_the_one_rule_6_picks() {
    let score = |world: &str| -> (f64, usize) {
        let path = root().join(format!("validation/results/{world}/validation.csv"));
        let mut r = csv::Reader::from_path(&path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
        let h = r.headers().unwrap().clone();
        let col = |name: &str| h.iter().position(|c| c == name).unwrap();
        let (kind, role, tir, lo, hi, ours) = (
            col("kind"),
            col("role"),
            col("published_tir"),
            col("published_ci_low"),
            col("published_ci_high"),
            col("ours_tir"),
        );
        let (mut sum, mut arms) = (0.0, 0);
        for rec in r.records() {
            let rec = rec.unwrap();
            if &rec[kind] != "arm" || &rec[role] != "control" {
                continue;
            }
            let num = |i: usize| rec[i].parse::<f64>().unwrap();
            let half_width = (num(hi) - num(lo)) / 2.0;
            sum += ((num(ours) - num(tir)) / half_width).powi(2);
            arms += 1;
        }
        (sum, arms)
    };
    let (plain, n_plain) = score("plain");
    let (free_living, n_free) = score("free_living");
    assert_eq!(n_plain, n_free, "both tables have the same control arms");
    assert!(n_plain >= 4, "the suite's four control arms: {n_plain}");
    let chosen = if free_living < plain {
        trial::scenario::spec::World::FreeLiving
    } else {
        trial::scenario::spec::World::Plain
    };
    assert_eq!(
        trial::scenario::spec::World::DEFAULT,
        chosen,
        "rule 6 scores: plain {plain:.1}, free living {free_living:.1}"
    );
}
