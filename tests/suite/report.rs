//! `trial report` and `trial plot`'s figures (src/report/): the page of a run opens in
//! headless Chromium without script errors, draws every figure with a non-zero size and has
//! no in-page link that leads nowhere; the numbers it shows are summary.csv's (TIR),
//! compare.csv's (forest plot), predictions.csv's (calibration bands), the patients'
//! (daily TIR averages to each patient's TIR), and a reference computation's (AGP of a
//! committed trace); two runs are compared arm by arm; bad input is refused with exit 2.

use crate::common;
use common::{assert_refused, root, run_scenario, stderr, trial};
use std::path::{Path, PathBuf};

/// The values of `attr="..."` in `text`, in order.
fn attribute_values(text: &str, attr: &str) -> Vec<String> {
    text.split(&format!("{attr}=\""))
        .skip(1)
        .map(|rest| rest.split('"').next().unwrap().to_string())
        .collect()
}

/// Every digit of column `col` of figure `figure`'s numbers table in a page (NaN for a
/// cell without a value).
fn shown(html: &str, figure: &str, col: &str) -> Vec<f64> {
    let table = html
        .split(&format!(
            "<table class=\"numbers\" data-figure=\"{figure}\">"
        ))
        .nth(1)
        .unwrap_or_else(|| panic!("no numbers of {figure}"))
        .split("</table>")
        .next()
        .unwrap();
    table
        .split(&format!("<td data-col=\"{col}\""))
        .skip(1)
        .map(|cell| {
            cell.strip_prefix(" data-v=\"")
                .map_or(f64::NAN, |v| v.split('"').next().unwrap().parse().unwrap())
        })
        .collect()
}

/// The text cells of column `col` of figure `figure`'s numbers table.
fn shown_text(html: &str, figure: &str, col: &str) -> Vec<String> {
    html.split(&format!(
        "<table class=\"numbers\" data-figure=\"{figure}\">"
    ))
    .nth(1)
    .unwrap_or_else(|| panic!("no numbers of {figure}"))
    .split("</table>")
    .next()
    .unwrap()
    .split(&format!("<td data-col=\"{col}\">"))
    .skip(1)
    .map(|c| c.split('<').next().unwrap().to_string())
    .collect()
}

/// A column of a CSV file, by header name.
fn csv_column(path: &Path, name: &str) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = header.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(i).unwrap().to_string())
        .collect()
}

fn numbers(path: &Path, name: &str) -> Vec<f64> {
    csv_column(path, name)
        .iter()
        .map(|v| v.parse().unwrap_or(f64::NAN))
        .collect()
}

fn chromium() -> Option<String> {
    let found = trial::report::pdf::chromium();
    if found.is_none() {
        assert!(
            std::env::var_os("TRIAL_REQUIRE_CHROMIUM").is_none(),
            "TRIAL_REQUIRE_CHROMIUM is set but no chromium was found"
        );
        eprintln!("SKIPPED: the browser half of this test needs chromium (TRIAL_CHROMIUM)");
    }
    found
}

fn smoke_run(dir: &Path, name: &str, extra: &[&str]) -> PathBuf {
    let run = dir.join(name);
    let mut args = vec!["--traces"];
    args.extend_from_slice(extra);
    let o = run_scenario(&root().join("scenarios/smoke.toml"), &run, &args);
    assert!(o.status.success(), "{}", stderr(&o));
    run
}

