//! Hostile input on the doors of the fourth round (issue 37): inputs named as outputs, special
//! files, foreign files quoted back, misleading messages, parts of another build and edited
//! parts. Each case asserts the exit code and the message; each failed before its fix.

use crate::common;
use common::{assert_refused, root, run_scenario, stderr, trial, write_file};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// The smoke scenario with its cohort at `cohort` and `extra` appended.
fn smoke_with(dir: &Path, cohort: &Path, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(root().join("scenarios/smoke.toml"))
        .unwrap()
        .replace(
            "cohort = \"../cohorts/smoke.csv\"",
            &format!(
                "cohort = {}",
                serde_json::to_string(&cohort.to_string_lossy()).unwrap()
            ),
        );
    write_file(dir, "s.toml", &format!("{text}\n{extra}"))
}

fn mkfifo(path: &Path) {
    let made = std::process::Command::new("mkfifo")
        .arg(path)
        .status()
        .unwrap();
    assert!(made.success());
}

/// Runs trial with `args`, failing the test if it takes over `limit_s` (a blocked open).
fn trial_within(args: &[&str], limit_s: u64) -> std::process::Output {
    let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_trial"));
    command.args(args).current_dir(root());
    common::output_within(command, limit_s)
}

#[test]
fn an_output_is_never_one_of_the_commands_own_inputs() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    std::fs::create_dir(&out).unwrap();
    // A cohort kept as `patients.csv` in the directory the run writes to.
    let cohort = out.join("patients.csv");
    std::fs::copy(root().join("cohorts/smoke.csv"), &cohort).unwrap();
    let before = std::fs::read(&cohort).unwrap();
    let s = smoke_with(tmp.path(), &cohort, "");
    let o = run_scenario(&s, &out, &[]);
    assert_refused(
        &o,
        &["--out", "patients.csv", "one of this command's inputs"],
    );
    assert_eq!(
        std::fs::read(&cohort).unwrap(),
        before,
        "the input was overwritten"
    );
    assert!(!out.join("summary.csv").exists(), "partial output");

    // Commands that read a run directory refuse to write over one of its files.
    let run = tmp.path().join("run");
    let o = run_scenario(&root().join("scenarios/smoke.toml"), &run, &["--traces"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let summary = std::fs::read(run.join("summary.csv")).unwrap();
    let run_s = run.to_str().unwrap();
    let in_run = |f: &str| run.join(f).to_string_lossy().into_owned();
    let cases: Vec<Vec<String>> = vec![
        vec![
            "plot".into(),
            run_s.into(),
            "--figure".into(),
            "tir-bars".into(),
            "--out".into(),
            in_run("summary.csv"),
        ],
        vec![
            "report".into(),
            run_s.into(),
            "--out".into(),
            in_run("run.json"),
        ],
        vec!["merge".into(), run_s.into(), "--out".into(), run_s.into()],
    ];
    for args in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = trial(&args);
        assert_refused(&o, &["--out", "one of this command's inputs"]);
    }
    assert_eq!(std::fs::read(run.join("summary.csv")).unwrap(), summary);
}

