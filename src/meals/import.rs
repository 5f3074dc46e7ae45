//! Meal logs from CSV: `patient_id,minutes,carbs_g[,kind]`, one eating event per row;
//! `minutes` counts from the start of the simulation (integer, 0 to 365 days: a scenario lasts
//! at most 365 days, and a larger number is usually a clock time such as epoch minutes),
//! `carbs_g` is grams of carbohydrate (0 < carbs <= 500), `kind` is `meal` or `snack`
//! (default `meal`). Rows whose `patient_id` is `*` are eaten by every patient of the cohort.

use super::{MealEvent, MealKind};
use crate::csv_input::CsvFile;
use crate::error::InputError;
use std::collections::BTreeMap;
use std::path::Path;

pub const COLUMNS: [&str; 4] = ["patient_id", "minutes", "carbs_g", "kind"];
/// The `patient_id` of rows that every patient eats.
pub(crate) const EVERY_PATIENT: &str = "*";
const MAX_CARBS_G: f64 = 500.0;
/// The latest time a meal may have: the end of day 365, the longest scenario.
pub(crate) const MAX_MINUTES: u32 = 365 * crate::units::MIN_PER_DAY;

/// Reads a meal log; events per patient, sorted by time.
pub fn read_csv(path: &Path) -> Result<BTreeMap<String, Vec<MealEvent>>, InputError> {
    let csv = CsvFile::read(path)?;
    csv.deny_unknown_columns(&COLUMNS)?;
    let id = csv.require("patient_id")?;
    let minutes = csv.require("minutes")?;
    let carbs = csv.require("carbs_g")?;
    let kind = csv.column("kind");
    let mut out: BTreeMap<String, Vec<MealEvent>> = BTreeMap::new();
    for row in &csv.rows {
        let patient = row.fields[id].clone();
        if patient.is_empty() {
            return Err(csv.error(row, id, "patient id is empty"));
        }
        let m = csv.f64_at(row, minutes)?;
        if m < 0.0 || m.fract() != 0.0 {
            return Err(csv.error(
                row,
                minutes,
                format!("must be a whole number of minutes >= 0, got {m}"),
            ));
        }
        if m >= f64::from(MAX_MINUTES) {
            return Err(csv.error(
                row,
                minutes,
                format!(
                    "{m} minutes is past the 365 days a scenario may last; minutes count from \
                     the start of the simulation (is this a clock time, e.g. epoch minutes?)"
                ),
            ));
        }
        let g = csv.f64_at(row, carbs)?;
        if !(g > 0.0 && g <= MAX_CARBS_G) {
            return Err(csv.error(
                row,
                carbs,
                format!("must be in (0, {MAX_CARBS_G}] g, got {g}"),
            ));
        }
        let k = match kind.map(|c| row.fields[c].to_ascii_lowercase()) {
            None => MealKind::Meal,
            Some(s) if s.is_empty() || s == "meal" => MealKind::Meal,
            Some(s) if s == "snack" => MealKind::Snack,
            Some(s) => {
                return Err(csv.error(
                    row,
                    kind.unwrap_or(0),
                    format!("`{}` is not `meal` or `snack`", crate::error::quoted(&s)),
                ));
            }
        };
        out.entry(patient).or_default().push(MealEvent {
            minutes: m as u32,
            carbs_g: g,
            kind: k,
        });
    }
    for events in out.values_mut() {
        events.sort_by(|a, b| a.minutes.cmp(&b.minutes).then(a.kind.cmp(&b.kind)));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<BTreeMap<String, Vec<MealEvent>>, InputError> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.csv");
        std::fs::write(&p, text).unwrap();
        read_csv(&p)
    }

    #[test]
    fn reads_and_sorts_per_patient() {
        let m = parse("patient_id,minutes,carbs_g,kind\na,600,40,meal\na,60,10,SNACK\nb,5,20,\n")
            .unwrap();
        assert_eq!(m["a"][0].minutes, 60);
        assert_eq!(m["a"][0].kind, MealKind::Snack);
        assert_eq!(m["b"][0].kind, MealKind::Meal);
    }

    #[test]
    fn bad_rows_name_line_and_column() {
        let e = parse("patient_id,minutes,carbs_g\na,60,-5\n").unwrap_err();
        assert_eq!((e.field.as_str(), e.line), ("carbs_g", Some(2)));
        let e = parse("patient_id,minutes,carbs_g\na,6.5,5\n").unwrap_err();
        assert_eq!(e.field, "minutes");
        let e = parse("patient_id,minutes,grams\na,6,5\n").unwrap_err();
        assert_eq!(e.field, "grams");
        // Regression: epoch minutes simulated 54 years and reported nonsense with exit 0.
        let e = parse("patient_id,minutes,carbs_g\na,28000000,50\n").unwrap_err();
        assert_eq!((e.field.as_str(), e.line), ("minutes", Some(2)));
        assert!(e.message.contains("365 days"), "{}", e.message);
    }
}
