//! What every arm of a scenario shares: the scenario-wide settings of the file's own tables
//! (`[simulation]`, `[sensor]`, `[pumps]`, `[rescue]`, `[circadian]`, `[variability]`,
//! `[outcomes]`, through the registry of `world_settings`), the `ohsu_code` preset, the
//! `world`, and the exercise sessions,
//! checked as a whole by `world_settings::check_world`.

use super::exercise;
use super::settings::Value;
use super::settings::world_settings::{self, WorldError, WorldFault};
use super::spec::{ScenarioSpec, World};
use crate::closed_loop::LoopSettings;
use crate::cohort::VirtualPatient;
use crate::error::InputError;
use crate::toml_input::TomlSource;
use std::ops::Range;
use std::path::Path;

/// The loop settings of `spec`; `days` is the longest simulation of any patient.
pub(crate) fn loop_settings(
    path: &Path,
    text: &str,
    spec: &ScenarioSpec,
    patients: &[VirtualPatient],
    days: u32,
) -> Result<LoopSettings, InputError> {
    let src = TomlSource::new(path, text);
    // Every value with where it was set: the world check points at the entry at fault. A
    // preset or a world changes defaults only: keys the file gives come after it and keep their values.
    let mut given: Vec<(&'static str, Value, Range<usize>)> = Vec::new();
    if let Some(preset) = &spec.preset {
        for (key, value) in preset.get_ref().settings() {
            given.push((key, value, preset.span()));
        }
    }
    // A file that names no world gets the default one; a fault its settings cause is then
    // reported at the file's start.
    let (world, world_span) = spec
        .world
        .as_ref()
        .map_or((World::DEFAULT, 0..0), |w| (*w.get_ref(), w.span()));
    for (key, value) in world.settings() {
        given.push((key, value, world_span.clone()));
    }
    for (table, entries) in spec.world_tables() {
        let Some(entries) = entries else { continue };
        let set = world_settings::table_entries(table, entries.get_ref())
            .map_err(|(entry, field, why)| src.error_in(entry.span(), &field, why))?;
        given.extend(
            set.into_iter()
                .map(|(key, v, entry)| (key, v, entry.span())),
        );
    }
    let base = LoopSettings {
        exercise: exercise::plan(path, text, &spec.exercise, patients, days)?,
        ..LoopSettings::default()
    };
    base.with_settings(given.iter().map(|(k, v, _)| (*k, v)), patients)
        .map_err(|e| match e {
            WorldError::Entry { index, why } => {
                let (key, _, span) = &given[index];
                src.error_in(span.clone(), key, why)
            }
            WorldError::World(fault) => {
                let mut places: Vec<(&str, Range<usize>)> = given
                    .iter()
                    .map(|(k, _, span)| (*k, span.clone()))
                    .collect();
                if let Some(first) = spec.exercise.first() {
                    places.push(("exercise", first.span()));
                }
                located(src, &fault, &places)
            }
        })
}

/// A world fault as an input error, at the last place the file set the first of its keys
/// that it set (a preset's keys at the preset), naming that key: a file that sets only
/// `insulin_max_per_step_u` is told about that key, not about the increment it left alone.
fn located(src: TomlSource<'_>, fault: &WorldFault, given: &[(&str, Range<usize>)]) -> InputError {
    let key = fault.key_set(|k| given.iter().any(|(g, _)| *g == k));
    match given.iter().rev().find(|(k, _)| *k == key) {
        Some((_, span)) => src.error_in(span.clone(), key, fault.why.clone()),
        None => src.error_unplaced(key, &fault.why),
    }
}
