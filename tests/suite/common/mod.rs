//! Helpers shared by the integration tests: the crate root and running the built binary.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use trial::meals::xpt::{Dataset, Value, VarType, Variable};

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs the `trial` binary from the crate root.
pub fn trial(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_trial"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("the trial binary runs")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// Part files (not temporaries) in a run's parts directory; 0 if it does not exist.
pub fn count_parts(dir: &std::path::Path) -> usize {
    std::fs::read_dir(dir).map_or(0, |entries| {
        entries
            .filter_map(Result::ok)
            .filter(|e| {
                let n = e.file_name().to_string_lossy().into_owned();
                !n.starts_with('.') && n.ends_with(".part")
            })
            .count()
    })
}

/// `trial run SCENARIO --out OUT -q EXTRA...`.
pub fn run_scenario(scenario: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "run",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-q",
    ];
    args.extend_from_slice(extra);
    trial(&args)
}

/// A transport-file variable without a label.
pub fn xpt_var(name: &str, kind: VarType, length: usize) -> Variable {
    Variable {
        name: name.into(),
        label: String::new(),
        kind,
        length,
    }
}

pub fn xpt_text(s: &str) -> Value {
    Value::Text(s.into())
}

/// An ML (meals) dataset of (USUBJID, MLCAT, MLDTC) rows.
pub fn ml_dataset(rows: &[(&str, &str, &str)]) -> Dataset {
    Dataset {
        name: "ML".into(),
        variables: vec![
            xpt_var("USUBJID", VarType::Character, 12),
            xpt_var("MLCAT", VarType::Character, 12),
            xpt_var("MLDTC", VarType::Character, 19),
        ],
        rows: rows
            .iter()
            .map(|&(s, c, d)| vec![xpt_text(s), xpt_text(c), xpt_text(d)])
            .collect(),
    }
}

/// A scenario file in `dir` with the given cohort, `[meals]` text and one standard-therapy
/// arm named `a`.
pub fn scenario_with(dir: &Path, cohort: &Path, meals: &str) -> PathBuf {
    let text = format!(
        "cohort = {:?}\n{meals}\n[[arms]]\nname = \"a\"\ncontroller = \"standard_therapy\"\n",
        cohort.to_str().unwrap()
    );
    let p = dir.join("scenario.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// `trial meals t1dexi` for the smoke cohort, with an optional ML dataset and subject map.
pub fn t1dexi_import(fa: &Path, ml: Option<&Path>, map: Option<&Path>, out: &Path) -> Output {
    let cohort = root().join("cohorts/smoke.csv");
    let mut args = vec!["meals", "t1dexi", "--fa", fa.to_str().unwrap()];
    if let Some(ml) = ml {
        args.extend(["--ml", ml.to_str().unwrap()]);
    }
    if let Some(map) = map {
        args.extend(["--map", map.to_str().unwrap()]);
    }
    args.extend([
        "--cohort",
        cohort.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    trial(&args)
}

/// A copy of the repository file `rel` in `dir` under `name`, its relative paths (`"../x"`)
/// made absolute so that the copy works anywhere, with `edit` applied and `extra` appended.
pub fn rooted_copy(
    dir: &Path,
    rel: &str,
    name: &str,
    edit: impl Fn(String) -> String,
    extra: &str,
) -> PathBuf {
    let text = std::fs::read_to_string(root().join(rel))
        .unwrap()
        .replace("\"../", &format!("\"{}/", root().display()));
    let p = dir.join(name);
    std::fs::write(&p, edit(text) + extra).unwrap();
    p
}

/// `trial COMMAND FILE --out OUT -q`.
pub fn trial_on(command: &str, file: &Path, out: &Path) -> Output {
    trial(&[
        command,
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-q",
    ])
}

/// Asserts a refusal: exit 2, and every fragment of `wanted` in the message.
pub fn assert_refused(o: &Output, wanted: &[&str]) {
    assert_eq!(o.status.code(), Some(2), "{}", stderr(o));
    for w in wanted {
        assert!(stderr(o).contains(w), "no `{w}` in: {}", stderr(o));
    }
}

/// Writes `text` to `dir/name` and returns the path.
pub fn write_file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// Runs `command` with its output captured, killing it and failing the test if it takes over
/// `limit_s` (a hang is the defect such a test looks for).
pub fn output_within(mut command: Command, limit_s: u64) -> Output {
    let child = command
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the command starts");
    let pid = child.id();
    let (send, receive) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = send.send(child.wait_with_output());
    });
    match receive.recv_timeout(std::time::Duration::from_secs(limit_s)) {
        Ok(o) => o.expect("the command's output"),
        Err(_) => {
            let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
            panic!("{command:?} did not end within {limit_s} s");
        }
    }
}
