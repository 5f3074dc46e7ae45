//! Each patient's glucose trace under every arm, as a strip over the whole run: the target of
//! the link from the patient's row. A page holding 99 patients x 6 arms x 12 days at 5 minutes
//! would be tens of megabytes, so readings are averaged into bins of the smallest width in
//! [`BIN_WIDTHS_MIN`] that keeps the page under [`MAX_POINTS`] points in all; the figure says
//! the width it used. The full-resolution trace is in the run's traces.parquet.

use super::figure::{Figure, svg_open};
use crate::closed_loop::OutcomeSignal;
use crate::report::plot::COLOURS;
use crate::run::trace_reader::Traces;
use std::fmt::Write;

/// The bin widths tried, minutes (5 = every reading).
pub(crate) const BIN_WIDTHS_MIN: [f64; 9] =
    [5.0, 15.0, 30.0, 60.0, 120.0, 180.0, 240.0, 360.0, 720.0];

/// The most points drawn over every strip of a page.
pub(crate) const MAX_POINTS: usize = 100_000;

/// The bin width for `traces` (see the module documentation).
pub(crate) fn bin_width_min(traces: &Traces) -> f64 {
    let readings: usize = traces
        .iter()
        .flat_map(|(_, p)| p.values())
        .map(|t| t.minutes.len())
        .sum();
    BIN_WIDTHS_MIN
        .into_iter()
        .find(|w| (readings as f64 * 5.0 / w) as usize <= MAX_POINTS)
        .unwrap_or(BIN_WIDTHS_MIN[BIN_WIDTHS_MIN.len() - 1])
}

/// The mean glucose of each bin of `width` minutes: (bin start, mean), NaN for a bin without
/// readings.
fn binned(minutes: &[f64], glucose: &[f64], width: f64) -> Vec<(f64, f64)> {
    let mut sums: Vec<(f64, u32)> = Vec::new();
    for (m, g) in minutes.iter().zip(glucose) {
        let b = (m / width).floor() as usize;
        if sums.len() <= b {
            sums.resize(b + 1, (0.0, 0));
        }
        if g.is_finite() {
            sums[b].0 += g;
            sums[b].1 += 1;
        }
    }
    sums.into_iter()
        .enumerate()
        .map(|(b, (s, n))| {
            (
                b as f64 * width,
                if n > 0 { s / f64::from(n) } else { f64::NAN },
            )
        })
        .collect()
}

/// The strip of patient `pid` (position `k`, its id `trace-<k>`) over every arm of `traces`.
pub fn figure(
    traces: &Traces,
    pid: &str,
    k: usize,
    signal: OutcomeSignal,
    width_min: f64,
) -> Figure {
    let series: Vec<(&str, Vec<(f64, f64)>)> = traces
        .iter()
        .filter_map(|(arm, by_patient)| {
            let t = by_patient.get(pid)?;
            Some((
                arm.as_str(),
                binned(&t.minutes, t.glucose(signal), width_min),
            ))
        })
        .collect();
    let end_min = series
        .iter()
        .flat_map(|(_, s)| s.last())
        .map(|(m, _)| m + width_min)
        .fold(width_min, f64::max);
    let (w, h, left, top, bottom) = (760.0, 130.0, 50.0, 8.0, 108.0);
    let (g_lo, g_hi) = (40.0, 400.0);
    let x = |m: f64| left + (w - left - 10.0) * m / end_min;
    let y = |g: f64| bottom - (bottom - top) * (g.clamp(g_lo, g_hi) - g_lo) / (g_hi - g_lo);
    let id = format!("trace-{k}");
    let mut svg = svg_open(
        &id,
        w,
        h,
        &format!(
            "Patient {pid}: {} under each arm, means of {width_min} minutes over the run; \
             numbers in the table below",
            signal.label()
        ),
    );
    let _ = write!(
        svg,
        "<rect x=\"{left}\" y=\"{:.1}\" width=\"{}\" height=\"{:.1}\" fill=\"#e8f5e9\"/>",
        y(180.0),
        w - left - 10.0,
        y(70.0) - y(180.0)
    );
    for (a, (_, s)) in series.iter().enumerate() {
        let pts: Vec<String> = s
            .iter()
            .filter(|(_, g)| g.is_finite())
            .map(|(m, g)| format!("{:.1},{:.1}", x(m + width_min / 2.0), y(*g)))
            .collect();
        let _ = write!(
            svg,
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"1.2\"/>",
            pts.join(" "),
            COLOURS[a % COLOURS.len()]
        );
    }
    for g in [70.0, 180.0, 300.0] {
        let _ = write!(
            svg,
            "<text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{g}</text>",
            left - 4.0,
            y(g) + 4.0
        );
    }
    let days = (end_min / 1440.0).ceil() as usize;
    for d in 0..=days {
        let _ = write!(
            svg,
            "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"middle\" font-size=\"10\">day {d}</text>",
            x((d as f64 * 1440.0).min(end_min)),
            h - 6.0
        );
    }
    svg.push_str("</svg>");
    let mut f = Figure::new(
        &id,
        svg,
        &format!(
            "Patient {pid}: mean {} of each {width_min}-minute bin, a line per arm (colours as \
             in the daily panels); the green band is 70-180 mg/dL.",
            signal.label()
        ),
    );
    f.compact = true;
    let bins = series.iter().map(|(_, s)| s.len()).max().unwrap_or(0);
    f.float_column(
        "minutes",
        "minutes from start",
        0,
        (0..bins).map(|b| b as f64 * width_min).collect(),
    );
    for (arm, s) in &series {
        f.float_column(
            arm,
            arm,
            1,
            (0..bins)
                .map(|b| s.get(b).map_or(f64::NAN, |p| p.1))
                .collect(),
        );
    }
    f
}
