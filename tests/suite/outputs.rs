//! Output directories keep what is not the command's own (docs/outputs.md): a run never
//! touches a calibration's journal, a calibration never touches a run's or another
//! protocol's, a `parts/` directory trial did not write is left alone, and a finished run
//! removes only the files it wrote.

use crate::common;
use common::{assert_refused, run_scenario, stderr, trial};
use std::path::Path;

/// Every part file under `dir`, at any depth.
fn parts_under(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .map(|p| {
            if p.is_dir() {
                parts_under(&p)
            } else {
                usize::from(p.extension().is_some_and(|e| e == "part"))
            }
        })
        .sum()
}

/// An unfinished calibration's journal: one shard of the smoke protocol (it stops after
/// journalling its share of the batch).
fn calibration_journal(out: &Path) -> usize {
    let o = trial(&[
        "calibrate",
        "calibration/smoke.toml",
        "--out",
        out.to_str().unwrap(),
        "--shard",
        "1/2",
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let n = parts_under(&out.join("parts"));
    assert!(n > 0);
    n
}

#[test]
fn a_run_refuses_an_unfinished_calibration_and_leaves_its_journal() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("cal");
    let n = calibration_journal(&out);
    for flags in [&[][..], &["--resume"], &["--restart"]] {
        let o = run_scenario(Path::new("scenarios/smoke.toml"), &out, flags);
        assert_refused(
            &o,
            &[
                "`trial calibrate` of protocol `smoke`",
                "trial calibrate calibration/smoke.toml --out",
                "--resume",
            ],
        );
    }
    assert_eq!(parts_under(&out.join("parts")), n);
    assert!(!out.join("summary.csv").exists(), "no partial output");
}

#[test]
fn a_calibration_refuses_another_protocols_journal_and_a_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("cal");
    let n = calibration_journal(&out);
    for flags in [&[][..], &["--resume"], &["--restart"]] {
        let mut args = vec![
            "calibrate",
            "calibration/smoke_objective.toml",
            "--out",
            out.to_str().unwrap(),
            "-q",
        ];
        args.extend_from_slice(flags);
        assert_refused(&trial(&args), &["of protocol `smoke`", "not of this"]);
    }
    assert_eq!(parts_under(&out.join("parts")), n);

    let run = tmp.path().join("run");
    let o = run_scenario(Path::new("scenarios/smoke.toml"), &run, &["--keep-parts"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let kept = parts_under(&run.join("parts"));
    for flags in [&["--resume"][..], &["--restart"]] {
        let mut args = vec![
            "calibrate",
            "calibration/smoke.toml",
            "--out",
            run.to_str().unwrap(),
            "-q",
        ];
        args.extend_from_slice(flags);
        assert_refused(
            &trial(&args),
            &["`trial run` of scenario", "trial run scenarios/smoke.toml"],
        );
    }
    assert_eq!(parts_under(&run.join("parts")), kept);
}

#[test]
fn a_users_own_parts_directory_is_never_removed() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    std::fs::create_dir_all(out.join("parts")).unwrap();
    std::fs::write(out.join("parts/notes.txt"), "mine").unwrap();
    for flags in [&[][..], &["--resume"], &["--restart"]] {
        let o = run_scenario(Path::new("scenarios/smoke.toml"), &out, flags);
        assert_refused(&o, &["no trial journal claims", "parts"]);
    }
    assert_eq!(
        std::fs::read_to_string(out.join("parts/notes.txt")).unwrap(),
        "mine"
    );
}

#[test]
fn a_finished_run_removes_only_the_files_it_wrote() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let smoke = Path::new("scenarios/smoke.toml");
    let o = run_scenario(smoke, &out, &["--keep-parts"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.join("parts/journal.json").exists());
    // A file of the user's own beside the journal survives a restart and the clean-up.
    std::fs::write(out.join("parts/notes.txt"), "mine").unwrap();
    let o = run_scenario(smoke, &out, &["--restart"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(parts_under(&out.join("parts")), 0);
    assert!(!out.join("parts/journal.json").exists());
    assert_eq!(
        std::fs::read_to_string(out.join("parts/notes.txt")).unwrap(),
        "mine"
    );
    // Without a file of the user's, nothing of the journal is left.
    let clean = tmp.path().join("clean");
    assert!(run_scenario(smoke, &clean, &[]).status.success());
    assert!(!clean.join("parts").exists());
}
