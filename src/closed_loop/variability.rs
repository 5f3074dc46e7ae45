//! Free-living variability (docs/model.md, "Free-living variability"): what changes in a
//! person from meal to meal, dose to dose and day to day, as scenario-wide settings
//! (`[variability]`). Each part is off at its default, and a run with every part off is byte
//! for byte a run without this module: nothing here is drawn or applied.
//!
//! - an intraday insulin-sensitivity profile per patient (Visentin et al. 2015's seven
//!   breakfast / lunch / dinner classes);
//! - a day-to-day insulin-sensitivity factor (log-normal, mean 1; the same draw as the
//!   `insulin_sensitivity_daily` hazard kind);
//! - a meal-absorption factor per meal (log-normal, mean 1);
//! - an insulin-absorption factor per dose (log-normal, mean 1, on the insulin that reaches
//!   the body);
//! - a carbohydrate-counting error per announced meal (normal, relative, with a bias);
//! - missed and late boluses: an announced meal whose bolus the user forgets, or gives late.
//!
//! Every draw comes from the patient's own stream ([`Stream::Variability`]), one sub-stream
//! per part, so that turning one part on changes no other part's draws, and the same patient
//! meets the same world in every arm.

use super::controller::Announcement;
use crate::cohort::Therapy;
use crate::rng::{Rng, Stream, mix};
use crate::units::{CONTROL_PERIOD_MIN, MIN_PER_DAY};

/// The bounds of a log-normal factor (a day's sensitivity, a meal's absorption, a dose's
/// absorption): half and double, our choice; at the free-living CVs (0.16-0.30) a draw
/// beyond them is rarer than 1 in 100 000, so the bounds only guard larger CVs.
pub(crate) const FACTOR_BOUNDS: (f64, f64) = (0.5, 2.0);

/// The smallest carbohydrate estimate, as a fraction of the truth (an estimate is never 0
/// or negative).
pub(crate) const MIN_COUNT_FRACTION: f64 = 0.1;

/// How late a late bolus is, minutes: the middle of the 60-120 minutes after a meal's start
/// that Adolfsson et al. 2020's smart-pen study counts as late (docs/model.md).
pub(crate) const DEFAULT_LATE_BOLUS_DELAY_MIN: u32 = 90;

/// An intraday insulin-sensitivity profile.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SensitivityProfile {
    /// None: the patient's own sensitivity all day (the circadian sinusoid may still act).
    #[default]
    None,
    /// Visentin et al. 2015: each patient draws one of seven classes of (breakfast, lunch,
    /// dinner) levels, high or low.
    Visentin2015,
}

impl SensitivityProfile {
    pub const ALL: [SensitivityProfile; 2] =
        [SensitivityProfile::None, SensitivityProfile::Visentin2015];

    pub fn name(self) -> &'static str {
        match self {
            SensitivityProfile::None => "none",
            SensitivityProfile::Visentin2015 => "visentin2015",
        }
    }
}

/// The `[variability]` settings of a scenario.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Variability {
    pub sensitivity_profile: SensitivityProfile,
    /// Coefficient of variation of the day-to-day sensitivity factor (0: none).
    pub sensitivity_daily_cv: f64,
    /// Coefficient of variation of each meal's absorption-rate factor (0: none).
    pub meal_absorption_cv: f64,
    /// Coefficient of variation of each dose's absorption factor (0: none).
    pub insulin_absorption_cv: f64,
    /// Mean relative error of a carbohydrate count (negative: under-counted).
    pub carb_count_bias: f64,
    /// Standard deviation of the relative error of a carbohydrate count (0: none).
    pub carb_count_sd: f64,
    /// The fraction of announced meals whose announcement (and so bolus) is never made.
    pub missed_bolus_fraction: f64,
    /// The fraction of the remaining announcements made late, and by how many minutes.
    pub late_bolus_fraction: f64,
    pub late_bolus_delay_min: u32,
    /// The pump's programmed basal rate, ICR and correction factor follow the intraday
    /// profile segment by segment, as a clinician sets time-of-day settings (default true;
    /// acts only with a profile).
    pub therapy_follows_profile: bool,
}

impl Default for Variability {
    fn default() -> Self {
        Variability {
            sensitivity_profile: SensitivityProfile::None,
            sensitivity_daily_cv: 0.0,
            meal_absorption_cv: 0.0,
            insulin_absorption_cv: 0.0,
            carb_count_bias: 0.0,
            carb_count_sd: 0.0,
            missed_bolus_fraction: 0.0,
            late_bolus_fraction: 0.0,
            late_bolus_delay_min: DEFAULT_LATE_BOLUS_DELAY_MIN,
            therapy_follows_profile: true,
        }
    }
}

