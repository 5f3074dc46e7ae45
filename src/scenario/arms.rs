//! From `[[arms]]` tables to validated [`Arm`]s, and `[[sweeps]]` grids expanded into arms.
//! Every key of `[arms.announce]`, `[arms.standard_therapy]`, `[arms.pramlintide]`,
//! `[arms.mpc]` and `[arms.mdd]` goes through the one registry of settings
//! ([`super::settings`]); this module adds what concerns the arm as a whole (which tables go
//! with which controller, a basal rate for basal pramlintide, the detector's weights file).

use super::settings::world_settings::{self, WorldError};
use super::settings::{self, Value};
use super::spec::{ArmSpec, ControllerKind, SweepSpec};
use super::{Arm, ArmSettingError, ControllerConfig, PramlintideArm, hashed, resolve};
use crate::bail_at;
use crate::closed_loop::AnnounceSettings;
use crate::closed_loop::controller::external::{DEFAULT_TIMEOUT_S, ExternalSettings};
use crate::closed_loop::controller::mpc::MddSettings;
use crate::closed_loop::controller::{MpcSettings, StandardTherapySettings};
use crate::closed_loop::meal_detector::network::Network;
use crate::error::InputError;
use crate::scenario::InputFile;
use crate::toml_input::TomlSource;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use toml::Spanned;

/// A new arm of this controller with every default.
fn base(name: &str, controller: ControllerKind) -> Arm {
    Arm {
        name: name.to_string(),
        controller: match controller {
            ControllerKind::StandardTherapy => {
                ControllerConfig::StandardTherapy(StandardTherapySettings::default())
            }
            ControllerKind::Mpc => ControllerConfig::Mpc(MpcSettings::default()),
            // The program is set from [arms.external] by `build`.
            ControllerKind::External => ControllerConfig::External(ExternalSettings {
                command: Vec::new(),
                dir: PathBuf::new(),
                timeout_s: DEFAULT_TIMEOUT_S,
            }),
            ControllerKind::Python => ControllerConfig::Hosted(Default::default()),
        },
        announce: AnnounceSettings::default(),
        hazard_arm: None,
        hazards: Default::default(),
        pramlintide: PramlintideArm::None,
        swept: Vec::new(),
    }
}

/// Is `name` a valid arm name? Letters, digits, `_`, `-`, `.`, starting with a letter or a
/// digit (so a name is never a path such as `..`).
pub(crate) fn valid_name(name: &str) -> bool {
    name.chars()
        .next()
        .is_some_and(|c| c.is_ascii_alphanumeric())
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c))
}

/// Builds one arm from its `[[arms]]` table; `inputs` gains the detector's weights file.
pub(super) fn build(
    src: &TomlSource<'_>,
    spec: &ArmSpec,
    inputs: &mut Vec<InputFile>,
) -> Result<Arm, InputError> {
    let name = spec.name.get_ref();
    if !valid_name(name) {
        bail_at!(
            src,
            &spec.name,
            "arms.name",
            "`{name}`: use letters, digits, `_`, `-` or `.`, starting with a letter or digit"
        );
    }
    let mut arm = base(name, spec.controller);
    let kind = spec.controller;
    check_tables_fit_controller(src, spec)?;
    let base_dir = src.path.parent().unwrap_or(Path::new("."));
    if kind == ControllerKind::External {
        arm.controller = ControllerConfig::External(external(src, spec, base_dir, inputs)?);
    }
    if let Some(t) = &spec.mdd
        && let ControllerConfig::Mpc(m) = &mut arm.controller
    {
        m.mdd = Some(MddSettings::new(detector(src, t, base_dir, inputs)?));
    }
    // Delivery first: the other pramlintide keys depend on it.
    if let Some(t) = &spec.pramlintide {
        match t.get_ref().get("delivery") {
            Some(v) => apply(src, &mut arm, "pramlintide", "delivery", v)?,
            None => {
                return Err(src.error(
                    t,
                    "arms.pramlintide.delivery",
                    "say how pramlintide is delivered: delivery = \"fixed_ratio\", \"basal\", \
                     \"independent\" or \"none\""
                        .into(),
                ));
            }
        }
    }
    for (table_name, table) in [
        ("announce", &spec.announce),
        ("standard_therapy", &spec.standard_therapy),
        ("pramlintide", &spec.pramlintide),
        ("mpc", &spec.mpc),
        ("mdd", &spec.mdd),
    ] {
        let Some(t) = table else { continue };
        for (key, value) in t.get_ref() {
            let skip = matches!(
                (table_name, key.as_str()),
                ("pramlintide", "delivery") | ("mdd", "model")
            );
            if !skip {
                apply(src, &mut arm, table_name, key, value)?;
            }
        }
    }
    check_whole(src, spec, &arm)?;
    Ok(arm)
}

