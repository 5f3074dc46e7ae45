//! Controllers in any language (`controller = "external"`, src/closed_loop/controller/
//! external.rs; docs/external_controllers.md): the example Python re-implementation of
//! standard therapy reproduces the built-in arm's rows exactly, and a controller that hangs,
//! answers garbage, NaN or a negative dose, raises, or cannot start fails its patient with the
//! reason while the other arms run.

use crate::common;
use common::{root, run_scenario, stderr, write_file};
use std::path::Path;

/// The smoke scenario's cohort and meals with these arms, in the default (free-living) world
/// but with one basal rate and ratio all day, as the example controller keeps them (the
/// world's pump therapy otherwise follows the intraday sensitivity profile): counting errors,
/// missed and late boluses and each dose's absorption reach both arms alike.
fn scenario(dir: &Path, arms: &str) -> std::path::PathBuf {
    let text = format!(
        "name = \"external\"\nseed = 7\ncohort = \"{}/cohorts/smoke.csv\"\n\n[meals]\n\
         source = \"generate\"\nmin_days = 3\nmax_days = 3\n\n[sensor]\nkind = \"dexcom_g6\"\n\n\
         [variability]\ntherapy_follows_profile = false\n\n{arms}",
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
            "0 is outside [0.001, 3600]",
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

/// Processes whose command line holds `marker`, other than this test's own.
fn processes_with(marker: &str) -> Vec<String> {
    let me = std::process::id().to_string();
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let pid = entry.file_name().to_string_lossy().into_owned();
        if !pid.chars().all(|c| c.is_ascii_digit()) || pid == me {
            continue;
        }
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
        if cmdline.contains(marker) {
            found.push(format!("{pid}: {cmdline}"));
        }
    }
    found
}

/// `trial run` of `scenario` into `out`, killed and failed if it takes over `limit_s`.
fn run_within(scenario: &Path, out: &Path, limit_s: u64) -> std::process::Output {
    let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_trial"));
    command.args([
        "run",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    common::output_within(command, limit_s)
}

/// `trial run` of `scenario` into `out` on two threads, in the background.
fn spawn_run(scenario: &Path, out: &Path) -> std::process::Child {
    std::process::Command::new(env!("CARGO_BIN_EXE_trial"))
        .args([
            "run",
            scenario.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "-q",
        ])
        .args(["--threads", "2"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap()
}

#[test]
fn children_that_never_read_flood_or_send_an_endless_line_fail_their_patients_in_bounded_time_and_memory()
 {
    let tmp = tempfile::tempdir().unwrap();
    // (arm, shell program, what the failure says). None reads its standard input after the
    // first lines, so trial's writes fill the pipe within the first day.
    let cases = [
        (
            "never_reads",
            r#"while :; do echo '{"insulin_u": 0}'; sleep 0.001; done"#,
            "it did not read its input within 2 s",
        ),
        (
            "floods",
            r#"yes '{"insulin_u": 0}'"#,
            "it did not read its input within 2 s",
        ),
        (
            "endless_line",
            r#"read l; read l; head -c 200000000 /dev/zero | tr '\0' x"#,
            "its reply line is longer than 65536 bytes",
        ),
    ];
    let mut arms = String::from("[[arms]]\nname = \"fine\"\ncontroller = \"standard_therapy\"\n\n");
    for (name, program, _) in &cases {
        arms.push_str(&format!(
            "[[arms]]\nname = \"{name}\"\ncontroller = \"external\"\n[arms.external]\n\
             command = [\"sh\", \"-c\", {}]\ntimeout_s = 2\n\n",
            serde_json::to_string(program).unwrap()
        ));
    }
    let s = scenario(tmp.path(), &arms);
    let out = tmp.path().join("out");
    let before = max_rss_of_children_kb();
    let o = run_within(&s, &out, 240);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    // A flood queued without bound reached gigabytes within seconds; the reply queue and line
    // are bounded now (the largest child this test process waited for, trial included).
    let rss_kb = max_rss_of_children_kb();
    assert!(
        rss_kb < 1_000_000 || rss_kb == before,
        "peak resident memory {rss_kb} kB"
    );
    let patients = std::fs::read_to_string(out.join("patients.csv")).unwrap();
    assert!(
        rows_of(&patients, "fine")
            .iter()
            .all(|r| r.contains(",ok,"))
    );
    for (name, _, why) in cases {
        let rows = rows_of(&patients, name);
        assert_eq!(rows.len(), 6, "{name}");
        for r in rows {
            assert!(
                r.contains(",failed,") && r.contains(why),
                "{name}: `{why}` not in {r}"
            );
        }
    }
}

/// The largest resident set of any child this process has waited for, kB.
#[allow(unsafe_code)] // getrusage: std has no such measure
fn max_rss_of_children_kb() -> i64 {
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: getrusage fills the struct it is given.
    unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage) };
    usage.ru_maxrss
}

#[test]
fn a_grandchild_holding_standard_error_neither_delays_the_patient_nor_outlives_it() {
    let tmp = tempfile::tempdir().unwrap();
    let marker = format!("trial-grandchild-{}", std::process::id());
    // The child starts a grandchild that keeps the child's standard error open for a minute,
    // then exits before its first reply.
    let program = format!(
        "python3 -c 'import time; time.sleep(60)' {marker} >/dev/null </dev/null & echo started >&2; exit 3"
    );
    let arms = format!(
        "[[arms]]\nname = \"exits\"\ncontroller = \"external\"\n[arms.external]\n\
         command = [\"sh\", \"-c\", {}]\ntimeout_s = 2\n",
        serde_json::to_string(&program).unwrap()
    );
    let s = scenario(tmp.path(), &arms);
    let out = tmp.path().join("out");
    let t0 = std::time::Instant::now();
    let o = run_within(&s, &out, 50);
    let took = t0.elapsed().as_secs_f64();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    // Six patients, each waiting at most the stderr allowance once the child is gone (the
    // grandchild's minute used to be waited for, patient by patient).
    assert!(took < 30.0, "{took} s");
    let patients = std::fs::read_to_string(out.join("patients.csv")).unwrap();
    for r in rows_of(&patients, "exits") {
        assert!(r.contains(",failed,") && r.contains("started"), "{r}");
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    assert_eq!(
        processes_with(&marker),
        Vec::<String>::new(),
        "left running"
    );
}

#[test]
fn killing_trial_with_sigkill_leaves_no_controller_or_grandchild_running() {
    let tmp = tempfile::tempdir().unwrap();
    let marker = format!("trial-orphan-{}", std::process::id());
    // A controller that starts a grandchild and then answers slowly, so the run is in its
    // middle when trial is killed.
    let slow = write_file(
        tmp.path(),
        "slow.py",
        "import sys, time\nfor line in sys.stdin:\n    if '\"step\"' in line:\n        \
         time.sleep(0.2)\n        print('{\"insulin_u\": 0}', flush=True)\n",
    );
    let program = format!(
        "python3 -c 'import time; time.sleep(600)' {marker} </dev/null >/dev/null 2>&1 & exec python3 {} {marker}",
        slow.display()
    );
    let arms = format!(
        "[[arms]]\nname = \"slow\"\ncontroller = \"external\"\n[arms.external]\n\
         command = [\"sh\", \"-c\", {}]\ntimeout_s = 60\n",
        serde_json::to_string(&program).unwrap()
    );
    let s = scenario(tmp.path(), &arms);
    let out = tmp.path().join("out");
    let mut child = spawn_run(&s, &out);
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    // Two patients at a time: their controllers and grandchildren (four processes).
    while processes_with(&marker).len() < 4 {
        assert!(
            std::time::Instant::now() < deadline,
            "the controllers never started"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::process::Command::new("kill")
        .args(["-9", &child.id().to_string()])
        .status()
        .unwrap();
    let _ = child.wait();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    let scenario_dir = tmp.path().to_string_lossy().into_owned();
    loop {
        // The controllers, their grandchildren and the guardians (copies of trial, whose
        // command line names the scenario's directory).
        let left: Vec<String> = processes_with(&marker)
            .into_iter()
            .chain(processes_with(&scenario_dir))
            .collect();
        if left.is_empty() {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "left running: {left:?}"
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
}

#[test]
fn a_program_that_cannot_start_leaves_no_guardian_and_its_stderr_reaches_no_terminal_raw() {
    let tmp = tempfile::tempdir().unwrap();
    // While a slow arm runs, the patients whose program could not be started have nothing
    // left running (each once left an orphaned guardian, a copy of trial, until trial ended).
    let slow = write_file(
        tmp.path(),
        "slow.py",
        "import sys, time\nfor line in sys.stdin:\n    if '\"step\"' in line:\n        \
         time.sleep(0.01)\n        print('{\"insulin_u\": 0}', flush=True)\n",
    );
    let escapes = r#"printf '\033]0;owned\007\033[2J' >&2; exit 1"#;
    let arms = format!(
        "[[arms]]\nname = \"missing\"\ncontroller = \"external\"\n[arms.external]\n\
         command = [\"no-such-program-of-trial\"]\n\n\
         [[arms]]\nname = \"escapes\"\ncontroller = \"external\"\n[arms.external]\n\
         command = [\"sh\", \"-c\", {}]\n\n\
         [[arms]]\nname = \"slow\"\ncontroller = \"external\"\n[arms.external]\n\
         command = [\"python3\", \"{}\"]\ntimeout_s = 60\n",
        serde_json::to_string(escapes).unwrap(),
        slow.display()
    );
    let s = scenario(tmp.path(), &arms);
    let out = tmp.path().join("out");
    let mut child = spawn_run(&s, &out);
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while processes_with(&slow.to_string_lossy()).is_empty() {
        assert!(
            std::time::Instant::now() < deadline,
            "the slow arm never started"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    // Copies of trial's command line: trial itself and the guardians of at most two running
    // patients (each failed start once left one more).
    let me = format!("{} run {}", env!("CARGO_BIN_EXE_trial"), s.display());
    let copies = processes_with(&me);
    assert!(
        copies.len() <= 3,
        "{} copies of trial: {copies:#?}",
        copies.len()
    );
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(1));
    let patients = std::fs::read_to_string(out.join("patients.csv")).unwrap();
    for r in rows_of(&patients, "escapes") {
        assert!(
            !r.contains('\u{1b}') && !r.contains('\u{7}'),
            "raw escapes: {r:?}"
        );
        assert!(r.contains("\\u{1b}]0;owned\\u{7}"), "{r}");
    }
}
