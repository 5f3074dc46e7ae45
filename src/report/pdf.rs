//! `trial report --pdf`: the page printed to PDF by headless Chromium (optional: the HTML page
//! is the product and needs no browser to be written).

use anyhow::{Context, anyhow};
use std::path::Path;

/// The headless browser: TRIAL_CHROMIUM, else the first of the usual names that runs.
pub fn chromium() -> Option<String> {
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

/// Prints `page` to `pdf` (through a temporary file beside it, renamed when whole).
pub fn print(browser: &str, page: &Path, pdf: &Path) -> anyhow::Result<()> {
    let page = std::fs::canonicalize(page)?;
    let tmp = pdf.with_extension("pdf.part");
    let o = std::process::Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--no-pdf-header-footer",
        ])
        .arg(format!("--print-to-pdf={}", tmp.display()))
        .arg(format!("file://{}", page.display()))
        .output()
        .with_context(|| format!("starting {browser}"))?;
    let whole = std::fs::read(&tmp).is_ok_and(|b| b.starts_with(b"%PDF"));
    if !o.status.success() || !whole {
        let _ = std::fs::remove_file(&tmp);
        return Err(anyhow!(
            "{browser} did not print {} to PDF: {}",
            page.display(),
            String::from_utf8_lossy(&o.stderr).trim()
        ));
    }
    std::fs::rename(&tmp, pdf).with_context(|| format!("writing {}", pdf.display()))
}
