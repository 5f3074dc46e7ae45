//! Every setting, declared once: its key (`table.name`, as written in the scenario under
//! `[arms.<table>]`, or in the scenario's own `[<table>]` for the scenario-wide ones of
//! [`world_settings`]), what values it takes, its unit, what it means, whether a sweep or
//! a calibration may vary it, and how it reads and writes an [`Arm`]. The arm parser, the
//! `[[sweeps]]` expansion, `trial calibrate`'s free parameters and `trial settings` (the
//! README's key table) all go through [`all`], so a name, range or default cannot
//! disagree between them.
//!
//! Defaults are not written here: they are what a freshly built arm holds (`MpcSettings`,
//! `MddSettings::new`, `DosingSettings::default`, ...) or `LoopSettings::default()`, read
//! back through `get`.

mod arm_settings;
mod setting;
pub mod world_settings;

use crate::closed_loop::LoopSettings;
use crate::cohort::VirtualPatient;
use crate::scenario::Arm;
pub use arm_settings::ARM_SETTINGS;
pub use setting::{Domain, Scope, Setting, Value};
pub(crate) use setting::{positive, real};
use world_settings::WorldError;

/// Every setting: the arms' ([`ARM_SETTINGS`]), then the scenario-wide ones
/// ([`world_settings::WORLD_SETTINGS`]).
pub fn all() -> impl Iterator<Item = &'static Setting> {
    ARM_SETTINGS.iter().chain(world_settings::WORLD_SETTINGS)
}

/// The setting with this key.
pub fn find(key: &str) -> Option<&'static Setting> {
    all().find(|s| s.key == key)
}

/// Every sweepable key, for error messages.
pub(crate) fn sweepable_keys() -> Vec<&'static str> {
    all()
        .filter(|s| s.domain.sweepable())
        .map(|s| s.key)
        .collect()
}

/// Writes `value` of the arm setting `key` into `arm`, checked against the setting's domain
/// first: the one way every route (`[[arms]]`, `[[sweeps]]`, `--settings`, a calibration
/// parameter, `trial mdd eval`'s flags) sets an arm setting. The route then runs
/// [`Arm::check_complete`] once the arm has all of its values.
pub fn apply(arm: &mut Arm, key: &str, value: &Value) -> Result<(), String> {
    let s = find(key).ok_or_else(|| format!("`{key}` is not a setting"))?;
    let v = s.domain.check(value)?;
    (s.set)(arm, &v)
}

/// Writes `value` of the scenario-wide setting `key`, checked against its domain: the one way
/// a settings fragment or a calibration parameter sets one.
pub(crate) fn apply_scenario(
    world: &mut LoopSettings,
    key: &str,
    value: &Value,
) -> Result<(), String> {
    let s = find(key)
        .filter(|s| s.is_scenario_wide())
        .ok_or_else(|| format!("`{key}` is not a scenario-wide setting that can be set here"))?;
    let v = s.domain.check(value)?;
    s.set_scenario(world, &v)
}

/// The README's table of keys: key, values, unit, default, meaning.
pub(crate) fn markdown_table() -> String {
    let defaults = crate::scenario::default_arms();
    let world = LoopSettings::default();
    let mut out =
        String::from("| key | values | unit | default | meaning |\n|---|---|---|---|---|\n");
    for s in all() {
        let default = match (s.domain, s.value_in(&world, &defaults)) {
            (Domain::Path, _) => "- (off)".to_string(),
            (Domain::Whole { .. }, Some(Value::Number(x))) => format!("`{x}`"),
            (_, Some(v)) => format!("`{}`", v.toml()),
            (_, None) => "-".to_string(),
        };
        out.push_str(&format!(
            "| `[{}{}] {}` | {} | {} | {} | {} |\n",
            if s.is_scenario_wide() { "" } else { "arms." },
            s.table(),
            s.name(),
            s.domain.describe(),
            if s.unit.is_empty() { "-" } else { s.unit },
            default,
            s.doc
        ));
    }
    out
}

/// The world's one apply step (here, beside the registry it goes through, so that
/// `world_settings` declares settings and checks the world without calling back up).
impl LoopSettings {
    /// Writes one scenario-wide setting, checked against its domain
    /// ([`apply_scenario`]). A route that writes several then checks the
    /// world whole; [`LoopSettings::with_settings`] does both.
    pub fn set(&mut self, key: &str, value: &Value) -> Result<(), String> {
        apply_scenario(self, key, value)
    }

    /// A copy with each `(key, value)` written in order, then checked as a whole for this
    /// cohort ([`world_settings::check_world`]): the one apply step of every route that sets the world (the
    /// scenario's tables and preset, a settings fragment, a calibration parameter).
    pub fn with_settings<'v>(
        &self,
        entries: impl IntoIterator<Item = (&'v str, &'v Value)>,
        patients: &[VirtualPatient],
    ) -> Result<LoopSettings, WorldError> {
        let mut world = self.clone();
        for (index, (key, value)) in entries.into_iter().enumerate() {
            world
                .set(key, value)
                .map_err(|why| WorldError::Entry { index, why })?;
        }
        world_settings::check_world(&world, patients).map_err(WorldError::World)?;
        Ok(world)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_unique_and_dotted() {
        let every: Vec<&Setting> = all().collect();
        for (i, s) in every.iter().enumerate() {
            assert!(s.key.contains('.'), "{}", s.key);
            assert!(every[..i].iter().all(|t| t.key != s.key), "{}", s.key);
        }
    }

    #[test]
    fn zero_insulin_weight_is_refused_everywhere() {
        let d = find("mpc.insulin_weight").unwrap().domain;
        assert!(d.check(&Value::Number(0.0)).is_err());
        assert!(d.check(&Value::Number(1.0)).is_ok());
    }

    #[test]
    fn a_limit_takes_none() {
        let d = find("mpc.max_iob_fraction_tdi").unwrap().domain;
        assert!(d.check(&Value::Word("none".into())).is_ok());
        assert!(d.check(&Value::Word("off".into())).is_err());
    }
}