impl Variability {
    /// Is any part on (anything drawn or applied)?
    pub fn is_on(&self) -> bool {
        self.sensitivity_profile != SensitivityProfile::None
            || self.sensitivity_daily_cv > 0.0
            || self.meal_absorption_cv > 0.0
            || self.insulin_absorption_cv > 0.0
            || self.carb_count_bias != 0.0
            || self.carb_count_sd > 0.0
            || self.missed_bolus_fraction > 0.0
            || self.late_bolus_fraction > 0.0
    }
}

/// Visentin et al. 2015's classes: (breakfast, lunch, dinner) high (true) or low, and each
/// class's probability among their 20 subjects. Class 1 (all high) has no pattern.
pub(crate) const VISENTIN_CLASSES: [([bool; 3], f64); 7] = [
    ([true, true, true], 0.10),
    ([true, true, false], 0.05),
    ([true, false, true], 0.05),
    ([true, false, false], 0.10),
    ([false, true, true], 0.20),
    ([false, true, false], 0.20),
    ([false, false, true], 0.30),
];

/// A low level, relative to the high: mean and SD (Visentin et al. 2015, "40% +- 23%"), and
/// the range a draw is kept in (redrawn outside it): a low level is below 60% of the high by
/// their definition, and we keep it above 10%.
pub(crate) const LOW_LEVEL: (f64, f64) = (0.40, 0.23);
pub(crate) const LOW_LEVEL_RANGE: (f64, f64) = (0.10, 0.60);

/// Where each level starts, minute of the day: breakfast's at 04:00, lunch's at 11:00,
/// dinner's at 17:00 (Visentin et al. 2015); each change is a linear ramp over the next hour.
pub(crate) const SEGMENT_START_MIN: [u32; 3] = [240, 660, 1020];
pub(crate) const RAMP_MIN: u32 = 60;

/// One patient's levels (breakfast, lunch, dinner), scaled so that the day's mean factor
/// is 1: the cohort's therapy (basal, ICR) was set for the patient's average sensitivity,
/// and the profile moves sensitivity around that average, not the average itself.
pub(crate) fn visentin_levels(rng: &mut Rng) -> [f64; 3] {
    let u = rng.uniform();
    let mut cumulative = 0.0;
    let mut class = VISENTIN_CLASSES[VISENTIN_CLASSES.len() - 1].0;
    for (pattern, p) in VISENTIN_CLASSES {
        cumulative += p;
        if u < cumulative {
            class = pattern;
            break;
        }
    }
    let mut levels = [1.0; 3];
    for (level, high) in levels.iter_mut().zip(class) {
        if !high {
            *level = loop {
                let x = rng.normal_with(LOW_LEVEL.0, LOW_LEVEL.1);
                if (LOW_LEVEL_RANGE.0..LOW_LEVEL_RANGE.1).contains(&x) {
                    break x;
                }
            };
        }
    }
    let mean = daily_mean(levels);
    levels.map(|l| l / mean)
}

/// The profile's factor at a minute of the day, from its levels.
pub(crate) fn profile_factor(levels: [f64; 3], minute_of_day: u32) -> f64 {
    // The segment in force and the one before it.
    let i = segment(minute_of_day);
    let start = SEGMENT_START_MIN[i];
    let since = (minute_of_day + MIN_PER_DAY - start) % MIN_PER_DAY;
    let (from, to) = (levels[(i + 2) % 3], levels[i]);
    if since < RAMP_MIN {
        from + (to - from) * f64::from(since) / f64::from(RAMP_MIN)
    } else {
        to
    }
}

/// The level of the segment in force at a minute of the day (no ramp): what a pump's
/// time-of-day settings hold.
pub(crate) fn segment_level(levels: [f64; 3], minute_of_day: u32) -> f64 {
    levels[segment(minute_of_day)]
}

/// The segment (breakfast 0, lunch 1, dinner 2) in force at a minute of the day; before
/// 04:00, the previous day's dinner.
fn segment(minute_of_day: u32) -> usize {
    SEGMENT_START_MIN
        .iter()
        .rposition(|&s| minute_of_day >= s)
        .unwrap_or(2)
}

/// The mean over the day of [`profile_factor`] at the 5-minute periods' starts.
fn daily_mean(levels: [f64; 3]) -> f64 {
    let periods = MIN_PER_DAY / CONTROL_PERIOD_MIN;
    (0..periods)
        .map(|k| profile_factor(levels, k * CONTROL_PERIOD_MIN))
        .sum::<f64>()
        / f64::from(periods)
}