fn report(args: &[&str]) -> String {
    let o = trial(&[&["report"], args].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let out = args[args.iter().position(|a| *a == "--out").unwrap() + 1];
    std::fs::read_to_string(out).unwrap()
}

const PROTOCOL_A: &str = "calibration/results/protocol_a";
const PROTOCOL_D: &str = "calibration/results/protocol_d";

#[test]
fn the_report_renders_in_a_browser_and_shows_the_runs_numbers() {
    let tmp = tempfile::tempdir().unwrap();
    let run = smoke_run(tmp.path(), "run", &[]);
    let page = tmp.path().join("report.html");
    let html = report(&[
        run.to_str().unwrap(),
        "--calibration",
        PROTOCOL_A,
        "--calibration",
        PROTOCOL_D,
        "--out",
        page.to_str().unwrap(),
    ]);
    assert!(html.len() < 5_000_000, "{} bytes", html.len());
    // Nothing is fetched: no script, style, image or font from elsewhere (the SVG namespace
    // is a name, not a fetch).
    for fetch in ["src=", "<link", "@import", "url(", "href=\"http"] {
        assert!(!html.contains(fetch), "a reference to fetch: {fetch}");
    }
    // The TIR per arm is summary.csv's, to the last digit.
    let tir = shown(&html, "fig-tir", "pct_70_180");
    assert_eq!(tir, numbers(&run.join("summary.csv"), "pct_70_180_mean"));
    // The forest plot's differences and confidence intervals are compare.csv's.
    let o = trial(&[
        "compare",
        run.to_str().unwrap(),
        "--metrics",
        "pct_70_180",
        "--out",
        tmp.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for column in ["mean_diff", "ci95_low", "ci95_high", "t_p_bonferroni"] {
        let want = numbers(&tmp.path().join("compare.csv"), column);
        assert_eq!(want.len(), 2, "{column}");
        assert_eq!(shown(&html, "fig-forest", column), want, "{column}");
    }
    // Each calibration's bands are its predictions.csv.
    for (i, dir) in [PROTOCOL_A, PROTOCOL_D].iter().enumerate() {
        let predictions = root().join(dir).join("predictions.csv");
        for column in ["published", "best", "min", "max"] {
            let want = numbers(&predictions, column);
            let got = shown(&html, &format!("fig-bands-{i}"), column);
            assert_eq!(got.len(), want.len(), "{dir} {column}");
            for (g, w) in got.iter().zip(&want) {
                assert!(
                    g == w || (g.is_nan() && w.is_nan()),
                    "{dir} {column}: {g} {w}"
                );
            }
        }
    }
    // Daily TIR: every smoke day is whole, so a patient's days average to its TIR.
    let patients = run.join("patients.csv");
    let (arm, pid, tir_patient) = (
        csv_column(&patients, "arm"),
        csv_column(&patients, "patient_id"),
        numbers(&patients, "pct_70_180"),
    );
    let (daily_pid, daily_arm) = (
        shown_text(&html, "fig-daily", "patient_id"),
        shown_text(&html, "fig-daily", "arm"),
    );
    let days: Vec<Vec<f64>> = (1..=3)
        .map(|d| shown(&html, "fig-daily", &format!("day_{d}")))
        .collect();
    assert_eq!(daily_arm.len(), arm.len());
    for i in 0..arm.len() {
        let r = (0..daily_arm.len())
            .find(|&r| daily_arm[r] == arm[i] && daily_pid[r] == pid[i])
            .unwrap();
        let mean = days.iter().map(|d| d[r]).sum::<f64>() / 3.0;
        assert!(
            (mean - tir_patient[i]).abs() < 1e-9,
            "{} {}: {mean} vs {}",
            arm[i],
            pid[i],
            tir_patient[i]
        );
    }
    let figures = html.matches("<figure>").count();
    // TIR bars, forest, an AGP per arm, the meal, daily TIR, a trace per patient, 2 bands.
    assert_eq!(figures, 1 + 1 + 3 + 1 + 1 + 6 + 2);
    // Each patient's row leads to its trace.
    assert_eq!(attribute_values(&html, "href").len(), 6);

    let Some(browser) = chromium() else { return };
    let o = std::process::Command::new(&browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--window-size=1000,2000",
        ])
        .arg("--dump-dom")
        .arg(format!("file://{}", page.display()))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let dom = String::from_utf8_lossy(&o.stdout);
    let check = dom
        .split("id=\"trial-selfcheck\" hidden=\"\">")
        .nth(1)
        .and_then(|rest| rest.split("</pre>").next())
        .unwrap_or_else(|| {
            panic!(
                "no self-check in the rendered page: {}",
                &dom[..dom.len().min(500)]
            )
        });
    let v: serde_json::Value = serde_json::from_str(&check.replace("&quot;", "\"")).unwrap();
    assert_eq!(v["errors"].as_array().unwrap().len(), 0, "{}", v["errors"]);
    assert_eq!(
        v["broken_links"].as_array().unwrap().len(),
        0,
        "{}",
        v["broken_links"]
    );
    let drawn = v["figures"].as_array().unwrap();
    assert_eq!(drawn.len(), figures);
    for f in drawn {
        assert!(
            f["width"].as_f64().unwrap() > 0.0 && f["height"].as_f64().unwrap() > 0.0,
            "{f}"
        );
    }
    let in_browser: Vec<f64> = v["tir"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_str().unwrap().parse().unwrap())
        .collect();
    assert_eq!(in_browser, tir);

    // The PDF, through the same browser.
    let pdf_page = tmp.path().join("printed.html");
    let o = trial(&[
        "report",
        run.to_str().unwrap(),
        "--out",
        pdf_page.to_str().unwrap(),
        "--pdf",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let pdf = std::fs::read(tmp.path().join("printed.pdf")).unwrap();
    assert!(pdf.starts_with(b"%PDF") && pdf.len() > 10_000);
}

#[test]
fn two_runs_of_one_cohort_are_compared_arm_by_arm() {
    let tmp = tempfile::tempdir().unwrap();
    let (one, two) = (
        smoke_run(tmp.path(), "one", &[]),
        smoke_run(tmp.path(), "two", &["--seed", "8"]),
    );
    let page = tmp.path().join("both.html");
    let html = report(&[
        one.to_str().unwrap(),
        two.to_str().unwrap(),
        "--out",
        page.to_str().unwrap(),
    ]);
    let o = trial(&[
        "compare",
        one.to_str().unwrap(),
        two.to_str().unwrap(),
        "--metrics",
        "pct_70_180",
        "--out",
        tmp.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = tmp.path().join("compare.csv");
    assert_eq!(
        shown(&html, "fig-forest", "mean_diff"),
        numbers(&csv, "mean_diff")
    );
    assert!(html.contains("announced: run 2 - run 1"));
    let tir = shown(&html, "fig-tir", "pct_70_180");
    let want: Vec<f64> = [&one, &two]
        .iter()
        .flat_map(|r| numbers(&r.join("summary.csv"), "pct_70_180_mean"))
        .collect();
    assert_eq!(tir, want);
    assert!(html.contains("announced (run 2)"));
}

#[test]
fn bad_input_is_refused_with_nothing_written() {
    let tmp = tempfile::tempdir().unwrap();
    let page = tmp.path().join("page.html");
    let page_arg = page.to_str().unwrap();
    // Not a run.
    let o = trial(&["report", tmp.path().to_str().unwrap(), "--out", page_arg]);
    assert_refused(&o, &["run.json", "not a run directory"]);
    // A trace figure asked of a run without traces.
    let plain = tmp.path().join("plain");
    let o = run_scenario(&root().join("scenarios/smoke.toml"), &plain, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = trial(&[
        "report",
        plain.to_str().unwrap(),
        "--patient",
        "vp001",
        "--out",
        page_arg,
    ]);
    assert_refused(&o, &["--patient", "no traces.parquet", "--traces"]);
    let o = trial(&[
        "plot",
        plain.to_str().unwrap(),
        "--figure",
        "agp",
        "--out",
        tmp.path().join("agp.svg").to_str().unwrap(),
    ]);
    assert_refused(&o, &["traces.parquet", "--traces"]);
    // A traces.parquet left by an earlier run into the same directory is not this run's.
    let again = smoke_run(tmp.path(), "again", &[]);
    let o = run_scenario(&root().join("scenarios/smoke.toml"), &again, &["--restart"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(again.join("traces.parquet").exists());
    let o = trial(&[
        "plot",
        again.to_str().unwrap(),
        "--figure",
        "agp",
        "--out",
        tmp.path().join("agp.svg").to_str().unwrap(),
    ]);
    assert_refused(&o, &["traces.parquet", "left from an earlier run"]);
    let left = tmp.path().join("left.html");
    let html = report(&[again.to_str().unwrap(), "--out", left.to_str().unwrap()]);
    assert!(!html.contains("fig-agp") && !html.contains("fig-daily"));
    // Two runs of different cohorts: one patient's weight differs.
    let cohort = std::fs::read_to_string(root().join("cohorts/smoke.csv")).unwrap();
    let changed = cohort.replacen("vp001,100.", "vp001,90.", 1);
    assert_ne!(changed, cohort);
    std::fs::write(tmp.path().join("other.csv"), changed).unwrap();
    let scenario = std::fs::read_to_string(root().join("scenarios/smoke.toml"))
        .unwrap()
        .replace("../cohorts/smoke.csv", "other.csv");
    let other_scenario = tmp.path().join("other.toml");
    std::fs::write(&other_scenario, scenario).unwrap();
    let other = tmp.path().join("other");
    let o = run_scenario(&other_scenario, &other, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = trial(&[
        "report",
        plain.to_str().unwrap(),
        other.to_str().unwrap(),
        "--out",
        page_arg,
    ]);
    assert_refused(&o, &["RUN2", "different cohort files"]);
    // Not a calibration.
    let o = trial(&[
        "report",
        plain.to_str().unwrap(),
        "--calibration",
        plain.to_str().unwrap(),
        "--out",
        page_arg,
    ]);
    assert_refused(&o, &["predictions.csv", "not a calibration"]);
    assert!(!page.exists());
}

/// The AGP of the committed trace (tests/golden/agp_trace.csv: 18 days of CGM with missing
/// readings) equals the percentiles by their definition (numpy's default, linear between
/// order statistics) in every bin, to 1e-9; python/tests checks the same file against numpy.
#[test]
fn the_agp_of_a_committed_trace_equals_a_reference_computation() {
    let tmp = tempfile::tempdir().unwrap();
    let (svg, csv) = (tmp.path().join("agp.svg"), tmp.path().join("agp.csv"));
    let trace = root().join("tests/golden/agp_trace.csv");
    let o = trial(&[
        "plot",
        trace.to_str().unwrap(),
        "--figure",
        "agp",
        "--out",
        svg.to_str().unwrap(),
        "--numbers",
        csv.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&trace).unwrap();
    let mut bins: Vec<Vec<f64>> = vec![Vec::new(); 288];
    for line in text.lines().skip(1) {
        let (m, g) = line.split_once(',').unwrap();
        if let Ok(g) = g.parse::<f64>() {
            let m: f64 = m.parse().unwrap();
            bins[((m % 1440.0) / 5.0) as usize].push(g);
        }
    }
    let percentile = |xs: &mut Vec<f64>, q: f64| {
        xs.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let pos = q * (xs.len() - 1) as f64;
        let (lo, frac) = (pos.floor() as usize, pos - pos.floor());
        if lo + 1 < xs.len() {
            xs[lo] + (xs[lo + 1] - xs[lo]) * frac
        } else {
            xs[lo]
        }
    };
    let mut worst = 0.0_f64;
    for (name, q) in [
        ("p05_mg_dl", 0.05),
        ("p25_mg_dl", 0.25),
        ("p50_mg_dl", 0.5),
        ("p75_mg_dl", 0.75),
        ("p95_mg_dl", 0.95),
    ] {
        let got = numbers(&csv, name);
        assert_eq!(got.len(), 288);
        for (b, xs) in bins.iter_mut().enumerate() {
            worst = worst.max((got[b] - percentile(xs, q)).abs());
        }
    }
    assert!(worst <= 1e-9, "{worst}");
    let svg = std::fs::read_to_string(&svg).unwrap();
    assert!(svg.starts_with("<svg xmlns=\"http://www.w3.org/2000/svg\""));
}

/// Each figure stands alone as an SVG file, with its numbers as CSV.
/// `trial plot SOURCE --figure FIGURE --out SVG --numbers CSV EXTRA...`.
fn plot_with_numbers(
    source: &Path,
    figure: &str,
    svg: &Path,
    csv: &Path,
    extra: &[&str],
) -> std::process::Output {
    let mut args = vec![
        "plot",
        source.to_str().unwrap(),
        "--figure",
        figure,
        "--out",
        svg.to_str().unwrap(),
        "--numbers",
        csv.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    trial(&args)
}

#[test]
fn every_figure_is_written_alone_with_its_numbers() {
    let tmp = tempfile::tempdir().unwrap();
    let run = smoke_run(tmp.path(), "run", &[]);
    let cases: [(&str, &str, &[&str]); 6] = [
        ("tir-bars", "pct_70_180", &[]),
        ("forest", "mean_diff", &[]),
        ("agp", "p50_mg_dl", &[]),
        ("profile", "p50_mg_dl", &["--arms", "unannounced,announced"]),
        ("meal", "cgm_mg_dl", &["--patient", "vp002"]),
        ("bands", "best", &[]),
    ];
    for (figure, column, extra) in cases {
        let source = if figure == "bands" {
            root().join(PROTOCOL_A)
        } else {
            run.clone()
        };
        let (svg, csv) = (
            tmp.path().join(format!("{figure}.svg")),
            tmp.path().join(format!("{figure}.csv")),
        );
        let o = plot_with_numbers(&source, figure, &svg, &csv, extra);
        assert!(o.status.success(), "{figure}: {}", stderr(&o));
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.starts_with("<svg xmlns="), "{figure}");
        assert!(text.trim_end().ends_with("</svg>"), "{figure}");
        assert_eq!(text.matches("<svg").count(), text.matches("</svg>").count());
        let values = numbers(&csv, column);
        assert!(values.iter().any(|v| v.is_finite()), "{figure}: {column}");
    }
    // tir-bars' numbers are summary.csv's.
    assert_eq!(
        numbers(&tmp.path().join("tir-bars.csv"), "pct_70_180"),
        numbers(&run.join("summary.csv"), "pct_70_180_mean")
    );
    // profile's arms follow --arms.
    let arms = csv_column(&tmp.path().join("profile.csv"), "arm");
    assert_eq!(arms[0], "unannounced");
    assert_eq!(arms[288], "announced");
    let o = trial(&[
        "plot",
        run.to_str().unwrap(),
        "--figure",
        "forest",
        "--arms",
        "announced",
        "--out",
        tmp.path().join("x.svg").to_str().unwrap(),
    ]);
    assert_refused(&o, &["--arms", "trace figures"]);
}

/// Markup that, if it reached a page unescaped, would mark the page when run.
const INJECTED: [&str; 3] = [
    "vp<script>document.documentElement.dataset.injected=1</script>",
    "\"><img/src=x/onerror=document.documentElement.dataset.injected=2>&'",
    "<script>document.documentElement.dataset.injected=3</script>",
];

/// Opens `file` in headless Chromium and returns the DOM after its scripts ran.
fn rendered(browser: &str, file: &Path) -> String {
    let o = std::process::Command::new(browser)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--dump-dom"])
        .arg(format!("file://{}", file.display()))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn names_from_a_cohort_or_an_edited_run_never_run_as_script_in_the_report_or_a_figure() {
    let tmp = tempfile::tempdir().unwrap();
    // Patient ids from a cohort file may hold anything but spaces and commas.
    let cohort = std::fs::read_to_string(root().join("cohorts/smoke.csv"))
        .unwrap()
        .replace("vp001", INJECTED[0])
        .replace(
            "vp002",
            &format!("\"{}\"", INJECTED[1].replace('"', "\"\"")),
        );
    let cohort_path = tmp.path().join("cohort.csv");
    std::fs::write(&cohort_path, cohort).unwrap();
    let run = tmp.path().join("run");
    let o = run_scenario(
        &root().join("scenarios/smoke.toml"),
        &run,
        &["--traces", "--cohort", cohort_path.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    // Arm names are checked in a scenario, but a run directory can be edited: one arm is
    // renamed to markup in every table and in run.json.
    let edited = python_rename_arm(&run, "unannounced", INJECTED[2]);
    let run_s = run.to_str().unwrap();
    let mut pages: Vec<PathBuf> = Vec::new();
    for patient in [INJECTED[0], INJECTED[1]] {
        let page = tmp.path().join(format!("report{}.html", pages.len()));
        let o = trial(&[
            "report",
            run_s,
            "--calibration",
            PROTOCOL_A,
            "--patient",
            patient,
            "--out",
            page.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        pages.push(page);
    }
    for (figure, extra) in [
        ("tir-bars", vec![]),
        ("forest", vec![]),
        ("agp", vec![]),
        ("profile", vec![]),
        ("meal", vec!["--patient", INJECTED[0]]),
        ("meal", vec!["--patient", INJECTED[1]]),
    ] {
        let svg = tmp.path().join(format!("{figure}{}.svg", pages.len()));
        let csv = tmp.path().join(format!("{figure}{}.csv", pages.len()));
        let o = plot_with_numbers(&run, figure, &svg, &csv, &extra);
        assert!(o.status.success(), "{figure}: {}", stderr(&o));
        pages.push(svg);
    }
    for page in &pages {
        let text = std::fs::read_to_string(page).unwrap();
        assert!(
            !text.contains("<script>document"),
            "{}: raw markup",
            page.display()
        );
        assert!(!text.contains("<img/src"), "{}: raw markup", page.display());
        if edited {
            assert!(
                text.contains("&lt;script&gt;document"),
                "{}: the arm is not shown",
                page.display()
            );
        }
    }
    let Some(browser) = chromium() else { return };
    for page in &pages {
        let dom = rendered(&browser, page);
        assert!(
            !dom.contains("data-injected="),
            "{}: injected script ran",
            page.display()
        );
        // The names are there, as text.
        assert!(
            dom.contains("dataset.injected="),
            "{}: no name shown",
            page.display()
        );
    }
}

/// Renames arm `from` to `to` in a run directory's CSV, JSON and Parquet files (Parquet by
/// pyarrow); false when pyarrow is missing here (then CI, which requires it, does it).
fn python_rename_arm(run: &Path, from: &str, to: &str) -> bool {
    let script = r#"
import json, pathlib, sys
import pyarrow as pa, pyarrow.compute as pc, pyarrow.parquet as pq
run, old, new = pathlib.Path(sys.argv[1]), sys.argv[2], sys.argv[3]
for p in run.glob("*.parquet"):
    t = pq.read_table(p)
    cols = [pc.replace_substring(c.cast(pa.string()), old, new) if c.type in (pa.string(), pa.large_string()) or pa.types.is_dictionary(c.type) else c for c in t.columns]
    pq.write_table(pa.table(cols, names=t.column_names), p)
for p in list(run.glob("*.csv")) + list(run.glob("*.md")):
    p.write_text(p.read_text().replace(old, new))
r = json.loads((run / "run.json").read_text())
r["arms"] = [new if a == old else a for a in r["arms"]]
(run / "run.json").write_text(json.dumps(r))
"#;
    let o = std::process::Command::new("python3")
        .args(["-c", script, run.to_str().unwrap(), from, to])
        .output();
    match o {
        Ok(o) if o.status.success() => true,
        Ok(o) if std::env::var_os("TRIAL_REQUIRE_PYARROW").is_some() => {
            panic!("renaming the arm: {}", stderr(&o))
        }
        _ => {
            eprintln!("SKIPPED: the edited-arm half of this test needs python3 with pyarrow");
            false
        }
    }
}
