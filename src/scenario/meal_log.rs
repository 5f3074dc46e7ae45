//! A scenario's `[meals]`: generated (days drawn per patient) or a meal log read and checked
//! against the cohort (every patient has meals, no one else does; rows for `*` are everyone's;
//! events after `meals.days` are left out with a warning).

use super::spec::{MealSource, MealsSpec};
use super::{InputFile, Meals, resolve};
use crate::bail_at;
use crate::cohort::VirtualPatient;
use crate::error::InputError;
use crate::meals::generator::GeneratorSettings;
use crate::meals::import;
use crate::toml_input::TomlSource;
use crate::units::MIN_PER_DAY;
use std::path::Path;

/// Where the scenario came from, for errors and relative paths.
pub(crate) struct Context<'a> {
    /// The scenario file, where errors point.
    pub toml: TomlSource<'a>,
    /// The scenario file's directory.
    pub base: &'a Path,
    pub cohort_path: &'a Path,
}

/// The meals of `m`, recording a meal log among the `inputs`.
pub fn meals(
    c: &Context<'_>,
    m: &MealsSpec,
    patients: &[VirtualPatient],
    inputs: &mut Vec<InputFile>,
    warnings: &mut Vec<String>,
) -> Result<Meals, InputError> {
    match m.source {
        MealSource::Generate => generated(c, m),
        MealSource::Csv => logged(c, m, patients, inputs, warnings),
    }
}

/// `source = "generate"`: days drawn between `min_days` and `max_days`.
fn generated(c: &Context<'_>, m: &MealsSpec) -> Result<Meals, InputError> {
    if let Some(p) = &m.path {
        return Err(c
            .toml
            .error(p, "meals.path", "only used with source = \"csv\"".into()));
    }
    if let Some(d) = &m.days {
        return Err(c.toml.error(
            d,
            "meals.days",
            "with source = \"generate\" use min_days and max_days".into(),
        ));
    }
    let (lo, hi) = (m.min_days.get_ref().0, m.max_days.get_ref().0);
    if lo > hi {
        let culprit = if m.max_days.span().end > 0 {
            &m.max_days
        } else {
            &m.min_days
        };
        bail_at!(
            c.toml,
            culprit,
            "meals.max_days",
            "max_days ({hi}) is below min_days ({lo})"
        );
    }
    Ok(Meals::Generated(GeneratorSettings {
        min_days: lo,
        max_days: hi,
    }))
}

/// `source = "csv"`: a meal log with every cohort patient's meals (rows for patient `*`
/// are everyone's), fingerprinted among the run's inputs.
fn logged(
    c: &Context<'_>,
    m: &MealsSpec,
    patients: &[VirtualPatient],
    inputs: &mut Vec<InputFile>,
    warnings: &mut Vec<String>,
) -> Result<Meals, InputError> {
    let Some(p) = &m.path else {
        return Err(c.toml.error_unplaced(
            "meals.path",
            "source = \"csv\" needs a path to the meal log",
        ));
    };
    let meal_path = resolve(c.base, p.get_ref());
    if let Some(why) = crate::input_file::not_a_file(&meal_path) {
        bail_at!(
            c.toml,
            p,
            "meals.path",
            "meal log {} {why}",
            meal_path.display()
        );
    }
    let mut events = import::read_csv(&meal_path)?;
    // Rows for patient `*` are every patient's meals.
    if let Some(shared) = events.remove(import::EVERY_PATIENT) {
        for p in patients {
            let own = events.entry(p.id.clone()).or_default();
            own.extend_from_slice(&shared);
            own.sort_by(|a, b| a.minutes.cmp(&b.minutes).then(a.kind.cmp(&b.kind)));
        }
    }
    if let Some(unknown) = events
        .keys()
        .find(|id| !patients.iter().any(|p| &p.id == *id))
    {
        return Err(InputError::new(
            &meal_path,
            "patient_id",
            format!(
                "patient `{unknown}` is not in the cohort {}",
                c.cohort_path.display()
            ),
        ));
    }
    if let Some(missing) = patients.iter().find(|p| !events.contains_key(&p.id)) {
        return Err(InputError::new(
            &meal_path,
            "patient_id",
            format!("cohort patient `{}` has no meals in the log", missing.id),
        ));
    }
    inputs.push(super::hashed("meals", &meal_path)?);
    let days = m.days.as_ref().map(|d| d.get_ref().0);
    if let Some(d) = days {
        let end = d * MIN_PER_DAY;
        let after: usize = events
            .values()
            .map(|v| v.iter().filter(|e| e.minutes >= end).count())
            .sum();
        if after > 0 {
            warnings.push(format!(
                "{}: {after} logged eating events fall after day {d} (meals.days = {d}) \
                 and are not simulated",
                meal_path.display()
            ));
        }
    }
    Ok(Meals::Logged { events, days })
}
