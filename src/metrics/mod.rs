//! Outcomes of one patient in one arm (the paper's Table 3 rows), one definition per column
//! (docs/model.md, "Outcomes"). Column names are an interface: users script against them.
//!
//! On CGM samples g_i on a 5-min grid, n valid samples (missing ones excluded from n):
//! - `pct_below_54`, `pct_below_70`: % of samples strictly below; `pct_70_180`: 70 <= g <= 180;
//!   `pct_above_180`, `pct_above_250`: strictly above. The ranges nest.
//! - `lbgi`, `hbgi`: Kovatchev risk, f(g) = 1.509 ((ln g)^1.084 - 5.381), r = 10 f^2;
//!   LBGI = mean of r over samples with f < 0 (0 elsewhere), HBGI likewise for f > 0. A plain
//!   per-sample mean: no clipping, no hourly averaging.
//! - `mean_mg_dl`, `sd_mg_dl` (n - 1), `cv_pct` = 100 SD / mean, `gmi_pct` = 3.31 + 0.02392 mean
//!   (Bergenstal et al. 2018).
//! - `low_events_per_day`: level-1 events, at least 15 consecutive minutes below 70 mg/dL,
//!   ended by at least 15 consecutive minutes at or above 70 (iglu's rule); a missing sample
//!   interrupts a run but neither starts nor ends an event. Per day of valid data (n x 5 min).
//! - `rescues_per_day`, `insulin_u_per_day` (delivered), `pramlintide_mcg_per_day`
//!   (delivered): per simulated day; empty for CGM files, which carry no doses.
//! - `controller_fallbacks_per_day`: control periods in which the algorithm failed (e.g. a QP
//!   that did not solve) and a safe action was delivered instead, per simulated day.
//! - `mdd_sensitivity`, `mdd_fp_per_day`, `mdd_u_per_day`, `mdd_delay_min`,
//!   `mdd_carb_error_g` (mean absolute error of the carbohydrate estimate over true
//!   positives), `mdd_carb_rel_rmse` (relative RMS error of the estimate over every
//!   detection, a false one counting 100%): the meal detector's score ([`mdd`]); empty when
//!   the arm has no detector.

pub mod cgm_file;
pub mod columns;
pub mod mdd;

pub use columns::{COLUMNS, TIR};

use crate::closed_loop::LoopResult;
use crate::units::{CONTROL_PERIOD_MIN, MIN_PER_DAY};

/// The first columns, computed from glucose alone (what a CGM record has).
pub const GLUCOSE_COLUMNS: usize = 12;

/// Minutes below 70 (and then at or above 70) that start (end) a level-1 low event.
pub(crate) const LOW_EVENT_MIN: f64 = 15.0;

/// One row of outcomes; `None` where a column does not apply (doses of a CGM file) or
/// cannot be computed (no valid sample).
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    pub values: [Option<f64>; COLUMNS.len()],
}

impl Outcome {
    pub fn get(&self, column: &str) -> Option<f64> {
        COLUMNS
            .iter()
            .position(|c| *c == column)
            .and_then(|i| self.values[i])
    }

    /// Sets the column named `column`, one of [`COLUMNS`] (a name that is not one is a defect
    /// of trial: every caller names a column of this file).
    fn set(&mut self, column: &str, value: Option<f64>) {
        let i = COLUMNS
            .iter()
            .position(|c| *c == column)
            .unwrap_or_else(|| panic!("`{column}` is not an outcome column"));
        self.values[i] = value;
    }
}

/// Kovatchev's symmetrised glucose scale; 0 at 112.5 mg/dL.
pub(crate) fn risk_f(g_mg_dl: f64) -> f64 {
    1.509 * (g_mg_dl.ln().powf(1.084) - 5.381)
}

/// Glucose columns (the first 12) from CGM samples `sample_min` apart; `None` = missing.
pub(crate) fn glucose_columns(
    samples: &[Option<f64>],
    sample_min: f64,
) -> [Option<f64>; GLUCOSE_COLUMNS] {
    let valid: Vec<f64> = samples.iter().flatten().copied().collect();
    let n = valid.len();
    if n == 0 {
        return [None; GLUCOSE_COLUMNS];
    }
    let nf = n as f64;
    let pct =
        |pred: &dyn Fn(f64) -> bool| 100.0 * valid.iter().filter(|&&g| pred(g)).count() as f64 / nf;
    let (mut lbgi, mut hbgi) = (0.0, 0.0);
    for &g in &valid {
        let f = risk_f(g);
        let r = 10.0 * f * f;
        if f < 0.0 {
            lbgi += r;
        } else if f > 0.0 {
            hbgi += r;
        }
    }
    let mean = crate::stats::mean(&valid);
    let sd = crate::stats::sd(&valid);
    let days = nf * sample_min / f64::from(MIN_PER_DAY);
    let events = low_events(samples, sample_min);
    let opt = |v: f64| v.is_finite().then_some(v);
    [
        Some(pct(&|g| g < 54.0)),
        Some(pct(&|g| g < 70.0)),
        Some(pct(&|g| (70.0..=180.0).contains(&g))),
        Some(pct(&|g| g > 180.0)),
        Some(pct(&|g| g > 250.0)),
        Some(lbgi / nf),
        Some(hbgi / nf),
        Some(mean),
        opt(sd),
        opt(100.0 * sd / mean),
        Some(3.31 + 0.02392 * mean),
        Some(f64::from(events) / days),
    ]
}

