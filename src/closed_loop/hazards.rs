//! Hazards: what goes wrong in real life, injected into one patient's loop (`[[hazards]]` in
//! a scenario; docs/hazards.md states every kind, its magnitude and where it acts). A hazard
//! has a kind, occurrences (windows of the run) and the patients it concerns. It acts at one
//! of four places of the period ([`super::simulation`]):
//! - the sensor's reading, before the controller sees it (compression low, drift, calibration
//!   error, noise burst, stuck value, dropout);
//! - what the pumps deliver into the body, after the pump has recorded the dose as given
//!   (occlusion, partial delivery, pramlintide-pump failure): the device's record, and so
//!   the trace's dose columns, keep what the pump believes it gave;
//! - the meals eaten and the announcements made (skipped or delayed meals, an unlogged
//!   snack; a missed or doubled bolus announcement, misestimated carbohydrate);
//! - the body's insulin sensitivity and meal absorption, day by day.
//!
//! With no hazard nothing here runs, and a run's bytes are those of a run without the feature.

use super::controller::Announcement;
use crate::meals::{MealEvent, MealKind, MealSchedule};
use crate::rng::{Rng, Stream, mix};
use crate::units::{CONTROL_PERIOD_MIN, MIN_PER_DAY};

/// The most hazards of one arm (each is a bit of the trace's mask).
pub(crate) const MAX_HAZARDS: usize = 52;

/// What goes wrong, with its magnitude.
#[derive(Clone, Debug, PartialEq)]
pub enum HazardKind {
    /// The reading falls by `drop_mg_dl` (a sensor compressed under a sleeping body).
    SensorCompressionLow { drop_mg_dl: f64 },
    /// A bias growing linearly from 0 to `end_bias_mg_dl` over the window.
    SensorDrift { end_bias_mg_dl: f64 },
    /// The reading is `gain x true + offset_mg_dl`.
    SensorCalibration { gain: f64, offset_mg_dl: f64 },
    /// Gaussian noise of `sd_mg_dl` added to each reading.
    SensorNoiseBurst { sd_mg_dl: f64 },
    /// The reading stays at the value of the window's first period.
    SensorStuck,
    /// No reading at all (NaN to the controller; a missing sample in the outcomes).
    SensorDropout,
    /// No insulin reaches the body; with an alarm, the occlusion ends (the user changes the
    /// set) once `alarm_after_u` units have been missed.
    PumpOcclusion { alarm_after_u: Option<f64> },
    /// Only `fraction` of each dose reaches the body.
    PumpPartial { fraction: f64 },
    /// No pramlintide reaches the body.
    PramlintidePumpFailure,
    /// Announcements made in the window are not made (the user forgets the bolus).
    BolusMissed,
    /// Announcements made in the window are made twice.
    BolusDoubled,
    /// Meals that start in the window are not eaten; their announcements stay.
    MealSkipped,
    /// Meals that start in the window are eaten `delay_min` later; announcements stay.
    MealDelayed { delay_min: u32 },
    /// Announcements made in the window state `(1 + relative_error) x` the carbohydrate.
    CarbsMisestimated { relative_error: f64 },
    /// `carbs_g` eaten at each window's start, never announced.
    UnloggedSnack { carbs_g: f64 },
    /// Insulin sensitivity multiplied each day by a factor drawn from a log-normal
    /// distribution of mean 1 and coefficient of variation `cv`, bounded to
    /// `variability::FACTOR_BOUNDS`.
    SensitivityDayToDay { cv: f64 },
    /// The meal gut's rates multiplied each day by a factor drawn as for sensitivity.
    AbsorptionDayToDay { cv: f64 },
}

/// When a hazard happens.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Timing {
    /// Once, from this minute of the run.
    At(u32),
    /// Every day from this minute of the day.
    Daily(u32),
    /// At random, a Poisson process of this many occurrences per day (seeded per patient and
    /// hazard), occurrences never overlapping.
    Random(f64),
    /// The whole run (the physiology kinds).
    WholeRun,
}

/// One `[[hazards]]` entry, checked.
#[derive(Clone, Debug, PartialEq)]
pub struct Hazard {
    pub name: String,
    pub kind: HazardKind,
    pub timing: Timing,
    /// Length of each occurrence, minutes.
    pub duration_min: u32,
    /// The patients it concerns (None: every patient).
    pub patients: Option<Vec<String>>,
}

