//! The consensus time-in-ranges bar of each arm: % of time < 54, 54-69, 70-180, 181-250 and
//! > 250 mg/dL (Battelino et al. 2019), stacked, from the means of the run's summary.

use super::figure::{Figure, esc, row_label, svg_open};
use std::fmt::Write;

/// The ranges: column name in the figure's numbers, label, colour.
pub(crate) const RANGES: [(&str, &str, &str); 5] = [
    ("pct_below_54", "< 54", "#8b0000"),
    ("pct_54_69", "54-69", "#e4312b"),
    ("pct_70_180", "70-180", "#3a9a45"),
    ("pct_181_250", "181-250", "#f2b01e"),
    ("pct_above_250", "> 250", "#e07b00"),
];

/// One arm's five ranges, % of time, from its mean % below 54 and 70, in range, and above 180
/// and 250.
pub(crate) fn ranges(b54: f64, b70: f64, tir: f64, a180: f64, a250: f64) -> [f64; 5] {
    [b54, b70 - b54, tir, a180 - a250, a250]
}

/// The figure of `arms` (label, ranges), on `signal` (e.g. "CGM").
pub fn figure(arms: &[(String, [f64; 5])], signal: &str) -> Figure {
    let (w, row_h, left) = (760.0, 34.0, 230.0);
    let h = row_h * arms.len() as f64 + 40.0;
    let mut svg = svg_open(
        "fig-tir",
        w,
        h,
        &format!("Time in ranges per arm ({signal}), % of time; numbers in the table below"),
    );
    for (i, (arm, segs)) in arms.iter().enumerate() {
        let y = 10.0 + row_h * i as f64;
        row_label(&mut svg, left - 8.0, y + 18.0, arm);
        let mut x = left;
        for (v, (_, label, colour)) in segs.iter().zip(RANGES) {
            let width = (w - left - 20.0) * v.max(0.0) / 100.0;
            let _ = write!(
                svg,
                "<rect x=\"{x:.2}\" y=\"{y}\" width=\"{width:.2}\" height=\"24\" fill=\"{colour}\"><title>{} {} mg/dL: {v:.1}%</title></rect>",
                esc(arm),
                esc(label)
            );
            x += width;
        }
    }
    let legend_y = h - 12.0;
    for (i, (_, label, colour)) in RANGES.iter().enumerate() {
        let x = left + 100.0 * i as f64;
        let _ = write!(
            svg,
            "<rect x=\"{x}\" y=\"{}\" width=\"12\" height=\"12\" fill=\"{colour}\"/><text x=\"{}\" y=\"{legend_y}\">{}</text>",
            legend_y - 10.0,
            x + 16.0,
            esc(label)
        );
    }
    svg.push_str("</svg>");
    let mut f = Figure::new(
        "fig-tir",
        svg,
        "Mean % of time per range over each arm's patients (the international consensus \
         ranges, mg/dL).",
    );
    f.text_column("arm", "arm", arms.iter().map(|a| a.0.clone()).collect());
    for (k, (name, label, _)) in RANGES.iter().enumerate() {
        let header = format!("% {label}");
        f.float_column(name, &header, 2, arms.iter().map(|a| a.1[k]).collect());
    }
    f
}
