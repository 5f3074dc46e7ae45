//! Regression tests for what a newcomer tripped over (issue 13), one per defect, through the
//! built binary: each failed before its fix.

use crate::common;

use common::{root, run_scenario, stderr, trial};
use std::process::{Command, Stdio};

fn write(dir: &std::path::Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Defect 1: meals after `meals.days` were dropped without a word.
#[test]
fn meals_after_the_last_simulated_day_are_announced() {
    let tmp = tempfile::tempdir().unwrap();
    let meals = write(
        tmp.path(),
        "meals.csv",
        "patient_id,minutes,carbs_g\nvp001,60,40\nvp002,60,40\nvp003,60,40\nvp004,60,40\nvp005,60,40\nvp006,60,40\nvp001,3000,50\n",
    );
    let s = common::scenario_with(
        tmp.path(),
        &root().join("cohorts/smoke.csv"),
        &format!(
            "[meals]\nsource = \"csv\"\npath = {:?}\ndays = 1",
            meals.to_str().unwrap()
        ),
    );
    let o = run_scenario(&s, &tmp.path().join("out"), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("1 logged eating events fall after day 1"),
        "{}",
        stderr(&o)
    );
}

/// Defect 3: two runs into one `--out` both computed and the later silently won. The second
/// is refused at once naming the first's pid; a killed run's stale lock does not block
/// `--resume`.
#[test]
fn a_second_run_into_an_out_in_use_is_refused_and_a_stale_lock_is_taken_over() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let scenario = root().join("scenarios/table3.toml");
    let mut first = Command::new(env!("CARGO_BIN_EXE_trial"))
        .args([
            "run",
            scenario.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--threads",
            "1",
            "-q",
        ])
        .current_dir(root())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let lock = out.join(".trial.lock");
    let started = std::time::Instant::now();
    while !lock.exists() {
        assert!(
            started.elapsed().as_secs() < 60,
            "the first run never took its lock"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let t = std::time::Instant::now();
    let o = run_scenario(&scenario, &out, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(&format!("pid {}", first.id())),
        "{}",
        stderr(&o)
    );
    assert!(t.elapsed().as_secs() < 20, "the refusal was not immediate");
    // Kill it once its journal is started, so that what the next commands find is known.
    while !out.join("parts/journal.json").exists() {
        assert!(
            started.elapsed().as_secs() < 60,
            "the first run never started its journal"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    first.kill().unwrap();
    first.wait().unwrap();
    assert!(lock.exists(), "a killed run leaves its lock");
    let o = run_scenario(
        &root().join("scenarios/smoke.toml"),
        &out,
        &["--resume", "--restart"],
    );
    assert_eq!(
        o.status.code(),
        Some(2),
        "--resume and --restart together are usage errors"
    );
    // The stale lock is taken over; the killed run's journal is table3's, so another
    // scenario is refused there (docs/outputs.md) and table3 itself may restart.
    let o = run_scenario(&root().join("scenarios/smoke.toml"), &out, &["--restart"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("of scenario `table3`"),
        "{}",
        stderr(&o)
    );
    assert!(
        !lock.exists(),
        "a refused run releases the lock it took over"
    );
    let o = run_scenario(&scenario, &out, &["--restart", "--patients", "vp001"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!lock.exists(), "a finished run releases its lock");
}

/// Defect 4: exit code 1 also meant "could not write". Now 3, distinct from 1 (some patients
/// failed) and 2 (bad input); a path through a file is bad usage (2).
#[test]
fn io_and_environment_failures_exit_3_and_a_path_through_a_file_exits_2() {
    let smoke = root().join("scenarios/smoke.toml");
    let o = run_scenario(
        &smoke,
        std::path::Path::new("/proc/trial-cannot-write-here"),
        &[],
    );
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let tmp = tempfile::tempdir().unwrap();
    let file = write(tmp.path(), "f.txt", "x");
    let o = run_scenario(&smoke, &file.join("sub"), &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is a file"), "{}", stderr(&o));
    let help = trial(&["--help"]);
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(
        text.contains("Exit codes") && text.contains("3 an I/O"),
        "{text}"
    );
}

/// Defect 7: `--threads 100000` ran 11 minutes and aborted.
#[test]
fn an_absurd_thread_count_is_refused_at_once() {
    let o = run_scenario(
        &root().join("scenarios/smoke.toml"),
        std::path::Path::new("/tmp/x"),
        &["--threads", "100000"],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--threads"), "{}", stderr(&o));
}

/// Defect 8: misleading messages.
#[test]
fn messages_say_what_is_wrong() {
    // A directory given as the scenario file.
    let o = trial(&["run", "scenarios"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("is a directory"), "{}", stderr(&o));
    // An arm compared with itself.
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    assert!(
        run_scenario(&root().join("scenarios/smoke.toml"), &run, &[])
            .status
            .success()
    );
    let o = trial(&[
        "compare",
        run.to_str().unwrap(),
        "--arms",
        "announced,announced",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("named twice"), "{}", stderr(&o));
}

/// Defect 10: every option of every command has help text.
#[test]
fn every_option_has_help_text() {
    let commands: &[&[&str]] = &[
        &["run"],
        &["merge"],
        &["calibrate"],
        &["settings"],
        &["paper"],
        &["compare"],
        &["plot"],
        &["metrics"],
        &["bench"],
        &["meals", "t1dexi"],
        &["cohort", "generate"],
        &["cohort", "import"],
        &["cohort", "show"],
        &["mdd", "dataset"],
        &["mdd", "train"],
        &["mdd", "eval"],
    ];
    for c in commands {
        let mut args = c.to_vec();
        args.push("--help");
        let o = trial(&args);
        assert!(o.status.success(), "{c:?}: {}", stderr(&o));
        let text = String::from_utf8_lossy(&o.stdout).to_string();
        let lines: Vec<&str> = text.lines().collect();
        let indent = |l: &str| l.len() - l.trim_start().len();
        for (i, line) in lines.iter().enumerate() {
            let t = line.trim_start();
            // Options (`-x`, `--flag`) and arguments (`<NAME>`), not `- value: text` bullets.
            let item = line.starts_with("  ")
                && (t.starts_with('<') || (t.starts_with('-') && !t.starts_with("- ")));
            if !item {
                continue;
            }
            // The text follows on the same line ("--flag <V>  Text") or, in clap's long
            // format, on the next line, indented deeper.
            let same_line = t.split("  ").filter(|p| !p.trim().is_empty()).count() >= 2;
            let next_line = lines
                .get(i + 1)
                .is_some_and(|n| !n.trim().is_empty() && indent(n) > indent(line));
            assert!(same_line || next_line, "{c:?}: no help text for `{t}`");
        }
    }
}

/// Defect 10: `trial metrics` printed dose rows a CGM file cannot have, and its JSON keys were
/// not in column order.
#[test]
fn metrics_show_only_glucose_columns_in_table_order() {
    let tmp = tempfile::tempdir().unwrap();
    let cgm = write(
        tmp.path(),
        "cgm.csv",
        "minutes,glucose_mg_dl\n0,100\n5,110\n10,190\n15,60\n20,65\n",
    );
    let o = trial(&["metrics", cgm.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    let keys: Vec<&str> = text
        .split('"')
        .enumerate()
        .filter(|(i, _)| i % 2 == 1)
        .map(|(_, k)| k)
        .collect();
    let want: Vec<&str> = trial::metrics::COLUMNS[..trial::metrics::GLUCOSE_COLUMNS]
        .iter()
        .copied()
        .chain(["n_readings", "n_samples", "n_missing"])
        .collect();
    assert_eq!(keys, want);
    let o = trial(&["metrics", cgm.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(!text.contains("insulin_u_per_day"), "{text}");
}

/// Defect 10: the paper report's rows follow the paper (our column order), and a run with
/// only some of a table's arms is reported for those arms.
#[test]
fn the_paper_report_follows_the_paper_and_reports_partial_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let o = run_scenario(
        &root().join("scenarios/smoke_mpc.toml"),
        &run,
        &["--threads", "2"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = trial(&["paper", run.to_str().unwrap(), "--table", "table3"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(run.join("table3.md")).unwrap();
    let pos = |c: &str| md.find(&format!("`{c}`")).unwrap_or(usize::MAX);
    let mut last = 0;
    for c in [
        "pct_below_54",
        "pct_70_180",
        "pct_above_250",
        "lbgi",
        "mean_mg_dl",
        "mdd_u_per_day",
    ] {
        assert!(pos(c) > last, "{c} out of order");
        last = pos(c);
    }
    // smoke_mpc has every Table 4 arm; a partial run: only two of them.
    let partial = tmp.path().join("partial");
    let o = run_scenario(&root().join("scenarios/smoke_mpc.toml"), &partial, &[]);
    assert!(o.status.success());
    let summary = std::fs::read_to_string(partial.join("summary.csv")).unwrap();
    let kept: Vec<&str> = summary
        .lines()
        .filter(|l| !l.starts_with("basal_pram_4") && !l.starts_with("basal_pram_8"))
        .collect();
    std::fs::write(partial.join("summary.csv"), kept.join("\n") + "\n").unwrap();
    let o = trial(&["paper", partial.to_str().unwrap(), "--table", "table4"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(partial.join("table4.md")).unwrap();
    assert!(
        md.contains("`basal_pram_4`") && md.contains("4 of table4's 6 arms"),
        "{md}"
    );
}
