//! Scoring the meal detector (docs/model.md, "Outcomes"): a detection is a true positive when it
//! falls within 45 min after an eating event not yet matched (greedy in time, one detection
//! per meal, the earliest open meal first). Sensitivity = TP / eating events;
//! FP/day = (detections - TP) / days; MDD units/day = detector boluses per day; delay = mean
//! minutes from meal to its detection (true positives only); carbohydrate relative RMS error
//! = sqrt(mean over every detection of ((true - estimate) / estimate)^2), a false positive's
//! true carbohydrate being 0 (an error of 100%): the uncertainty of a detected meal's size as
//! the MPC's estimator sees it. Every logged eating event, meal or snack, counts.

use crate::closed_loop::meal_detector::Detection;
use crate::meals::MealEvent;

pub(crate) const MATCH_WINDOW_MIN: u32 = 45;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MddScore {
    pub sensitivity: Option<f64>,
    pub fp_per_day: f64,
    pub u_per_day: f64,
    pub mean_delay_min: Option<f64>,
    pub true_positives: usize,
    /// Mean absolute error of the carbohydrate estimate over true positives, g.
    pub carb_mae_g: Option<f64>,
    /// Relative RMS error of the carbohydrate estimate over all detections (false ones: 1).
    pub carb_rel_rmse: Option<f64>,
}

pub fn score(detections: &[Detection], meals: &[MealEvent], days: u32) -> MddScore {
    let mut matched = vec![false; meals.len()];
    let (mut tp, mut delay, mut carb_err) = (0usize, 0.0, 0.0);
    let mut rel_sq = 0.0;
    for d in detections {
        let hit = meals.iter().enumerate().find(|(i, m)| {
            !matched[*i] && m.minutes <= d.time_min && d.time_min <= m.minutes + MATCH_WINDOW_MIN
        });
        if let Some((i, m)) = hit {
            matched[i] = true;
            tp += 1;
            delay += f64::from(d.time_min - m.minutes);
            carb_err += (d.carbs_g - m.carbs_g).abs();
            rel_sq += ((m.carbs_g - d.carbs_g) / d.carbs_g).powi(2);
        } else {
            rel_sq += 1.0;
        }
    }
    let days = f64::from(days);
    MddScore {
        sensitivity: (!meals.is_empty()).then(|| tp as f64 / meals.len() as f64),
        fp_per_day: (detections.len() - tp) as f64 / days,
        u_per_day: detections.iter().map(|d| d.bolus_u).sum::<f64>() / days,
        mean_delay_min: (tp > 0).then(|| delay / tp as f64),
        true_positives: tp,
        carb_mae_g: (tp > 0).then(|| carb_err / tp as f64),
        carb_rel_rmse: (!detections.is_empty()).then(|| (rel_sq / detections.len() as f64).sqrt()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::meals::MealKind;

    fn meal(m: u32) -> MealEvent {
        MealEvent {
            minutes: m,
            carbs_g: 50.0,
            kind: MealKind::Meal,
        }
    }
    fn det(t: u32) -> Detection {
        Detection {
            time_min: t,
            carbs_g: 40.0,
            bolus_u: 2.0,
        }
    }

    #[test]
    fn greedy_matching_one_detection_per_meal() {
        let meals = [meal(100), meal(400)];
        // 120 matches 100; 130 is a second detection of the same meal (FP); 460 is too late.
        let s = score(&[det(120), det(130), det(460)], &meals, 1);
        assert_eq!(s.true_positives, 1);
        assert_eq!(s.sensitivity, Some(0.5));
        assert_eq!(s.fp_per_day, 2.0);
        assert_eq!(s.u_per_day, 6.0);
        assert_eq!(s.mean_delay_min, Some(20.0));
        assert_eq!(s.carb_mae_g, Some(10.0));
        // One true positive off by 10 g on an estimate of 40 g, two false ones.
        let rel = ((0.25f64.powi(2) + 2.0) / 3.0).sqrt();
        assert!((s.carb_rel_rmse.unwrap() - rel).abs() < 1e-12);
        // A detection before the meal is never a true positive.
        assert_eq!(score(&[det(99)], &meals, 1).true_positives, 0);
        // Exactly 45 min after still counts.
        assert_eq!(score(&[det(145)], &meals, 1).true_positives, 1);
    }
}
