//! `trial report` (src/report/): the page of a run opens in headless Chromium without script
//! errors, draws every figure with a non-zero size, shows each arm's TIR as summary.csv has
//! it and the paired differences as compare.csv has them, needs nothing from the network, and
//! refuses a directory that is not a run.

mod common;
use common::{root, run_scenario, stderr, trial};
use std::path::Path;

/// The values of `attr="..."` in the page, in order.
fn attribute_values(html: &str, attr: &str) -> Vec<String> {
    html.split(&format!("{attr}=\""))
        .skip(1)
        .map(|rest| rest.split('"').next().unwrap().to_string())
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

fn chromium() -> Option<String> {
    if let Ok(c) = std::env::var("TRIAL_CHROMIUM") {
        return Some(c);
    }
    ["chromium", "chromium-browser", "google-chrome"]
        .into_iter()
        .find(|c| {
            std::process::Command::new(c)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        })
        .map(str::to_string)
}

#[test]
fn the_report_renders_in_a_browser_and_shows_the_runs_numbers() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let o = run_scenario(&root().join("scenarios/smoke.toml"), &run, &["--traces"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let page = tmp.path().join("report.html");
    let o = trial(&[
        "report",
        run.to_str().unwrap(),
        "--out",
        page.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(html.len() < 5_000_000, "{} bytes", html.len());
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "a network reference"
    );
    // The TIR per arm is summary.csv's, to the last digit.
    let tir: Vec<f64> = attribute_values(&html, "data-tir")
        .iter()
        .map(|v| v.parse().unwrap())
        .collect();
    let want: Vec<f64> = csv_column(&run.join("summary.csv"), "pct_70_180_mean")
        .iter()
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(tir, want);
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
    for (attr, column) in [
        ("data-diff", "mean_diff"),
        ("data-lo", "ci95_low"),
        ("data-hi", "ci95_high"),
    ] {
        let shown: Vec<f64> = attribute_values(&html, attr)
            .iter()
            .map(|v| v.parse().unwrap())
            .collect();
        let want: Vec<f64> = csv_column(&tmp.path().join("compare.csv"), column)
            .iter()
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(shown.len(), 2, "{attr}");
        assert_eq!(shown, want, "{attr}");
    }
    let figures = html.matches("<figure>").count();
    assert_eq!(figures, 1 + 1 + 3, "TIR bars, forest plot, an AGP per arm");

    let Some(browser) = chromium() else {
        assert!(
            std::env::var_os("TRIAL_REQUIRE_CHROMIUM").is_none(),
            "TRIAL_REQUIRE_CHROMIUM is set but no chromium was found"
        );
        eprintln!("SKIPPED: the browser half of this test needs chromium (TRIAL_CHROMIUM)");
        return;
    };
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
    let check = check.replace("&quot;", "\"");
    let v: serde_json::Value = serde_json::from_str(&check).unwrap();
    assert_eq!(
        v["errors"].as_array().unwrap().len(),
        0,
        "script errors: {}",
        v["errors"]
    );
    let drawn = v["figures"].as_array().unwrap();
    assert_eq!(drawn.len(), figures);
    for f in drawn {
        assert!(
            f["width"].as_f64().unwrap() > 0.0 && f["height"].as_f64().unwrap() > 0.0,
            "{f}"
        );
    }
    let shown: Vec<f64> = v["tir"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p[1].as_str().unwrap().parse().unwrap())
        .collect();
    assert_eq!(shown, tir);
}

#[test]
fn a_directory_that_is_not_a_run_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let o = trial(&["report", tmp.path().to_str().unwrap()]);
    common::assert_refused(&o, &["run.json", "not a run directory"]);
    assert!(!tmp.path().join("report.html").exists());
}
