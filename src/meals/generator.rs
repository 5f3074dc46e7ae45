//! A T1DEXI-like meal generator. T1DEXI itself (Riddell et al. 2023) is released only under a
//! data-use agreement, so the published limits are the target: 1-9 eating events a day and
//! 30-359 g of carbohydrate a day (5th-95th percentiles), events logged as MEAL or SNACK.
//!
//! Every distribution, with its rationale (times are minutes after midnight):
//!
//! | quantity | distribution | why |
//! |---|---|---|
//! | days simulated | uniform integer in [min_days, max_days] | the paper's scenarios last 3-12 days |
//! | habitual meal time (per patient) | breakfast N(465, 50^2) in [330, 630]; lunch N(750, 40^2) in [660, 870]; dinner N(1125, 50^2) in [990, 1290] | 07:45, 12:30, 18:45: usual adult meal clock, with person-to-person spread |
//! | daily meal time | habit + N(0, 30^2) | day-to-day variation of about half an hour |
//! | meal skipped | breakfast 0.30, lunch 0.20, dinner 0.10 | breakfast is the most often skipped meal; logged data also miss entries |
//! | meal carbs | lognormal, median 30 / 38 / 48 g, sigma 0.45, x patient and day factors, in [5, 200] g | log-normal sizes; dinner largest |
//! | patient size factor | lognormal, sigma 0.4 | people differ in how much they eat |
//! | day factor | lognormal, sigma 0.5 | light and heavy days (and, in logged data, days with missed entries) |
//! | snacks per day | Poisson(rate), rate per patient uniform in [0.3, 2.0] | 0-3 snacks on most days |
//! | snack time | uniform in [540, 1350] (09:00-22:30), at least 45 min from a meal (10 tries) | snacks fall between meals |
//! | snack carbs | lognormal, median 12 g, sigma 0.6, in [2, 60] g | small, very variable |
//! | events per day | at least 1 (a dinner is forced), at most 9 (smallest snacks dropped) | the published range |
//!
//! The medians and spreads were set so that the daily totals' 5th and 95th percentiles land
//! near the published 30 and 359 g (400 patients x 3-12 days: 35 g and 342 g, median 119 g);
//! a test checks them within 30%.

use super::{MealEvent, MealKind, MealSchedule};
use crate::rng::Rng;
use crate::units::MIN_PER_DAY;

/// Scenario settings for generated meals.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeneratorSettings {
    pub min_days: u32,
    pub max_days: u32,
}

struct MealSlot {
    habit_mean_min: f64,
    habit_sd_min: f64,
    habit_range: (f64, f64),
    skip_probability: f64,
    median_carbs_g: f64,
}

const SLOTS: [MealSlot; 3] = [
    // breakfast
    MealSlot {
        habit_mean_min: 465.0,
        habit_sd_min: 50.0,
        habit_range: (330.0, 630.0),
        skip_probability: 0.30,
        median_carbs_g: 30.0,
    },
    // lunch
    MealSlot {
        habit_mean_min: 750.0,
        habit_sd_min: 40.0,
        habit_range: (660.0, 870.0),
        skip_probability: 0.20,
        median_carbs_g: 38.0,
    },
    // dinner
    MealSlot {
        habit_mean_min: 1125.0,
        habit_sd_min: 50.0,
        habit_range: (990.0, 1290.0),
        skip_probability: 0.10,
        median_carbs_g: 48.0,
    },
];
const DAILY_TIME_SD_MIN: f64 = 30.0;
const MEAL_SIGMA: f64 = 0.45;
const MEAL_CARBS_RANGE_G: (f64, f64) = (5.0, 200.0);
const PATIENT_FACTOR_SIGMA: f64 = 0.4;
const DAY_FACTOR_SIGMA: f64 = 0.5;
const SNACK_RATE_RANGE: (f64, f64) = (0.3, 2.0);
const SNACK_WINDOW_MIN: (f64, f64) = (540.0, 1350.0);
const SNACK_MIN_GAP_MIN: f64 = 45.0;
const SNACK_MEDIAN_G: f64 = 12.0;
const SNACK_SIGMA: f64 = 0.6;
const SNACK_CARBS_RANGE_G: (f64, f64) = (2.0, 60.0);
const MAX_EVENTS_PER_DAY: usize = 9;

fn lognormal(rng: &mut Rng, median: f64, sigma: f64) -> f64 {
    median * (sigma * rng.normal()).exp()
}

