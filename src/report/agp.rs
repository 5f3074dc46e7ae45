//! The ambulatory glucose profile (AGP) of an arm: every CGM reading of every patient and day,
//! binned by time of day into the 288 five-minute periods of a day, and in each bin the 5th,
//! 25th, 50th, 75th and 95th percentiles (numpy's default interpolation,
//! `stats::quantile_sorted`). The consensus report (Battelino et al. 2019) draws the same
//! bands; we do not smooth across bins. [`figure`] draws one arm's profile.

use super::figure::{Figure, svg_open};
use crate::stats::quantile_sorted;
use crate::units::{CONTROL_PERIOD_MIN, MIN_PER_DAY};
use std::fmt::Write;

/// The percentiles drawn, as fractions.
pub(crate) const PERCENTILES: [f64; 5] = [0.05, 0.25, 0.50, 0.75, 0.95];

/// The percentiles' column names in a figure's numbers.
pub const COLUMNS: [&str; 5] = [
    "p05_mg_dl",
    "p25_mg_dl",
    "p50_mg_dl",
    "p75_mg_dl",
    "p95_mg_dl",
];

/// The figure's size.
pub(crate) const WIDTH: f64 = 760.0;
pub(crate) const HEIGHT: f64 = 260.0;

/// Bins per day.
pub(crate) const BINS: usize = (MIN_PER_DAY / CONTROL_PERIOD_MIN) as usize;

/// One arm's profile: for each bin (minute of day `5 k`), the percentiles, mg/dL (NaN for a
/// bin without readings).
#[derive(Clone, Debug, PartialEq)]
pub struct Profile {
    pub bands: Vec<[f64; 5]>,
    /// Readings behind the profile.
    pub readings: usize,
}

/// The profile of `(minutes from the start, CGM mg/dL)` readings of any number of patients.
pub fn profile(readings: impl IntoIterator<Item = (f64, f64)>) -> Profile {
    let mut bins: Vec<Vec<f64>> = vec![Vec::new(); BINS];
    let mut n = 0;
    for (minute, cgm) in readings {
        if !cgm.is_finite() {
            continue;
        }
        let of_day = minute.rem_euclid(f64::from(MIN_PER_DAY));
        let bin = ((of_day / f64::from(CONTROL_PERIOD_MIN)) as usize).min(BINS - 1);
        bins[bin].push(cgm);
        n += 1;
    }
    let bands = bins
        .into_iter()
        .map(|mut b| {
            b.sort_by(f64::total_cmp);
            PERCENTILES.map(|q| quantile_sorted(&b, q))
        })
        .collect();
    Profile { bands, readings: n }
}

