//! Regressions of input defects found by a hostile tester (issue 19, point 7): each case with
//! its exit code (2) and the words of its message. A directory where a file is expected says
//! so; CRLF files report the line an editor shows; a published-cells file's errors name the
//! line and the dotted key; `plot --meal-min` refuses a minute without a meal; calibration
//! batches are bounded before any work; an anchor the scenario cannot compute is refused;
//! `compare` pairs only runs of one cohort file; `cohort import` refuses to overwrite its
//! input and a duplicate patient; calibration parameters are numbers in Parquet.

use crate::common;
use common::{assert_refused, root, run_scenario, stderr, trial, trial_on, write_file};

/// `text` with every relative path `"../x"` made absolute from the repository root.
fn rooted(text: &str) -> String {
    text.replace("\"../", &format!("\"{}/", root().display()))
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap()
}

#[test]
fn a_directory_where_a_file_is_expected_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("a_dir");
    std::fs::create_dir_all(&dir).unwrap();
    let d = dir.to_str().unwrap();
    let out = tmp.path().join("out");
    let o = out.to_str().unwrap();
    let is_dir = "is a directory, not a file";

    let s = write_file(
        tmp.path(),
        "cohort.toml",
        &rooted(&read("scenarios/smoke.toml")).replace(
            &format!("\"{}/cohorts/smoke.csv\"", root().display()),
            &format!("{d:?}"),
        ),
    );
    assert_refused(
        &trial(&["run", s.to_str().unwrap(), "--out", o]),
        &["field `cohort`", is_dir],
    );
    assert_refused(
        &trial(&["run", "scenarios/smoke.toml", "--cohort", d, "--out", o]),
        &["--cohort", is_dir],
    );
    let meals = rooted(&read("scenarios/smoke.toml")).replace(
        "[meals]\n",
        &format!("[meals]\nsource = \"csv\"\npath = {d:?}\n"),
    );
    let meals = meals.replace("source = \"generate\"\n", "");
    let s = write_file(tmp.path(), "meals.toml", &meals);
    assert_refused(
        &trial(&["run", s.to_str().unwrap(), "--out", o]),
        &["meals.path", is_dir],
    );
    let s = write_file(
        tmp.path(),
        "model.toml",
        &rooted(&read("scenarios/mdd_arms.toml")).replace(
            &format!("\"{}/models/mdd_insulin_only.json\"", root().display()),
            &format!("{d:?}"),
        ),
    );
    assert_refused(
        &trial(&["run", s.to_str().unwrap(), "--out", o]),
        &["arms.mdd.model", is_dir],
    );
    let protocol = rooted(&read("calibration/smoke.toml"));
    let p = write_file(
        tmp.path(),
        "p1.toml",
        &protocol.replace(
            &format!(
                "scenario = \"{}/scenarios/smoke_mpc.toml\"",
                root().display()
            ),
            &format!("scenario = {d:?}"),
        ),
    );
    assert_refused(
        &trial(&["calibrate", p.to_str().unwrap(), "--out", o]),
        &["field `scenario`", is_dir],
    );
    let p = write_file(
        tmp.path(),
        "p2.toml",
        &protocol.replace(
            &format!(
                "published = \"{}/scenarios/published/jacobs2025.toml\"",
                root().display()
            ),
            &format!("published = {d:?}"),
        ),
    );
    assert_refused(
        &trial(&["calibrate", p.to_str().unwrap(), "--out", o]),
        &["field `published`", is_dir],
    );
}

#[test]
fn a_crlf_cohort_reports_the_line_an_editor_shows() {
    let tmp = tempfile::tempdir().unwrap();
    let text = read("cohorts/smoke.csv");
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut fields: Vec<String> = lines[3].split(',').map(String::from).collect();
    fields[1] = "heavy".into();
    lines[3] = fields.join(",");
    let c = write_file(tmp.path(), "crlf.csv", &(lines.join("\r\n") + "\r\n"));
    let out = tmp.path().join("out");
    assert_refused(
        &trial(&[
            "run",
            "scenarios/smoke.toml",
            "--cohort",
            c.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]),
        &["crlf.csv:4:", "`heavy` is not a number"],
    );
}

