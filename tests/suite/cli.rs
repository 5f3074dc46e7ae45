//! End-to-end tests through the built `trial` binary: the bad-input corpus, determinism
//! (threads, cohort order), failure isolation, Parquet against CSV (pyarrow), metrics against
//! an independent implementation, committed cohorts and a small golden output.

use crate::common;

use common::{root, run_scenario, scenario_with, stderr, t1dexi_import, trial};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn bad_input_corpus_exits_2_naming_file_line_and_field_and_writes_nothing() {
    let corpus = root().join("tests/corpus/bad");
    let expected = std::fs::read_to_string(corpus.join("EXPECTED.tsv")).unwrap();
    let mut checked = 0;
    for line in expected
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
    {
        let cols: Vec<&str> = line.split('\t').collect();
        let (name, field, at_line) = (cols[0], cols[1], cols[2]);
        let file = corpus.join(name);
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("out");
        // The name the message must carry: the corpus file's, or where the test put it.
        let mut named = name.to_string();
        let o = if name.starts_with("scenario_") {
            run_scenario(&file, &out, &[])
        } else if name.starts_with("cohort_") {
            let s = scenario_with(tmp.path(), &file, "[meals]\nsource = \"generate\"");
            run_scenario(&s, &out, &[])
        } else if name.starts_with("meals_") {
            let meals = format!(
                "[meals]\nsource = \"csv\"\npath = {:?}",
                file.to_str().unwrap()
            );
            let s = scenario_with(tmp.path(), &root().join("cohorts/smoke.csv"), &meals);
            run_scenario(&s, &out, &[])
        } else if name.starts_with("calibration_") {
            trial(&[
                "calibrate",
                file.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
        } else if name.starts_with("cgm_") {
            trial(&["metrics", file.to_str().unwrap()])
        } else if name.starts_with("record_") {
            trial(&[
                "twin",
                "import",
                file.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
        } else if name.starts_with("mat_") {
            trial(&[
                "cohort",
                "import",
                file.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
        } else if name.starts_with("xpt_") || name.starts_with("xptml_") {
            let good = root().join("tests/corpus/good");
            let (fa, ml) = if name.starts_with("xptml_") {
                (good.join("FAMLPI.xpt"), file.clone())
            } else {
                (file.clone(), good.join("ML.xpt"))
            };
            t1dexi_import(&fa, Some(&ml), None, &out)
        } else if name.starts_with("map_") {
            let good = root().join("tests/corpus/good/FAMLPI.xpt");
            t1dexi_import(&good, None, Some(&file), &out)
        } else if name.starts_with("weights_") {
            let s = tmp.path().join("s.toml");
            std::fs::write(
                &s,
                format!(
                    "cohort = {:?}\n[meals]\nsource = \"generate\"\n[[arms]]\nname = \"a\"\n\
                     controller = \"mpc\"\n[arms.mdd]\nmodel = {:?}\n",
                    root().join("cohorts/smoke.csv").to_str().unwrap(),
                    file.to_str().unwrap()
                ),
            )
            .unwrap();
            run_scenario(&s, &out, &[])
        } else if name.starts_with("part_") || name.starts_with("shard_") {
            // A real one-shard run with one of its files replaced by the corpus file.
            let shard = tmp.path().join("shard");
            let smoke = root().join("scenarios/smoke.toml");
            assert!(
                run_scenario(&smoke, &shard, &["--shard", "1/1"])
                    .status
                    .success()
            );
            let target = if name.starts_with("part_") {
                std::fs::read_dir(shard.join("parts"))
                    .unwrap()
                    .map(|e| e.unwrap().path())
                    .min()
                    .unwrap()
            } else {
                shard.join("shard.json")
            };
            std::fs::copy(&file, &target).unwrap();
            named = target.file_name().unwrap().to_str().unwrap().to_string();
            trial(&[
                "merge",
                shard.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ])
        } else {
            panic!("unknown corpus file kind: {name}");
        };
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: exit code; stderr: {err}");
        assert!(
            err.contains(&named),
            "{name}: message does not name the file {named}: {err}"
        );
        assert!(
            err.contains(&format!("field `{field}`")),
            "{name}: message does not name `{field}`: {err}"
        );
        if at_line != "-" {
            assert!(
                err.contains(&format!("{named}:{at_line}")),
                "{name}: message does not name line {at_line}: {err}"
            );
        }
        assert!(!err.contains("panicked"), "{name}: panic: {err}");
        assert!(!out.exists(), "{name}: output was written");
        checked += 1;
    }
    // Every corpus file is listed, so none is silently skipped.
    let files = std::fs::read_dir(&corpus).unwrap().count() - 1;
    assert_eq!(
        checked, files,
        "EXPECTED.tsv lists {checked} of {files} corpus files"
    );
}

#[test]
fn bad_arguments_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let smoke = root().join("scenarios/smoke.toml");
    let o = run_scenario(
        &smoke,
        &tmp.path().join("r"),
        &["--patients", "vp001,nobody"],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--patients") && stderr(&o).contains("nobody"));
    for bad in [
        &["--threads", "0"][..],
        &["--shard", "5/4"],
        &["--shard", "0/4"],
        &["--shard", "two"],
        &["--resume", "--restart"],
    ] {
        let o = run_scenario(&smoke, &tmp.path().join("r"), bad);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(bad[0]), "{bad:?}: {}", stderr(&o));
        assert!(!tmp.path().join("r").exists());
    }
    // merge: no shard directories, or a directory that is not a shard.
    let o = trial(&["merge", "--out", tmp.path().join("m").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let o = trial(&[
        "merge",
        tmp.path().to_str().unwrap(),
        "--out",
        tmp.path().join("m").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("shard.json"), "{}", stderr(&o));
    assert!(!tmp.path().join("m").exists());
}

const TABLES: [&str; 4] = [
    "patients.csv",
    "summary.csv",
    "patients.parquet",
    "summary.parquet",
];

#[test]
fn tables_do_not_depend_on_thread_count() {
    for name in ["default", "smoke_mpc"] {
        let tmp = tempfile::tempdir().unwrap();
        let scenario = root().join(format!("scenarios/{name}.toml"));
        let (a, b) = (tmp.path().join("t1"), tmp.path().join("t2"));
        assert!(
            run_scenario(&scenario, &a, &["--threads", "1"])
                .status
                .success()
        );
        assert!(
            run_scenario(&scenario, &b, &["--threads", "2"])
                .status
                .success()
        );
        for t in TABLES {
            assert!(
                read(&a.join(t)) == read(&b.join(t)),
                "{name}: {t} differs between 1 and 2 threads"
            );
        }
    }
}

#[test]
fn tables_do_not_depend_on_cohort_order() {
    let tmp = tempfile::tempdir().unwrap();
    let cohort = std::fs::read_to_string(root().join("cohorts/ohsu99.csv")).unwrap();
    let mut lines: Vec<&str> = cohort.lines().collect();
    let header = lines.remove(0);
    // A fixed shuffle: odd rows reversed, then even rows.
    let mut shuffled: Vec<&str> = lines.iter().skip(1).step_by(2).rev().copied().collect();
    shuffled.extend(lines.iter().step_by(2).copied());
    let shuffled_path = tmp.path().join("shuffled.csv");
    std::fs::write(
        &shuffled_path,
        format!("{header}\n{}\n", shuffled.join("\n")),
    )
    .unwrap();
    let original = std::fs::read_to_string(root().join("scenarios/default.toml")).unwrap();
    let moved = original.replace(
        "cohort = \"../cohorts/ohsu99.csv\"",
        &format!("cohort = {:?}", shuffled_path.to_str().unwrap()),
    );
    assert_ne!(original, moved);
    let moved_path = tmp.path().join("default.toml");
    std::fs::write(&moved_path, moved).unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    assert!(
        run_scenario(&root().join("scenarios/default.toml"), &a, &[])
            .status
            .success()
    );
    assert!(run_scenario(&moved_path, &b, &[]).status.success());
    for t in TABLES {
        assert!(
            read(&a.join(t)) == read(&b.join(t)),
            "{t} differs for a shuffled cohort"
        );
    }
}

#[test]
fn a_failing_patient_is_a_status_row_and_exit_1() {
    let tmp = tempfile::tempdir().unwrap();
    let mut cohort = std::fs::read_to_string(root().join("cohorts/smoke.csv")).unwrap();
    // Insulin action 2000 times the population's: the RK4 plant (1-min steps) goes unstable.
    cohort.push_str("broken,70,4.0,0.0003,0.02,,,,\n");
    let c = tmp.path().join("cohort.csv");
    std::fs::write(&c, cohort).unwrap();
    let s = scenario_with(
        tmp.path(),
        &c,
        "[meals]\nsource = \"generate\"\nmin_days = 3\nmax_days = 3",
    );
    let out = tmp.path().join("out");
    let o = run_scenario(&s, &out, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let rows = std::fs::read_to_string(out.join("patients.csv")).unwrap();
    let broken: Vec<&str> = rows
        .lines()
        .filter(|l| l.starts_with("a,broken,"))
        .collect();
    assert_eq!(broken.len(), 1);
    assert!(
        broken[0].contains(",failed,") && broken[0].contains("diverged"),
        "{}",
        broken[0]
    );
    assert_eq!(rows.lines().filter(|l| l.contains(",ok,")).count(), 6);
}

fn python_has_pyarrow() -> bool {
    Command::new("python3")
        .args(["-c", "import pyarrow"])
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn parquet_files_open_in_pyarrow_with_the_csv_columns_and_values() {
    if !python_has_pyarrow() {
        assert!(
            std::env::var("TRIAL_REQUIRE_PYARROW").is_err(),
            "TRIAL_REQUIRE_PYARROW is set but python3 cannot import pyarrow"
        );
        eprintln!(
            "SKIPPED parquet/pyarrow comparison: python3 has no pyarrow (pip install pyarrow)"
        );
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let o = run_scenario(&root().join("scenarios/smoke.toml"), &out, &["--traces"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = Command::new("python3")
        .arg(root().join("tests/parquet_matches_csv.py"))
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        stderr(&o)
    );
}

/// `contrib/compare_outputs.py` (docs/performance.md) finds nothing between a run and its
/// copy, reports a tiny change outside glucose without failing, and fails on glucose moved
/// by more than its tolerance.
#[test]
fn compare_outputs_tells_a_moved_glucose_from_rounding_elsewhere() {
    if !python_has_pyarrow() {
        assert!(std::env::var("TRIAL_REQUIRE_PYARROW").is_err());
        eprintln!("SKIPPED compare_outputs.py: python3 has no pyarrow");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let (old, new) = (tmp.path().join("old"), tmp.path().join("new"));
    let o = run_scenario(&root().join("scenarios/smoke.toml"), &old, &["--traces"]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::create_dir(&new).unwrap();
    for f in std::fs::read_dir(&old).unwrap() {
        let f = f.unwrap().path();
        if f.is_file() {
            std::fs::copy(&f, new.join(f.file_name().unwrap())).unwrap();
        }
    }
    let compare = || {
        let o = Command::new("python3")
            .arg(root().join("contrib/compare_outputs.py"))
            .args([&old, &new])
            .output()
            .unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
        )
    };
    assert_eq!(compare(), (Some(0), String::new()));
    // Move one patient's value of a column by `by` in new/patients.csv.
    let nudge = |column: &str, by: f64| {
        let path = new.join("patients.csv");
        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines: Vec<String> = text.lines().map(String::from).collect();
        let at = lines[0].split(',').position(|c| c == column).unwrap();
        let mut cells: Vec<String> = lines[1].split(',').map(String::from).collect();
        cells[at] = (cells[at].parse::<f64>().unwrap() + by).to_string();
        lines[1] = cells.join(",");
        std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    };
    nudge("insulin_u_per_day", 1e-12);
    let (code, said) = compare();
    assert_eq!(code, Some(0), "{said}");
    assert!(
        said.contains("patients.csv: insulin_u_per_day: 1 cells differ"),
        "{said}"
    );
    nudge("mean_mg_dl", 1e-6);
    let (code, said) = compare();
    assert_eq!(code, Some(1), "{said}");
    assert!(
        said.contains("mean_mg_dl") && said.contains("BEYOND"),
        "{said}"
    );
}

#[test]
fn metrics_agree_with_an_independent_implementation_on_peer_data() {
    let Some(peer) = trial::shared_inputs::shared_input("peer-data", "metrics cross-check") else {
        return;
    };
    for f in [
        "E_t1dcpd_adu001_guardianrt_7d.csv",
        "F_real_dexcom_g6_cgmquantify.csv",
    ] {
        let path = peer.join(f);
        let ours = trial(&["metrics", path.to_str().unwrap(), "--json"]);
        assert!(ours.status.success(), "{}", stderr(&ours));
        let theirs = Command::new("python3")
            .arg(root().join("tests/independent_metrics.py"))
            .arg(&path)
            .output()
            .unwrap();
        assert!(theirs.status.success(), "{}", stderr(&theirs));
        let parse = |bytes: &[u8]| -> BTreeMap<String, serde_json::Value> {
            serde_json::from_slice(bytes).unwrap()
        };
        let (a, b) = (parse(&ours.stdout), parse(&theirs.stdout));
        for (k, v) in &b {
            let x = a[k].as_f64().unwrap_or_else(|| panic!("{f}: {k} missing"));
            let y = v.as_f64().unwrap();
            assert!(
                (x - y).abs() <= 1e-9 * y.abs().max(1.0),
                "{f}: {k}: ours {x}, independent {y}"
            );
        }
    }
}

#[test]
fn committed_cohorts_are_reproduced_by_their_documented_commands() {
    let tmp = tempfile::tempdir().unwrap();
    for (file, n, seed) in [
        ("cohorts/ohsu99.csv", "99", "2019"),
        ("cohorts/ohsu274.csv", "274", "2019"),
        ("cohorts/smoke.csv", "6", "7"),
    ] {
        let out = tmp.path().join("c.csv");
        let o = trial(&[
            "cohort",
            "generate",
            "--n",
            n,
            "--seed",
            seed,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(
            read(&out) == read(&root().join(file)),
            "{file} is not what `cohort generate --n {n} --seed {seed}` makes"
        );
    }
}

#[test]
fn golden_smoke_summary() {
    // Regenerate deliberately after a model change: UPDATE_GOLDEN=1 cargo test --release golden
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    assert!(
        run_scenario(&root().join("scenarios/smoke.toml"), &out, &[])
            .status
            .success()
    );
    let got = read(&out.join("summary.csv"));
    let golden = root().join("tests/golden/smoke_summary.csv");
    if std::env::var("UPDATE_GOLDEN").is_ok() {
        std::fs::write(&golden, &got).unwrap();
    }
    assert!(
        got == read(&golden),
        "summary.csv of scenarios/smoke.toml changed; see tests/golden"
    );
}

#[test]
fn clarity_export_reads_like_the_equivalent_plain_file() {
    let good = root().join("tests/corpus/good");
    let json = |f: &str| -> serde_json::Value {
        let o = trial(&["metrics", good.join(f).to_str().unwrap(), "--json"]);
        assert!(o.status.success(), "{f}: {}", stderr(&o));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let (clarity, plain) = (json("clarity_export.csv"), json("clarity_as_plain.csv"));
    assert_eq!(clarity, plain);
    // 7 EGV readings (the calibration row is not one) on 9 bins, two of them empty.
    assert_eq!(clarity["n_readings"], 7);
    assert_eq!(clarity["n_missing"], 2);
    // Low (40), 60, 58, 65: 20 min below 70 after the first reading, one event.
    assert!(clarity["low_events_per_day"].as_f64().unwrap() > 0.0);
}

#[test]
fn compare_reproduces_summary_means_and_refuses_mismatched_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    assert!(
        run_scenario(&root().join("scenarios/smoke_mpc.toml"), &a, &[])
            .status
            .success()
    );
    let o = trial(&[
        "compare",
        a.to_str().unwrap(),
        "--metrics",
        "pct_70_180,mean_mg_dl",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Every arm's mean over the paired rows equals summary.csv's (no patient failed).
    let summary = std::fs::read_to_string(a.join("summary.csv")).unwrap();
    let mut lines = summary.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "pct_70_180_mean").unwrap();
    let means: BTreeMap<String, f64> = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].to_string(), f[col].parse().unwrap())
        })
        .collect();
    let cmp = std::fs::read_to_string(a.join("compare.csv")).unwrap();
    let mut checked = 0;
    for l in cmp.lines().skip(1).filter(|l| l.contains(",pct_70_180,")) {
        let f: Vec<&str> = l.split(',').collect();
        let (arm_b, arm_a) = f[0].split_once(" - ").unwrap();
        let (ma, mb): (f64, f64) = (f[3].parse().unwrap(), f[4].parse().unwrap());
        assert!(
            (ma - means[arm_a]).abs() < 1e-9 && (mb - means[arm_b]).abs() < 1e-9,
            "{l}"
        );
        checked += 1;
    }
    assert_eq!(checked, means.len() - 1);
    // The same run twice: no difference at all.
    let o = trial(&[
        "compare",
        a.to_str().unwrap(),
        a.to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let same = std::fs::read_to_string(b.join("compare.csv")).unwrap();
    assert!(
        same.lines()
            .skip(1)
            .all(|l| l.split(',').nth(5) == Some("0")),
        "{same}"
    );
    // A run of another cohort is refused.
    let other = tmp.path().join("other");
    assert!(
        run_scenario(
            &root().join("scenarios/smoke_mpc.toml"),
            &other,
            &["--patients", "vp001,vp002"]
        )
        .status
        .success()
    );
    let o = trial(&["compare", a.to_str().unwrap(), other.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("not the same cohort"), "{}", stderr(&o));
}

#[test]
fn paper_report_puts_ours_beside_the_published_cells() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    // smoke_mpc's arms carry table3's names (6 patients, 3 days: a mechanics check only).
    assert!(
        run_scenario(&root().join("scenarios/smoke_mpc.toml"), &run, &[])
            .status
            .success()
    );
    // Every arm kind acts: the pram-aware MPC is not the unaware one, the independent arm
    // not insulin-only (the smoke scenario once had no detector, and they were identical).
    let summary = std::fs::read_to_string(run.join("summary.csv")).unwrap();
    let row = |arm: &str| {
        let line = summary
            .lines()
            .find(|l| l.starts_with(&format!("{arm},")))
            .unwrap_or_else(|| panic!("no arm {arm}"));
        line.split_once(',').unwrap().1.to_string()
    };
    assert_ne!(row("fixed_ratio_6_aware"), row("fixed_ratio_6_unaware"));
    assert_ne!(row("independent"), row("insulin_only"));
    let o = trial(&["paper", run.to_str().unwrap(), "--table", "table3"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(run.join("table3.md")).unwrap();
    assert!(
        md.contains("| In range (70-180 mg/dL), % `pct_70_180` |"),
        "{md}"
    );
    assert!(
        md.contains("91.59 (8.58)"),
        "the paper's pram-aware TIR is shown"
    );
    assert_eq!(
        md.matches("- `").count(),
        3,
        "one verdict per non-reference arm"
    );
    let o = trial(&["paper", run.to_str().unwrap(), "--table", "table9"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_sweep_expands_into_the_arms_it_stands_for() {
    // smoke_mpc.toml with its five explicit basal arms replaced by one swept arm.
    let text = std::fs::read_to_string(root().join("scenarios/smoke_mpc.toml")).unwrap();
    let first_basal = text.find("\n[[arms]]\nname = \"basal_pram_2\"").unwrap();
    let swept = format!(
        "{}\n[[arms]]\nname = \"basal_pram\"\ncontroller = \"mpc\"\n[arms.mpc]\nmodel = \"aware\"\n[arms.announce]\nfraction = 0.0\n[arms.mdd]\nmodel = \"../models/mdd_insulin_only.json\"\n[arms.pramlintide]\ndelivery = \"basal\"\nmcg_per_h_per_u_h = 1.0\n\n[[sweeps]]\narm = \"basal_pram\"\nsetting = \"pramlintide.mcg_per_h_per_u_h\"\nvalues = [2, 4, 6, 8, 10]\n",
        &text[..first_basal]
    )
    .replace("\"../", &format!("\"{}/", root().display()));
    let tmp = tempfile::tempdir().unwrap();
    let scenario = tmp.path().join("swept.toml");
    std::fs::write(&scenario, swept).unwrap();
    let (a, b) = (tmp.path().join("explicit"), tmp.path().join("swept"));
    assert!(
        run_scenario(&root().join("scenarios/smoke_mpc.toml"), &a, &[])
            .status
            .success()
    );
    let o = run_scenario(&scenario, &b, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        read(&a.join("patients.csv")) == read(&b.join("patients.csv")),
        "the sweep differs from the explicit arms"
    );
    // A sweep over a setting the arm does not have is refused with its location.
    let bad = std::fs::read_to_string(&scenario)
        .unwrap()
        .replace("pramlintide.mcg_per_h_per_u_h\"", "pramlintide.mcg_per_u\"");
    std::fs::write(&scenario, bad).unwrap();
    let o = run_scenario(&scenario, &tmp.path().join("bad"), &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("field `sweeps.setting`")
            && stderr(&o).contains("only used with delivery = \"fixed_ratio\""),
        "{}",
        stderr(&o)
    );
}

#[test]
fn plots_draw_every_arm_from_the_traces() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    assert!(
        run_scenario(
            &root().join("scenarios/smoke_mpc.toml"),
            &run,
            &["--traces"]
        )
        .status
        .success()
    );
    let svg = tmp.path().join("profile.svg");
    let o = trial(&[
        "plot",
        run.to_str().unwrap(),
        "--figure",
        "profile",
        "--arms",
        "insulin_only,basal_pram_10",
        "--out",
        svg.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert_eq!(
        text.matches("<polyline").count(),
        2,
        "one median line per arm"
    );
    assert!(text.contains("basal_pram_10") && text.ends_with("</svg>"));
    let meal = tmp.path().join("meal.svg");
    let o = trial(&[
        "plot",
        run.to_str().unwrap(),
        "--figure",
        "meal",
        "--patient",
        "vp001",
        "--meal-min",
        "660",
        "--out",
        meal.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // CGM, insulin and pramlintide lines for each of the 9 arms.
    assert_eq!(
        std::fs::read_to_string(&meal)
            .unwrap()
            .matches("<polyline")
            .count(),
        27
    );
    let o = trial(&[
        "plot",
        run.to_str().unwrap(),
        "--figure",
        "meal",
        "--patient",
        "nobody",
        "--meal-min",
        "480",
        "--out",
        meal.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
}

/// The README's arm-settings table is `trial settings` (one registry for the parser, sweeps,
/// calibration and the documentation).
#[test]
fn the_readme_settings_table_is_the_registry() {
    let o = trial(&["settings"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8(o.stdout).unwrap();
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let start = readme
        .find("<!-- settings:start -->\n")
        .expect("start marker")
        + 24;
    let end = readme.find("<!-- settings:end -->").expect("end marker");
    assert!(
        readme[start..end] == table,
        "README.md's settings table differs from `trial settings`: paste its output between the markers"
    );
}

/// The realism ladder's rungs (`validation/ladder/<digit>_*.toml`) are settings fragments,
/// not scenarios; `ladder.toml` beside them is one.
fn is_ladder_fragment(path: &std::path::Path) -> bool {
    path.parent().is_some_and(|d| d.ends_with("ladder"))
        && path
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.starts_with(|c: char| c.is_ascii_digit()))
}

/// Every committed scenario loads (so a scenario no test runs, like the million
/// patient-days, still cannot rot); `scenarios/published/` holds published values instead,
/// and `validation/trials.toml` the validation suite's published trials.
#[test]
fn every_committed_scenario_loads() {
    let mut dirs = vec![root().join("scenarios"), root().join("validation")];
    let mut loaded = 0;
    while let Some(dir) = dirs.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                if !path.ends_with("published") {
                    dirs.push(path);
                }
            } else if path.extension().is_some_and(|e| e == "toml")
                && !path.ends_with("trials.toml")
                && !is_ladder_fragment(&path)
            {
                trial::scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
                loaded += 1;
            }
        }
    }
    assert!(loaded >= 20, "{loaded} scenarios");
}

/// `trial bench --json` on small scenarios reports the MPC step timed without the parts'
/// stopwatch, the same steps with it, the cost of one clock read, and every part of the step:
/// the figures' presence and sanity, not their size (speed is a benchmark's business).
#[test]
fn bench_reports_the_step_with_and_without_the_parts_stopwatch() {
    let o = trial(&[
        "bench",
        "--json",
        "--repeat",
        "1",
        "--scenario",
        "scenarios/smoke.toml",
        "--uva-padova-scenario",
        "scenarios/uva_padova/simglucose_parity.toml",
        "--mpc-scenario",
        "scenarios/smoke_mpc.toml",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report: BTreeMap<String, serde_json::Value> = serde_json::from_slice(&o.stdout).unwrap();
    let figure = |k: &str| {
        report
            .get(k)
            .and_then(serde_json::Value::as_f64)
            .unwrap_or_else(|| panic!("no figure {k} in {report:?}"))
    };
    for k in [
        "mpc_step_median_us",
        "mpc_step_p99_us",
        "mpc_step_profiled_median_us",
        "clock_read_ns",
    ] {
        assert!(
            figure(k).is_finite() && figure(k) > 0.0,
            "{k}: {}",
            figure(k)
        );
    }
    assert!(figure("mpc_step_p99_us") >= figure("mpc_step_median_us"));
    for part in [
        "estimate",
        "detect",
        "linearize",
        "discretize",
        "predict",
        "condense",
        "qp",
        "safety",
    ] {
        let share = figure(&format!("mpc_part_{part}_share"));
        assert!(share > 0.0 && share < 1.0, "{part}: share {share}");
        assert!(
            figure(&format!("mpc_part_{part}_median_us")) >= 0.0,
            "{part}"
        );
    }
}

/// Two scenarios in one `trial run` (each into runs/<its name>): the job they share (an arm
/// equal in every setting, under another name) runs once, the tables are those of the two
/// run alone, byte for byte, and an arm that differs in one setting is not shared.
#[test]
fn scenarios_of_one_run_share_equal_jobs_and_keep_their_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let cohort = root().join("cohorts/smoke.csv");
    let model = root().join("models/mdd_insulin_only.json");
    let head = |name: &str| {
        format!(
            "name = \"{name}\"\nseed = 3\ncohort = {:?}\n[meals]\nsource = \"generate\"\n\
             min_days = 1\nmax_days = 1\n[sensor]\nkind = \"dexcom_g6\"\n",
            cohort.to_str().unwrap()
        )
    };
    let mpc = |name: &str, extra: &str| {
        format!(
            "[[arms]]\nname = \"{name}\"\ncontroller = \"mpc\"\n{extra}[arms.announce]\n\
             fraction = 0.0\n[arms.mdd]\nmodel = {:?}\n",
            model.to_str().unwrap()
        )
    };
    let a = format!(
        "{}{}[[arms]]\nname = \"standard\"\ncontroller = \"standard_therapy\"\n",
        head("shared_a"),
        mpc("insulin_only", "")
    );
    let b = format!(
        "{}{}{}",
        head("shared_b"),
        mpc("target_115", "[arms.mpc]\ntarget_mg_dl = 115.0\n"),
        mpc("control", "")
    );
    std::fs::write(tmp.path().join("a.toml"), a).unwrap();
    std::fs::write(tmp.path().join("b.toml"), b).unwrap();
    let run = |dir: &Path, args: &[&str]| {
        std::fs::create_dir_all(dir).unwrap();
        let o = Command::new(env!("CARGO_BIN_EXE_trial"))
            .arg("run")
            .args(args)
            .current_dir(dir)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    let (pa, pb) = (tmp.path().join("a.toml"), tmp.path().join("b.toml"));
    let (pa, pb) = (pa.to_str().unwrap(), pb.to_str().unwrap());
    let together = tmp.path().join("together");
    let stdout = run(&together, &[pa, pb]);
    // The 6 patients of `control` take `insulin_only`'s results; `target_115` runs.
    assert!(
        stdout.contains("6 taken from an earlier scenario of this command"),
        "{stdout}"
    );
    let alone = tmp.path().join("alone");
    run(&alone, &[pa, "-q"]);
    run(&alone, &[pb, "-q"]);
    for name in ["shared_a", "shared_b"] {
        let files: Vec<_> = std::fs::read_dir(alone.join("runs").join(name))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .filter(|f| f != "run.json")
            .collect();
        assert!(files.len() >= 5, "{files:?}");
        for f in files {
            let (x, y) = (
                read(&together.join("runs").join(name).join(&f)),
                read(&alone.join("runs").join(name).join(&f)),
            );
            assert!(
                x == y,
                "{name}/{f:?} differs between the shared and the separate runs"
            );
        }
    }
    // Several scenarios take no --out, two of one name would write one directory, and a bad
    // scenario anywhere stops the command before the first runs.
    std::fs::write(
        tmp.path().join("bad.toml"),
        "name = \"bad\"\nseed = \"x\"\n",
    )
    .unwrap();
    let bad = tmp.path().join("bad.toml");
    // (An arm whose controller only the Python package supplies: refused by `trial run`.)
    let python = format!(
        "{}[[arms]]\nname = \"p\"\ncontroller = \"python\"\n",
        head("hosted")
    );
    std::fs::write(tmp.path().join("python.toml"), python).unwrap();
    let python = tmp.path().join("python.toml");
    for args in [
        vec![pa, pb, "--out", "x"],
        vec![pa, pa],
        vec![pa, bad.to_str().unwrap()],
        vec![pa, python.to_str().unwrap()],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_trial"))
            .arg("run")
            .args(&args)
            .current_dir(tmp.path())
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(!tmp.path().join("runs").exists(), "{args:?} wrote output");
    }
}

/// `trial run --world W` is the scenario with `world = "W"` in its file: the free-living world
/// on the smoke scenario (which names the plain one) gives the bytes of a copy that names the
/// free-living world and differs from the plain run; `--world plain` gives the plain run's
/// bytes; `--runs DIR` puts each scenario's run in DIR/<name>; an unknown world is exit 2.
#[test]
fn run_world_overrides_the_scenarios_world_and_runs_places_the_directories() {
    let tmp = tempfile::tempdir().unwrap();
    let smoke = root().join("scenarios/smoke.toml");
    let free = common::rooted_copy(
        tmp.path(),
        "scenarios/smoke.toml",
        "smoke_free.toml",
        |t| t.replace("world = \"plain\"", "world = \"free_living\""),
        "",
    );
    let runs = tmp.path().join("runs");
    let go = |scenario: &Path, extra: &[&str], out: &Path| {
        let mut args = vec!["run", scenario.to_str().unwrap(), "--quiet"];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", out.to_str().unwrap()]);
        let o = trial(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read(out.join("patients.csv")).unwrap()
    };
    let plain = go(&smoke, &[], &tmp.path().join("plain"));
    let overridden = go(&smoke, &["--world", "free_living"], &tmp.path().join("w"));
    let named = go(&free, &[], &tmp.path().join("named"));
    assert_eq!(
        overridden, named,
        "--world free_living is world = \"free_living\""
    );
    assert_ne!(
        overridden, plain,
        "the free-living world changes the results"
    );
    let plain_again = go(&free, &["--world", "plain"], &tmp.path().join("p2"));
    assert_eq!(plain_again, plain, "--world plain is the plain world");
    let o = trial(&[
        "run",
        smoke.to_str().unwrap(),
        "--quiet",
        "--runs",
        runs.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(runs.join("smoke/patients.csv").is_file());
    let o = trial(&["run", smoke.to_str().unwrap(), "--world", "moon"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("unknown world `moon`"),
        "{}",
        stderr(&o)
    );
}
