//! Results checked against the ranges physics allows (docs/outputs.md, "Plausibility").
//!
//! Two checks, of different weight:
//! - an outcome row outside what the quantity can be (a percentage outside [0, 100], a
//!   negative mean glucose, a non-finite value) cannot have been computed by trial: a part
//!   file holding one was edited or damaged, however its checksum reads, and is refused by
//!   `trial merge` and recomputed by `--resume` ([`check_outcome`]);
//! - plasma glucose outside [`PHYSIOLOGICAL_MG_DL`] can be computed (a scenario that drives
//!   the plant far from anything it was identified on), but is no person's glucose: the run
//!   says so in summary.md and run.json, as a warning, and still writes its tables
//!   ([`glucose_warning`]).

use crate::metrics::{COLUMNS, Outcome};
use crate::patient_result::PatientResult;

/// The plasma glucose range the models speak for, mg/dL. Below 10 mg/dL the brain has no
/// fuel left; above 1000 mg/dL a person is in a hyperosmolar emergency (such values are
/// reported only from intensive care). The plants were identified on data between about 40
/// and 400 mg/dL, so a simulated value outside [10, 1000] is the model extrapolating, not
/// evidence about a person.
pub(crate) const PHYSIOLOGICAL_MG_DL: (f64, f64) = (10.0, 1000.0);

/// Columns that are a share of time, %.
fn is_percentage(column: &str) -> bool {
    column.starts_with("pct_")
}

/// Columns that cannot be negative (glucose, its spread and risk indices, counts, doses).
fn is_non_negative(column: &str) -> bool {
    !matches!(column, "mdd_carb_error_g" | "mdd_delay_min")
}

/// Why an outcome row cannot have been computed, or `Ok`.
pub(crate) fn check_outcome(outcome: &Outcome) -> Result<(), String> {
    for (column, value) in COLUMNS.iter().zip(outcome.values) {
        let Some(v) = value else { continue };
        let bad = if !v.is_finite() {
            Some("is not a finite number")
        } else if is_percentage(column) && !(0.0..=100.0).contains(&v) {
            Some("is a percentage outside [0, 100]")
        } else if is_non_negative(column) && v < 0.0 {
            Some("is negative")
        } else if *column == "mean_mg_dl" && v == 0.0 {
            Some("is a mean glucose of 0")
        } else {
            None
        };
        if let Some(why) = bad {
            return Err(format!(
                "outcome {column} = {} {why}",
                crate::error::number(v)
            ));
        }
    }
    Ok(())
}

/// Why a result (read back from a part file) cannot have been computed by trial, or `Ok`:
/// its outcome ([`check_outcome`]) and what its columns and trace must agree on (the time
/// in the three main ranges adds to 100 %, a narrower range holds no more time than the
/// wider one it lies in, one trace step per control period, the recorded plasma range is
/// the trace's).
pub(crate) fn check_result(r: &PatientResult) -> Result<(), String> {
    if r.days == 0 {
        return Err("days = 0: every simulation lasts a day or more".into());
    }
    if let Some(o) = &r.outcome {
        check_outcome(o)?;
        let get = |c: &str| o.get(c);
        if r.status == crate::patient_result::Status::Ok
            && get(crate::metrics::columns::TIR).is_none()
        {
            return Err("an ok result without its time in range".into());
        }
        if let (Some(low), Some(mid), Some(high)) = (
            get(crate::metrics::columns::BELOW_70),
            get(crate::metrics::columns::TIR),
            get(crate::metrics::columns::ABOVE_180),
        ) && (low + mid + high - 100.0).abs() > 1e-6
        {
            return Err(format!(
                "the times below 70, in 70-180 and above 180 mg/dL add to {} %, not 100",
                crate::error::number(low + mid + high)
            ));
        }
        for (narrow, wide) in [
            ("pct_below_54", "pct_below_70"),
            ("pct_above_250", "pct_above_180"),
        ] {
            if let (Some(n), Some(w)) = (get(narrow), get(wide))
                && n > w + 1e-9
            {
                return Err(format!("{narrow} = {} exceeds {wide} = {}", n, w));
            }
        }
    }
    if let Some((lo, hi)) = r.plasma_range_mg_dl
        && !(lo.is_finite() && hi.is_finite() && lo <= hi)
    {
        return Err(format!(
            "the plasma range [{}, {}] mg/dL is no range",
            crate::error::number(lo),
            crate::error::number(hi)
        ));
    }
    if let Some(t) = &r.trace {
        let steps = u64::from(r.days) * u64::from(crate::units::MIN_PER_DAY)
            / u64::from(crate::units::CONTROL_PERIOD_MIN);
        if t.plasma_glucose_mg_dl.len() as u64 != steps {
            return Err(format!(
                "a trace of {} steps for {} days ({steps} control periods)",
                t.plasma_glucose_mg_dl.len(),
                r.days
            ));
        }
        let of_trace = range_mg_dl(&t.plasma_glucose_mg_dl);
        if r.plasma_range_mg_dl.is_some() && r.plasma_range_mg_dl != of_trace {
            return Err("the recorded plasma range is not the trace's".into());
        }
    }
    Ok(())
}

