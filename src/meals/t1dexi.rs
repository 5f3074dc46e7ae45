//! T1DEXI meal logs from their SDTM transport files, turned into the meal CSV that scenarios
//! read (`patient_id,minutes,carbs_g,kind`).
//!
//! Rules (README, "Real meal logs"; docs/model.md, "Meals"):
//! - Carbohydrate: rows of the FA dataset (FAMLPI, per food item, or FAMLPM, per meal) with
//!   FATESTCD = "DCARBT" and FACAT = "CONSUMED"; grams in FASTRESN (FASTRESU, when present,
//!   must be "g"); time in FADTC (ISO 8601, minutes at least). Without the FACAT filter the
//!   same food is counted more than once.
//! - One eating event per subject and FADTC: food items logged at the same time are summed.
//! - Kind, from ML when it is given: the ML row of the same subject with MLDTC equal to the
//!   event's time; MLCAT "MEAL" -> meal, "SNACK" -> snack, "RESCUE CARBS" -> dropped (the
//!   simulator applies its own rescue rule). An event without an ML row is a meal.
//! - Dropped and counted, never silently: rows without a time of day, events of 0 g, events
//!   over 500 g (the meal CSV's limit), rescue carbohydrate.
//! - Time: minutes from midnight of the subject's first event's day.
//! - Subjects to patients: subjects sorted by USUBJID are given, in order, to the cohort's
//!   patients sorted by id; extra subjects are left out. Fewer subjects than patients is an
//!   error. Or explicitly, by a map CSV `usubjid,patient_id` naming every patient once.

use super::xpt::{self, Dataset, Value, VarType};
use crate::csv_input::CsvFile;
use crate::error::InputError;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

const MAX_CARBS_G: f64 = 500.0;

#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    pub minutes: u32,
    pub carbs_g: f64,
    pub snack: bool,
}

/// What the import kept and dropped.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Counts {
    pub carb_rows: usize,
    pub events: usize,
    pub no_time: usize,
    pub zero: usize,
    pub over_limit: usize,
    pub rescue: usize,
    pub without_ml: usize,
    pub subjects_unused: usize,
}

/// Meal events per cohort patient id, with the counts.
pub struct Imported {
    pub events: BTreeMap<String, Vec<Event>>,
    /// USUBJID of each patient.
    pub subjects: BTreeMap<String, String>,
    pub counts: Counts,
}

/// The index of a required variable of the given type.
fn column(path: &Path, ds: &Dataset, name: &str, kind: VarType) -> Result<usize, InputError> {
    let i = ds.variable(name).ok_or_else(|| {
        InputError::new(
            path,
            name,
            format!("dataset {} has no variable {name}", ds.name),
        )
    })?;
    if ds.variables[i].kind != kind {
        let want = match kind {
            VarType::Character => "character",
            VarType::Numeric => "numeric",
        };
        return Err(InputError::new(
            path,
            name,
            format!("must be a {want} variable"),
        ));
    }
    Ok(i)
}

fn text_at(row: &[Value], i: usize) -> &str {
    match &row[i] {
        Value::Text(s) => s,
        Value::Number(_) => "",
    }
}

/// Minutes since 1970-01-01T00:00 of an ISO 8601 date-time with at least hours and minutes;
/// `Ok(None)` for a date without a time (a partial SDTM date).
pub(crate) fn iso_minutes(s: &str) -> Result<Option<i64>, String> {
    let bad = || {
        format!(
            "`{}` is not an ISO 8601 date-time (YYYY-MM-DDThh:mm[:ss])",
            crate::error::quoted(s)
        )
    };
    let (date, time) = match s.split_once('T') {
        Some((d, t)) => (d, Some(t)),
        None => (s, None),
    };
    let parts: Vec<&str> = date.split('-').collect();
    if parts.len() != 3 || parts[0].len() != 4 || parts[1].len() != 2 || parts[2].len() != 2 {
        return if parts.len() < 3 && !date.is_empty() && date.len() <= 7 {
            Ok(None)
        } else {
            Err(bad())
        };
    }
    let num = |p: &str| p.parse::<i64>().map_err(|_| bad());
    let (y, m, d) = (num(parts[0])?, num(parts[1])?, num(parts[2])?);
    if !(1..=12).contains(&m) || !(1..=31).contains(&d) {
        return Err(bad());
    }
    let Some(time) = time.filter(|t| !t.is_empty()) else {
        return Ok(None);
    };
    let hm: Vec<&str> = time.split(':').collect();
    if hm.len() < 2 || hm[0].len() != 2 || hm[1].len() != 2 {
        return Err(bad());
    }
    let (h, min) = (num(hm[0])?, num(hm[1])?);
    if h > 23 || min > 59 {
        return Err(bad());
    }
    let days = crate::calendar::days_from_civil(y, m, d);
    Ok(Some(days * 1440 + h * 60 + min))
}

