//! Controllers in any language (`controller = "external"`, src/closed_loop/controller/
//! external.rs; docs/external_controllers.md): the example Python re-implementation of
//! standard therapy reproduces the built-in arm's rows exactly, and a controller that hangs,
//! answers garbage, NaN or a negative dose, raises, or cannot start fails its patient with the
//! reason while the other arms run.

mod common;
use common::{root, run_scenario, stderr, write_file};
use std::path::Path;

/// The smoke scenario's cohort and meals with these arms.
fn scenario(dir: &Path, arms: &str) -> std::path::PathBuf {
    let text = format!(
        "name = \"external\"\nseed = 7\ncohort = \"{}/cohorts/smoke.csv\"\n\n[meals]\n\
         source = \"generate\"\nmin_days = 3\nmax_days = 3\n\n[sensor]\nkind = \"dexcom_g6\"\n\n{arms}",
        root().display()
    );
    write_file(dir, "external.toml", &text)
}

/// patients.csv rows of one arm, without the arm's name.
fn rows_of(csv: &str, arm: &str) -> Vec<String> {
    csv.lines()
        .filter_map(|l| l.strip_prefix(&format!("{arm},")).map(str::to_string))
        .collect()
}

#[test]
fn the_python_standard_therapy_reproduces_the_built_in_arm_exactly() {
    let tmp = tempfile::tempdir().unwrap();
    let example = root().join("examples/standard_therapy.py");
    let arms = format!(
        "[[arms]]\nname = \"built_in\"\ncontroller = \"standard_therapy\"\n\
         [arms.standard_therapy]\ncorrection = true\n\
         [arms.announce]\nfraction = 0.7\ndelay_min = 20\n\n\
         [[arms]]\nname = \"python\"\ncontroller = \"external\"\n\
         [arms.external]\ncommand = [\"python3\", \"{}\", \"--correction\"]\n\
         [arms.announce]\nfraction = 0.7\ndelay_min = 20\n",
        example.display()
    );
    let s = scenario(tmp.path(), &arms);
    let out = tmp.path().join("out");
    let o = run_scenario(&s, &out, &["--traces"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let patients = std::fs::read_to_string(out.join("patients.csv")).unwrap();
    let (built_in, python) = (rows_of(&patients, "built_in"), rows_of(&patients, "python"));
    assert_eq!(built_in.len(), 6);
    assert!(built_in.iter().all(|r| r.contains(",ok,")), "{built_in:?}");
    assert_eq!(
        built_in, python,
        "the external arm's rows differ from the built-in arm's"
    );
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(rows_of(&summary, "built_in"), rows_of(&summary, "python"));
}

#[test]
fn a_failing_external_controller_fails_its_patients_with_the_reason() {
    let tmp = tempfile::tempdir().unwrap();
    // (arm name, program in Python, timeout, what the failure says). The programs that do
    // answer get a minute: the first answer includes Python's start, and 30 of them start
    // at once here (5 arms x 6 patients), beside the other tests, on as few as 2 cores; 5 s
    // was once too little under CI's load.
    let cases = [
        (
            "hangs",
            "import time\ntime.sleep(60)",
            "0.5",
            "no reply within 0.5 s",
        ),
        (
            "garbage",
            "import sys\nfor l in sys.stdin: print('hello', flush=True)",
            "60",
            "at minute 0 is not {",
        ),
        (
            "nan",
            "import sys\nfor l in sys.stdin:\n    if 'step' in l: print('{\"insulin_u\": NaN}', flush=True)",
            "60",
            "at minute 0 is not {",
        ),
        (
            "negative",
            "import sys\nfor l in sys.stdin:\n    if 'step' in l: print('{\"insulin_u\": -1}', flush=True)",
            "60",
            "insulin_u = -1: doses are finite and >= 0",
        ),
        (
            "raises",
            "raise ValueError('my controller is broken')",
            "60",
            "ValueError: my controller is broken",
        ),
    ];
    let mut arms = String::from("[[arms]]\nname = \"fine\"\ncontroller = \"standard_therapy\"\n\n");
    for (name, program, timeout, _) in &cases {
        let file = write_file(tmp.path(), &format!("{name}.py"), program);
        arms.push_str(&format!(
            "[[arms]]\nname = \"{name}\"\ncontroller = \"external\"\n[arms.external]\n\
             command = [\"python3\", \"{}\"]\ntimeout_s = {timeout}\n\n",
            file.display()
        ));
    }
    arms.push_str(
        "[[arms]]\nname = \"missing\"\ncontroller = \"external\"\n[arms.external]\n\
         command = [\"no-such-program-of-trial\"]\n",
    );
    let s = scenario(tmp.path(), &arms);
    let out = tmp.path().join("out");
    let o = run_scenario(&s, &out, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let patients = std::fs::read_to_string(out.join("patients.csv")).unwrap();
    assert!(
        rows_of(&patients, "fine")
            .iter()
            .all(|r| r.contains(",ok,"))
    );
    let mut all = cases.map(|(name, _, _, why)| (name, why)).to_vec();
    all.push(("missing", "cannot start `no-such-program-of-trial`"));
    for (name, why) in all {
        let rows = rows_of(&patients, name);
        assert_eq!(rows.len(), 6, "{name}");
        for r in rows {
            assert!(
                r.contains(",failed,") && r.contains("external controller") && r.contains(why),
                "{name}: `{why}` not in {r}"
            );
        }
    }
}

#[test]
fn an_external_arm_without_its_program_and_a_python_arm_on_the_command_line_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    for (arms, wanted) in [
        (
            "[[arms]]\nname = \"x\"\ncontroller = \"external\"\n",
            "needs [arms.external] command",
        ),
        (
            "[[arms]]\nname = \"x\"\ncontroller = \"external\"\n[arms.external]\ncommand = []\n",
            "arms.external.command",
        ),
        (
            "[[arms]]\nname = \"x\"\ncontroller = \"external\"\n[arms.external]\n\
             command = [\"python3\"]\ntimeout_s = 0\n",
            "0 is outside (0, 3600]",
        ),
        (
            "[[arms]]\nname = \"x\"\ncontroller = \"standard_therapy\"\n[arms.external]\n\
             command = [\"python3\"]\n",
            "only used with controller = \"external\"",
        ),
        // A Python arm's object comes from the Python package, never from the command line.
        (
            "[[arms]]\nname = \"mine\"\ncontroller = \"python\"\n",
            "arm `mine`: controller = \"python\" arms take their controller from the Python package",
        ),
    ] {
        let s = scenario(tmp.path(), arms);
        let o = run_scenario(&s, &out, &[]);
        common::assert_refused(&o, &["external.toml:", wanted]);
        assert!(!out.exists(), "partial output");
    }
}