/// A log-normal factor of mean 1 and coefficient of variation `cv`, within
/// [`FACTOR_BOUNDS`].
pub(crate) fn lognormal_factor(rng: &mut Rng, cv: f64) -> f64 {
    let sigma = (1.0 + cv * cv).ln().sqrt();
    (sigma * rng.normal() - sigma * sigma / 2.0)
        .exp()
        .clamp(FACTOR_BOUNDS.0, FACTOR_BOUNDS.1)
}

/// One factor per day of a run of `horizon_min` (the day-to-day sensitivity of
/// `[variability]` and of the `insulin_sensitivity_daily` hazard; the day-to-day absorption
/// of `meal_absorption_daily`).
pub(crate) fn daily_factors(cv: f64, seed: u64, stream: Stream, horizon_min: u32) -> Vec<f64> {
    let mut rng = Rng::stream(seed, stream);
    (0..horizon_min.div_ceil(MIN_PER_DAY))
        .map(|_| lognormal_factor(&mut rng, cv))
        .collect()
}

/// The sub-stream of each part.
#[derive(Clone, Copy)]
enum Part {
    Profile = 1,
    Daily = 2,
    Meals = 3,
    Insulin = 4,
    Counting = 5,
    Missed = 6,
    Late = 7,
}

fn part_rng(patient_seed: u64, part: Part) -> Rng {
    Rng::stream(mix(patient_seed, part as u64), Stream::Variability)
}

/// One patient's free-living variability through a run.
pub(crate) struct PatientVariability {
    settings: Variability,
    /// The intraday profile's levels (None: no profile).
    levels: Option<[f64; 3]>,
    /// Each day's sensitivity factor (empty: none).
    daily: Vec<f64>,
    meals: Rng,
    insulin: Rng,
    /// The absorption factor of the last meal eaten (1 before the first).
    meal_factor: f64,
}

impl PatientVariability {
    pub fn new(settings: Variability, patient_seed: u64, horizon_min: u32) -> Self {
        let levels = match settings.sensitivity_profile {
            SensitivityProfile::None => None,
            SensitivityProfile::Visentin2015 => {
                Some(visentin_levels(&mut part_rng(patient_seed, Part::Profile)))
            }
        };
        let daily = if settings.sensitivity_daily_cv > 0.0 {
            let seed = mix(patient_seed, Part::Daily as u64);
            daily_factors(
                settings.sensitivity_daily_cv,
                seed,
                Stream::Variability,
                horizon_min,
            )
        } else {
            Vec::new()
        };
        PatientVariability {
            settings,
            levels,
            daily,
            meals: part_rng(patient_seed, Part::Meals),
            insulin: part_rng(patient_seed, Part::Insulin),
            meal_factor: 1.0,
        }
    }

    pub fn is_on(&self) -> bool {
        self.settings.is_on()
    }

    /// The sensitivity factor at `now` (None: no sensitivity part on).
    pub fn sensitivity(&self, now: u32) -> Option<f64> {
        let profile = self.levels.map(|l| profile_factor(l, now % MIN_PER_DAY));
        let day = self.daily.get((now / MIN_PER_DAY) as usize).copied();
        match (profile, day) {
            (None, None) => None,
            (p, d) => Some(p.unwrap_or(1.0) * d.unwrap_or(1.0)),
        }
    }

    /// The therapy the pump holds at `now` when its time-of-day settings follow the profile
    /// (None: they do not, or there is no profile). A segment `level` times as sensitive as
    /// the day's mean gets basal / level, and ICR and CF x level: the same meal and the same
    /// excess take 1 / level of the insulin.
    pub fn programmed(&self, therapy: &Therapy, now: u32) -> Option<Therapy> {
        if !self.settings.therapy_follows_profile {
            return None;
        }
        let level = segment_level(self.levels?, now % MIN_PER_DAY);
        Some(Therapy {
            tdir_u_per_day: therapy.tdir_u_per_day,
            basal_u_per_h: therapy.basal_u_per_h / level,
            icr_g_per_u: therapy.icr_g_per_u * level,
            cf_mg_dl_per_u: therapy.cf_mg_dl_per_u * level,
        })
    }

    /// The meal-absorption factor from now on, given that a meal is eaten now (`eats`): each
    /// meal draws its own, which holds until the next meal (None: the part is off). The gut
    /// has one rate, so a meal still being absorbed takes the new meal's rate.
    pub fn meal_absorption(&mut self, eats: bool) -> Option<f64> {
        let cv = self.settings.meal_absorption_cv;
        if cv <= 0.0 {
            return None;
        }
        if eats {
            self.meal_factor = lognormal_factor(&mut self.meals, cv);
        }
        Some(self.meal_factor)
    }