/// A controller's own table (`[arms.mpc]`, `[arms.mdd]`, ...) only in an arm of that
/// controller.
fn check_tables_fit_controller(src: &TomlSource<'_>, spec: &ArmSpec) -> Result<(), InputError> {
    let kind = spec.controller;
    for (span, field, wanted, needs) in [
        (
            spec.mpc.as_ref().map(|t| t.span()),
            "arms.mpc",
            ControllerKind::Mpc,
            "mpc",
        ),
        (
            spec.mdd.as_ref().map(|t| t.span()),
            "arms.mdd",
            ControllerKind::Mpc,
            "mpc",
        ),
        (
            spec.standard_therapy.as_ref().map(|t| t.span()),
            "arms.standard_therapy",
            ControllerKind::StandardTherapy,
            "standard_therapy",
        ),
        (
            spec.external.as_ref().map(|t| t.span()),
            "arms.external",
            ControllerKind::External,
            "external",
        ),
    ] {
        if let Some(span) = span
            && kind != wanted
        {
            return Err(src.error_in(
                span,
                field,
                format!("only used with controller = \"{needs}\""),
            ));
        }
    }
    Ok(())
}

/// The meal detector's network, from `[arms.mdd] model` (a weights file, fingerprinted
/// among the run's inputs).
fn detector(
    src: &TomlSource<'_>,
    t: &super::spec::SettingsTable,
    base_dir: &Path,
    inputs: &mut Vec<InputFile>,
) -> Result<Arc<Network>, InputError> {
    let Some(model) = t.get_ref().get("model") else {
        return Err(src.error(
            t,
            "arms.mdd.model",
            "meal detection needs the weights file: model = \"...\"".into(),
        ));
    };
    let Some(file) = model.get_ref().as_str() else {
        return Err(src.error(model, "arms.mdd.model", "expected a file path".into()));
    };
    let model_path = resolve(base_dir, Path::new(file));
    if let Some(why) = crate::input_file::not_a_file(&model_path) {
        bail_at!(
            src,
            model,
            "arms.mdd.model",
            "weights file {} {why}",
            model_path.display()
        );
    }
    let network = Arc::new(Network::load(&model_path)?);
    if !inputs.iter().any(|i| i.path == model_path) {
        inputs.push(hashed("mdd_model", &model_path)?);
    }
    Ok(network)
}

/// The program of an external arm: its command (the files it names among the run's
/// fingerprinted inputs, so that results of an edited controller are never resumed) and
/// timeout.
fn external(
    src: &TomlSource<'_>,
    spec: &ArmSpec,
    base_dir: &Path,
    inputs: &mut Vec<InputFile>,
) -> Result<ExternalSettings, InputError> {
    let Some(t) = &spec.external else {
        return Err(src.error(
            &spec.name,
            "arms.external",
            "controller = \"external\" needs [arms.external] command = [\"program\", \
             \"argument\", ...]"
                .into(),
        ));
    };
    let t = t.get_ref();
    let command = t.command.get_ref().clone();
    if command.is_empty() || command[0].is_empty() {
        return Err(src.error(&t.command, "arms.external.command", "no program".into()));
    }
    let timeout_s = match &t.timeout_s {
        // No process answers within less than a millisecond.
        Some(v)
            if !(v.get_ref().is_finite() && *v.get_ref() >= 0.001 && *v.get_ref() <= 3600.0) =>
        {
            bail_at!(
                src,
                v,
                "arms.external.timeout_s",
                "{} is outside [0.001, 3600]",
                crate::error::number(*v.get_ref())
            );
        }
        Some(v) => *v.get_ref(),
        None => DEFAULT_TIMEOUT_S,
    };
    // The child runs in the scenario's directory; a program given as a path there is named
    // by its full path (a relative program is otherwise looked up from our directory).
    let dir = std::fs::canonicalize(if base_dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        base_dir
    })
    .map_err(|e| src.error(&t.command, "arms.external.command", format!("{e}")))?;
    let mut command = command;
    for (i, word) in command.iter_mut().enumerate() {
        let file = dir.join(word.as_str());
        if file.is_file() {
            if i == 0 {
                *word = file.display().to_string();
            }
            if !inputs.iter().any(|f| f.path == file) {
                inputs.push(hashed("external_controller", &file)?);
            }
        }
    }
    Ok(ExternalSettings {
        command,
        dir,
        timeout_s,
    })
}

