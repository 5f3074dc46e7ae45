//! Markdown tables for papers and notes.

/// A Markdown table from a header and rows of already-formatted cells.
pub fn table(header: &[String], rows: &[Vec<String>]) -> String {
    let mut out = String::new();
    out.push_str(&format!("| {} |\n", header.join(" | ")));
    out.push_str(&format!("|{}\n", "---|".repeat(header.len())));
    for r in rows {
        out.push_str(&format!("| {} |\n", r.join(" | ")));
    }
    out
}

/// `mean (SD)` with two decimals, as in the paper's tables; `-` when undefined.
pub(crate) fn mean_sd(mean: f64, sd: f64) -> String {
    match (mean.is_finite(), sd.is_finite()) {
        (true, true) => format!("{mean:.2} ({sd:.2})"),
        (true, false) => format!("{mean:.2} (-)"),
        _ => "-".to_string(),
    }
}
