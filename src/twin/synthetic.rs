//! A record of a known twin: the truth a fit is checked against (docs/twin.md, "Checked
//! against a truth"). A day of three meals with boluses and an unbolused snack on a constant
//! basal, repeated, and the twin's CGM-site glucose every 5 minutes with normal sensor noise
//! of the twin's SD, rounded to whole mg/dL as CGMs report it.

use super::parameters::{Theta, twin_params};
use super::replay::{Inputs, replay};
use crate::plant::uva_padova::UvaPadovaParams;
use crate::units::CONTROL_PERIOD_MIN;
use std::fmt::Write as _;

/// The day's meals: (minutes after 06:00, carbohydrate g, bolus U per 10 g).
const MEALS: [(u32, f64, f64); 4] = [
    (90, 50.0, 0.8),
    (390, 70.0, 0.8),
    (600, 20.0, 0.0),
    (780, 80.0, 0.6),
];

/// The record's CSV (`time,cgm_mg_dl,carbs_g,bolus_u,basal_u_per_h`) for `days` days from
/// 2025-01-06 06:00 of the twin of `base` at `theta` (meals and boluses: [`MEALS`]).
pub(crate) fn record_csv(
    base: &UvaPadovaParams,
    weight_kg: f64,
    basal_u_per_h: f64,
    theta: Theta,
    days: u32,
    seed: u64,
) -> String {
    let bins = (days * 1440 / CONTROL_PERIOD_MIN) as usize;
    let mut carbs = vec![0.0; bins];
    let mut bolus = vec![0.0; bins];
    for day in 0..days {
        for (min, g, per_10g) in MEALS {
            let k = ((day * 1440 + min) / CONTROL_PERIOD_MIN) as usize;
            carbs[k] = g;
            bolus[k] = g / 10.0 * per_10g;
        }
    }
    let period_h = f64::from(CONTROL_PERIOD_MIN) / 60.0;
    let inputs = Inputs {
        carbs_g: carbs.clone(),
        insulin_u: bolus.iter().map(|b| b + basal_u_per_h * period_h).collect(),
        steady_basal_u_per_h: basal_u_per_h,
    };
    let p = twin_params(base, weight_kg, basal_u_per_h, theta).expect("a valid truth");
    let glucose = replay(&p, &inputs).expect("the truth simulates");
    let mut rng = crate::rng::Rng::from_seed(seed);
    let mut s = String::from("time,cgm_mg_dl,carbs_g,bolus_u,basal_u_per_h\n");
    for k in 0..bins {
        let minutes = 6 * 60 + k as i64 * i64::from(CONTROL_PERIOD_MIN);
        let (day, min) = (minutes.div_euclid(1440), minutes.rem_euclid(1440));
        let cgm = (glucose[k] + theta.cgm_sd_mg_dl * rng.normal())
            .round()
            .clamp(40.0, 400.0);
        let cell = |v: f64| {
            if v > 0.0 {
                v.to_string()
            } else {
                String::new()
            }
        };
        let _ = writeln!(
            s,
            "2025-01-{:02} {:02}:{:02},{cgm},{},{},{}",
            6 + day,
            min / 60,
            min % 60,
            cell(carbs[k]),
            cell(bolus[k]),
            if k == 0 {
                basal_u_per_h.to_string()
            } else {
                String::new()
            }
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The truth behind `tests/twin/synthetic_uva_day.csv`.
    pub(crate) const TRUTH: Theta = Theta {
        insulin_sensitivity_x: 1.3,
        absorption_x: 0.8,
        gastric_emptying_x: 1.25,
        basal_glucose_mg_dl: 125.0,
        start_glucose_mg_dl: 125.0,
        cgm_sd_mg_dl: 6.0,
    };

    pub(crate) fn adult_001() -> UvaPadovaParams {
        let cohort = crate::twin::population::shipped().unwrap();
        match &cohort
            .iter()
            .find(|p| p.id == "adult#001")
            .unwrap()
            .physiology
        {
            crate::cohort::Physiology::UvaPadova(p) => (**p).clone(),
            _ => unreachable!(),
        }
    }

    #[test]
    fn the_committed_synthetic_record_is_what_its_truth_gives() {
        let csv = record_csv(&adult_001(), 75.0, 1.0, TRUTH, 1, 40);
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/twin/synthetic_uva_day.csv"
        );
        if std::env::var_os("TRIAL_WRITE_FIXTURES").is_some() {
            std::fs::write(path, &csv).unwrap();
        }
        assert_eq!(std::fs::read_to_string(path).unwrap(), csv);
    }
}