/// One patient's schedule from that patient's meal stream.
pub fn generate(settings: GeneratorSettings, rng: &mut Rng) -> MealSchedule {
    let days = rng.integer_in(settings.min_days, settings.max_days);
    let habits: Vec<f64> = SLOTS
        .iter()
        .map(|s| {
            rng.normal_with(s.habit_mean_min, s.habit_sd_min)
                .clamp(s.habit_range.0, s.habit_range.1)
        })
        .collect();
    let patient_factor = lognormal(rng, 1.0, PATIENT_FACTOR_SIGMA);
    let snack_rate = rng.uniform_in(SNACK_RATE_RANGE.0, SNACK_RATE_RANGE.1);

    let mut events = Vec::new();
    for day in 0..days {
        let day_factor = lognormal(rng, 1.0, DAY_FACTOR_SIGMA);
        let mut today: Vec<(f64, f64, MealKind)> = Vec::new();
        for (slot, habit) in SLOTS.iter().zip(&habits) {
            // Draw every random number whether or not the meal is skipped, so that one
            // setting's change does not shift the rest of the stream.
            let skipped = rng.bernoulli(slot.skip_probability);
            let time = (habit + rng.normal_with(0.0, DAILY_TIME_SD_MIN)).clamp(0.0, 1439.0);
            let carbs =
                (lognormal(rng, slot.median_carbs_g, MEAL_SIGMA) * patient_factor * day_factor)
                    .clamp(MEAL_CARBS_RANGE_G.0, MEAL_CARBS_RANGE_G.1);
            if !skipped {
                today.push((time, carbs, MealKind::Meal));
            }
        }
        if today.is_empty() {
            // At least one eating event a day: keep dinner at its habitual time.
            let carbs = (SLOTS[2].median_carbs_g * patient_factor * day_factor)
                .clamp(MEAL_CARBS_RANGE_G.0, MEAL_CARBS_RANGE_G.1);
            today.push((habits[2], carbs, MealKind::Meal));
        }
        let n_snacks = rng.poisson(snack_rate);
        for _ in 0..n_snacks {
            let mut time = rng.uniform_in(SNACK_WINDOW_MIN.0, SNACK_WINDOW_MIN.1);
            for _ in 0..10 {
                let clear = today
                    .iter()
                    .all(|(t, _, _)| (t - time).abs() >= SNACK_MIN_GAP_MIN);
                if clear {
                    break;
                }
                time = rng.uniform_in(SNACK_WINDOW_MIN.0, SNACK_WINDOW_MIN.1);
            }
            let carbs = lognormal(rng, SNACK_MEDIAN_G, SNACK_SIGMA)
                .clamp(SNACK_CARBS_RANGE_G.0, SNACK_CARBS_RANGE_G.1);
            today.push((time, carbs, MealKind::Snack));
        }
        while today.len() > MAX_EVENTS_PER_DAY {
            let smallest = today
                .iter()
                .enumerate()
                .filter(|(_, e)| e.2 == MealKind::Snack)
                .min_by(|a, b| a.1.1.total_cmp(&b.1.1))
                .map(|(i, _)| i)
                .expect("more than 9 events means at least 6 snacks");
            today.remove(smallest);
        }
        for (time, carbs, kind) in today {
            events.push(MealEvent {
                minutes: day * MIN_PER_DAY + time.round() as u32,
                // Whole grams, as logged.
                carbs_g: carbs.round().max(1.0),
                kind,
            });
        }
    }
    events.sort_by(|a, b| a.minutes.cmp(&b.minutes).then(a.kind.cmp(&b.kind)));
    MealSchedule { days, events }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::stats::quantile_sorted as percentile;

    fn many_days() -> (Vec<f64>, Vec<usize>) {
        let settings = GeneratorSettings {
            min_days: 3,
            max_days: 12,
        };
        let (mut totals, mut counts) = (Vec::new(), Vec::new());
        for patient in 0..400 {
            let mut rng = Rng::from_seed(1000 + patient);
            let s = generate(settings, &mut rng);
            assert!((3..=12).contains(&s.days));
            for day in 0..s.days {
                let todays: Vec<&MealEvent> = s
                    .events
                    .iter()
                    .filter(|e| e.minutes / MIN_PER_DAY == day)
                    .collect();
                counts.push(todays.len());
                totals.push(todays.iter().map(|e| e.carbs_g).sum());
            }
        }
        totals.sort_by(f64::total_cmp);
        (totals, counts)
    }

    #[test]
    fn daily_totals_match_published_t1dexi_percentiles() {
        let (totals, counts) = many_days();
        let p5 = percentile(&totals, 0.05);
        let p95 = percentile(&totals, 0.95);
        eprintln!(
            "daily carbs: p5 {p5:.0} g, median {:.0} g, p95 {p95:.0} g",
            percentile(&totals, 0.5)
        );
        // Published: 30 and 359 g/day. Allow +-30% for a generator built from a summary.
        assert!((21.0..=39.0).contains(&p5), "5th percentile {p5}");
        assert!((251.0..=467.0).contains(&p95), "95th percentile {p95}");
        assert!(counts.iter().all(|c| (1..=9).contains(c)));
    }

    #[test]
    fn events_are_sorted_and_inside_the_schedule() {
        let mut rng = Rng::from_seed(5);
        let s = generate(
            GeneratorSettings {
                min_days: 4,
                max_days: 4,
            },
            &mut rng,
        );
        assert_eq!(s.days, 4);
        assert!(s.events.windows(2).all(|w| w[0].minutes <= w[1].minutes));
        assert!(
            s.events
                .iter()
                .all(|e| e.minutes < s.duration_min() && e.carbs_g >= 1.0)
        );
    }
}