/// Reads a subject map (`usubjid,patient_id`): patient id -> USUBJID, each patient of the
/// cohort exactly once, each subject at most once.
pub fn read_map(
    path: &Path,
    patient_ids: &[String],
) -> Result<BTreeMap<String, String>, InputError> {
    let csv = CsvFile::read(path)?;
    csv.deny_unknown_columns(&["usubjid", "patient_id"])?;
    let (subject, patient) = (csv.require("usubjid")?, csv.require("patient_id")?);
    let mut map = BTreeMap::new();
    let mut subjects = BTreeSet::new();
    for row in &csv.rows {
        let (s, p) = (&row.fields[subject], &row.fields[patient]);
        if !patient_ids.contains(p) {
            return Err(csv.error(row, patient, format!("patient `{p}` is not in the cohort")));
        }
        if map.insert(p.clone(), s.clone()).is_some() {
            return Err(csv.error(row, patient, format!("patient `{p}` is mapped twice")));
        }
        if !subjects.insert(s.clone()) {
            return Err(csv.error(row, subject, format!("subject `{s}` is mapped twice")));
        }
    }
    if let Some(missing) = patient_ids.iter().find(|p| !map.contains_key(*p)) {
        return Err(InputError::new(
            path,
            "patient_id",
            format!("patient `{missing}` of the cohort has no subject"),
        ));
    }
    Ok(map)
}

/// Reads the FA dataset (and ML, when given) and gives the subjects' meals to
/// `patient_ids`: by `map` (patient id -> USUBJID, from [`read_map`]) or by sorted order.
pub fn import(
    fa_path: &Path,
    ml_path: Option<&Path>,
    patient_ids: &[String],
    map: Option<(&Path, &BTreeMap<String, String>)>,
) -> Result<Imported, InputError> {
    let fa = xpt::read(fa_path)?;
    let usubjid = column(fa_path, &fa, "USUBJID", VarType::Character)?;
    let testcd = column(fa_path, &fa, "FATESTCD", VarType::Character)?;
    let cat = column(fa_path, &fa, "FACAT", VarType::Character)?;
    let dtc = column(fa_path, &fa, "FADTC", VarType::Character)?;
    let unit = fa.variable("FASTRESU");
    let resn = column(fa_path, &fa, "FASTRESN", VarType::Numeric)?;
    let mut counts = Counts::default();
    // (subject, minute) -> grams.
    let mut grams: BTreeMap<(String, i64), f64> = BTreeMap::new();
    for (r, row) in fa.rows.iter().enumerate() {
        if !text_at(row, testcd).eq_ignore_ascii_case("DCARBT")
            || !text_at(row, cat).eq_ignore_ascii_case("CONSUMED")
        {
            continue;
        }
        let at = |field: &str, msg: String| {
            InputError::new(fa_path, field, format!("observation {}: {msg}", r + 1))
        };
        counts.carb_rows += 1;
        if let Some(u) = unit {
            let u = text_at(row, u);
            if !u.is_empty() && !u.eq_ignore_ascii_case("g") {
                return Err(at("FASTRESU", format!("unit `{u}`; expected g")));
            }
        }
        let g = match &row[resn] {
            Value::Number(Some(g)) if *g >= 0.0 && g.is_finite() => *g,
            Value::Number(Some(g)) => return Err(at("FASTRESN", format!("{g} g"))),
            _ => return Err(at("FASTRESN", "carbohydrate is missing".into())),
        };
        let Some(minute) = iso_minutes(text_at(row, dtc)).map_err(|m| at("FADTC", m))? else {
            counts.no_time += 1;
            continue;
        };
        *grams
            .entry((text_at(row, usubjid).to_string(), minute))
            .or_default() += g;
    }

    // ML categories by (subject, minute).
    let mut categories: BTreeMap<(String, i64), String> = BTreeMap::new();
    if let Some(ml_path) = ml_path {
        let ml = xpt::read(ml_path)?;
        let id = column(ml_path, &ml, "USUBJID", VarType::Character)?;
        let cat = column(ml_path, &ml, "MLCAT", VarType::Character)?;
        let dtc = column(ml_path, &ml, "MLDTC", VarType::Character)?;
        for (r, row) in ml.rows.iter().enumerate() {
            let minute = iso_minutes(text_at(row, dtc)).map_err(|m| {
                InputError::new(ml_path, "MLDTC", format!("observation {}: {m}", r + 1))
            })?;
            let c = text_at(row, cat).to_ascii_uppercase();
            if !matches!(c.as_str(), "MEAL" | "SNACK" | "RESCUE CARBS") {
                return Err(InputError::new(
                    ml_path,
                    "MLCAT",
                    format!(
                        "observation {}: `{c}` is not MEAL, SNACK or RESCUE CARBS",
                        r + 1
                    ),
                ));
            }
            if let Some(minute) = minute {
                categories
                    .entry((text_at(row, id).to_string(), minute))
                    .or_insert(c);
            }
        }
    }

    let mut by_subject: BTreeMap<String, Vec<(i64, f64, bool)>> = BTreeMap::new();
    for ((subject, minute), g) in grams {
        let category = categories.get(&(subject.clone(), minute));
        match category.map(String::as_str) {
            Some("RESCUE CARBS") => {
                counts.rescue += 1;
                continue;
            }
            None if ml_path.is_some() => counts.without_ml += 1,
            _ => {}
        }
        if g <= 0.0 {
            counts.zero += 1;
            continue;
        }
        if g > MAX_CARBS_G {
            counts.over_limit += 1;
            continue;
        }
        let snack = category.is_some_and(|c| c == "SNACK");
        by_subject
            .entry(subject)
            .or_default()
            .push((minute, g, snack));
    }
    let pairs: Vec<(String, String)> = match map {
        Some((map_path, map)) => {
            let mut pairs = Vec::new();
            for (patient, subject) in map {
                if !by_subject.contains_key(subject) {
                    return Err(InputError::new(
                        map_path,
                        "usubjid",
                        format!(
                            "subject `{subject}` (for patient `{patient}`) has no meals in {}",
                            fa_path.display()
                        ),
                    ));
                }
                pairs.push((patient.clone(), subject.clone()));
            }
            pairs
        }
        None => sorted_pairs(fa_path, patient_ids, &by_subject)?,
    };
    counts.subjects_unused = by_subject.len() - pairs.len();
    let mut events = BTreeMap::new();
    let mut subjects = BTreeMap::new();
    for (patient, subject) in pairs {
        let list = &by_subject[&subject];
        let day0 = list[0].0.div_euclid(1440) * 1440;
        let evs: Vec<Event> = list
            .iter()
            .map(|&(m, g, snack)| Event {
                minutes: (m - day0) as u32,
                carbs_g: g,
                snack,
            })
            .collect();
        counts.events += evs.len();
        subjects.insert(patient.clone(), subject);
        events.insert(patient, evs);
    }
    Ok(Imported {
        events,
        subjects,
        counts,
    })
}