/// One `key = value` of `[arms.<table>]`.
fn apply(
    src: &TomlSource<'_>,
    arm: &mut Arm,
    table: &str,
    key: &str,
    value: &Spanned<toml::Value>,
) -> Result<(), InputError> {
    let full = format!("{table}.{key}");
    let field = format!("arms.{full}");
    let Some(setting) = settings::find(&full) else {
        let known: Vec<&str> = settings::ARM_SETTINGS
            .iter()
            .filter(|s| s.table() == table)
            .map(|s| s.name())
            .collect();
        bail_at!(
            src,
            value,
            &field,
            "unknown key `{key}` in [arms.{table}]; known: {}",
            known.join(", ")
        );
    };
    Value::from_toml(value.get_ref())
        .and_then(|v| arm.set(setting.key, &v))
        .map_err(|m| src.error(value, &field, m))
}

/// [`Arm::check_complete`], located at the arm's `[arms.pramlintide]` (or its name).
fn check_whole(src: &TomlSource<'_>, spec: &ArmSpec, arm: &Arm) -> Result<(), InputError> {
    arm.check_complete().map_err(|m| match &spec.pramlintide {
        Some(t) => src.error(t, "arms.pramlintide", m),
        None => src.error(&spec.name, "arms", m),
    })
}

/// Replaces the sweep's arm by one arm per value, named `<arm>_<value>`, in place.
pub(super) fn expand_sweep(
    src: &TomlSource<'_>,
    arms: &mut Vec<Arm>,
    sweep: &SweepSpec,
) -> Result<(), InputError> {
    let (name, key) = (sweep.arm.get_ref(), sweep.setting.get_ref().as_str());
    let Some(index) = arms.iter().position(|a| &a.name == name) else {
        bail_at!(src, &sweep.arm, "sweeps.arm", "no arm named `{name}`");
    };
    let setting = settings::find(key).filter(|s| s.domain.sweepable());
    let Some(setting) = setting else {
        bail_at!(
            src,
            &sweep.setting,
            "sweeps.setting",
            "`{key}` cannot be swept; one of {}",
            settings::sweepable_keys().join(", ")
        );
    };
    if sweep.values.get_ref().is_empty() {
        return Err(src.error(&sweep.values, "sweeps.values", "no values".into()));
    }
    let mut expanded: Vec<Arm> = Vec::new();
    for raw in sweep.values.get_ref() {
        let v = Value::from_toml(raw)
            .and_then(|v| setting.domain.check(&v))
            .map_err(|m| src.error(&sweep.values, "sweeps.values", format!("{m} for {key}")))?;
        let mut arm = arms[index].with_setting(setting.key, &v).map_err(|m| {
            src.error(
                &sweep.setting,
                "sweeps.setting",
                format!("{m} ({key} = {v})"),
            )
        })?;
        arm.swept.push(setting.key);
        arm.name = format!("{name}_{v}");
        if arms.iter().chain(&expanded).any(|a| a.name == arm.name) {
            bail_at!(
                src,
                &sweep.values,
                "sweeps.values",
                "arm `{}` would exist twice",
                arm.name
            );
        }
        expanded.push(arm);
    }
    arms.splice(index..=index, expanded);
    Ok(())
}

/// Arms with every default, one of each kind, so that every setting's default can be read
/// (`trial settings`, the README). The detector has placeholder weights.
pub fn default_arms() -> Vec<Arm> {
    let standard = base("standard_therapy", ControllerKind::StandardTherapy);
    let mut mpc = base("mpc", ControllerKind::Mpc);
    if let ControllerConfig::Mpc(m) = &mut mpc.controller {
        let placeholder = Network::new(
            &[crate::closed_loop::meal_detector::features::N_FEATURES, 2],
            1.0,
            |_, _| 0.0,
        );
        m.mdd = Some(MddSettings::new(Arc::new(placeholder)));
    }
    mpc.pramlintide = PramlintideArm::FixedRatio {
        mcg_per_u: crate::closed_loop::controller::mpc::CO_FORMULATION_MCG_PER_U,
    };
    vec![standard, mpc]
}