#[test]
fn published_cells_errors_name_the_line_and_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    let published = read("scenarios/published/jacobs2025.toml");
    let line_of = |needle: &str| {
        published
            .lines()
            .position(|l| l.starts_with(needle))
            .unwrap()
            + 1
    };
    for (name, text, wanted) in [
        (
            "value.toml",
            published.replace(
                "pct_70_180 = [[64.13, 12.46]",
                "pct_70_180 = [[64.13, \"x\"]",
            ),
            format!(
                ":{}:1: field `table3.cells.pct_70_180`",
                line_of("pct_70_180")
            ),
        ),
        (
            "count.toml",
            published.replace("lbgi = [[0.1, 0.06], ", "lbgi = ["),
            format!(
                ":{}:1: field `table3.cells.lbgi`: 3 cells for 4 arms",
                line_of("lbgi")
            ),
        ),
        (
            "column.toml",
            published.replacen("hbgi = ", "hbgx = ", 1),
            format!(":{}:1: field `table3.cells.hbgx`", line_of("hbgi")),
        ),
        (
            "table.toml",
            published.replace("[table3.cells]", "[table3.cels]"),
            format!(
                ":{}:1: field `table3.cels`: unknown key",
                line_of("[table3.cells]")
            ),
        ),
    ] {
        let f = write_file(tmp.path(), name, &text);
        let protocol = rooted(&read("calibration/smoke.toml")).replace(
            &format!(
                "\"{}/scenarios/published/jacobs2025.toml\"",
                root().display()
            ),
            &format!("{:?}", f.to_str().unwrap()),
        );
        let p = write_file(tmp.path(), &format!("p_{name}"), &protocol);
        let out = tmp.path().join("out");
        assert_refused(&trial_on("calibrate", &p, &out), &[name, &wanted]);
    }
}

#[test]
fn a_meal_figure_at_a_minute_without_a_meal_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let o = run_scenario(&root().join("scenarios/smoke.toml"), &run, &["--traces"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let svg = tmp.path().join("m.svg");
    assert_refused(
        &trial(&[
            "plot",
            run.to_str().unwrap(),
            "--figure",
            "meal",
            "--patient",
            "vp001",
            "--meal-min",
            "17",
            "--out",
            svg.to_str().unwrap(),
        ]),
        &[
            "--meal-min",
            "eats nothing at minute 17",
            "meals start at minutes",
        ],
    );
    assert!(!svg.exists());
}

#[test]
fn calibration_batches_are_bounded_before_any_work() {
    let tmp = tempfile::tempdir().unwrap();
    let mut protocol = rooted(&read("calibration/smoke.toml"));
    for key in [
        "mpc.reference_tau_min",
        "mpc.disturbance_tau_min",
        "mpc.glucose_sd_mg_per_kg",
        "mpc.max_basal_multiple",
    ] {
        protocol +=
            &format!("\n[[parameters]]\nsetting = \"{key}\"\nrange = [2.0, 9.0]\ngrid = 40\n");
    }
    let p = write_file(tmp.path(), "huge.toml", &protocol);
    let out = tmp.path().join("out");
    assert_refused(
        &trial_on("calibrate", &p, &out),
        &[
            "huge.toml:",
            "above the limit of 100000",
            "3 x 3 x 40 x 40 x 40 x 40",
        ],
    );
    assert!(!out.exists(), "nothing written");
}

#[test]
fn an_anchor_on_the_detector_of_an_arm_without_one_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let protocol = rooted(&read("calibration/smoke.toml")).replace(
        "cell = \"pct_above_250\"\ntolerance = 5.0",
        "cell = \"mdd_sensitivity\"\ntolerance = 0.1",
    );
    // smoke.toml anchors insulin_only of smoke_mpc, which has a detector: point it at a
    // scenario whose insulin_only arm has none.
    let scenario = rooted(&read("scenarios/smoke_mpc.toml")).replace(
        &format!(
            "[arms.mdd]\nmodel = \"{}/models/mdd_insulin_only.json\"\n",
            root().display()
        ),
        "",
    );
    let s = write_file(tmp.path(), "no_detector.toml", &scenario);
    let protocol = protocol.replace(
        &format!(
            "scenario = \"{}/scenarios/smoke_mpc.toml\"",
            root().display()
        ),
        &format!("scenario = {:?}", s.to_str().unwrap()),
    );
    let p = write_file(tmp.path(), "mdd_anchor.toml", &protocol);
    let out = tmp.path().join("out");
    assert_refused(
        &trial_on("calibrate", &p, &out),
        &[
            "anchors.cell",
            "`mdd_sensitivity` measures the meal detector",
            "has none",
        ],
    );
}

