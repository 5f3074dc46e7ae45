//! Scale and robustness through the built binary: shards merged into the tables of one run,
//! a run killed with SIGKILL and resumed, mismatched or damaged parts refused, and injected
//! faults (diverging physiology, an unsolvable QP, a panic) isolated to their rows.

use crate::common;

use common::{root, run_scenario as run, stderr, trial};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

const TABLES: [&str; 6] = [
    "patients.csv",
    "patients.parquet",
    "summary.csv",
    "summary.parquet",
    "summary.md",
    "traces.parquet",
];

fn assert_same_tables(a: &Path, b: &Path) {
    for t in TABLES {
        let (x, y) = (std::fs::read(a.join(t)), std::fs::read(b.join(t)));
        let (x, y) = (x.unwrap(), y.unwrap_or_else(|e| panic!("{t}: {e}")));
        assert!(
            x == y,
            "{t} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

/// The MPC smoke scenario (every arm kind, 6 patients, 3 days), with its relative paths
/// (cohort, detector weights) made absolute so that the copy can live anywhere.
fn smoke_mpc(dir: &Path, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(root().join("scenarios/smoke_mpc.toml"))
        .unwrap()
        .replace("\"../", &format!("\"{}/", root().display()));
    let p = dir.join("smoke_mpc.toml");
    std::fs::write(&p, format!("{text}\n{extra}")).unwrap();
    p
}

/// One uninterrupted run of the MPC smoke scenario with traces, made once and shared by the
/// tests that compare against it.
fn reference() -> &'static Path {
    static FULL: OnceLock<PathBuf> = OnceLock::new();
    FULL.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("robustness-reference-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let full = dir.join("full");
        let o = run(&smoke_mpc(&dir, ""), &full, &["--traces"]);
        assert!(o.status.success(), "{}", stderr(&o));
        full
    })
}

#[test]
fn merged_shards_are_byte_identical_to_one_run() {
    let tmp = tempfile::tempdir().unwrap();
    let s = smoke_mpc(tmp.path(), "");
    let full = reference();
    let shards: Vec<PathBuf> = (1..=4).map(|i| tmp.path().join(format!("s{i}"))).collect();
    for (i, dir) in shards.iter().enumerate() {
        let spec = format!("{}/4", i + 1);
        let o = run(&s, dir, &["--traces", "--shard", &spec, "--threads", "1"]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(
            !dir.join("patients.csv").exists(),
            "a shard writes parts only"
        );
    }
    // Shards given in any order.
    let merged = tmp.path().join("merged");
    let mut args = vec!["merge", "--out", merged.to_str().unwrap(), "-q"];
    args.extend(shards.iter().rev().map(|p| p.to_str().unwrap()));
    let o = trial(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_tables(full, &merged);

    // A shard run again with --resume (a requeued array task) keeps every result it has;
    // without --resume it refuses to overwrite them.
    let o = run(&s, &shards[1], &["--traces", "--shard", "2/4"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = run(&s, &shards[1], &["--traces", "--shard", "2/4", "--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let manifest = std::fs::read_to_string(shards[1].join("run.json")).unwrap();
    assert!(manifest.contains("\"resumed_results\": 18"), "{manifest}");
    let o = run(&s, &shards[1], &["--traces", "--shard", "3/4", "--resume"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "another shard's directory: {}",
        stderr(&o)
    );

    // A missing shard, a shard given twice and a shard of another seed are refused.
    let nothing = tmp.path().join("nothing");
    let bad_sets: Vec<(Vec<&Path>, &str)> = vec![
        (
            shards[..3].iter().map(|p| p.as_path()).collect(),
            "4 of 4 missing",
        ),
        (
            vec![&shards[0], &shards[0], &shards[1], &shards[2]],
            "given twice",
        ),
    ];
    for (set, why) in bad_sets {
        let mut args = vec!["merge", "--out", nothing.to_str().unwrap()];
        args.extend(set.iter().map(|p| p.to_str().unwrap()));
        let o = trial(&args);
        assert_eq!(o.status.code(), Some(2), "{why}: {}", stderr(&o));
        assert!(stderr(&o).contains(why), "{}", stderr(&o));
        assert!(!nothing.exists());
    }
    let other = tmp.path().join("other_seed");
    assert!(
        run(&s, &other, &["--traces", "--shard", "4/4", "--seed", "9"])
            .status
            .success()
    );
    let o = trial(&[
        "merge",
        "--out",
        nothing.to_str().unwrap(),
        shards[0].to_str().unwrap(),
        shards[1].to_str().unwrap(),
        shards[2].to_str().unwrap(),
        other.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("field `fingerprint`"), "{}", stderr(&o));
    assert!(!nothing.exists());
}

#[test]
fn a_killed_run_resumes_to_the_tables_of_an_uninterrupted_one() {
    let tmp = tempfile::tempdir().unwrap();
    let s = smoke_mpc(tmp.path(), "");
    let full = reference();

    let out = tmp.path().join("killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_trial"))
        .args(["run", s.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .args(["-q", "--traces", "--threads", "1"])
        .spawn()
        .unwrap();
    // SIGKILL once a few results are on disk: no destructor, no clean-up runs.
    let started = Instant::now();
    while common::count_parts(&out.join("parts")) < 5 {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "no parts appeared"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let kept = common::count_parts(&out.join("parts"));
    assert!(
        (5..54).contains(&kept),
        "{kept} of 54 results were written before the kill"
    );
    // Nothing under a final name is half-written: no table yet, every part reads back.
    assert!(!out.join("patients.csv").exists());
    let listed = trial::run::parts::list(&out.join("parts")).unwrap();
    assert_eq!(listed.len(), kept);
    for path in listed {
        trial::run::parts::read(&path).unwrap_or_else(|e| panic!("{e}"));
    }

    // Without --resume the leftovers are not silently discarded.
    let o = run(&s, &out, &["--traces"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--resume"), "{}", stderr(&o));

    let o = run(&s, &out, &["--traces", "--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_tables(full, &out);
    let manifest = std::fs::read_to_string(out.join("run.json")).unwrap();
    assert!(
        manifest.contains(&format!("\"resumed_results\": {kept}")),
        "{manifest}"
    );
    assert!(
        !out.join("parts").exists(),
        "the journal is removed when done"
    );
}

#[test]
fn resume_refuses_parts_of_other_inputs_and_recomputes_damaged_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let s = smoke_mpc(tmp.path(), "");
    let full = reference();
    let out = tmp.path().join("kept");
    assert!(
        run(&s, &out, &["--traces", "--keep-parts"])
            .status
            .success()
    );
    // Damage one part (as a power cut might) and leave a writer's temporary behind.
    let parts = out.join("parts");
    let victim = std::fs::read_dir(&parts)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let bytes = std::fs::read(&victim).unwrap();
    std::fs::write(&victim, &bytes[..bytes.len() / 2]).unwrap();
    std::fs::write(parts.join(".a000-x.part.tmp-1"), b"half").unwrap();
    std::fs::remove_file(out.join("patients.csv")).unwrap();
    let o = run(&s, &out, &["--traces", "--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("recomputing"), "{}", stderr(&o));
    assert_same_tables(full, &out);

    // Parts of another seed are refused, and nothing is written.
    assert!(
        run(&s, &out, &["--traces", "--keep-parts", "--restart"])
            .status
            .success()
    );
    std::fs::remove_file(out.join("summary.md")).unwrap();
    let o = run(&s, &out, &["--traces", "--resume", "--seed", "5"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("field `fingerprint`"), "{}", stderr(&o));
    assert!(!out.join("summary.md").exists());
}

#[test]
fn injected_faults_fail_only_their_rows() {
    let tmp = tempfile::tempdir().unwrap();
    // A cohort with one patient whose insulin action is 2000 times the population's, on an
    // ordinary patient's therapy: the plant's RK4 integration diverges (a physiology
    // fault, not an injected one).
    let mut cohort = std::fs::read_to_string(root().join("cohorts/smoke.csv")).unwrap();
    cohort.push_str("broken,70,4.0,0.0003,0.02,45,1.05,12.5,37.7\n");
    let c = tmp.path().join("cohort.csv");
    std::fs::write(&c, cohort).unwrap();
    let faults = "[[faults]]\npatient = \"vp002\"\narm = \"insulin_only\"\n\
                  kind = \"qp_unsolvable\"\n\n[[faults]]\npatient = \"vp003\"\nkind = \"panic\"\n";
    let s = smoke_mpc(tmp.path(), faults);
    let text = std::fs::read_to_string(&s).unwrap().replace(
        &format!("{:?}", root().join("cohorts/smoke.csv").to_str().unwrap()),
        &format!("{:?}", c.to_str().unwrap()),
    );
    std::fs::write(&s, text).unwrap();
    let out = tmp.path().join("out");
    let o = run(&s, &out, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let rows = std::fs::read_to_string(out.join("patients.csv")).unwrap();
    let status = |arm: &str, id: &str| -> String {
        rows.lines()
            .find(|l| l.starts_with(&format!("{arm},{id},")))
            .unwrap_or_else(|| panic!("no row {arm},{id}"))
            .to_string()
    };
    assert!(
        status("insulin_only", "vp002")
            .contains(",failed,the controller's optimisation failed in 864 of 864")
    );
    assert!(status("fixed_ratio_6_aware", "vp002").contains(",ok,"));
    for arm in ["insulin_only", "independent", "basal_pram_10"] {
        assert!(status(arm, "vp003").contains(",failed,internal error (panic)"));
        assert!(status(arm, "broken").contains(",failed,integration diverged"));
        for id in ["vp001", "vp004", "vp005", "vp006"] {
            assert!(status(arm, id).contains(",ok,"), "{}", status(arm, id));
        }
    }
    // The healthy patients' rows are exactly those of a run without the faults.
    let clean_rows = std::fs::read_to_string(reference().join("patients.csv")).unwrap();
    for line in clean_rows.lines().skip(1) {
        let untouched = ["vp001", "vp004", "vp005", "vp006"]
            .iter()
            .any(|id| line.contains(&format!(",{id},")));
        if untouched {
            assert!(rows.contains(line), "row changed: {line}");
        }
    }
}