#[test]
fn special_files_are_refused_at_once_and_a_process_substitution_still_reads() {
    let tmp = tempfile::tempdir().unwrap();
    let fifo = tmp.path().join("fifo");
    mkfifo(&fifo);
    let fifo_s = fifo.to_str().unwrap();
    let scenario = root().join("scenarios/smoke.toml");
    let scenario_s = scenario.to_str().unwrap();
    let out = tmp.path().join("out");
    let out_s = out.to_str().unwrap();
    for (args, wanted) in [
        (
            vec!["metrics", fifo_s],
            "is a named pipe (FIFO), not a regular file",
        ),
        (
            vec!["metrics", "/dev/zero"],
            "is a device, not a regular file",
        ),
        (
            vec!["run", fifo_s, "--out", out_s],
            "is a named pipe (FIFO)",
        ),
        (vec!["run", "/dev/null", "--out", out_s], "is a device"),
        (
            vec!["run", scenario_s, "--settings", fifo_s, "--out", out_s],
            "is a named pipe (FIFO)",
        ),
    ] {
        let o = trial_within(&args, 30);
        assert_refused(&o, &[wanted]);
        assert!(!out.exists(), "partial output");
    }
    // A shell's process substitution: a stream for `trial metrics`, a refusal (not "does not
    // exist") for a cohort.
    let cgm = write_file(
        tmp.path(),
        "cgm.csv",
        "minutes,glucose_mg_dl\n0,100\n5,110\n10,190\n",
    );
    let bin = env!("CARGO_BIN_EXE_trial");
    let o = std::process::Command::new("bash")
        .arg("-c")
        .arg(format!("{bin} metrics <(cat {})", cgm.display()))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("pct_70_180"));
    let o = std::process::Command::new("bash")
        .arg("-c")
        .arg(format!(
            "{bin} run {scenario_s} --out {out_s} --cohort <(cat {}/cohorts/smoke.csv)",
            root().display()
        ))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("is a pipe, not a regular file"),
        "{}",
        stderr(&o)
    );

    // A run.json naming a FIFO as its scenario: the report is written, not blocked.
    let run = tmp.path().join("run");
    let o = run_scenario(&scenario, &run, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let record = std::fs::read_to_string(run.join("run.json")).unwrap();
    let edited = record.replace(
        &format!("\"{}\"", scenario.display()),
        &format!("\"{fifo_s}\""),
    );
    let edited = if edited == record {
        record.replace("\"scenarios/smoke.toml\"", &format!("\"{fifo_s}\""))
    } else {
        edited
    };
    assert_ne!(edited, record, "run.json names its scenario as {record}");
    std::fs::write(run.join("run.json"), edited).unwrap();
    let page = tmp.path().join("page.html");
    let o = trial_within(
        &[
            "report",
            run.to_str().unwrap(),
            "--out",
            page.to_str().unwrap(),
        ],
        60,
    );
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_foreign_file_is_named_and_never_quoted_at_length() {
    let tmp = tempfile::tempdir().unwrap();
    let s = smoke_with(tmp.path(), Path::new("/proc/self/environ"), "");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_trial"))
        .args([
            "run",
            s.to_str().unwrap(),
            "--out",
            tmp.path().join("o").to_str().unwrap(),
        ])
        .env("TRIAL_TEST_SECRET", "hunter2-is-my-password")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("/proc/self/environ"), "{e}");
    assert!(
        !e.contains("hunter2-is-my-password"),
        "the environment was quoted: {e}"
    );
    // Whatever the file's first line holds, a quotation is cut to a few dozen characters.
    let line = e.lines().next().unwrap_or("");
    assert!(line.len() < 400, "{} characters: {line}", line.len());
}

