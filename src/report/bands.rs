//! A calibration's predictions as a dot-and-interval plot: per published cell (table, arm,
//! cell), the band [min, max] over the protocol's ensemble, its best setting's value and the
//! paper's value, anchors (the cells the protocol was fitted to) marked. Cells differ in unit,
//! so each row has its own scale, stated at its ends.

use super::figure::{Figure, esc, row_label, svg_open};
use crate::csv_input::CsvFile;
use crate::error::InputError;
use std::fmt::Write;
use std::path::Path;

/// One row of predictions.csv.
struct Cell {
    table: String,
    arm: String,
    cell: String,
    published: f64,
    best: f64,
    min: f64,
    max: f64,
    anchor: bool,
}

fn read(calibration: &Path) -> Result<Vec<Cell>, InputError> {
    let path = calibration.join("predictions.csv");
    if !path.is_file() {
        return Err(InputError::new(
            &path,
            "(file)",
            "not a calibration's output directory: no predictions.csv (run `trial calibrate`)",
        ));
    }
    let csv = CsvFile::read(&path)?;
    let cols = csv.require_all(&[
        "table",
        "arm",
        "cell",
        "published",
        "best",
        "min",
        "max",
        "anchor",
    ])?;
    let num = |s: &str| s.parse::<f64>().unwrap_or(f64::NAN);
    Ok(csv
        .rows
        .iter()
        .map(|r| {
            let f = |i: usize| r.fields[cols[i]].as_str();
            Cell {
                table: f(0).to_string(),
                arm: f(1).to_string(),
                cell: f(2).to_string(),
                published: num(f(3)),
                best: num(f(4)),
                min: num(f(5)),
                max: num(f(6)),
                anchor: f(7) == "yes",
            }
        })
        .collect())
}

/// The bands of the calibration in `calibration` (its predictions.csv); `index` makes the id
/// unique in a page.
pub fn figure(calibration: &Path, index: usize) -> Result<Figure, InputError> {
    let cells = read(calibration)?;
    let name = calibration
        .file_name()
        .map_or("calibration".into(), |n| n.to_string_lossy().to_string());
    let (w, row_h, left, right, table_gap) = (760.0, 16.0, 330.0, 680.0, 24.0);
    let mut tables: Vec<&str> = Vec::new();
    for c in &cells {
        if !tables.contains(&c.table.as_str()) {
            tables.push(&c.table);
        }
    }
    let h = row_h * cells.len() as f64 + table_gap * tables.len() as f64 + 40.0;
    let id = format!("fig-bands-{index}");
    let mut svg = svg_open(
        &id,
        w,
        h,
        &format!(
            "Calibration {name}: for each published cell, the predicted band over the \
             ensemble, the best setting's value and the paper's value; numbers in the table \
             below"
        ),
    );
    let mut y = 10.0;
    let mut current = "";
    for c in &cells {
        if c.table != current {
            current = &c.table;
            y += table_gap;
            let _ = write!(
                svg,
                "<text x=\"10\" y=\"{:.1}\" font-weight=\"bold\">{}</text>",
                y - 8.0,
                esc(current)
            );
        }
        let label = format!(
            "{}{} · {}",
            if c.anchor { "⚓ " } else { "" },
            c.arm,
            c.cell
        );
        row_label(&mut svg, left - 36.0, y + 4.0, &label);
        let values = [c.published, c.best, c.min, c.max];
        let finite: Vec<f64> = values.into_iter().filter(|v| v.is_finite()).collect();
        if !finite.is_empty() {
            let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let pad = ((hi - lo) * 0.1).max(hi.abs().max(1e-3) * 0.02);
            let (lo, hi) = (lo - pad, hi + pad);
            let x = |v: f64| left + (v - lo) / (hi - lo) * (right - left);
            let _ = write!(
                svg,
                "<text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\" font-size=\"9\" \
                 fill=\"#777\">{}</text><text x=\"{:.1}\" y=\"{:.1}\" font-size=\"9\" \
                 fill=\"#777\">{}</text>",
                left - 4.0,
                y + 3.0,
                short(lo),
                right + 4.0,
                y + 3.0,
                short(hi)
            );
            if c.min.is_finite() && c.max.is_finite() {
                let _ = write!(
                    svg,
                    "<line x1=\"{:.1}\" x2=\"{:.1}\" y1=\"{y:.1}\" y2=\"{y:.1}\" \
                     stroke=\"#6baed6\" stroke-width=\"5\"/>",
                    x(c.min),
                    x(c.max)
                );
            }
            if c.best.is_finite() {
                let _ = write!(
                    svg,
                    "<circle cx=\"{:.1}\" cy=\"{y:.1}\" r=\"3.5\" fill=\"#08306b\"/>",
                    x(c.best)
                );
            }
            if c.published.is_finite() {
                let inside = c.published >= c.min && c.published <= c.max;
                let colour = if inside { "#222" } else { "#d62728" };
                let px = x(c.published);
                let _ = write!(
                    svg,
                    "<path d=\"M{:.1},{:.1}L{:.1},{y:.1}L{:.1},{:.1}L{:.1},{y:.1}Z\" \
                     fill=\"{colour}\"/>",
                    px,
                    y - 5.0,
                    px + 4.0,
                    px,
                    y + 5.0,
                    px - 4.0
                );
            }
        }
        y += row_h;
    }
    let _ = write!(
        svg,
        "<text x=\"10\" y=\"{:.1}\">band: ensemble [min, max]; dot: best setting; diamond: \
         the paper (red when outside the band); ⚓ anchor</text></svg>",
        h - 10.0
    );
    let mut f = Figure::new(
        &id,
        svg,
        &format!(
            "Calibration `{name}`: every published cell against the protocol's predicted \
             band. Anchored cells were fitted; every other cell is a prediction."
        ),
    );
    let text = |g: fn(&Cell) -> &str| cells.iter().map(|c| g(c).to_string()).collect();
    let nums = |g: fn(&Cell) -> f64| cells.iter().map(g).collect();
    f.text_column("table", "table", text(|c| &c.table));
    f.text_column("arm", "arm", text(|c| &c.arm));
    f.text_column("cell", "cell", text(|c| &c.cell));
    f.text_column(
        "anchor",
        "anchor",
        text(|c| if c.anchor { "yes" } else { "no" }),
    );
    f.float_column("published", "paper", 3, nums(|c| c.published));
    f.float_column("best", "best", 3, nums(|c| c.best));
    f.float_column("min", "band min", 3, nums(|c| c.min));
    f.float_column("max", "band max", 3, nums(|c| c.max));
    Ok(f)
}

/// A scale end, short.
fn short(v: f64) -> String {
    if v.abs() < 5e-4 {
        "0".into()
    } else if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.3}")
    }
}
