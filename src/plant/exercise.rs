//! Exercise (Resalat et al. 2019, as the OHSU code implements it): a session raises insulin-
//! dependent and -independent glucose uptake and hepatic insulin action while it lasts, and
//! its uptake gain decays for 5 h after it ends. Equations: docs/model.md, "Exercise".
//!
//! The multipliers are evaluated once per 5-min control period at the period's start (the
//! authors' loop does the same) and held across it, whatever the integrator.

/// Minutes after a session's nominal end during which its uptake gain still decays.
pub(crate) const AFTER_EFFECT_MIN: u32 = 300;
/// Time constant of the gain's rise and of its decay, minutes.
pub(crate) const GAIN_TAU_MIN: f64 = 30.0;
/// Basal peripheral glucose uptake, mg/min (Lenart & Parker 2002), the scale of M_PGU.
const BASAL_UPTAKE_MG_MIN: f64 = 35.0;
/// Basal hepatic glucose production, mg/min (Lenart & Parker 2002), the scale of M_HGP.
const BASAL_HGP_MG_MIN: f64 = 155.0;
/// Gain of insulin-dependent uptake per unit of active muscle mass.
const PIU_PER_ACTIVE_MASS: f64 = 2.4;
/// The uptake gain at a session's onset, mg/min.
const ONSET_GAIN_MG_MIN: f64 = 0.1;

/// One bout of exercise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Session {
    /// Minute of the simulation at which it starts.
    pub onset_min: u32,
    /// Nominal length, minutes.
    pub duration_min: u32,
    /// Intensity, % of VO2max (0-100).
    pub intensity_pct_vo2max: f64,
    /// Fraction of the body's muscle mass at work (0-1).
    pub active_muscle_fraction: f64,
}

impl Session {
    /// The nominal end, minutes.
    pub fn end_min(&self) -> u32 {
        self.onset_min + self.duration_min
    }

    /// Whether a period starting at `t_min` is part of the session (the authors' inclusive
    /// test: a 45-min session from minute 60 covers the periods starting at 60..=105).
    pub fn in_session(&self, t_min: u32) -> bool {
        (self.onset_min..=self.end_min()).contains(&t_min)
    }

    /// The multipliers at `t_min`, or `None` before the onset and after the after-effect.
    pub fn effect_at(&self, t_min: u32) -> Option<Multipliers> {
        if t_min < self.onset_min || t_min > self.end_min() + AFTER_EFFECT_MIN {
            return None;
        }
        let g_ss = steady_gain_mg_min(self.intensity_pct_vo2max);
        let pamm = self.active_muscle_fraction;
        Some(if self.in_session(t_min) {
            let g = rising_gain_mg_min(g_ss, f64::from(t_min - self.onset_min));
            Multipliers::during(g, pamm)
        } else {
            let at_end = rising_gain_mg_min(g_ss, f64::from(self.duration_min));
            let since_end = f64::from(t_min - self.end_min());
            Multipliers::after(at_end * (-since_end / GAIN_TAU_MIN).exp(), pamm)
        })
    }
}

/// Steady-state uptake gain at intensity `pvo2` (% VO2max): G_ss = 0.006 P^2 + 1.2264 P -
/// 10.1958, mg/min.
pub(crate) fn steady_gain_mg_min(pvo2: f64) -> f64 {
    0.006 * pvo2 * pvo2 + 1.2264 * pvo2 - 10.1958
}

/// The gain `tau` minutes into a session: G = G_ss + (0.1 - G_ss) exp(-tau / 30), mg/min.
pub(crate) fn rising_gain_mg_min(g_ss: f64, tau_min: f64) -> f64 {
    g_ss + (ONSET_GAIN_MG_MIN - g_ss) * (-tau_min / GAIN_TAU_MIN).exp()
}

/// Factors on the plant's insulin sensitivities: Sf1 and Sf2 are multiplied by
/// `piu * pgu`, Sf3 by `hgp`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Multipliers {
    /// Insulin-independent peripheral glucose uptake, M_PGU = 1 + G PAMM / 35.
    pub pgu: f64,
    /// Insulin-dependent uptake, M_PIU = 1 + 2.4 PAMM during a session, 1 after.
    pub piu: f64,
    /// Hepatic glucose production (insulin's suppression of it), M_HGP = 1 + G PAMM / 155.
    pub hgp: f64,
}

impl Multipliers {
    /// No exercise.
    pub const NONE: Multipliers = Multipliers {
        pgu: 1.0,
        piu: 1.0,
        hgp: 1.0,
    };

    /// During a session with gain `g` (mg/min) and active muscle fraction `pamm`.
    pub fn during(g: f64, pamm: f64) -> Self {
        Multipliers {
            pgu: 1.0 + g * pamm / BASAL_UPTAKE_MG_MIN,
            piu: 1.0 + PIU_PER_ACTIVE_MASS * pamm,
            hgp: 1.0 + g * pamm / BASAL_HGP_MG_MIN,
        }
    }

    /// After a session, with the decayed gain `g`.
    pub fn after(g: f64, pamm: f64) -> Self {
        Multipliers {
            piu: 1.0,
            ..Multipliers::during(g, pamm)
        }
    }

