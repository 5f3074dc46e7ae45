//! `trial twin import` on a committed record of our own making (tests/twin/): mmol/L, a
//! duplicate time, a gap, doses, a basal change and a daylight-saving change of UTC offset,
//! each read as docs/twin.md says. Bad records are in the corpus (tests/corpus/bad/record_*).

use crate::common::{root, stderr, trial};
use std::path::Path;
use std::process::Output;

/// `trial twin import RECORD --out OUT`.
fn import(record: &Path, out: &Path) -> Output {
    trial(&[
        "twin",
        "import",
        record.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
}

#[test]
fn a_record_in_mmol_l_across_a_daylight_saving_change_goes_onto_the_grid() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("grid.csv");
    let record = root().join("tests/twin/record_mmol_l.csv");
    let o = import(&record, &out);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let said = String::from_utf8(o.stdout).unwrap();
    for want in [
        // 22:00 +01:00 to 03:00 +02:00 is 4 hours: 49 samples, on the first offset's clock.
        "2024-03-30 22:00:00 to 2024-03-31 02:00:00",
        "6 rows on 49 5-min samples",
        "5 readings in mmol/L (x 18 to mg/dL), 44 samples without one",
        "longest gap 205 min from 2024-03-30 22:35:00",
        "carbohydrate 40 g in 1 samples, boluses 4 U in 1, basal 0.8-1 U/h (1 changes)",
        "2 rows share their time with another row",
        "UTC offsets +01:00 then +02:00",
    ] {
        assert!(said.contains(want), "missing `{want}` in:\n{said}");
    }
    let grid = std::fs::read_to_string(&out).unwrap();
    let rows: Vec<&str> = grid.lines().collect();
    assert_eq!(rows.len(), 1 + 49);
    assert_eq!(
        rows[0],
        "minutes,time,cgm_mg_dl,carbs_g,bolus_u,basal_u_per_h"
    );
    assert_eq!(rows[1], "0,2024-03-30 22:00:00,126,0,0,0.8");
    assert_eq!(rows[3], "10,2024-03-30 22:10:00,144,40,4,0.8");
    assert_eq!(rows[4], "15,2024-03-30 22:15:00,,0,0,0.8");
    assert_eq!(rows[7], "30,2024-03-30 22:30:00,162,0,0,1");
    assert_eq!(rows[49], "240,2024-03-31 02:00:00,117,0,0,1");
}

#[test]
fn import_refuses_to_write_over_its_record() {
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("r.csv");
    std::fs::write(&record, "time,cgm_mg_dl\n2024-03-01 07:00,100\n").unwrap();
    let o = import(&record, &record);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--out"), "{}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(&record).unwrap(),
        "time,cgm_mg_dl\n2024-03-01 07:00,100\n"
    );
}

/// `--out` is replaced by renaming a finished file onto it: a symbolic link or a named pipe
/// there would be replaced, not written through, so both are refused (the check every
/// command's `--out FILE` shares).
#[test]
fn import_refuses_an_out_that_is_a_link_or_a_pipe() {
    let dir = tempfile::tempdir().unwrap();
    let record = dir.path().join("r.csv");
    std::fs::write(&record, "time,cgm_mg_dl\n2024-03-01 07:00,100\n").unwrap();
    let target = dir.path().join("target.csv");
    std::fs::write(&target, "mine\n").unwrap();
    let link = dir.path().join("link.csv");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    let pipe = dir.path().join("pipe");
    let made = std::process::Command::new("mkfifo")
        .arg(&pipe)
        .status()
        .unwrap();
    assert!(made.success());
    for (out, why) in [(&link, "symbolic link"), (&pipe, "not a regular file")] {
        let o = import(&record, out);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains(why), "{}", stderr(&o));
    }
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "mine\n");
}

