//! `trial twin record RUN --arm A --patient P`: a simulated patient's trace as a record in
//! the plain layout (docs/twin.md, "Checked against a truth"), so that a twin can be fitted
//! to a virtual patient whose truth is known, of any model. Each 5-minute period is a row at
//! the period's start (from 2025-01-06 00:00, the run's minute 0): the CGM, the
//! carbohydrate eaten (meals and rescues), and the insulin split into the patient's basal
//! rate (its cohort therapy) and a bolus of the rest; a period that delivered less than the
//! basal (a suspension) sets the rate to what it delivered, and the next period restores it.

use crate::error::InputError;
use crate::run::trace_reader::{ArmTrace, TraceFile};
use crate::units::CONTROL_PERIOD_MIN;
use std::fmt::Write as _;
use std::path::Path;

/// The trace of (`arm`, `patient`) in the run `run`.
pub(crate) fn trace(run: &Path, arm: &str, patient: &str) -> Result<ArmTrace, InputError> {
    let file = TraceFile::open(run)?;
    let mut found = None;
    file.each(
        &["cgm_mg_dl", "insulin_u", "carbs_g"],
        &|a| a == arm,
        &mut |_, p, t| {
            if p == patient {
                found = Some(t);
            }
            Ok(())
        },
    )?;
    found.ok_or_else(|| {
        InputError::new(
            file.path(),
            "patient_id",
            format!("no trace of patient `{patient}` in arm `{arm}`"),
        )
    })
}

/// The record's CSV of `t` for a patient on `basal_u_per_h`.
pub(crate) fn record_csv(t: &ArmTrace, basal_u_per_h: f64) -> String {
    let period_h = f64::from(CONTROL_PERIOD_MIN) / 60.0;
    let basal_step = basal_u_per_h * period_h;
    let mut s = String::from("time,cgm_mg_dl,carbs_g,bolus_u,basal_u_per_h\n");
    let mut rate_in_force = f64::NAN;
    for k in 0..t.minutes.len() {
        let minute = t.minutes[k] as i64;
        let (day, min) = (minute.div_euclid(1440), minute.rem_euclid(1440));
        let (y, m, d) =
            crate::calendar::civil_from_days(crate::calendar::days_from_civil(2025, 1, 6) + day);
        let insulin = t.insulin[k];
        let (rate, bolus) = if insulin + 1e-12 >= basal_step {
            (basal_u_per_h, insulin - basal_step)
        } else {
            (insulin / period_h, 0.0)
        };
        let rate_cell = if rate == rate_in_force {
            String::new()
        } else {
            rate_in_force = rate;
            rate.to_string()
        };
        let positive = |v: f64| {
            if v > 1e-12 {
                v.to_string()
            } else {
                String::new()
            }
        };
        let _ = writeln!(
            s,
            "{y}-{m:02}-{d:02} {:02}:{:02},{},{},{},{rate_cell}",
            min / 60,
            min % 60,
            t.cgm[k],
            positive(t.carbs_g[k]),
            positive(bolus),
        );
    }
    s
}
