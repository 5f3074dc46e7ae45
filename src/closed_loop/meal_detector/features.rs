//! What the meal detector sees at each 5-minute step: only device data (CGM, delivered
//! insulin, the clock, the patient's TDI). One definition, used for training and in the loop.
//!
//! | index | feature | scaling |
//! |---|---|---|
//! | 0 | CGM now | (g - 140) / 40 |
//! | 1-11 | rise over the last k periods, k = 1..11 (a 60-min window) | (g_t - g_{t-k}) / 20 |
//! | 12 | 5-min acceleration | (g_t - 2 g_{t-1} + g_{t-2}) / 5 |
//! | 13 | 15-min acceleration | ((g_t - g_{t-3}) - (g_{t-3} - g_{t-6})) / 20 |
//! | 14 | insulin on board, OHSU curve | IOB / (TDI / 24) |
//! | 15 | insulin delivered in the last 30 min | U / (TDI / 24) |
//! | 16, 17 | time of day | sin, cos of 2 pi minute / 1440 |
//!
//! Missing history (the first hour) repeats the oldest reading. The insulin-on-board curve is
//! OHSU's (Mosquera-Lopez and Jacobs 2022): a dose's weight rises linearly to 1 over 30 min,
//! stays 1 for an hour, then decays as exp(-0.012 (t - 90)); 8 h of history are used.

use crate::units::{CONTROL_PERIOD_MIN, MIN_PER_DAY};

pub(crate) const N_FEATURES: usize = 18;
pub(crate) const WINDOW: usize = 12;
/// Periods of delivered insulin the insulin-on-board feature weighs (8 h).
pub(crate) const IOB_HISTORY: usize = 96;

pub(crate) const NAMES: [&str; N_FEATURES] = [
    "cgm_now",
    "rise_5",
    "rise_10",
    "rise_15",
    "rise_20",
    "rise_25",
    "rise_30",
    "rise_35",
    "rise_40",
    "rise_45",
    "rise_50",
    "rise_55",
    "accel_5",
    "accel_15",
    "iob_hours",
    "insulin_30min_hours",
    "tod_sin",
    "tod_cos",
];

/// The OHSU insulin-on-board weight of a dose `age_min` minutes old.
pub(crate) fn iob_weight(age_min: f64) -> f64 {
    if age_min < 30.0 {
        age_min / 30.0
    } else if age_min <= 90.0 {
        1.0
    } else {
        (-0.012 * (age_min - 90.0)).exp()
    }
}

/// `iob_weight` of a dose 1, 2, ..., `IOB_HISTORY` periods old, computed once (the detector
/// weighs the whole history every step).
pub(crate) fn iob_weights_by_age() -> &'static [f64; IOB_HISTORY] {
    static WEIGHTS: std::sync::LazyLock<[f64; IOB_HISTORY]> = std::sync::LazyLock::new(|| {
        std::array::from_fn(|i| iob_weight(((i + 1) as u32 * CONTROL_PERIOD_MIN) as f64))
    });
    &WEIGHTS
}

/// Insulin on board (U) from the delivered history, oldest first; the last entry is one period old.
pub(crate) fn insulin_on_board(insulin_u: &[f64]) -> f64 {
    insulin_u
        .iter()
        .rev()
        .zip(iob_weights_by_age())
        .map(|(u, w)| u * w)
        .sum()
}

/// Features at a step: `cgm` ends with the current reading; `insulin_u` is the delivered
/// history before this step.
pub(crate) fn features(
    cgm: &[f64],
    insulin_u: &[f64],
    minute_of_day: u32,
    tdi_u_per_day: f64,
) -> [f64; N_FEATURES] {
    let n = cgm.len();
    let g = |k: usize| cgm[n - 1 - k.min(n - 1)];
    let hourly = tdi_u_per_day / 24.0;
    let mut f = [0.0; N_FEATURES];
    f[0] = (g(0) - 140.0) / 40.0;
    for (k, rise) in f.iter_mut().enumerate().take(WINDOW).skip(1) {
        *rise = (g(0) - g(k)) / 20.0;
    }
    f[12] = (g(0) - 2.0 * g(1) + g(2)) / 5.0;
    f[13] = ((g(0) - g(3)) - (g(3) - g(6))) / 20.0;
    f[14] = insulin_on_board(insulin_u) / hourly;
    f[15] = insulin_u.iter().rev().take(6).sum::<f64>() / hourly;
    [f[16], f[17]] = time_of_day(minute_of_day);
    f
}

/// sin and cos of 2 pi minute / 1440: from a table of every minute of the day, computed
/// once by the same expression (so with the same bits), beyond it computed.
fn time_of_day(minute_of_day: u32) -> [f64; 2] {
    fn exact(minute: u32) -> [f64; 2] {
        let angle = std::f64::consts::TAU * f64::from(minute) / f64::from(MIN_PER_DAY);
        [angle.sin(), angle.cos()]
    }
    static TABLE: std::sync::LazyLock<Vec<[f64; 2]>> =
        std::sync::LazyLock::new(|| (0..MIN_PER_DAY).map(exact).collect());
    TABLE
        .get(minute_of_day as usize)
        .copied()
        .unwrap_or_else(|| exact(minute_of_day))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_time_of_day_table_has_the_expressions_bits() {
        for minute in [0, 1, 359, 360, 719, 720, 1234, 1439, 1440, 5000] {
            let angle = std::f64::consts::TAU * f64::from(minute) / f64::from(MIN_PER_DAY);
            assert_eq!(time_of_day(minute), [angle.sin(), angle.cos()], "{minute}");
        }
    }

    #[test]
    fn iob_curve_shape() {
        assert_eq!(iob_weight(0.0), 0.0);
        assert!((iob_weight(15.0) - 0.5).abs() < 1e-12);
        assert_eq!(iob_weight(60.0), 1.0);
        assert!((iob_weight(90.0 + 1.0 / 0.012) - (-1.0f64).exp()).abs() < 1e-12);
    }

    #[test]
    fn a_rising_trace_gives_positive_rises_and_short_history_is_padded() {
        let cgm: Vec<f64> = (0..20).map(|k| 100.0 + 2.0 * f64::from(k)).collect();
        let f = features(&cgm, &[0.1; 20], 720, 48.0);
        assert!((f[1] - 0.1).abs() < 1e-12 && (f[11] - 1.1).abs() < 1e-12);
        assert!(f[12].abs() < 1e-12);
        let short = features(&[120.0], &[], 0, 48.0);
        assert!(short[1..12].iter().all(|&x| x == 0.0));
        assert_eq!(short[17], 1.0);
    }
}