#[test]
fn compare_refuses_runs_of_two_cohort_files_with_the_same_ids() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    assert!(
        run_scenario(&root().join("scenarios/smoke.toml"), &a, &[])
            .status
            .success()
    );
    // The same ids, other patients: every weight 1 kg heavier.
    let text = read("cohorts/smoke.csv");
    let mut lines = text.lines();
    let mut other = lines.next().unwrap().to_string() + "\n";
    for l in lines {
        let mut f: Vec<String> = l.split(',').map(String::from).collect();
        f[1] = (f[1].parse::<f64>().unwrap() + 1.0).to_string();
        other += &(f.join(",") + "\n");
    }
    let c = write_file(tmp.path(), "other.csv", &other);
    let o = run_scenario(
        &root().join("scenarios/smoke.toml"),
        &b,
        &["--cohort", c.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_refused(
        &trial(&["compare", a.to_str().unwrap(), b.to_str().unwrap()]),
        &[
            "RUN2",
            "different cohort files",
            "does not name the same patient",
        ],
    );
}

#[test]
fn cohort_import_refuses_to_overwrite_its_input_and_a_duplicate_patient() {
    let tmp = tempfile::tempdir().unwrap();
    let cohort = write_file(tmp.path(), "c.csv", &read("cohorts/smoke.csv"));
    assert_refused(
        &trial(&[
            "cohort",
            "import",
            cohort.to_str().unwrap(),
            "--out",
            cohort.to_str().unwrap(),
        ]),
        &["--out", "is an input of this import"],
    );
    assert_eq!(
        std::fs::read_to_string(&cohort).unwrap(),
        read("cohorts/smoke.csv")
    );
    let Some(params) = trial::shared_inputs::shared_input(
        "peer-data/simglucose/vpatient_params.csv",
        "a duplicate patient in Quest.csv",
    ) else {
        return;
    };
    let quest = std::fs::read_to_string(params.with_file_name("Quest.csv")).unwrap();
    let second = quest.lines().nth(1).unwrap();
    let q = write_file(tmp.path(), "Quest.csv", &format!("{quest}{second}\n"));
    let out = tmp.path().join("uva.csv");
    let last_line = quest.lines().count() + 1;
    assert_refused(
        &trial(&[
            "cohort",
            "import",
            params.to_str().unwrap(),
            "--quest",
            q.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]),
        &[
            &format!("Quest.csv:{last_line}"),
            "field `Name`",
            "appears twice",
        ],
    );
    assert!(!out.exists());
}

#[test]
fn calibration_parameters_are_numbers_in_parquet() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("cal");
    let o = trial(&[
        "calibrate",
        "calibration/smoke.toml",
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let f = trial::table::parquet::ParquetFile::read(&out.join("evaluations.parquet"), "").unwrap();
    // A range parameter is a double column; one with `none` among its values stays text.
    assert!(f.text("mpc.insulin_weight").is_err(), "stored as text");
    assert!(
        f.numbers("mpc.insulin_weight")
            .unwrap()
            .iter()
            .all(Option::is_some)
    );
    assert!(f.text("mpc.max_iob_fraction_tdi").is_ok());
}