impl Hazard {
    pub fn applies_to(&self, patient_id: &str) -> bool {
        self.patients
            .as_ref()
            .is_none_or(|ids| ids.iter().any(|i| i == patient_id))
    }

    /// The occurrences, `[start, end)` minutes, of hazard `index` for a patient, within a
    /// run of `horizon_min`.
    pub fn windows(&self, index: usize, patient_seed: u64, horizon_min: u32) -> Vec<(u32, u32)> {
        let d = self.duration_min;
        match self.timing {
            Timing::At(start) => vec![(start, start + d)],
            Timing::Daily(minute) => (0..horizon_min.div_ceil(MIN_PER_DAY))
                .map(|day| day * MIN_PER_DAY + minute)
                .filter(|&s| s < horizon_min)
                .map(|s| (s, s + d))
                .collect(),
            Timing::WholeRun => vec![(0, horizon_min)],
            Timing::Random(per_day) => {
                let mut rng = Rng::stream(mix(patient_seed, index as u64), Stream::Hazards);
                let mean_gap_min = f64::from(MIN_PER_DAY) / per_day;
                let (mut out, mut t) = (Vec::new(), 0.0_f64);
                loop {
                    t += -(1.0 - rng.uniform()).ln() * mean_gap_min;
                    let period = f64::from(CONTROL_PERIOD_MIN);
                    let start = (t / period).round() * period;
                    if start >= f64::from(horizon_min) {
                        break out;
                    }
                    let start = start as u32;
                    out.push((start, start + d));
                    t = f64::from(start + d);
                }
            }
        }
    }
}

/// The hazards of one arm.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HazardPlan {
    pub hazards: Vec<Hazard>,
}

impl HazardPlan {
    pub fn is_empty(&self) -> bool {
        self.hazards.is_empty()
    }

    pub fn names(&self) -> Vec<String> {
        self.hazards.iter().map(|h| h.name.clone()).collect()
    }
}

/// One hazard of one patient: its occurrences and what it remembers.
struct Active {
    kind: HazardKind,
    /// Its bit in the trace's mask (its index in the plan).
    bit: u64,
    windows: Vec<(u32, u32)>,
    /// Stuck value of the current window.
    held_mg_dl: Option<f64>,
    /// The occlusion window being counted and the insulin it has missed, U.
    missed: (Option<usize>, f64),
    /// The occlusion window its alarm ended.
    alarmed: Option<usize>,
}

impl Active {
    fn window(&self, now: u32) -> Option<usize> {
        self.windows.iter().position(|&(s, e)| s <= now && now < e)
    }
}

/// Every hazard of one patient in one arm, as the loop applies them.
pub(crate) struct PatientHazards {
    active: Vec<Active>,
    noise: Rng,
    /// Each day's insulin-sensitivity and meal-absorption factors (empty: no such hazard).
    day_factors: Vec<f64>,
    absorption_factors: Vec<f64>,
}

