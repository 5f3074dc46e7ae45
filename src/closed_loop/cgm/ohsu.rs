//! The CGM of the OHSU group's own Python simulator (headers Young, Resalat and Jacobs, 2021;
//! its numbers only, after Vettoretti et al. 2019's form; docs/model.md, "Devices"):
//!
//! - interstitial glucose, one step of a first-order lag as that code writes it:
//!   IG_k = BG_{k-1} + (Ts / tau) (BG_k - BG_{k-1}), Ts = 5 min, tau = 3.78 min (IG_0 = BG_0);
//! - calibration: CGM_k = a(day) IG_k + b + v_k, a = 0.95 + 0.004 day, b = 6.35 mg/dL, `day`
//!   the whole days since the run started (0 on the first day);
//! - sensor noise, AR(2) at 5-min steps: v_k = 1.30 v_{k-1} - 0.42 v_{k-2} + w_k,
//!   w ~ N(0, 3.19^2), started in its stationary distribution (SD about 8.7 mg/dL), with our
//!   own seeded random numbers.
//!
//! It replaces the shared blood-to-interstitial lag (`sensor.lag_min` is refused with it);
//! the reporting range clips the reading as for every noisy sensor.

use super::{FrontEnd, Sensor};
use crate::rng::Rng;
use crate::units::{CONTROL_PERIOD_MIN, MIN_PER_DAY};

/// Interstitial time constant, min.
pub(crate) const TAU_MIN: f64 = 3.78;
/// Calibration gain on day 0 and its daily drift.
pub(crate) const GAIN_DAY0: f64 = 0.95;
pub(crate) const GAIN_PER_DAY: f64 = 0.004;
/// Calibration offset, mg/dL.
pub(crate) const OFFSET_MG_DL: f64 = 6.35;
/// AR(2) coefficients and innovation SD (mg/dL) of the sensor noise.
pub(crate) const AR: (f64, f64) = (1.30, -0.42);
pub(crate) const INNOVATION_SD_MG_DL: f64 = 3.19;

pub struct OhsuCgm {
    front: FrontEnd,
    rng: Rng,
    innovation_sd: f64,
    previous_blood: Option<f64>,
    /// (v_{k-1}, v_{k-2}).
    v: (f64, f64),
}

/// Stationary variance and lag-1 correlation of the AR(2) noise.
pub(crate) fn stationary() -> (f64, f64) {
    let (p1, p2) = AR;
    let s2 = INNOVATION_SD_MG_DL * INNOVATION_SD_MG_DL;
    let var = s2 * (1.0 - p2) / ((1.0 + p2) * ((1.0 - p2).powi(2) - p1 * p1));
    (var, p1 / (1.0 - p2))
}

/// The calibration gain on day `day`.
pub(crate) fn gain(day: u32) -> f64 {
    GAIN_DAY0 + GAIN_PER_DAY * f64::from(day)
}

impl OhsuCgm {
    pub fn new(front: FrontEnd, rng: Rng) -> Self {
        Self::with_innovation_sd(front, rng, INNOVATION_SD_MG_DL)
    }

    /// The sensor with another innovation SD (0 reads the calibration curve exactly: tests).
    pub fn with_innovation_sd(front: FrontEnd, mut rng: Rng, innovation_sd: f64) -> Self {
        let (var, rho) = stationary();
        let scale = innovation_sd / INNOVATION_SD_MG_DL;
        let sd = var.sqrt() * scale;
        let v2 = sd * rng.normal();
        let v1 = rho * v2 + sd * (1.0 - rho * rho).sqrt() * rng.normal();
        OhsuCgm {
            front,
            rng,
            innovation_sd,
            previous_blood: None,
            v: (v1, v2),
        }
    }

    fn interstitial(&mut self, blood: f64) -> f64 {
        let step = f64::from(CONTROL_PERIOD_MIN) / TAU_MIN;
        let ig = match self.previous_blood {
            None => blood,
            Some(prev) => prev + step * (blood - prev),
        };
        self.previous_blood = Some(blood);
        ig
    }
}

impl Sensor for OhsuCgm {
    fn read(&mut self, time_min: u32, plasma_mg_dl: f64) -> f64 {
        let ig = self.interstitial(plasma_mg_dl);
        let v = AR.0 * self.v.0 + AR.1 * self.v.1 + self.innovation_sd * self.rng.normal();
        self.v = (v, self.v.0);
        let day = time_min / MIN_PER_DAY;
        self.front.clip(gain(day) * ig + OFFSET_MG_DL + v)
    }
}

#[cfg(test)]
mod tests {
    use super::super::{SensorKind, SensorSettings};
    use super::*;
    use crate::rng::Stream;

    fn sensor(sd: f64) -> OhsuCgm {
        let front = FrontEnd::new(&SensorSettings {
            kind: SensorKind::Ohsu,
            clip_mg_dl: None,
            lag_min: 0.0,
        });
        OhsuCgm::with_innovation_sd(front, Rng::stream(11, Stream::Sensor), sd)
    }

    /// Without noise the reading is the source's formula: the 1.32 x step towards the new
    /// blood glucose, then a IG + b with a drifting by 0.004 a day.
    #[test]
    fn noiseless_readings_follow_the_published_formula() {
        let mut s = sensor(0.0);
        let blood = [100.0, 100.0, 150.0, 150.0, 120.0];
        let mut prev: Option<f64> = None;
        for (k, &bg) in blood.iter().enumerate() {
            let ig = prev.map_or(bg, |p| p + 5.0 / 3.78 * (bg - p));
            let expected = 0.95 * ig + 6.35;
            let got = s.read(5 * k as u32, bg);
            assert!((got - expected).abs() < 1e-12, "k {k}: {got} vs {expected}");
            prev = Some(bg);
        }
        // Day 3 (minute 4320 onwards): a = 0.962, from a steady blood glucose.
        let mut s = sensor(0.0);
        s.read(4315, 200.0);
        let got = s.read(4320, 200.0);
        assert!((got - (0.962 * 200.0 + 6.35)).abs() < 1e-12, "{got}");
        // Day 0's thresholds as model.md gives them: CGM 70 <=> BG 67.0.
        assert!(((70.0 - OFFSET_MG_DL) / GAIN_DAY0 - 67.0).abs() < 0.01);
    }

    /// The noise has the AR(2)'s stationary SD (about 8.7 mg/dL) and lag-1 correlation
    /// (0.915): over 200 000 samples the sampling error of both is below 2% and 0.005.
    #[test]
    fn noise_has_the_ar2_statistics() {
        let (var, rho) = stationary();
        assert!((var.sqrt() - 8.74).abs() < 0.01, "{}", var.sqrt());
        let mut s = sensor(INNOVATION_SD_MG_DL);
        let n = 200_000u32;
        // A blood glucose held at 100 on day 0: the noise is the reading less 101.35.
        let v: Vec<f64> = (0..n)
            .map(|k| s.read(5 * (k % 200), 100.0) - (0.95 * 100.0 + 6.35))
            .collect();
        let mean = v.iter().sum::<f64>() / f64::from(n);
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / f64::from(n)).sqrt();
        let lag1 = v
            .windows(2)
            .map(|w| (w[0] - mean) * (w[1] - mean))
            .sum::<f64>()
            / (f64::from(n) * sd * sd);
        assert!((sd / var.sqrt() - 1.0).abs() < 0.02, "sd {sd}");
        assert!((lag1 - rho).abs() < 0.005, "lag-1 {lag1} vs {rho}");
        assert!(mean.abs() < 0.5, "mean {mean}");
    }
}
