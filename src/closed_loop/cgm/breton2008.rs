//! Breton and Kovatchev 2008 CGM error (as in simglucose's Dexcom row): an AR(1) process on a
//! 15-min grid, e_n = 0.7 (e_{n-1} + w_n), w ~ N(0, 1), passed through a Johnson transform,
//! noise = xi + lambda sinh((e - gamma) / delta), and linearly interpolated to the 5-min samples.

use super::{FrontEnd, Sensor};
use crate::rng::Rng;

const PHI: f64 = 0.7;
const XI: f64 = -5.47;
const LAMBDA: f64 = 15.9574;
const GAMMA: f64 = -0.5444;
const DELTA: f64 = 1.6898;
const GRID_MIN: u32 = 15;

pub struct Breton2008 {
    front: FrontEnd,
    rng: Rng,
    /// AR(1) values at the grid points bracketing the current sample.
    left: f64,
    right: f64,
    /// Grid index of `left`.
    left_index: u32,
}

impl Breton2008 {
    pub fn new(front: FrontEnd, mut rng: Rng) -> Self {
        // Start in the stationary distribution: Var e = phi^2 / (1 - phi^2).
        let sd = (PHI * PHI / (1.0 - PHI * PHI)).sqrt();
        let left = sd * rng.normal();
        let right = PHI * (left + rng.normal());
        Breton2008 {
            front,
            rng,
            left,
            right,
            left_index: 0,
        }
    }

    fn noise_at(&mut self, time_min: u32) -> f64 {
        let index = time_min / GRID_MIN;
        while self.left_index < index {
            self.left = self.right;
            self.right = PHI * (self.left + self.rng.normal());
            self.left_index += 1;
        }
        let frac = f64::from(time_min % GRID_MIN) / f64::from(GRID_MIN);
        let e = self.left + frac * (self.right - self.left);
        XI + LAMBDA * ((e - GAMMA) / DELTA).sinh()
    }
}

impl Sensor for Breton2008 {
    fn read(&mut self, time_min: u32, plasma_mg_dl: f64) -> f64 {
        let ig = self.front.interstitial(plasma_mg_dl);
        let noise = self.noise_at(time_min);
        self.front.clip(ig + noise)
    }
}

#[cfg(test)]
mod tests {
    use super::super::{SensorKind, SensorSettings, build};

    #[test]
    fn error_moments_match_the_johnson_transform() {
        // Mean and SD of xi + lambda sinh((e - gamma)/delta) with e ~ N(0, 0.49/0.51):
        // E sinh(a + bZ) = sinh(a) exp(b^2/2); E sinh^2 = (exp(2b^2) cosh(2a) - 1)/2.
        let var_e: f64 = 0.49 / 0.51;
        let (a, b2): (f64, f64) = (0.5444 / 1.6898, var_e / (1.6898f64 * 1.6898));
        let mean = -5.47 + 15.9574 * a.sinh() * (b2 / 2.0).exp();
        let e_sq = ((2.0 * b2).exp() * (2.0 * a).cosh() - 1.0) / 2.0;
        let sd = 15.9574 * (e_sq - (a.sinh() * (b2 / 2.0).exp()).powi(2)).sqrt();
        let settings = SensorSettings {
            kind: SensorKind::Breton2008,
            clip_mg_dl: None,
            lag_min: 0.0,
        };
        // Many short independent sensors (grid points only) to avoid autocorrelation.
        let mut errs = Vec::new();
        for seed in 0..4000 {
            let mut s = build(&settings, seed);
            for k in 0..10 {
                errs.push(s.read(k * 15 * 20, 200.0) - 200.0);
            }
        }
        let n = errs.len() as f64;
        let m = errs.iter().sum::<f64>() / n;
        let s = (errs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        assert!((m - mean).abs() < 0.3, "mean {m} vs {mean}");
        assert!((s - sd).abs() < 0.05 * sd, "sd {s} vs {sd}");
    }
}