impl PatientHazards {
    pub fn new(plan: &HazardPlan, patient_id: &str, patient_seed: u64, horizon_min: u32) -> Self {
        let (mut day_factors, mut absorption_factors) = (Vec::new(), Vec::new());
        let active = plan
            .hazards
            .iter()
            .enumerate()
            .filter(|(_, h)| h.applies_to(patient_id))
            .map(|(i, h)| {
                let seed = mix(patient_seed, i as u64);
                match h.kind {
                    HazardKind::SensitivityDayToDay { cv } => {
                        day_factors = daily_factors(cv, seed, horizon_min);
                    }
                    HazardKind::AbsorptionDayToDay { cv } => {
                        absorption_factors = daily_factors(cv, seed, horizon_min);
                    }
                    _ => {}
                }
                Active {
                    kind: h.kind.clone(),
                    bit: 1 << i,
                    windows: h.windows(i, patient_seed, horizon_min),
                    held_mg_dl: None,
                    missed: (None, 0.0),
                    alarmed: None,
                }
            })
            .collect();
        PatientHazards {
            active,
            noise: Rng::stream(mix(patient_seed, u64::MAX), Stream::Hazards),
            day_factors,
            absorption_factors,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.active.is_empty()
    }

    /// The hazards in effect in the period starting at `now`, as bits of their plan indices.
    pub fn mask(&self, now: u32) -> u64 {
        self.active
            .iter()
            .filter(|a| match a.window(now) {
                Some(w) => a.alarmed != Some(w),
                None => false,
            })
            .fold(0, |m, a| m | a.bit)
    }

    /// The reading the controller gets for the sensor's `cgm` at `now` (NaN: none).
    pub fn sense(&mut self, now: u32, cgm: f64) -> f64 {
        let mut out = cgm;
        let mut dropped = false;
        for a in &mut self.active {
            let Some(w) = a.window(now) else {
                if matches!(a.kind, HazardKind::SensorStuck) {
                    a.held_mg_dl = None;
                }
                continue;
            };
            out = match a.kind {
                HazardKind::SensorCompressionLow { drop_mg_dl } => out - drop_mg_dl,
                HazardKind::SensorDrift { end_bias_mg_dl } => {
                    let (s, e) = a.windows[w];
                    out + end_bias_mg_dl * f64::from(now - s) / f64::from(e - s)
                }
                HazardKind::SensorCalibration { gain, offset_mg_dl } => gain * out + offset_mg_dl,
                HazardKind::SensorNoiseBurst { sd_mg_dl } => out + sd_mg_dl * self.noise.normal(),
                HazardKind::SensorStuck => *a.held_mg_dl.get_or_insert(out),
                HazardKind::SensorDropout => {
                    dropped = true;
                    out
                }
                _ => out,
            };
        }
        if dropped {
            return f64::NAN;
        }
        // A sensor reports no glucose below 1 mg/dL (its own range is applied before).
        out.max(1.0)
    }

    /// Insulin that reaches the body of `delivered_u` given by the pump at `now`.
    pub fn insulin(&mut self, now: u32, delivered_u: f64) -> f64 {
        let mut out = delivered_u;
        for a in &mut self.active {
            let Some(w) = a.window(now) else { continue };
            match a.kind {
                HazardKind::PumpOcclusion { alarm_after_u } if a.alarmed != Some(w) => {
                    if a.missed.0 != Some(w) {
                        a.missed = (Some(w), 0.0);
                    }
                    a.missed.1 += out;
                    if alarm_after_u.is_some_and(|limit| a.missed.1 >= limit) {
                        // The alarm sounds; the user changes the set for the next period.
                        a.alarmed = Some(w);
                    }
                    out = 0.0;
                }
                HazardKind::PumpPartial { fraction } => out *= fraction,
                _ => {}
            }
        }
        out
    }

    /// Pramlintide that reaches the body of `delivered_mcg` given at `now`.
    pub fn pramlintide(&self, now: u32, delivered_mcg: f64) -> f64 {
        let failed = self.active.iter().any(|a| {
            matches!(a.kind, HazardKind::PramlintidePumpFailure) && a.window(now).is_some()
        });
        if failed { 0.0 } else { delivered_mcg }
    }

    /// The insulin-sensitivity factor of the day of `now` (None: no such hazard).
    pub fn sensitivity(&self, now: u32) -> Option<f64> {
        self.day_factors.get((now / MIN_PER_DAY) as usize).copied()
    }

    /// The meal-absorption factor of the day of `now` (None: no such hazard).
    pub fn absorption(&self, now: u32) -> Option<f64> {
        self.absorption_factors
            .get((now / MIN_PER_DAY) as usize)
            .copied()
    }

    /// The meals the patient eats: `schedule` with skipped meals left out, delayed meals
    /// moved (past the run's end: not eaten) and unlogged snacks added.
    pub fn eaten(&self, schedule: &MealSchedule) -> MealSchedule {
        let in_any = |kind: fn(&HazardKind) -> bool, t: u32| {
            self.active
                .iter()
                .filter(|a| kind(&a.kind))
                .any(|a| a.window(t).is_some())
        };
        let delay = |t: u32| -> u32 {
            self.active
                .iter()
                .filter_map(|a| match a.kind {
                    HazardKind::MealDelayed { delay_min } if a.window(t).is_some() => {
                        Some(delay_min)
                    }
                    _ => None,
                })
                .sum()
        };
        let end = schedule.duration_min();
        let mut events: Vec<MealEvent> = schedule
            .events
            .iter()
            .filter(|e| !in_any(|k| matches!(k, HazardKind::MealSkipped), e.minutes))
            .map(|e| MealEvent {
                minutes: e.minutes + delay(e.minutes),
                ..e.clone()
            })
            .filter(|e| e.minutes < end)
            .collect();
        for a in &self.active {
            if let HazardKind::UnloggedSnack { carbs_g } = a.kind {
                events.extend(a.windows.iter().filter(|w| w.0 < end).map(|w| MealEvent {
                    minutes: w.0,
                    carbs_g,
                    kind: MealKind::Snack,
                }));
            }
        }
        events.sort_by_key(|e| e.minutes);
        MealSchedule {
            days: schedule.days,
            events,
        }
    }

    /// The announcements the user makes: `(when, what)` with those in a missed-bolus window
    /// left out, those in a doubled-bolus window made twice and those in a misestimate window
    /// scaled.
    pub fn announced(&self, list: Vec<(u32, Announcement)>) -> Vec<(u32, Announcement)> {
        let mut out = Vec::with_capacity(list.len());
        for (t, mut a) in list {
            let mut copies = 1;
            for h in self.active.iter().filter(|h| h.window(t).is_some()) {
                match h.kind {
                    HazardKind::BolusMissed => copies = 0,
                    HazardKind::BolusDoubled => copies *= 2,
                    HazardKind::CarbsMisestimated { relative_error } => {
                        a.carbs_g *= 1.0 + relative_error;
                    }
                    _ => {}
                }
            }
            out.extend(std::iter::repeat_n((t, a), copies));
        }
        out
    }
}

/// Each day's factor: log-normal with mean 1 and coefficient of variation `cv`, bounded
/// (the one implementation, shared with `[variability]`).
fn daily_factors(cv: f64, seed: u64, horizon_min: u32) -> Vec<f64> {
    super::variability::daily_factors(cv, seed, Stream::Hazards, horizon_min)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HORIZON: u32 = 3 * MIN_PER_DAY;

    /// One hazard, every patient, from minute 100 for 60 minutes.
    fn one(kind: HazardKind) -> PatientHazards {
        at(kind, Timing::At(100), 60)
    }

    fn at(kind: HazardKind, timing: Timing, duration_min: u32) -> PatientHazards {
        let plan = HazardPlan {
            hazards: vec![Hazard {
                name: "h".into(),
                kind,
                timing,
                duration_min,
                patients: None,
            }],
        };
        PatientHazards::new(&plan, "p", 7, HORIZON)
    }

    #[test]
    fn sensor_hazards_change_the_reading_in_their_window_only() {
        let mut h = one(HazardKind::SensorCompressionLow { drop_mg_dl: 50.0 });
        assert_eq!(h.sense(95, 150.0), 150.0);
        assert_eq!(h.sense(100, 150.0), 100.0);
        assert_eq!(h.sense(155, 150.0), 100.0);
        assert_eq!(h.sense(160, 150.0), 150.0);
        assert_eq!(h.sense(120, 30.0), 1.0, "no reading below 1 mg/dL");

        let mut h = one(HazardKind::SensorDrift {
            end_bias_mg_dl: 30.0,
        });
        assert_eq!(h.sense(100, 150.0), 150.0);
        assert_eq!(h.sense(130, 150.0), 165.0);
        assert_eq!(h.sense(160, 150.0), 150.0);

        let mut h = one(HazardKind::SensorCalibration {
            gain: 1.2,
            offset_mg_dl: 10.0,
        });
        assert!((h.sense(110, 100.0) - 130.0).abs() < 1e-12);
        assert_eq!(h.sense(90, 100.0), 100.0);

        let mut h = one(HazardKind::SensorDropout);
        assert!(h.sense(100, 120.0).is_nan() && h.sense(155, 120.0).is_nan());
        assert_eq!(h.sense(160, 120.0), 120.0);

        let mut h = one(HazardKind::SensorStuck);
        assert_eq!(h.sense(100, 120.0), 120.0);
        assert_eq!(h.sense(105, 180.0), 120.0);
        assert_eq!(h.sense(155, 60.0), 120.0);
        assert_eq!(h.sense(160, 60.0), 60.0);

        let noisy = |seed_patient: &str| {
            let plan = HazardPlan {
                hazards: vec![Hazard {
                    name: "n".into(),
                    kind: HazardKind::SensorNoiseBurst { sd_mg_dl: 20.0 },
                    timing: Timing::At(100),
                    duration_min: 60,
                    patients: None,
                }],
            };
            let mut h = PatientHazards::new(&plan, seed_patient, 7, HORIZON);
            (0..60).map(|k| h.sense(k * 5, 150.0)).collect::<Vec<f64>>()
        };
        let a = noisy("p");
        assert_eq!(a, noisy("p"), "seeded");
        assert!(a[..20].iter().chain(&a[32..]).all(|&v| v == 150.0));
        let burst = &a[20..32];
        assert!(burst.iter().all(|&v| v != 150.0));
        let sd = crate::stats::sd(burst);
        assert!(sd > 5.0 && sd < 50.0, "{sd}");
    }

    #[test]
    fn pump_hazards_change_what_reaches_the_body() {
        let mut h = one(HazardKind::PumpPartial { fraction: 0.25 });
        assert_eq!(h.insulin(100, 0.4), 0.1);
        assert_eq!(h.insulin(160, 0.4), 0.4);

        let mut h = one(HazardKind::PumpOcclusion {
            alarm_after_u: Some(1.0),
        });
        assert_eq!(h.insulin(95, 0.5), 0.5);
        assert_eq!(h.mask(100), 1);
        assert_eq!(h.insulin(100, 0.5), 0.0);
        assert_eq!(h.insulin(105, 0.5), 0.0);
        // 1 U missed: the alarm ends it.
        assert_eq!(h.mask(110), 0);
        assert_eq!(h.insulin(110, 0.5), 0.5);

        let mut h = one(HazardKind::PumpOcclusion {
            alarm_after_u: None,
        });
        assert!((100..160).step_by(5).all(|t| h.insulin(t, 0.5) == 0.0));
        assert_eq!(h.insulin(160, 0.5), 0.5);

        let h = one(HazardKind::PramlintidePumpFailure);
        assert_eq!(h.pramlintide(120, 3.0), 0.0);
        assert_eq!(h.pramlintide(60, 3.0), 3.0);
        // Insulin is untouched by a pramlintide-pump failure, and the reverse.
        let mut h = one(HazardKind::PramlintidePumpFailure);
        assert_eq!(h.insulin(120, 0.5), 0.5);
        assert_eq!(
            one(HazardKind::PumpPartial { fraction: 0.0 }).pramlintide(120, 3.0),
            3.0
        );
    }

    fn meals() -> MealSchedule {
        let meal = |minutes, carbs_g| MealEvent {
            minutes,
            carbs_g,
            kind: MealKind::Meal,
        };
        MealSchedule {
            days: 3,
            events: vec![meal(50, 40.0), meal(120, 60.0), meal(4300, 30.0)],
        }
    }

    fn announcement(t: u32, carbs_g: f64) -> (u32, Announcement) {
        (
            t,
            Announcement {
                meal_time_min: t,
                carbs_g,
            },
        )
    }

    #[test]
    fn behaviour_hazards_change_meals_and_announcements() {
        let times = |s: MealSchedule| -> Vec<(u32, f64)> {
            s.events.iter().map(|e| (e.minutes, e.carbs_g)).collect()
        };
        assert_eq!(
            times(one(HazardKind::MealSkipped).eaten(&meals())),
            vec![(50, 40.0), (4300, 30.0)]
        );
        assert_eq!(
            times(one(HazardKind::MealDelayed { delay_min: 45 }).eaten(&meals())),
            vec![(50, 40.0), (165, 60.0), (4300, 30.0)]
        );
        // Delayed past the run's end: not eaten.
        let late = at(
            HazardKind::MealDelayed { delay_min: 30 },
            Timing::At(4295),
            10,
        );
        assert_eq!(times(late.eaten(&meals())), vec![(50, 40.0), (120, 60.0)]);
        let snack = at(
            HazardKind::UnloggedSnack { carbs_g: 15.0 },
            Timing::Daily(600),
            5,
        );
        assert_eq!(
            times(snack.eaten(&meals())),
            vec![
                (50, 40.0),
                (120, 60.0),
                (600, 15.0),
                (2040, 15.0),
                (3480, 15.0),
                (4300, 30.0)
            ]
        );
        // Announcements of the planned meals.
        let planned = vec![announcement(50, 40.0), announcement(120, 60.0)];
        let carbs =
            |l: Vec<(u32, Announcement)>| -> Vec<f64> { l.iter().map(|a| a.1.carbs_g).collect() };
        assert_eq!(
            carbs(one(HazardKind::BolusMissed).announced(planned.clone())),
            vec![40.0]
        );
        assert_eq!(
            carbs(one(HazardKind::BolusDoubled).announced(planned.clone())),
            vec![40.0, 60.0, 60.0]
        );
        assert_eq!(
            carbs(
                one(HazardKind::CarbsMisestimated {
                    relative_error: -0.5
                })
                .announced(planned.clone())
            ),
            vec![40.0, 30.0]
        );
        // Meal hazards leave announcements alone, and announcement hazards the meals.
        assert_eq!(
            carbs(one(HazardKind::MealSkipped).announced(planned.clone())),
            vec![40.0, 60.0]
        );
        assert_eq!(one(HazardKind::BolusMissed).eaten(&meals()), meals());
    }

    #[test]
    fn daily_sensitivity_is_seeded_bounded_and_absent_without_the_hazard() {
        let h = at(
            HazardKind::SensitivityDayToDay { cv: 0.5 },
            Timing::WholeRun,
            HORIZON,
        );
        let f: Vec<f64> = (0..3)
            .map(|d| h.sensitivity(d * MIN_PER_DAY + 7).unwrap())
            .collect();
        assert!(f.iter().all(|v| {
            (super::super::variability::FACTOR_BOUNDS.0
                ..=super::super::variability::FACTOR_BOUNDS.1)
                .contains(v)
        }));
        assert!(f[0] != f[1] && f[1] != f[2]);
        assert_eq!(h.sensitivity(100), h.sensitivity(1000), "one factor a day");
        assert_eq!(one(HazardKind::SensorStuck).sensitivity(100), None);
        // Absorption the same way, on its own draw.
        let a = at(
            HazardKind::AbsorptionDayToDay { cv: 0.5 },
            Timing::WholeRun,
            HORIZON,
        );
        assert!(a.sensitivity(100).is_none());
        let g: Vec<f64> = (0..3)
            .map(|d| a.absorption(d * MIN_PER_DAY).unwrap())
            .collect();
        assert!(g.iter().all(|v| {
            (super::super::variability::FACTOR_BOUNDS.0
                ..=super::super::variability::FACTOR_BOUNDS.1)
                .contains(v)
        }));
        assert!(g[0] != g[1] && one(HazardKind::SensorStuck).absorption(100).is_none());
        // Over many days the factors have about the stated mean and spread.
        let many = daily_factors(0.2, 11, 4000 * MIN_PER_DAY);
        let (m, cv) = (
            crate::stats::mean(&many),
            crate::stats::sd(&many) / crate::stats::mean(&many),
        );
        assert!(
            (m - 1.0).abs() < 0.02 && (cv - 0.2).abs() < 0.02,
            "{m} {cv}"
        );
    }

    #[test]
    fn random_occurrences_are_seeded_on_the_grid_and_never_overlap() {
        let h = Hazard {
            name: "r".into(),
            kind: HazardKind::SensorStuck,
            timing: Timing::Random(3.0),
            duration_min: 120,
            patients: None,
        };
        let horizon = 30 * MIN_PER_DAY;
        let w = h.windows(0, 42, horizon);
        assert_eq!(w, h.windows(0, 42, horizon));
        assert_ne!(w, h.windows(0, 43, horizon));
        assert_ne!(w, h.windows(1, 42, horizon));
        assert!(
            w.iter()
                .all(|&(s, e)| s % CONTROL_PERIOD_MIN == 0 && s < horizon && e == s + 120)
        );
        assert!(w.windows(2).all(|p| p[0].1 <= p[1].0));
        // About 3 a day (a Poisson process slowed by each occurrence's 2 hours).
        let per_day = w.len() as f64 / 30.0;
        assert!(per_day > 1.5 && per_day < 3.5, "{per_day}");
    }

    #[test]
    fn a_hazard_for_other_patients_does_nothing() {
        let plan = HazardPlan {
            hazards: vec![Hazard {
                name: "h".into(),
                kind: HazardKind::PumpPartial { fraction: 0.0 },
                timing: Timing::At(0),
                duration_min: HORIZON,
                patients: Some(vec!["someone".into()]),
            }],
        };
        let mut h = PatientHazards::new(&plan, "p", 7, HORIZON);
        assert!(h.is_empty());
        assert_eq!(h.insulin(100, 0.5), 0.5);
        assert_eq!(h.mask(100), 0);
    }
}