    /// The factor on Sf1 and Sf2.
    pub fn transport_and_disposal(&self) -> f64 {
        self.piu * self.pgu
    }
}

/// The multipliers at `t_min` from a patient's sessions (sorted by onset, not overlapping):
/// the latest session that has begun decides, so a new bout replaces the tail of the last.
pub(crate) fn multipliers_at(sessions: &[Session], t_min: u32) -> Multipliers {
    sessions
        .iter()
        .rev()
        .find(|s| s.onset_min <= t_min)
        .and_then(|s| s.effect_at(t_min))
        .unwrap_or(Multipliers::NONE)
}

/// The intensity of the session in progress at `t_min`, % VO2max (0 when none), for traces.
pub(crate) fn intensity_at(sessions: &[Session], t_min: u32) -> f64 {
    sessions
        .iter()
        .find(|s| s.in_session(t_min))
        .map_or(0.0, |s| s.intensity_pct_vo2max)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn authors_bout() -> Session {
        Session {
            onset_min: 60,
            duration_min: 45,
            intensity_pct_vo2max: 60.0,
            active_muscle_fraction: 0.5,
        }
    }

    #[test]
    fn steady_gain_is_the_quadratic() {
        // 0.006*3600 + 1.2264*60 - 10.1958 = 21.6 + 73.584 - 10.1958.
        assert!((steady_gain_mg_min(60.0) - 84.9882).abs() < 1e-12);
        assert!((steady_gain_mg_min(0.0) + 10.1958).abs() < 1e-12);
    }

    #[test]
    fn gain_rises_from_its_onset_value_to_the_steady_state() {
        let g_ss = steady_gain_mg_min(60.0);
        assert!((rising_gain_mg_min(g_ss, 0.0) - 0.1).abs() < 1e-12);
        let one_tau = rising_gain_mg_min(g_ss, 30.0);
        let expected = g_ss + (0.1 - g_ss) * (-1.0f64).exp();
        assert!((one_tau - expected).abs() < 1e-12);
        assert!((rising_gain_mg_min(g_ss, 1e4) - g_ss).abs() < 1e-9);
    }

    #[test]
    fn multipliers_at_the_steady_state_are_the_documented_values() {
        // docs/model.md: M_PGU about 2.21, M_PIU 2.2, M_HGP about 1.27 for PVO2 60, PAMM 0.5.
        let m = Multipliers::during(steady_gain_mg_min(60.0), 0.5);
        assert!((m.pgu - (1.0 + 84.9882 * 0.5 / 35.0)).abs() < 1e-12);
        assert!((m.pgu - 2.214).abs() < 1e-3);
        assert_eq!(m.piu, 2.2);
        assert!((m.hgp - (1.0 + 84.9882 * 0.5 / 155.0)).abs() < 1e-12);
        assert!((m.hgp - 1.274).abs() < 1e-3);
        assert!((m.transport_and_disposal() - m.piu * m.pgu).abs() < 1e-15);
    }

    #[test]
    fn after_a_session_only_the_gain_remains_and_decays() {
        let m = Multipliers::after(10.0, 0.5);
        assert_eq!(m.piu, 1.0);
        assert!((m.pgu - (1.0 + 5.0 / 35.0)).abs() < 1e-12);
        assert!((m.hgp - (1.0 + 5.0 / 155.0)).abs() < 1e-12);
    }

    #[test]
    fn session_windows_follow_the_authors_inclusive_test() {
        let s = authors_bout();
        let active: Vec<u32> = (0..600).step_by(5).filter(|&t| s.in_session(t)).collect();
        assert_eq!(active.len(), 10);
        assert_eq!((active[0], active[9]), (60, 105));
        assert_eq!(s.effect_at(55), None);
        // The decay phase runs from 110 to 405 inclusive; at 410 every multiplier is 1.
        let at_110 = s.effect_at(110).unwrap();
        assert_eq!(at_110.piu, 1.0);
        assert!(at_110.pgu > 1.0);
        let g_end = rising_gain_mg_min(steady_gain_mg_min(60.0), 45.0);
        let at_405 = s.effect_at(405).unwrap();
        let expected = 1.0 + g_end * (-300.0f64 / 30.0).exp() * 0.5 / 35.0;
        assert!((at_405.pgu - expected).abs() < 1e-12);
        assert_eq!(s.effect_at(410), None);
        assert_eq!(multipliers_at(&[s], 410), Multipliers::NONE);
        assert_eq!(intensity_at(&[s], 105), 60.0);
        assert_eq!(intensity_at(&[s], 110), 0.0);
    }

    #[test]
    fn a_later_session_replaces_the_tail_of_an_earlier_one() {
        let first = authors_bout();
        let second = Session {
            onset_min: 200,
            intensity_pct_vo2max: 30.0,
            ..first
        };
        let both = [first, second];
        assert_eq!(multipliers_at(&both, 150), first.effect_at(150).unwrap());
        assert_eq!(multipliers_at(&both, 200), second.effect_at(200).unwrap());
    }
}
