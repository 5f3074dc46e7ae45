//! The forest plot: `trial compare`'s paired differences in time in range with 95% CIs and
//! Bonferroni-adjusted p. For one run each arm against the first; for two runs each arm of
//! the second against the same arm of the first (patients paired by id).

use super::figure::{Figure, row_label, svg_open};
use crate::compare;
use crate::error::InputError;
use crate::table::{ColumnData, Table};
use std::fmt::Write;
use std::path::Path;

/// A text or float column of compare's table, by name.
fn column<'a>(t: &'a Table, name: &str) -> &'a ColumnData {
    t.column(name).expect("compare writes this column")
}

/// The forest plot of one run (two or more arms) or of two runs.
pub fn figure(runs: &[&Path]) -> Result<Figure, InputError> {
    let metrics = vec![crate::metrics::columns::TIR.to_string()];
    let read: Vec<compare::Run> = runs
        .iter()
        .map(|r| compare::Run::read(r, &metrics))
        .collect::<Result<_, _>>()?;
    let plan = compare::plan(&read, None, runs[0], runs.get(1).copied())?;
    let (t, _) = compare::compare(&read, &plan, &metrics);
    let (
        ColumnData::Text(labels),
        ColumnData::Float(diff),
        ColumnData::Float(lo),
        ColumnData::Float(hi),
        ColumnData::Float(p),
    ) = (
        column(&t, "comparison"),
        column(&t, "mean_diff"),
        column(&t, "ci95_low"),
        column(&t, "ci95_high"),
        column(&t, "t_p_bonferroni"),
    )
    else {
        unreachable!("compare's column types")
    };
    let finite: Vec<f64> = lo.iter().chain(hi.iter()).flatten().copied().collect();
    let span = finite.iter().fold(5.0_f64, |m, v| m.max(v.abs())) * 1.1;
    let (w, row_h, left, right) = (760.0, 30.0, 300.0, 740.0);
    let h = row_h * labels.len() as f64 + 50.0;
    let x = |v: f64| left + (v + span) / (2.0 * span) * (right - left);
    let reference = if runs.len() == 1 {
        "the first arm"
    } else {
        "the same arm of the first run"
    };
    let mut svg = svg_open(
        "fig-forest",
        w,
        h,
        &format!(
            "Paired difference in time in range against {reference}, percentage points, with \
             95% confidence intervals; numbers in the table below"
        ),
    );
    let _ = write!(
        svg,
        "<line x1=\"{z:.2}\" x2=\"{z:.2}\" y1=\"5\" y2=\"{}\" stroke=\"#888\"/>",
        h - 30.0,
        z = x(0.0)
    );
    for i in 0..labels.len() {
        let y = 20.0 + row_h * i as f64;
        row_label(&mut svg, left - 10.0, y + 5.0, &labels[i]);
        if let (Some(d), Some(l), Some(u)) = (diff[i], lo[i], hi[i]) {
            let _ = write!(
                svg,
                "<line x1=\"{:.2}\" x2=\"{:.2}\" y1=\"{y}\" y2=\"{y}\" stroke=\"#222\" stroke-width=\"2\"/><circle cx=\"{:.2}\" cy=\"{y}\" r=\"5\" fill=\"#1f77b4\"/>",
                x(l),
                x(u),
                x(d)
            );
        }
    }
    for v in [-span, 0.0, span] {
        let _ = write!(
            svg,
            "<text x=\"{:.2}\" y=\"{}\" text-anchor=\"middle\">{v:+.0}</text>",
            x(v),
            h - 12.0
        );
    }
    svg.push_str("</svg>");
    let mut f = Figure::new(
        "fig-forest",
        svg,
        &format!(
            "Each comparison's mean paired difference in % time 70-180 mg/dL against \
             {reference} (`trial compare`), with its 95% CI."
        ),
    );
    let floats = |v: &[Option<f64>]| v.iter().map(|x| x.unwrap_or(f64::NAN)).collect();
    f.text_column("comparison", "comparison", labels.clone());
    f.float_column("mean_diff", "difference, points", 2, floats(diff));
    f.float_column("ci95_low", "95% CI low", 2, floats(lo));
    f.float_column("ci95_high", "95% CI high", 2, floats(hi));
    f.float_column("t_p_bonferroni", "t p (Bonferroni)", 4, floats(p));
    Ok(f)
}