/// Number of level-1 low events (see the module documentation).
pub(crate) fn low_events(samples: &[Option<f64>], sample_min: f64) -> u32 {
    let needed = (LOW_EVENT_MIN / sample_min).ceil().max(1.0) as u32;
    let (mut in_event, mut below, mut above, mut events) = (false, 0u32, 0u32, 0u32);
    for s in samples {
        match *s {
            None => {
                below = 0;
                above = 0;
            }
            Some(g) if g < 70.0 => {
                below += 1;
                above = 0;
                if !in_event && below >= needed {
                    in_event = true;
                    events += 1;
                }
            }
            Some(_) => {
                above += 1;
                below = 0;
                if in_event && above >= needed {
                    in_event = false;
                }
            }
        }
    }
    events
}

/// Outcomes of a simulated patient who ate `meals`, the glucose rows on `signal`.
pub(crate) fn from_loop(
    result: &LoopResult,
    meals: &[crate::meals::MealEvent],
    signal: crate::closed_loop::OutcomeSignal,
) -> Outcome {
    let glucose = match signal {
        crate::closed_loop::OutcomeSignal::Cgm => &result.trace.cgm_mg_dl,
        crate::closed_loop::OutcomeSignal::Plasma => &result.trace.plasma_glucose_mg_dl,
    };
    // A missing reading (a sensor dropout, docs/hazards.md) is a missing sample.
    let samples: Vec<Option<f64>> = glucose
        .iter()
        .map(|&g| g.is_finite().then_some(g))
        .collect();
    let glucose = glucose_columns(&samples, f64::from(CONTROL_PERIOD_MIN));
    let days = f64::from(result.days);
    let mut o = Outcome {
        values: [None; COLUMNS.len()],
    };
    o.values[..GLUCOSE_COLUMNS].copy_from_slice(&glucose);
    let per_day = |n: f64| Some(n / days);
    o.set("rescues_per_day", per_day(f64::from(result.rescues)));
    o.set(
        "insulin_u_per_day",
        per_day(result.trace.insulin_u.iter().sum()),
    );
    o.set(
        "pramlintide_mcg_per_day",
        per_day(result.trace.pramlintide_mcg.iter().sum()),
    );
    o.set(
        "controller_fallbacks_per_day",
        per_day(f64::from(result.fallbacks)),
    );
    if let Some(detections) = &result.detections {
        let s = mdd::score(detections, meals, result.days);
        o.set("mdd_sensitivity", s.sensitivity);
        o.set("mdd_fp_per_day", Some(s.fp_per_day));
        o.set("mdd_u_per_day", Some(s.u_per_day));
        o.set("mdd_delay_min", s.mean_delay_min);
        o.set("mdd_carb_error_g", s.carb_mae_g);
        o.set("mdd_carb_rel_rmse", s.carb_rel_rmse);
    }
    o
}

/// Outcomes of a CGM record alone (the dose columns are empty).
pub fn from_cgm(samples: &[Option<f64>], sample_min: f64) -> Outcome {
    let mut values = [None; COLUMNS.len()];
    values[..GLUCOSE_COLUMNS].copy_from_slice(&glucose_columns(samples, sample_min));
    Outcome { values }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn col(o: &[Option<f64>; 12], name: &str) -> f64 {
        o[COLUMNS.iter().position(|c| *c == name).unwrap()].unwrap()
    }

    #[test]
    fn risk_is_zero_near_112_5() {
        assert!(risk_f(112.5).abs() < 0.01);
        assert!(risk_f(60.0) < 0.0 && risk_f(250.0) > 0.0);
    }

    #[test]
    fn ranges_are_strict_and_inclusive_as_documented() {
        let s: Vec<Option<f64>> = [53.9, 54.0, 69.9, 70.0, 180.0, 180.1, 250.0, 250.1]
            .iter()
            .map(|&g| Some(g))
            .collect();
        let o = glucose_columns(&s, 5.0);
        assert_eq!(col(&o, "pct_below_54"), 12.5);
        assert_eq!(col(&o, "pct_below_70"), 37.5);
        assert_eq!(col(&o, "pct_70_180"), 25.0);
        assert_eq!(col(&o, "pct_above_180"), 37.5);
        assert_eq!(col(&o, "pct_above_250"), 12.5);
    }

    #[test]
    fn low_events_need_15_minutes_below_and_15_above_to_end() {
        let run = |gs: &[f64]| low_events(&gs.iter().map(|&g| Some(g)).collect::<Vec<_>>(), 5.0);
        assert_eq!(run(&[100.0, 60.0, 60.0, 100.0]), 0); // 10 min
        assert_eq!(run(&[100.0, 60.0, 60.0, 60.0, 100.0]), 1);
        // A 10-min recovery does not end the event.
        assert_eq!(run(&[60.0, 60.0, 60.0, 80.0, 80.0, 60.0, 60.0, 60.0]), 1);
        assert_eq!(
            run(&[60.0, 60.0, 60.0, 80.0, 80.0, 80.0, 60.0, 60.0, 60.0]),
            2
        );
        // A gap interrupts the run below.
        let gap = [Some(60.0), Some(60.0), None, Some(60.0), Some(100.0)];
        assert_eq!(low_events(&gap, 5.0), 0);
    }

    #[test]
    fn missing_samples_are_excluded_from_n() {
        let s = [Some(100.0), None, Some(200.0), None];
        let o = glucose_columns(&s, 5.0);
        assert_eq!(col(&o, "mean_mg_dl"), 150.0);
        assert_eq!(col(&o, "pct_70_180"), 50.0);
        assert_eq!(glucose_columns(&[None, None], 5.0), [None; 12]);
    }
}