#[test]
fn messages_say_what_is_wrong_with_bounded_numbers_and_one_exit_code_for_output_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let cohort = root().join("cohorts/smoke.csv");
    let out = tmp.path().join("out");
    // A second sweep of one arm names the rule, not a missing arm.
    let sweep = "[[arms]]\nname = \"fr\"\ncontroller = \"mpc\"\n[arms.pramlintide]\n\
                 delivery = \"fixed_ratio\"\n\n[[sweeps]]\narm = \"fr\"\n\
                 setting = \"pramlintide.mcg_per_u\"\nvalues = [4.0, 8.0]\n\n[[sweeps]]\n\
                 arm = \"fr\"\nsetting = \"pramlintide.mcg_per_u\"\nvalues = [6.0]\n";
    let s = smoke_with(tmp.path(), &cohort, sweep);
    let o = run_scenario(&s, &out, &[]);
    assert_refused(&o, &["sweeps.arm", "is swept by an earlier [[sweeps]]"]);
    assert!(!stderr(&o).contains("no arm named"));
    // The pump limit that was set is the field named.
    let s = smoke_with(
        tmp.path(),
        &cohort,
        "[pumps]\ninsulin_max_per_step_u = 0.01\n",
    );
    let o = run_scenario(&s, &out, &[]);
    assert_refused(
        &o,
        &[
            "pumps.insulin_max_per_step_u",
            "exceeds the maximum per step 0.01 U",
        ],
    );
    // A number with 300 digits is shown with six significant ones.
    let external = "[[arms]]\nname = \"x\"\ncontroller = \"external\"\n[arms.external]\n\
                    command = [\"python3\"]\ntimeout_s = 1e300\n";
    let s = smoke_with(tmp.path(), &cohort, external);
    let o = run_scenario(&s, &out, &[]);
    assert_refused(&o, &["1e300 is outside [0.001, 3600]"]);
    assert!(!stderr(&o).contains("000000000000"), "{}", stderr(&o));
    assert!(!out.exists(), "partial output");

    // `trial safety` on a directory that is not there says so.
    let missing = tmp.path().join("no-such-run");
    let o = trial(&["safety", missing.to_str().unwrap()]);
    assert_refused(&o, &["no-such-run", "does not exist"]);
    assert!(!stderr(&o).contains("--traces"), "{}", stderr(&o));

    // An output that is a file, or a link to nothing: exit 2 in every command.
    let run = tmp.path().join("run");
    let o = run_scenario(&root().join("scenarios/smoke.toml"), &run, &["--traces"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let readme = root().join("README.md");
    let dangling = tmp.path().join("dangling");
    std::os::unix::fs::symlink(tmp.path().join("nowhere"), &dangling).unwrap();
    let run_s = run.to_str().unwrap();
    for target in [readme.to_str().unwrap(), dangling.to_str().unwrap()] {
        let o = trial(&["safety", run_s, "--out", target]);
        assert_eq!(
            o.status.code(),
            Some(2),
            "safety --out {target}: {}",
            stderr(&o)
        );
        let o = trial(&["run", "scenarios/smoke.toml", "--out", target, "-q"]);
        assert_eq!(
            o.status.code(),
            Some(2),
            "run --out {target}: {}",
            stderr(&o)
        );
    }
    assert!(std::fs::symlink_metadata(&dangling).is_ok());

    // A run.json with one value of the wrong type: its parse error with the line.
    let record = std::fs::read_to_string(run.join("run.json")).unwrap();
    let broken = record.replacen("\"failed\": 0", "\"failed\": \"none\"", 1);
    assert_ne!(broken, record);
    std::fs::write(run.join("run.json"), broken).unwrap();
    let page = tmp.path().join("page.html");
    let o = trial(&["report", run_s, "--out", page.to_str().unwrap()]);
    assert_refused(&o, &["run.json:", "failed", "invalid type"]);
}

/// An edit of a part file's JSON header.
type HeaderEdit = Box<dyn Fn(&mut serde_json::Value)>;

/// Rewrites the header of a part file with `edit` and recomputes its checksum, as someone
/// who knows the format would.
fn edit_part(path: &Path, edit: impl Fn(&mut serde_json::Value)) {
    let bytes = std::fs::read(path).unwrap();
    let body = &bytes[..bytes.len() - (7 + 64 + 1)];
    let magic_end = body.iter().position(|&b| b == b'\n').unwrap() + 1;
    let header_end = magic_end + body[magic_end..].iter().position(|&b| b == b'\n').unwrap();
    let mut header: serde_json::Value =
        serde_json::from_slice(&body[magic_end..header_end]).unwrap();
    edit(&mut header);
    let mut out = body[..magic_end].to_vec();
    out.extend(serde_json::to_vec(&header).unwrap());
    out.extend_from_slice(&body[header_end..]);
    let sum: String = Sha256::digest(&out)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    out.extend(format!("sha256 {sum}\n").into_bytes());
    std::fs::write(path, out).unwrap();
}

fn parts_in(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "part"))
        .collect();
    v.sort();
    v
}

