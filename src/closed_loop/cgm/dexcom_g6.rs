//! Dexcom G6 error model of Vettoretti et al. 2019 (docs/model.md, "Devices"):
//! CGM = a(d) IG + b(d) + v + cc, with calibration drift a(d) = 1.048 - 0.033 d + 0.002 d^2,
//! b(d) = -6.398 + 6.179 d - 0.448 d^2 (d = days since the sensor started), AR(2) sensor noise
//! v (1.220, -0.331; innovation variance 3.641) and AR(2) common component cc (1.34, -0.492;
//! variance 5.538), both at 5-min steps. Sensors last 10 days; each patient's first sensor
//! starts at a seeded point of its wear (uniform over the 10 days), and the AR states start
//! after a 100-sample burn-in, i.e. stationary.

use super::{FrontEnd, Sensor};
use crate::rng::Rng;

const SENSOR_DAYS: f64 = 10.0;
const V_AR: (f64, f64) = (1.220, -0.331);
const V_VAR: f64 = 3.641;
const CC_AR: (f64, f64) = (1.34, -0.492);
const CC_VAR: f64 = 5.538;
const BURN_IN: usize = 100;

pub struct DexcomG6 {
    front: FrontEnd,
    rng: Rng,
    v: (f64, f64),
    cc: (f64, f64),
    wear_offset_days: f64,
}

/// Calibration gain and offset after `d` days of wear.
pub fn calibration(d: f64) -> (f64, f64) {
    (
        1.048 - 0.033 * d + 0.002 * d * d,
        -6.398 + 6.179 * d - 0.448 * d * d,
    )
}

impl DexcomG6 {
    pub fn new(front: FrontEnd, mut rng: Rng) -> Self {
        let wear_offset_days = rng.uniform_in(0.0, SENSOR_DAYS);
        let mut s = DexcomG6 {
            front,
            rng,
            v: (0.0, 0.0),
            cc: (0.0, 0.0),
            wear_offset_days,
        };
        for _ in 0..BURN_IN {
            s.advance_noise();
        }
        s
    }

    fn advance_noise(&mut self) -> f64 {
        let v = V_AR.0 * self.v.0 + V_AR.1 * self.v.1 + V_VAR.sqrt() * self.rng.normal();
        let cc = CC_AR.0 * self.cc.0 + CC_AR.1 * self.cc.1 + CC_VAR.sqrt() * self.rng.normal();
        self.v = (v, self.v.0);
        self.cc = (cc, self.cc.0);
        v + cc
    }
}

impl Sensor for DexcomG6 {
    fn read(&mut self, time_min: u32, plasma_mg_dl: f64) -> f64 {
        let ig = self.front.interstitial(plasma_mg_dl);
        let d = (self.wear_offset_days + f64::from(time_min) / 1440.0) % SENSOR_DAYS;
        let (a, b) = calibration(d);
        let noise = self.advance_noise();
        self.front.clip(a * ig + b + noise)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calibration_starts_near_identity() {
        let (a, b) = calibration(0.0);
        assert!((a - 1.048).abs() < 1e-12 && (b + 6.398).abs() < 1e-12);
    }
}
