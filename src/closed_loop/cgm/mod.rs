//! Continuous glucose monitors: a [`Sensor`] turns plasma glucose into a CGM reading every
//! 5 minutes. Noise is seeded per patient from the sensor stream, so every arm sees the same
//! sensor errors (common random numbers).
//!
//! Models (docs/model.md, "Devices"): `ideal` (reads plasma glucose exactly, as the OHSU code does),
//! `breton2008` (Breton and Kovatchev 2008, the Dexcom row of simglucose), `dexcom_g6`
//! (Vettoretti et al. 2019) and `ohsu` (the OHSU group's own simulator's CGM, `ohsu.rs`). Noisy sensors optionally see interstitial glucose through a
//! first-order lag (`lag_min`, default 0: the paper's simulator has none) and clip their
//! readings to a reporting range (default 40-400 mg/dL).

mod breton2008;
mod dexcom_g6;
mod ohsu;

pub use breton2008::Breton2008;
pub use dexcom_g6::DexcomG6;
pub use ohsu::OhsuCgm;

use crate::rng::{Rng, Stream};
use crate::units::CONTROL_PERIOD_MIN;

/// A glucose sensor sampled once per control period, in time order.
pub trait Sensor: Send {
    /// The reading at `time_min` for plasma glucose `plasma_mg_dl`, in mg/dL.
    fn read(&mut self, time_min: u32, plasma_mg_dl: f64) -> f64;
}

/// Which sensor, with its settings (validated by the scenario).
#[derive(Clone, Debug, PartialEq)]
pub struct SensorSettings {
    pub kind: SensorKind,
    /// Reporting range; readings outside are clipped. `None` for the ideal sensor by default.
    pub clip_mg_dl: Option<(f64, f64)>,
    /// Blood-to-interstitial time constant, minutes (0 = no lag).
    pub lag_min: f64,
}

/// A scenario that says nothing: the ideal sensor, unclipped, without lag.
impl Default for SensorSettings {
    fn default() -> Self {
        SensorSettings {
            kind: SensorKind::Ideal,
            clip_mg_dl: None,
            lag_min: 0.0,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorKind {
    Ideal,
    Breton2008,
    DexcomG6,
    Ohsu,
}

impl SensorKind {
    /// The name as a scenario writes it.
    pub fn name(self) -> &'static str {
        match self {
            SensorKind::Ideal => "ideal",
            SensorKind::Breton2008 => "breton2008",
            SensorKind::DexcomG6 => "dexcom_g6",
            SensorKind::Ohsu => "ohsu",
        }
    }

    /// Every kind, in the README's order.
    pub const ALL: [SensorKind; 4] = [
        SensorKind::Ideal,
        SensorKind::Breton2008,
        SensorKind::DexcomG6,
        SensorKind::Ohsu,
    ];
}

/// Exactly plasma glucose (the OHSU simulator's measurement), optionally lagged and clipped.
pub struct Ideal {
    front: FrontEnd,
}

impl Sensor for Ideal {
    fn read(&mut self, _time_min: u32, plasma_mg_dl: f64) -> f64 {
        let ig = self.front.interstitial(plasma_mg_dl);
        self.front.clip(ig)
    }
}

/// The parts every sensor shares: the interstitial lag and the clipping range.
pub struct FrontEnd {
    /// Fraction of the blood-interstitial gap closed per sample: 1 - exp(-5 / tau).
    lag_gain: f64,
    interstitial: Option<f64>,
    clip: Option<(f64, f64)>,
}

impl FrontEnd {
    fn new(settings: &SensorSettings) -> Self {
        let lag_gain = if settings.lag_min > 0.0 {
            1.0 - (-f64::from(CONTROL_PERIOD_MIN) / settings.lag_min).exp()
        } else {
            1.0
        };
        FrontEnd {
            lag_gain,
            interstitial: None,
            clip: settings.clip_mg_dl,
        }
    }

    /// Interstitial glucose after this sample (starts equal to blood glucose).
    pub fn interstitial(&mut self, plasma_mg_dl: f64) -> f64 {
        let ig = match self.interstitial {
            None => plasma_mg_dl,
            Some(prev) => prev + self.lag_gain * (plasma_mg_dl - prev),
        };
        self.interstitial = Some(ig);
        ig
    }

    pub fn clip(&self, reading: f64) -> f64 {
        match self.clip {
            Some((lo, hi)) => reading.clamp(lo, hi),
            None => reading,
        }
    }
}

/// Builds the sensor of one patient from its seed.
pub fn build(settings: &SensorSettings, patient_seed: u64) -> Box<dyn Sensor> {
    let front = FrontEnd::new(settings);
    let rng = Rng::stream(patient_seed, Stream::Sensor);
    match settings.kind {
        SensorKind::Ideal => Box::new(Ideal { front }),
        SensorKind::Breton2008 => Box::new(Breton2008::new(front, rng)),
        SensorKind::DexcomG6 => Box::new(DexcomG6::new(front, rng)),
        SensorKind::Ohsu => Box::new(OhsuCgm::new(front, rng)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(kind: SensorKind) -> SensorSettings {
        SensorSettings {
            kind,
            clip_mg_dl: Some((40.0, 400.0)),
            lag_min: 0.0,
        }
    }

    fn errors(kind: SensorKind, seed: u64, glucose: f64, n: u32) -> Vec<f64> {
        let mut s = build(&settings(kind), seed);
        (0..n).map(|k| s.read(k * 5, glucose) - glucose).collect()
    }

    #[test]
    fn ideal_reads_plasma_exactly_and_clips() {
        let mut s = build(&settings(SensorKind::Ideal), 1);
        assert_eq!(s.read(0, 123.4), 123.4);
        assert_eq!(s.read(5, 20.0), 40.0);
        assert_eq!(s.read(10, 700.0), 400.0);
    }

    #[test]
    fn noise_is_seeded_per_patient() {
        for kind in [
            SensorKind::Breton2008,
            SensorKind::DexcomG6,
            SensorKind::Ohsu,
        ] {
            assert_eq!(errors(kind, 7, 150.0, 50), errors(kind, 7, 150.0, 50));
            assert_ne!(errors(kind, 7, 150.0, 50), errors(kind, 8, 150.0, 50));
        }
    }

    #[test]
    fn noisy_readings_stay_in_range() {
        for kind in [
            SensorKind::Breton2008,
            SensorKind::DexcomG6,
            SensorKind::Ohsu,
        ] {
            let mut s = build(&settings(kind), 3);
            for k in 0..2000 {
                let g = 30.0 + 500.0 * f64::from(k % 100) / 100.0;
                let r = s.read(k * 5, g);
                assert!((40.0..=400.0).contains(&r), "{kind:?}: {r}");
            }
        }
    }

    #[test]
    fn lag_follows_a_step_with_its_time_constant() {
        let mut s = build(
            &SensorSettings {
                kind: SensorKind::Ideal,
                clip_mg_dl: None,
                lag_min: 10.0,
            },
            1,
        );
        s.read(0, 100.0);
        // After one time constant (two 5-min samples) 63% of a step is seen.
        s.read(5, 200.0);
        let r = s.read(10, 200.0);
        assert!(
            (r - (100.0 + 100.0 * (1.0 - (-1.0f64).exp()))).abs() < 1e-9,
            "{r}"
        );
    }
}