#[test]
fn parts_of_another_build_are_refused_unless_allowed_and_edited_parts_do_not_merge() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = root().join("scenarios/smoke.toml");
    // Resume: a finished run's parts, one of them from "another build".
    let out = tmp.path().join("out");
    let o = run_scenario(&scenario, &out, &["--keep-parts"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let parts = parts_in(&out.join("parts"));
    edit_part(&parts[0], |h| {
        h["build"] = serde_json::json!("0".repeat(64))
    });
    let o = run_scenario(&scenario, &out, &["--resume"]);
    assert_refused(
        &o,
        &["build", "another build of trial", "--allow-other-build"],
    );
    let o = run_scenario(
        &scenario,
        &out,
        &["--resume", "--allow-other-build", "--keep-parts"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(
        record["other_builds_kept"],
        serde_json::json!(["0".repeat(64)])
    );
    assert_eq!(record["build_source_sha256"].as_str().unwrap().len(), 64);

    // Merge: two shards, one part from another build, then one edited to an impossible TIR.
    let shards: Vec<PathBuf> = (1..=2)
        .map(|i| tmp.path().join(format!("shard{i}")))
        .collect();
    for (i, dir) in shards.iter().enumerate() {
        let o = run_scenario(&scenario, dir, &["--shard", &format!("{}/2", i + 1)]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let merged = tmp.path().join("merged");
    let shard_args: Vec<&str> = shards.iter().map(|p| p.to_str().unwrap()).collect();
    let merge = |extra: &[&str]| {
        let mut args = vec!["merge"];
        args.extend_from_slice(&shard_args);
        args.extend_from_slice(&["--out", merged.to_str().unwrap(), "-q"]);
        args.extend_from_slice(extra);
        trial(&args)
    };
    let part = parts_in(&shards[0].join("parts"))[0].clone();
    let original = std::fs::read(&part).unwrap();
    edit_part(&part, |h| h["build"] = serde_json::json!("f".repeat(64)));
    assert_refused(&merge(&[]), &["another build of trial"]);
    assert!(!merged.exists(), "partial output");
    let o = merge(&["--allow-other-build"]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::write(&part, &original).unwrap();
    std::fs::remove_dir_all(&merged).unwrap();
    let tir = trial::metrics::COLUMNS
        .iter()
        .position(|c| *c == "pct_70_180")
        .unwrap();
    edit_part(&part, |h| {
        h["outcome_bits"][tir] = serde_json::json!(104.9f64.to_bits());
    });
    assert_refused(
        &merge(&[]),
        &["outcome pct_70_180 = 104.9 is a percentage outside [0, 100]"],
    );
    assert!(!merged.exists(), "partial output");
    // Columns that disagree, each in range; a trace of no steps (once a panic, exit 101).
    let below = trial::metrics::COLUMNS
        .iter()
        .position(|c| *c == "pct_below_70")
        .unwrap();
    let edits: [(&str, HeaderEdit); 3] = [
        (
            "add to",
            Box::new(move |h: &mut serde_json::Value| {
                h["outcome_bits"][below] = serde_json::json!(50.0f64.to_bits())
            }),
        ),
        (
            "days = 0",
            Box::new(|h: &mut serde_json::Value| h["days"] = serde_json::json!(0)),
        ),
        (
            "the plasma range",
            Box::new(|h: &mut serde_json::Value| {
                h["plasma_range_bits"] = serde_json::json!([300.0f64.to_bits(), 100.0f64.to_bits()])
            }),
        ),
    ];
    for (why, edit) in edits {
        std::fs::write(&part, &original).unwrap();
        edit_part(&part, edit);
        assert_refused(&merge(&[]), &[why]);
        assert!(!merged.exists(), "partial output");
    }
    let traced: Vec<PathBuf> = (1..=2)
        .map(|i| tmp.path().join(format!("traced{i}")))
        .collect();
    for (i, dir) in traced.iter().enumerate() {
        let shard = format!("{}/2", i + 1);
        let o = run_scenario(&scenario, dir, &["--shard", &shard, "--traces"]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let part = parts_in(&traced[0].join("parts"))[0].clone();
    edit_part(&part, |h| h["trace_steps"] = serde_json::json!(0));
    let traced_args: Vec<&str> = traced.iter().map(|p| p.to_str().unwrap()).collect();
    let mut args = vec!["merge"];
    args.extend_from_slice(&traced_args);
    args.extend_from_slice(&["--out", merged.to_str().unwrap(), "-q"]);
    assert_refused(&trial(&args), &["trace_steps", "0 steps"]);
}

#[test]
fn outputs_that_collide_with_each_other_or_with_a_named_input_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let scenario = tmp.path().join("scenario.toml");
    std::fs::write(
        &scenario,
        std::fs::read_to_string(root().join("scenarios/smoke.toml"))
            .unwrap()
            .replace(
                "\"../cohorts/smoke.csv\"",
                &format!("\"{}/cohorts/smoke.csv\"", root().display()),
            ),
    )
    .unwrap();
    let o = run_scenario(&scenario, &run, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let before = std::fs::read(&scenario).unwrap();
    let same = tmp.path().join("x.svg");
    let (run_s, same_s) = (run.to_str().unwrap(), same.to_str().unwrap());
    let o = trial(&[
        "plot",
        run_s,
        "--figure",
        "tir-bars",
        "--out",
        same_s,
        "--numbers",
        same_s,
    ]);
    assert_refused(&o, &["--numbers", "is also --out"]);
    // The page shows the scenario file run.json names: it is one of the report's inputs.
    let o = trial(&["report", run_s, "--out", scenario.to_str().unwrap()]);
    assert_refused(&o, &["--out", "one of this command's inputs"]);
    assert_eq!(std::fs::read(&scenario).unwrap(), before);
    // A missing run is the error, not the page's default place inside it.
    let o = trial(&["report", tmp.path().join("missing").to_str().unwrap()]);
    assert_refused(&o, &["missing", "does not exist"]);
    assert!(!stderr(&o).contains("--out"), "{}", stderr(&o));
    // The detector's trainer does not write its model over its dataset.
    let data = tmp.path().join("data.parquet");
    std::fs::write(&data, b"not parquet").unwrap();
    let o = trial(&[
        "mdd",
        "train",
        data.to_str().unwrap(),
        "--out",
        data.to_str().unwrap(),
    ]);
    assert_refused(&o, &["--out", "one of this command's inputs"]);
    assert_eq!(std::fs::read(&data).unwrap(), b"not parquet");
    // A timeout of 1e-320 s is no timeout, and a value just past the bound is shown as given.
    for (value, shown) in [
        ("1e-320", "1e-320 is outside"),
        ("3600.0000001", "3600.0000001 is outside"),
    ] {
        let text = format!(
            "{}\n[[arms]]\nname = \"x\"\ncontroller = \"external\"\n[arms.external]\n\
             command = [\"python3\"]\ntimeout_s = {value}\n",
            String::from_utf8_lossy(&before)
        );
        let s = write_file(tmp.path(), "timeout.toml", &text);
        let o = run_scenario(&s, &tmp.path().join("t"), &[]);
        assert_refused(&o, &[shown, "[0.001, 3600]"]);
    }
}

#[test]
fn a_run_whose_plasma_glucose_leaves_the_physiological_range_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    // The smoke scenario without its rescue rule: the corrected pump arm drives one patient's
    // plasma glucose below 10 mg/dL (found by this test), which the plant computes and no
    // person survives.
    let cohort = root().join("cohorts/smoke.csv");
    let s = smoke_with(tmp.path(), &cohort, "[rescue]\nenabled = false\n");
    let out = tmp.path().join("out");
    let o = run_scenario(&s, &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        md.contains("plasma glucose left the physiological range [10, 1000] mg/dL"),
        "{md}"
    );
    let record = std::fs::read_to_string(out.join("run.json")).unwrap();
    assert!(
        record.contains("plasma glucose left the physiological range"),
        "{record}"
    );
    // Announced standard therapy with the rescue rule stays inside and says nothing.
    let text = format!(
        "name = \"inside\"\nseed = 7\ncohort = {}\n[meals]\nsource = \"generate\"\n\
         min_days = 3\nmax_days = 3\n[[arms]]\nname = \"announced\"\n\
         controller = \"standard_therapy\"\n",
        serde_json::to_string(&cohort.to_string_lossy()).unwrap()
    );
    let inside = write_file(tmp.path(), "inside.toml", &text);
    let o = run_scenario(&inside, &tmp.path().join("inside"), &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(tmp.path().join("inside/summary.md")).unwrap();
    assert!(!md.contains("Warning"), "{md}");
}
