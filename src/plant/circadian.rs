//! A circadian cycle of insulin sensitivity (docs/model.md, "Circadian insulin sensitivity"):
//! factor(t) = 1 + amplitude sin(2 pi t / 1440 min + phase), evaluated at each 5-min period's
//! start and held across it, as the OHSU group's simulator does (its amplitude 0.2, off by
//! default there; Resalat et al. 2019 test their MPC under such changes). The plant decides
//! which parameters the factor scales (OHSU: Sf1, Sf2, Sf3; UVA/Padova: Vmx and kp3).
//!
//! The phase is per patient, by one of three rules: `subject_number` (the OHSU code's,
//! 2 pi x 0.77 x n with n the number at the end of the patient's id), `random` (uniform on
//! [0, 2 pi) from the patient's own stream, so it follows the patient across arms and
//! cohorts) or `aligned` (0 for everyone). Amplitude 0 (the default) leaves the plant alone.

use crate::rng::{Rng, Stream};
use crate::units::MIN_PER_DAY;
use std::f64::consts::TAU;

/// How each patient's phase is set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PhaseRule {
    SubjectNumber,
    Random,
    Aligned,
}

impl PhaseRule {
    pub const ALL: [PhaseRule; 3] = [
        PhaseRule::SubjectNumber,
        PhaseRule::Random,
        PhaseRule::Aligned,
    ];

    pub fn name(self) -> &'static str {
        match self {
            PhaseRule::SubjectNumber => "subject_number",
            PhaseRule::Random => "random",
            PhaseRule::Aligned => "aligned",
        }
    }
}

/// The cycle of a scenario (every patient, every arm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Circadian {
    /// Relative amplitude, in [0, 0.5]; 0 = no cycle.
    pub amplitude: f64,
    pub phase: PhaseRule,
}

impl Default for Circadian {
    fn default() -> Self {
        Circadian {
            amplitude: 0.0,
            phase: PhaseRule::SubjectNumber,
        }
    }
}

/// The OHSU code's phase step per subject, in turns.
const TURNS_PER_SUBJECT: f64 = 0.77;

/// The number at the end of a patient id (`vp010` -> 10), if it has one.
pub fn subject_number(id: &str) -> Option<u64> {
    let digits = id.len() - id.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    id[id.len() - digits..].parse().ok()
}

impl Circadian {
    pub fn is_on(&self) -> bool {
        self.amplitude > 0.0
    }

    /// The phase of one patient, radians; `Err` names why the rule cannot give one.
    pub fn phase_rad(&self, patient_id: &str, patient_seed: u64) -> Result<f64, String> {
        match self.phase {
            PhaseRule::Aligned => Ok(0.0),
            PhaseRule::Random => Ok(TAU * Rng::stream(patient_seed, Stream::Circadian).uniform()),
            PhaseRule::SubjectNumber => subject_number(patient_id)
                .map(|n| (TAU * TURNS_PER_SUBJECT * n as f64) % TAU)
                .ok_or_else(|| {
                    format!(
                        "patient `{patient_id}` has no number at the end of its id for the \
                         phase rule subject_number; use \"random\" or \"aligned\""
                    )
                }),
        }
    }

    /// The sensitivity factor at `time_min` for a patient of phase `phase_rad`.
    pub fn factor(&self, phase_rad: f64, time_min: u32) -> f64 {
        let day_fraction = f64::from(time_min % MIN_PER_DAY) / f64::from(MIN_PER_DAY);
        1.0 + self.amplitude * (TAU * day_fraction + phase_rad).sin()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_factor_is_the_published_sine() {
        let c = Circadian {
            amplitude: 0.2,
            phase: PhaseRule::SubjectNumber,
        };
        let phase = c.phase_rad("vp003", 0).unwrap();
        assert!((phase - (TAU * 0.77 * 3.0) % TAU).abs() < 1e-12);
        // 2 pi k / 288 + phase at the k-th 5-min sample, as the OHSU code writes it.
        for k in [0u32, 1, 72, 144, 287, 288, 1000] {
            let expected = 1.0 + 0.2 * (TAU * f64::from(k) / 288.0 + TAU * 0.77 * 3.0).sin();
            assert!((c.factor(phase, 5 * k) - expected).abs() < 1e-12, "k {k}");
        }
        // A quarter day into an aligned cycle: the peak.
        let aligned = Circadian {
            amplitude: 0.2,
            phase: PhaseRule::Aligned,
        };
        assert!((aligned.factor(0.0, 360) - 1.2).abs() < 1e-12);
    }

    #[test]
    fn phases_follow_their_rule() {
        let c = |phase| Circadian {
            amplitude: 0.2,
            phase,
        };
        assert_eq!(subject_number("vp010"), Some(10));
        assert_eq!(subject_number("adult#007"), Some(7));
        assert_eq!(subject_number("anna"), None);
        assert!(c(PhaseRule::SubjectNumber).phase_rad("anna", 1).is_err());
        let r = c(PhaseRule::Random);
        let (a, b) = (r.phase_rad("x", 1).unwrap(), r.phase_rad("x", 2).unwrap());
        assert!(a != b && (0.0..TAU).contains(&a) && (0.0..TAU).contains(&b));
        assert_eq!(
            r.phase_rad("y", 1).unwrap(),
            a,
            "the seed, not the id, sets it"
        );
        assert_eq!(c(PhaseRule::Aligned).phase_rad("x", 9).unwrap(), 0.0);
    }
}