/// The AGP figure of one arm (`index` makes its id unique in a page). Its numbers: every bin's
/// percentiles.
pub fn figure(index: usize, arm: &str, p: &Profile) -> Figure {
    let (w, h, left, top, bottom) = (WIDTH, HEIGHT, 50.0, 10.0, 230.0);
    let (g_lo, g_hi) = (40.0, 400.0);
    let x = |bin: usize| left + (w - left - 10.0) * bin as f64 / (BINS - 1) as f64;
    let y = |g: f64| bottom - (bottom - top) * (g.clamp(g_lo, g_hi) - g_lo) / (g_hi - g_lo);
    // A path through percentile `a` forwards and, for a band, back through `b`.
    let path = |a: usize, b: Option<usize>| -> String {
        let pts: Vec<usize> = (0..BINS).filter(|&k| p.bands[k][a].is_finite()).collect();
        let mut d = String::new();
        for (j, &k) in pts.iter().enumerate() {
            let step = if j == 0 { "M" } else { "L" };
            let _ = write!(d, "{step}{:.1},{:.1}", x(k), y(p.bands[k][a]));
        }
        if let Some(b) = b {
            for &k in pts.iter().rev() {
                let _ = write!(d, "L{:.1},{:.1}", x(k), y(p.bands[k][b]));
            }
        }
        d
    };
    let id = format!("fig-agp-{index}");
    let mut svg = svg_open(
        &id,
        w,
        h,
        &format!(
            "Ambulatory glucose profile of {arm}: median, 25-75% and 5-95% of CGM by time of \
             day over {n} readings; numbers in the table below",
            n = p.readings
        ),
    );
    let _ = write!(
        svg,
        "<rect x=\"{left}\" y=\"{y180:.1}\" width=\"{bw}\" height=\"{bh:.1}\" fill=\"#e8f5e9\"/>\
         <path d=\"{outer}\" fill=\"#c6dbef\"/><path d=\"{inner}\" fill=\"#6baed6\"/>\
         <path d=\"{median}\" fill=\"none\" stroke=\"#08306b\" stroke-width=\"2\"/>",
        y180 = y(180.0),
        bw = w - left - 10.0,
        bh = y(70.0) - y(180.0),
        outer = path(0, Some(4)),
        inner = path(1, Some(3)),
        median = path(2, None),
    );
    for g in [70.0, 180.0, 250.0, 400.0] {
        let _ = write!(
            svg,
            "<text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{g}</text>",
            left - 4.0,
            y(g) + 4.0
        );
    }
    for hour in [0, 6, 12, 18, 24] {
        let anchor = match hour {
            0 => "start",
            24 => "end",
            _ => "middle",
        };
        let _ = write!(
            svg,
            "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"{anchor}\">{hour:02}:00</text>",
            x((hour * 12).min(BINS - 1)),
            h - 10.0
        );
    }
    svg.push_str("</svg>");
    let mut f = Figure::new(
        &id,
        svg,
        &format!(
            "{arm}: median (line), 25-75% (dark) and 5-95% (light) of every reading at each \
             5-minute time of day; the green band is 70-180 mg/dL."
        ),
    );
    f.text_column("arm", "arm", vec![arm.to_string(); BINS]);
    f.float_column(
        "minute_of_day",
        "minute of day",
        0,
        (0..BINS)
            .map(|k| (k as u32 * CONTROL_PERIOD_MIN) as f64)
            .collect(),
    );
    for (i, (name, q)) in COLUMNS.iter().zip(PERCENTILES).enumerate() {
        let header = format!("{:.0}%, mg/dL", q * 100.0);
        f.float_column(name, &header, 1, p.bands.iter().map(|b| b[i]).collect());
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The percentile by its definition: position q (n - 1) between order statistics.
    fn reference(mut xs: Vec<f64>, q: f64) -> f64 {
        xs.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let pos = q * (xs.len() - 1) as f64;
        let lo = pos.floor() as usize;
        let frac = pos - lo as f64;
        if lo + 1 < xs.len() {
            xs[lo] * (1.0 - frac) + xs[lo + 1] * frac
        } else {
            xs[lo]
        }
    }

    #[test]
    fn each_bin_holds_the_percentiles_of_its_readings_across_days() {
        // Three days of a made-up trace: the value depends on the day and the time of day.
        let readings: Vec<(f64, f64)> = (0..3 * BINS)
            .map(|k| {
                let minute = (k * 5) as f64;
                let day = (k / BINS) as f64;
                (
                    minute,
                    100.0 + 40.0 * day + (k % BINS) as f64 * 0.1 + (k % 7) as f64,
                )
            })
            .collect();
        let p = profile(readings.clone());
        assert_eq!(p.readings, 3 * BINS);
        for bin in [0, 1, 143, 287] {
            let same_time: Vec<f64> = readings
                .iter()
                .enumerate()
                .filter(|(k, _)| k % BINS == bin)
                .map(|(_, r)| r.1)
                .collect();
            for (i, q) in PERCENTILES.iter().enumerate() {
                let want = reference(same_time.clone(), *q);
                assert!((p.bands[bin][i] - want).abs() <= 1e-9, "bin {bin} q {q}");
            }
        }
        // A bin without readings is NaN, not 0.
        assert!(profile([(0.0, 100.0)]).bands[5][2].is_nan());
    }
}