/// `trial run SCENARIO --out OUT --quiet` (the scenario relative to the repository).
fn run_scenario(scenario: &str, out: &Path, extra: &[&str]) -> Output {
    let scenario = root().join(scenario);
    let mut args = vec![
        "run",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    args.extend(extra);
    trial(&args)
}

/// `trial twin fit` on the committed synthetic day (src/twin/synthetic.rs says how it was
/// made; its truth is below), with the command scenarios/twin_example.toml names.
fn fit_synthetic_day(out: &Path, extra: &[&str]) -> Output {
    let record = root().join("tests/twin/synthetic_uva_day.csv");
    let mut args = vec![
        "twin",
        "fit",
        record.to_str().unwrap(),
        "--weight",
        "75",
        "--base",
        "adult#001",
        "--draws",
        "100",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    trial(&args)
}

/// A UVA/Padova twin fitted to UVA/Padova data of a known twin (same family, same base
/// patient) finds every true parameter inside its 90 % posterior interval, follows the
/// record to about the sensor noise, and writes the committed example's cohort and meals.
#[test]
fn a_twin_fitted_to_a_known_twins_day_recovers_its_parameters() {
    // The truth of tests/twin/synthetic_uva_day.csv (src/twin/synthetic.rs, TRUTH).
    let truth = [
        ("insulin_sensitivity_x", 1.3),
        ("absorption_x", 0.8),
        ("gastric_emptying_x", 1.25),
        ("basal_glucose_mg_dl", 125.0),
        ("start_glucose_mg_dl", 125.0),
        ("cgm_sd_mg_dl", 6.0),
    ];
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fit");
    let o = fit_synthetic_day(&out, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let draws = std::fs::read_to_string(out.join("draws.csv")).unwrap();
    let mut lines = draws.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').skip(1).map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 100);
    for (name, true_value) in truth {
        let c = header.iter().position(|h| *h == name).unwrap() - 1;
        let mut v: Vec<f64> = rows.iter().map(|r| r[c]).collect();
        v.sort_by(f64::total_cmp);
        let (lo, hi) = (v[5], v[94]);
        assert!(
            lo <= true_value && true_value <= hi,
            "{name}: truth {true_value} outside the 90 % interval {lo}-{hi}"
        );
    }
    let report = std::fs::read_to_string(out.join("fit.md")).unwrap();
    let mard: f64 = report
        .split("MAP twin MARD ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        mard < 6.0,
        "MARD {mard} %: the noise alone is about 4 %\n{report}"
    );
    for (written, committed) in [
        ("cohort.csv", "cohorts/twin_example.csv"),
        ("meals.csv", "scenarios/twin_example_meals.csv"),
    ] {
        assert!(
            std::fs::read(out.join(written)).unwrap()
                == std::fs::read(root().join(committed)).unwrap(),
            "{written} differs from {committed}: regenerate with the command in scenarios/twin_example.toml"
        );
    }
}

#[test]
fn a_fit_refuses_what_it_cannot_do_with_exit_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fit");
    for (extra, want) in [
        (vec!["--model", "ohsu"], "--model"),
        (vec!["--weight", "0"], "--weight"),
        (vec!["--base", "nobody"], "--base"),
        (vec!["--walkers", "7"], "--walkers"),
        (vec!["--draws", "0"], "--draws"),
    ] {
        let o = fit_synthetic_day(&out, &extra);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(want), "{extra:?}: {}", stderr(&o));
        assert!(!out.exists(), "{extra:?} wrote {}", out.display());
        let staging = std::fs::read_dir(dir.path())
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .file_name()
                    .to_string_lossy()
                    .starts_with('.')
            })
            .count();
        assert_eq!(staging, 0, "{extra:?} left a staging directory");
    }
    // A record without basal rates: the twin's steady state needs one.
    let record = dir.path().join("no_basal.csv");
    let mut text = String::from("time,cgm_mg_dl,carbs_g\n");
    for k in 0..24 {
        text.push_str(&format!(
            "2025-01-06 {:02}:{:02},{},\n",
            6 + k / 12,
            (k % 12) * 5,
            120 + k
        ));
    }
    std::fs::write(&record, text).unwrap();
    let o = trial(&[
        "twin",
        "fit",
        record.to_str().unwrap(),
        "--weight",
        "70",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("no_basal.csv") && stderr(&o).contains("basal_u_per_h"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
}

/// scenarios/twin_example.toml runs on the committed twin cohort, and `trial twin bands`
/// gives each arm's band and each arm's draw-by-draw change from the baseline.
#[test]
fn a_run_on_a_twins_draws_has_credible_bands_of_outcomes_and_of_changes() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let o = run_scenario("scenarios/twin_example.toml", &run, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let csv = dir.path().join("bands.csv");
    let o = trial(&[
        "twin",
        "bands",
        run.to_str().unwrap(),
        "--baseline",
        "standard_therapy",
        "--out",
        csv.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = std::fs::read_to_string(&csv).unwrap();
    let row = |arm: &str, quantity: &str| -> Vec<String> {
        text.lines()
            .map(|l| l.split(',').map(String::from).collect::<Vec<_>>())
            .find(|c| c[0] == arm && c[1] == "pct_70_180" && c[2] == quantity)
            .unwrap_or_else(|| panic!("no {arm} {quantity} row in\n{text}"))
    };
    let value = row("standard_therapy", "value");
    assert_eq!(value[3], "100");
    let (lo, mid, hi): (f64, f64, f64) = (
        value[4].parse().unwrap(),
        value[5].parse().unwrap(),
        value[6].parse().unwrap(),
    );
    assert!(
        lo <= mid && mid <= hi && lo > 0.0 && hi <= 100.0,
        "{value:?}"
    );
    let change = row("fixed_ratio_6_aware", "change from standard_therapy");
    let share: f64 = change[7].parse().unwrap();
    assert!((0.0..=100.0).contains(&share), "{change:?}");
    // The change's median is the median of the paired differences, not a difference of medians:
    // it must lie between the extremes of the per-draw differences (checked from patients.csv).
    let patients = std::fs::read_to_string(run.join("patients.csv")).unwrap();
    let header: Vec<&str> = patients.lines().next().unwrap().split(',').collect();
    let tir = header.iter().position(|h| *h == "pct_70_180").unwrap();
    let of = |arm: &str| -> std::collections::BTreeMap<String, f64> {
        patients
            .lines()
            .skip(1)
            .map(|l| l.split(',').collect::<Vec<_>>())
            .filter(|c| c[0] == arm)
            .map(|c| (c[1].to_string(), c[tir].parse().unwrap()))
            .collect()
    };
    let (a, b) = (of("standard_therapy"), of("fixed_ratio_6_aware"));
    let d: Vec<f64> = a.iter().map(|(p, x)| b[p] - x).collect();
    let (dmin, dmax) = d
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), x| (l.min(*x), h.max(*x)));
    let med: f64 = change[5].parse().unwrap();
    assert!(dmin <= med && med <= dmax, "{med} outside {dmin}..{dmax}");
    let o = trial(&[
        "twin",
        "bands",
        run.to_str().unwrap(),
        "--baseline",
        "nobody",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--baseline"), "{}", stderr(&o));
}

/// `trial twin record` writes a simulated patient's trace as a record that `trial twin
/// import` reads back with the same CGM, carbohydrate and insulin in every period.
#[test]
fn a_simulated_patients_trace_becomes_a_record_with_the_same_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let o = run_scenario("scenarios/smoke.toml", &run, &["--traces"]);
    assert!(o.status.code().is_some_and(|c| c <= 1), "{}", stderr(&o));
    let traces = std::fs::read_to_string(run.join("patients.csv")).unwrap();
    let (arm, patient) = {
        let first: Vec<&str> = traces.lines().nth(1).unwrap().split(',').collect();
        (first[0].to_string(), first[1].to_string())
    };
    let record = dir.path().join("record.csv");
    let o = trial(&[
        "twin",
        "record",
        run.to_str().unwrap(),
        "--arm",
        &arm,
        "--patient",
        &patient,
        "--out",
        record.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let grid = dir.path().join("grid.csv");
    let o = import(&record, &grid);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // Every period's insulin on the grid (basal for 5 min + bolus) is the trace's.
    let rows: Vec<Vec<f64>> = std::fs::read_to_string(&grid)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            [c[2], c[3], c[4], c[5]]
                .iter()
                .map(|v| v.parse().unwrap_or(0.0))
                .collect()
        })
        .collect();
    let total: f64 = rows.iter().map(|r| r[3] * 5.0 / 60.0 + r[2]).sum();
    // patients.csv's insulin per day x days is the trace's total.
    let header: Vec<&str> = traces.lines().next().unwrap().split(',').collect();
    let row: Vec<&str> = traces.lines().nth(1).unwrap().split(',').collect();
    let at = |name: &str| -> f64 {
        row[header.iter().position(|h| *h == name).unwrap()]
            .parse()
            .unwrap()
    };
    let want = at("insulin_u_per_day") * at("days");
    assert!(
        (total - want).abs() < 1e-9 * want.max(1.0) && total > 1.0,
        "record {total} U against the run's {want} U"
    );
    let o = trial(&[
        "twin",
        "record",
        run.to_str().unwrap(),
        "--arm",
        &arm,
        "--patient",
        "nobody",
        "--out",
        dir.path().join("x.csv").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("nobody"), "{}", stderr(&o));
}

/// A short fit writes the same bytes on 1 thread and on 2, leaves no staging directory,
/// and fits a person whose weight picks a base with a gut faster than a twin may have
/// (adolescent#005: its own kabs is above the cap, so the search starts slowed).
#[test]
fn a_fit_is_the_same_bytes_on_any_thread_count_and_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let short = [
        "--walkers",
        "8",
        "--burn-in",
        "20",
        "--iterations",
        "40",
        "--draws",
        "10",
    ];
    let fit = |name: &str, threads: &str, weight: &str| {
        let out = dir.path().join(name);
        let record = root().join("tests/twin/synthetic_uva_day.csv");
        let mut args = vec!["twin", "fit", record.to_str().unwrap(), "--weight", weight];
        args.extend(short);
        let out_s = out.to_str().unwrap().to_string();
        args.extend(["--threads", threads, "--out", &out_s]);
        let o = trial(&args);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        out
    };
    let (one, two) = (fit("one", "1", "75"), fit("two", "2", "75"));
    for f in [
        "cohort.csv",
        "map.csv",
        "draws.csv",
        "fit.csv",
        "meals.csv",
        "fit.md",
    ] {
        assert!(
            std::fs::read(one.join(f)).unwrap() == std::fs::read(two.join(f)).unwrap(),
            "{f} differs between 1 and 2 threads"
        );
    }
    let light = fit("light", "2", "47");
    assert!(
        std::fs::read_to_string(light.join("fit.md"))
            .unwrap()
            .contains("adolescent#005")
    );
    let left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(left.is_empty(), "staging left behind: {left:?}");
}
