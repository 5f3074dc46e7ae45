//! The ambulatory glucose profile (AGP) of an arm: every CGM reading of every patient and day,
//! binned by time of day into the 288 five-minute periods of a day, and in each bin the 5th,
//! 25th, 50th, 75th and 95th percentiles (numpy's default interpolation,
//! `stats::quantile_sorted`). The consensus report (Battelino et al. 2019) draws the same
//! bands; we do not smooth across bins.

use crate::stats::quantile_sorted;
use crate::units::{CONTROL_PERIOD_MIN, MIN_PER_DAY};

/// The percentiles drawn, as fractions.
pub const PERCENTILES: [f64; 5] = [0.05, 0.25, 0.50, 0.75, 0.95];

/// Bins per day.
pub const BINS: usize = (MIN_PER_DAY / CONTROL_PERIOD_MIN) as usize;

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