/// The default rule: subjects sorted by USUBJID to patients sorted by id.
fn sorted_pairs(
    fa_path: &Path,
    patient_ids: &[String],
    by_subject: &BTreeMap<String, Vec<(i64, f64, bool)>>,
) -> Result<Vec<(String, String)>, InputError> {
    if by_subject.len() < patient_ids.len() {
        return Err(InputError::new(
            fa_path,
            "USUBJID",
            format!(
                "{} subjects have meals but the cohort has {} patients; use a smaller cohort \
                 or --map",
                by_subject.len(),
                patient_ids.len()
            ),
        ));
    }
    let mut sorted_ids = patient_ids.to_vec();
    sorted_ids.sort();
    Ok(sorted_ids
        .into_iter()
        .zip(by_subject.keys().cloned())
        .collect())
}

/// The meal CSV of an import (rows by patient id, then time).
pub(crate) fn to_csv(imported: &Imported) -> String {
    let mut s = String::from("patient_id,minutes,carbs_g,kind\n");
    for (patient, evs) in &imported.events {
        for e in evs {
            s.push_str(&format!(
                "{patient},{},{},{}\n",
                e.minutes,
                e.carbs_g,
                if e.snack { "snack" } else { "meal" }
            ));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso_times_count_minutes_from_1970() {
        assert_eq!(iso_minutes("1970-01-01T00:00"), Ok(Some(0)));
        assert_eq!(iso_minutes("1970-01-02T01:30:59"), Ok(Some(1440 + 90)));
        assert_eq!(iso_minutes("2000-03-01T00:00"), Ok(Some(11_017 * 1440)));
        assert_eq!(iso_minutes("2021-06-15"), Ok(None));
        assert_eq!(iso_minutes("2021-06"), Ok(None));
        for bad in [
            "2021-13-01T00:00",
            "yesterday",
            "2021-06-15T7:00",
            "2021-06-15T25:00",
        ] {
            assert!(iso_minutes(bad).is_err(), "{bad}");
        }
    }
}