/// The lowest and highest plasma glucose of a series, mg/dL (None when empty).
pub(crate) fn range_mg_dl(plasma_mg_dl: &[f64]) -> Option<(f64, f64)> {
    let mut it = plasma_mg_dl.iter().copied();
    let first = it.next()?;
    Some(it.fold((first, first), |(lo, hi), v| (lo.min(v), hi.max(v))))
}

/// The warning a run's summary.md and run.json carry when some patient's plasma glucose
/// left [`PHYSIOLOGICAL_MG_DL`], or `None`.
pub(crate) fn glucose_warning(results: &[PatientResult]) -> Option<String> {
    let (lo, hi) = PHYSIOLOGICAL_MG_DL;
    let outside: Vec<&PatientResult> = results
        .iter()
        .filter(|r| {
            r.plasma_range_mg_dl
                .is_some_and(|(a, b)| !(a >= lo && b <= hi))
        })
        .collect();
    let first = outside.first()?;
    let lowest = outside
        .iter()
        .filter_map(|r| r.plasma_range_mg_dl)
        .map(|(a, _)| a)
        .fold(f64::INFINITY, f64::min);
    let highest = outside
        .iter()
        .filter_map(|r| r.plasma_range_mg_dl)
        .map(|(_, b)| b)
        .fold(f64::NEG_INFINITY, f64::max);
    Some(format!(
        "plasma glucose left the physiological range [{lo}, {hi}] mg/dL in {} of {} \
         patient-arms (first: arm `{}`, patient `{}`; lowest {} mg/dL, highest {} mg/dL): \
         read those outcomes as the model extrapolating far outside the data it was identified on, not as a person's",
        outside.len(),
        results.len(),
        first.arm,
        crate::error::quoted(&first.patient_id),
        crate::error::number(lowest),
        crate::error::number(highest)
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(column: &str, v: f64) -> Outcome {
        let mut values = [Some(1.0); COLUMNS.len()];
        values[COLUMNS.iter().position(|c| *c == column).unwrap()] = Some(v);
        Outcome { values }
    }

    #[test]
    fn outcomes_outside_their_quantity_are_refused_and_edges_are_not() {
        for (column, v, ok) in [
            ("pct_70_180", 104.9, false),
            ("pct_70_180", 100.0, true),
            ("pct_below_54", -0.1, false),
            ("pct_below_54", 0.0, true),
            ("mean_mg_dl", -50.0, false),
            ("mean_mg_dl", 0.0, false),
            ("lbgi", f64::NAN, false),
            ("insulin_u_per_day", f64::INFINITY, false),
            ("mdd_carb_error_g", -12.0, true),
        ] {
            let got = check_outcome(&outcome(column, v));
            assert_eq!(got.is_ok(), ok, "{column} = {v}: {got:?}");
        }
    }

    #[test]
    fn a_run_outside_the_physiological_range_is_named_in_the_warning() {
        let result = |id: &str, range: Option<(f64, f64)>| PatientResult {
            arm_index: 0,
            arm: "a".into(),
            patient_id: id.into(),
            status: crate::patient_result::Status::Ok,
            days: 1,
            outcome: None,
            trace: None,
            spilled_trace: None,
            plasma_range_mg_dl: range,
        };
        let inside = [result("p1", Some((60.0, 300.0))), result("p2", None)];
        assert_eq!(glucose_warning(&inside), None);
        let outside = [
            result("p1", Some((60.0, 300.0))),
            result("p2", Some((80.0, 11000.0))),
            result("p3", Some((9.0, 200.0))),
        ];
        let w = glucose_warning(&outside).unwrap();
        assert!(
            w.contains("in 2 of 3") && w.contains("p2") && w.contains("11000"),
            "{w}"
        );
        assert!(w.contains("lowest 9 mg/dL"), "{w}");
        assert_eq!(range_mg_dl(&[120.0, 40.0, 300.0]), Some((40.0, 300.0)));
    }
}