    /// The insulin that reaches the body of `delivered_u` given in one period: each dose its
    /// own factor (a dose of 0 draws none).
    pub fn insulin(&mut self, delivered_u: f64) -> f64 {
        let cv = self.settings.insulin_absorption_cv;
        if cv <= 0.0 || delivered_u <= 0.0 {
            return delivered_u;
        }
        delivered_u * lognormal_factor(&mut self.insulin, cv)
    }

    /// The announcements as the user makes them: each announced meal's count is the truth x
    /// (1 + e), e normal with the bias and SD (the count at least [`MIN_COUNT_FRACTION`] of
    /// the truth); a fraction of them is never made (a missed bolus), and a fraction of the
    /// rest is made [`Variability::late_bolus_delay_min`] late. Each part draws from its own
    /// sub-stream, once per announcement whatever the others do.
    pub fn counted(
        settings: &Variability,
        patient_seed: u64,
        list: Vec<(u32, Announcement)>,
    ) -> Vec<(u32, Announcement)> {
        let (bias, sd) = (settings.carb_count_bias, settings.carb_count_sd);
        let (missed, late) = (settings.missed_bolus_fraction, settings.late_bolus_fraction);
        if bias == 0.0 && sd == 0.0 && missed == 0.0 && late == 0.0 {
            return list;
        }
        let mut counting = part_rng(patient_seed, Part::Counting);
        let mut missing = part_rng(patient_seed, Part::Missed);
        let mut lateness = part_rng(patient_seed, Part::Late);
        let mut out: Vec<(u32, Announcement)> = list
            .into_iter()
            .filter_map(|(t, mut a)| {
                let e = bias + sd * counting.normal();
                let forgotten = missing.uniform() < missed;
                let is_late = lateness.uniform() < late;
                if forgotten {
                    return None;
                }
                if bias != 0.0 || sd > 0.0 {
                    a.carbs_g *= (1.0 + e).max(MIN_COUNT_FRACTION);
                }
                let when = if is_late {
                    t + settings.late_bolus_delay_min
                } else {
                    t
                };
                Some((when, a))
            })
            .collect();
        out.sort_by_key(|(t, _)| *t);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_visentin_classes_are_a_distribution_and_each_is_drawn_at_its_rate() {
        let total: f64 = VISENTIN_CLASSES.iter().map(|c| c.1).sum();
        assert!((total - 1.0).abs() < 1e-12);
        // Class by its low segments: count how often each pattern comes out.
        let mut rng = Rng::from_seed(3);
        let n = 20_000;
        let mut counts = [0usize; 7];
        for _ in 0..n {
            let l = visentin_levels(&mut rng);
            let top = l.iter().copied().fold(0.0, f64::max);
            let pattern = l.map(|x| x > 0.999 * top);
            let i = VISENTIN_CLASSES
                .iter()
                .position(|c| c.0 == pattern)
                .expect("a class");
            counts[i] += 1;
        }
        for (i, (_, p)) in VISENTIN_CLASSES.iter().enumerate() {
            let f = counts[i] as f64 / n as f64;
            // Binomial SD at most 0.0033 for n = 20000: 4 SD.
            assert!((f - p).abs() < 0.014, "class {} at {f}, not {p}", i + 1);
        }
    }

    #[test]
    fn a_profile_steps_at_its_hours_ramps_over_one_and_averages_one() {
        let levels = [0.5, 1.0, 0.8];
        assert_eq!(profile_factor(levels, 0), 0.8);
        assert_eq!(profile_factor(levels, 239), 0.8);
        assert_eq!(profile_factor(levels, 240), 0.8);
        assert!((profile_factor(levels, 270) - 0.65).abs() < 1e-12);
        assert_eq!(profile_factor(levels, 300), 0.5);
        assert_eq!(profile_factor(levels, 659), 0.5);
        assert!((profile_factor(levels, 690) - 0.75).abs() < 1e-12);
        assert_eq!(profile_factor(levels, 800), 1.0);
        assert!((profile_factor(levels, 1050) - 0.9).abs() < 1e-12);
        assert_eq!(profile_factor(levels, 1439), 0.8);
        // Drawn levels: day mean 1, low levels below 60% of the high.
        let mut rng = Rng::from_seed(9);
        for _ in 0..200 {
            let l = visentin_levels(&mut rng);
            assert!((daily_mean(l) - 1.0).abs() < 1e-12);
            let top = l.iter().copied().fold(0.0, f64::max);
            for x in l {
                assert!(x > 0.999 * top || x < 0.6 * top, "{l:?}");
            }
        }
    }

    #[test]
    fn lognormal_factors_have_mean_one_and_their_cv() {
        let mut rng = Rng::from_seed(11);
        let n = 100_000;
        let xs: Vec<f64> = (0..n).map(|_| lognormal_factor(&mut rng, 0.2)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!((mean - 1.0).abs() < 0.005, "{mean}");
        assert!((sd / mean - 0.2).abs() < 0.005, "{}", sd / mean);
        assert!(xs.iter().all(|x| (0.5..=2.0).contains(x)));
    }

    #[test]
    fn counts_are_the_truth_times_one_plus_a_normal_error() {
        let v = Variability {
            carb_count_bias: -0.1,
            carb_count_sd: 0.24,
            ..Variability::default()
        };
        let meals: Vec<(u32, Announcement)> = (0..20_000)
            .map(|i| {
                (
                    i * 5,
                    Announcement {
                        meal_time_min: i * 5,
                        carbs_g: 50.0,
                    },
                )
            })
            .collect();
        let counted = PatientVariability::counted(&v, 4, meals.clone());
        let e: Vec<f64> = counted
            .iter()
            .map(|(_, a)| a.carbs_g / 50.0 - 1.0)
            .collect();
        let mean = e.iter().sum::<f64>() / e.len() as f64;
        let sd = (e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / e.len() as f64).sqrt();
        assert!((mean + 0.1).abs() < 0.01, "{mean}");
        assert!((sd - 0.24).abs() < 0.01, "{sd}");
        assert!(
            counted
                .iter()
                .all(|(_, a)| a.carbs_g >= 50.0 * MIN_COUNT_FRACTION)
        );
        // Off: the list untouched.
        assert_eq!(
            PatientVariability::counted(&Variability::default(), 4, meals.clone()),
            meals
        );
    }

    #[test]
    fn missed_and_late_boluses_come_at_their_rates_and_leave_the_counts_alone() {
        // Meals an hour apart, so a 90-minute delay reorders announcements.
        let meals: Vec<(u32, Announcement)> = (0..20_000)
            .map(|i| {
                let t = i * 60;
                (
                    t,
                    Announcement {
                        meal_time_min: t,
                        carbs_g: 40.0 + f64::from(i % 7),
                    },
                )
            })
            .collect();
        let counting = Variability {
            carb_count_bias: -0.1,
            carb_count_sd: 0.24,
            ..Variability::default()
        };
        let behaving = Variability {
            missed_bolus_fraction: 0.1,
            late_bolus_fraction: 0.2,
            late_bolus_delay_min: 90,
            ..counting
        };
        let counted = PatientVariability::counted(&counting, 4, meals.clone());
        let made = PatientVariability::counted(&behaving, 4, meals.clone());
        let kept = made.len() as f64 / meals.len() as f64;
        assert!((kept - 0.9).abs() < 0.01, "{kept}");
        let late: Vec<&(u32, Announcement)> =
            made.iter().filter(|(t, a)| *t != a.meal_time_min).collect();
        let late_fraction = late.len() as f64 / made.len() as f64;
        assert!((late_fraction - 0.2).abs() < 0.01, "{late_fraction}");
        assert!(late.iter().all(|(t, a)| *t == a.meal_time_min + 90));
        assert!(made.windows(2).all(|w| w[0].0 <= w[1].0), "in time order");
        // Each announcement made carries the count it has without the behaviour parts.
        for (_, a) in &made {
            let same = &counted[(a.meal_time_min / 60) as usize].1;
            assert_eq!(same.meal_time_min, a.meal_time_min);
            assert_eq!(same.carbs_g, a.carbs_g);
        }
    }

    #[test]
    fn each_meal_draws_its_factor_and_it_holds_until_the_next() {
        let v = Variability {
            meal_absorption_cv: 0.3,
            ..Variability::default()
        };
        let mut p = PatientVariability::new(v, 5, MIN_PER_DAY);
        assert_eq!(p.meal_absorption(false), Some(1.0));
        let first = p.meal_absorption(true).unwrap();
        assert_eq!(p.meal_absorption(false), Some(first));
        let second = p.meal_absorption(true).unwrap();
        assert_ne!(first, second);
        let off = PatientVariability::new(Variability::default(), 5, MIN_PER_DAY);
        assert!(!off.is_on() && off.sensitivity(100).is_none());
    }
}