/// A settings fragment (`best.toml` of a calibration): `[arms.<table>] key = value` lines,
/// and the scenario-wide tables (`[simulation]`, `[sensor]`, `[pumps]`, `[rescue]`,
/// `[circadian]`, `[outcomes]`).
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SettingsFile {
    #[serde(default)]
    arms: std::collections::BTreeMap<String, super::spec::SettingsTable>,
    simulation: Option<super::spec::SettingsTable>,
    sensor: Option<super::spec::SettingsTable>,
    pumps: Option<super::spec::SettingsTable>,
    rescue: Option<super::spec::SettingsTable>,
    circadian: Option<super::spec::SettingsTable>,
    variability: Option<super::spec::SettingsTable>,
    outcomes: Option<super::spec::SettingsTable>,
}

/// Applies a settings fragment to every arm each setting acts on; a setting that acts on no
/// arm of the scenario is an error (it would silently do nothing). Scenario-wide values go
/// through the same registry and whole-world check as the scenario's own tables. The file
/// joins the run's inputs, so its results are fingerprinted with it.
pub fn apply_settings_file(scenario: &mut super::Scenario, path: &Path) -> Result<(), InputError> {
    let text = crate::input_file::read_to_string(path, "(file)")?;
    let src = TomlSource::new(path, &text);
    let spec: SettingsFile = src.parse()?;
    let scenario_wide = [
        ("simulation", &spec.simulation),
        ("sensor", &spec.sensor),
        ("pumps", &spec.pumps),
        ("rescue", &spec.rescue),
        ("circadian", &spec.circadian),
        ("variability", &spec.variability),
        ("outcomes", &spec.outcomes),
    ];
    let mut given: Vec<(&'static str, Value, &Spanned<toml::Value>)> = Vec::new();
    for (table, entries) in scenario_wide {
        let Some(entries) = entries else { continue };
        let set = world_settings::table_entries(table, entries.get_ref())
            .map_err(|(entry, field, why)| src.error(entry, &field, why))?;
        given.extend(set);
    }
    if let Some(&(_, _, first)) = given.first() {
        let pairs = given.iter().map(|(k, v, _)| (*k, v));
        scenario.settings = scenario
            .settings
            .with_settings(pairs, &scenario.patients)
            .map_err(|e| match e {
                WorldError::Entry { index, why } => {
                    let (key, _, entry) = &given[index];
                    src.error(*entry, key, why)
                }
                // At the fragment's entry for a key at fault, else at its first
                // scenario-wide entry (the fragment made the world fail).
                WorldError::World(fault) => {
                    let at = fault
                        .keys
                        .iter()
                        .find_map(|k| given.iter().find(|(g, _, _)| g == k))
                        .map_or(first, |&(_, _, e)| e);
                    let key = fault.key_set(|k| given.iter().any(|(g, _, _)| *g == k));
                    src.error(at, key, fault.why)
                }
            })?;
    }
    // The arm settings, each with its entry and field, in the file's order.
    let mut entries: Vec<(&'static str, Value, &Spanned<toml::Value>, String)> = Vec::new();
    for (table, table_entries) in &spec.arms {
        for (key, value) in table_entries.get_ref() {
            let full = format!("{table}.{key}");
            let field = format!("arms.{full}");
            let setting = settings::find(&full)
                .filter(|s| s.domain.sweepable())
                .ok_or_else(|| {
                    src.error(
                        value,
                        &field,
                        format!("`{full}` is not a setting that can be set here"),
                    )
                })?;
            let v = Value::from_toml(value.get_ref()).map_err(|m| src.error(value, &field, m))?;
            entries.push((setting.key, v, value, field));
        }
    }
    let mut acted_anywhere = vec![false; entries.len()];
    for arm in &mut scenario.arms {
        let pairs = entries.iter().map(|(k, v, _, _)| (*k, v));
        let (written, acted) = arm.with_settings(pairs).map_err(|e| match e {
            ArmSettingError::Entry { index, why } => {
                let (_, _, value, field) = &entries[index];
                src.error(*value, field, why)
            }
            ArmSettingError::Whole { first, why } => {
                let (_, _, value, field) = &entries[first];
                src.error(*value, field, format!("arm `{}`: {why}", arm.name))
            }
        })?;
        *arm = written;
        for (any, a) in acted_anywhere.iter_mut().zip(acted) {
            *any |= a;
        }
    }
    if let Some(i) = acted_anywhere.iter().position(|a| !a) {
        let (key, _, value, field) = &entries[i];
        bail_at!(
            src,
            *value,
            field,
            "no arm of {} has `{key}`",
            scenario.path.display()
        );
    }
    scenario.inputs.push(hashed("settings", path)?);
    Ok(())
}
