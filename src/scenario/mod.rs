//! Scenarios: a TOML file naming a cohort, the meals, the devices and the arms. [`load`]
//! parses and validates the whole run (including the cohort and meal files) before anything is
//! simulated, so a typo cannot kill a sweep at patient 9000. Errors name the file, line,
//! column and field.

pub mod arms;
mod devices;
mod exercise;
pub mod hazard_kinds;
pub mod hazards;
mod meal_log;
pub mod settings;
pub mod spec;

pub use arms::default_arms;

use crate::bail_at;
use crate::closed_loop::controller::external::{External, ExternalSettings};
use crate::closed_loop::controller::hosted::Hosted;
use crate::closed_loop::controller::{
    Controller, Mpc, MpcSettings, PramlintidePlan, StandardTherapy, StandardTherapySettings,
};
use crate::closed_loop::{AnnounceSettings, LoopSettings};
use crate::cohort::{self, VirtualPatient};
use crate::error::InputError;
use crate::meals::generator::{self, GeneratorSettings};
use crate::meals::{MealEvent, MealSchedule};
use crate::rng::{Rng, Stream};
use crate::toml_input::TomlSource;
use crate::units::MIN_PER_DAY;
use sha2::{Digest, Sha256};
pub use spec::FaultKind;
use spec::{FaultSpec, ScenarioSpec, World};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A file the run read, with its hash (recorded in run.json).
#[derive(Clone, Debug, serde::Serialize)]
pub struct InputFile {
    pub role: &'static str,
    pub path: PathBuf,
    pub sha256: String,
}

/// Where each patient's meals come from.
#[derive(Clone, Debug)]
pub enum Meals {
    Generated(GeneratorSettings),
    Logged {
        events: BTreeMap<String, Vec<MealEvent>>,
        /// Days for every patient; `None`: through each patient's last logged day.
        days: Option<u32>,
    },
}

impl Meals {
    /// The longest simulation of any patient, days.
    pub fn max_days(&self) -> u32 {
        match self {
            Meals::Generated(settings) => settings.max_days,
            Meals::Logged { events, days } => {
                days.unwrap_or_else(|| events.values().map(|e| logged_days(e)).max().unwrap_or(1))
            }
        }
    }

    /// The schedule of one patient: the same in every arm.
    pub fn schedule(&self, patient_id: &str, patient_seed: u64) -> MealSchedule {
        match self {
            Meals::Generated(settings) => {
                generator::generate(*settings, &mut Rng::stream(patient_seed, Stream::Meals))
            }
            Meals::Logged { events, days } => {
                let events = events.get(patient_id).cloned().unwrap_or_default();
                let days = days.unwrap_or_else(|| logged_days(&events));
                let end = days * MIN_PER_DAY;
                MealSchedule {
                    days,
                    events: events.into_iter().filter(|e| e.minutes < end).collect(),
                }
            }
        }
    }
}

/// Days through the last logged event (events sorted by time; at least 1).
fn logged_days(events: &[MealEvent]) -> u32 {
    events.last().map_or(1, |e| e.minutes / MIN_PER_DAY + 1)
}

/// A controller and its settings, ready to build one instance per patient.
#[derive(Clone, Debug, PartialEq)]
// One value per arm, cloned once per patient: its size does not matter.
#[allow(clippy::large_enum_variant)]
pub enum ControllerConfig {
    StandardTherapy(StandardTherapySettings),
    Mpc(MpcSettings),
    /// A controller in another process (`controller = "external"`).
    External(ExternalSettings),
    /// A controller the host program supplies (`controller = "python"`).
    Hosted(Hosted),
}

impl ControllerConfig {
    /// One controller for one patient, told the arm's pramlintide plan for that patient.
    pub fn build(&self, patient: &VirtualPatient, plan: PramlintidePlan) -> Box<dyn Controller> {
        match self {
            ControllerConfig::StandardTherapy(s) => Box::new(StandardTherapy::new(*s)),
            ControllerConfig::External(s) => Box::new(External::start(s, patient, plan)),
            ControllerConfig::Hosted(h) => h.build(patient, plan),
            ControllerConfig::Mpc(s) => {
                let settings = MpcSettings {
                    pramlintide: plan,
                    ..s.clone()
                };
                Box::new(Mpc::new(
                    settings,
                    patient.physiology.weight_kg(),
                    patient.therapy.basal_u_per_h,
                ))
            }
        }
    }
}

/// An arm's pramlintide delivery, before it is made personal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PramlintideArm {
    None,
    FixedRatio {
        mcg_per_u: f64,
    },
    /// mcg/h per U/h of the patient's basal insulin rate (the paper's "x IIR").
    Basal {
        mcg_per_h_per_u_h: f64,
    },
    Independent,
}

impl PramlintideArm {
    /// The plan for one patient. IIR, the insulin infusion rate that basal pramlintide scales
    /// with, is the patient's programmed basal rate (U/h), as in the paper.
    pub fn plan(&self, patient: &VirtualPatient) -> PramlintidePlan {
        match *self {
            PramlintideArm::None => PramlintidePlan::None,
            PramlintideArm::FixedRatio { mcg_per_u } => PramlintidePlan::FixedRatio { mcg_per_u },
            PramlintideArm::Basal { mcg_per_h_per_u_h } => PramlintidePlan::Basal {
                mcg_per_h: mcg_per_h_per_u_h * patient.therapy.basal_u_per_h,
            },
            PramlintideArm::Independent => PramlintidePlan::Independent,
        }
    }
}

#[derive(Clone, Debug)]
pub struct Arm {
    pub name: String,
    pub controller: ControllerConfig,
    pub announce: AnnounceSettings,
    pub pramlintide: PramlintideArm,
    /// Keys a `[[sweeps]]` entry set on this arm (its name carries their values), which no
    /// later route (`--settings`, a calibration parameter) may change.
    pub swept: Vec<&'static str>,
    /// What goes wrong in this arm (`[[hazards]]` and `[safety]`; none by default).
    pub hazards: crate::closed_loop::hazards::HazardPlan,
    /// A `[safety]` design's copy of an arm with a hazard: which arm it copies and which
    /// hazard it adds (None for every other arm).
    pub hazard_arm: Option<hazards::HazardArm>,
}

impl Arm {
    /// The checks that concern the arm as a whole, run after every route that sets its
    /// settings (`[[arms]]`, `[[sweeps]]`, `--settings`, a calibration parameter, `trial mdd
    /// eval`'s flags), so that one value is refused the same way whichever way it came.
    pub fn check_complete(&self) -> Result<(), String> {
        // An external controller decides its own pramlintide, as the aware MPC does.
        let aware = match &self.controller {
            ControllerConfig::Mpc(m) => m.pram_aware,
            ControllerConfig::External(_) | ControllerConfig::Hosted(_) => true,
            ControllerConfig::StandardTherapy(_) => false,
        };
        match self.pramlintide {
            PramlintideArm::Basal { mcg_per_h_per_u_h } if mcg_per_h_per_u_h.is_nan() => {
                Err("pramlintide.delivery = \"basal\" needs pramlintide.mcg_per_h_per_u_h".into())
            }
            PramlintideArm::Independent if !aware => Err(
                "pramlintide.delivery = \"independent\" needs controller = \"mpc\" with \
                 mpc.model = \"aware\" (or an external or python controller)"
                    .into(),
            ),
            _ => Ok(()),
        }
    }

    /// Writes one arm setting as every route does: a key a sweep set is refused, then the
    /// value is checked against the setting's domain and written ([`settings::apply`]). A
    /// route that writes several checks the arm whole once it has them all
    /// ([`Arm::check_complete`]); [`Arm::with_setting`] and [`Arm::with_settings`] do both.
    pub fn set(&mut self, key: &str, value: &settings::Value) -> Result<(), String> {
        self.check_not_swept(key)?;
        settings::apply(self, key, value)
    }

    /// A copy with one setting written and checked whole: a sweep's value, a flag of `trial
    /// mdd eval`, one value of a calibration parameter.
    pub fn with_setting(&self, key: &str, value: &settings::Value) -> Result<Arm, String> {
        let mut arm = self.clone();
        arm.set(key, value)?;
        arm.check_complete()?;
        Ok(arm)
    }

    /// A copy with each `(key, value)` written in order where it acts on the arm as it
    /// stands (after the ones before it), then checked whole if any acted: a settings
    /// fragment's and a calibration setting's route. Also says which of them acted.
    pub fn with_settings<'v>(
        &self,
        entries: impl IntoIterator<Item = (&'v str, &'v settings::Value)>,
    ) -> Result<(Arm, Vec<bool>), ArmSettingError> {
        let mut arm = self.clone();
        let mut acted = Vec::new();
        for (index, (key, value)) in entries.into_iter().enumerate() {
            let acts = settings::find(key).is_some_and(|s| (s.get)(&arm).is_some());
            if acts {
                arm.set(key, value)
                    .map_err(|why| ArmSettingError::Entry { index, why })?;
            }
            acted.push(acts);
        }
        if let Some(first) = acted.iter().position(|&a| a) {
            arm.check_complete()
                .map_err(|why| ArmSettingError::Whole { first, why })?;
        }
        Ok((arm, acted))
    }

    /// Refuses a change of a key a sweep set on this arm.
    pub fn check_not_swept(&self, key: &str) -> Result<(), String> {
        if self.swept.contains(&key) {
            return Err(format!(
                "`{key}` is swept on arm `{}` (its [[sweeps]] entry names the arm by the value); \
                 set it in the sweep's values instead",
                self.name
            ));
        }
        Ok(())
    }
}

/// Why [`Arm::with_settings`] refused: one of the values (`index` into them), or the arm as a
/// whole once they were written (`first`: the first value that acted on it).
#[derive(Debug, PartialEq)]
pub enum ArmSettingError {
    Entry { index: usize, why: String },
    Whole { first: usize, why: String },
}

/// A validated scenario with its cohort and meals loaded.
#[derive(Clone, Debug)]
pub struct Scenario {
    pub name: String,
    pub description: Option<String>,
    pub path: PathBuf,
    pub seed: u64,
    pub patients: Vec<VirtualPatient>,
    pub meals: Meals,
    pub settings: LoopSettings,
    pub arms: Vec<Arm>,
    pub inputs: Vec<InputFile>,
    /// Injected failures (empty in a normal run).
    pub faults: Vec<Fault>,
    /// What the user should hear about a valid scenario (meals left out, ...).
    pub warnings: Vec<String>,
}

/// One injected failure: `patient` fails by `kind` in `arm` (every arm when `None`).
#[derive(Clone, Debug, PartialEq)]
pub struct Fault {
    pub patient: String,
    pub arm: Option<String>,
    pub kind: FaultKind,
}

impl Scenario {
    /// The loop settings of `arm`: the scenario's, with the arm's hazards.
    pub fn settings_of(&self, arm: &Arm) -> std::borrow::Cow<'_, LoopSettings> {
        if arm.hazards.is_empty() {
            std::borrow::Cow::Borrowed(&self.settings)
        } else {
            std::borrow::Cow::Owned(LoopSettings {
                hazards: arm.hazards.clone(),
                ..self.settings.clone()
            })
        }
    }

    /// The fault injected into this (arm, patient), if any.
    pub fn fault(&self, arm: &str, patient: &str) -> Option<FaultKind> {
        self.faults
            .iter()
            .find(|f| f.patient == patient && f.arm.as_deref().is_none_or(|a| a == arm))
            .map(|f| f.kind)
    }
}

pub(crate) fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

pub(crate) fn hashed(role: &'static str, path: &Path) -> Result<InputFile, InputError> {
    let bytes = crate::input_file::read(path, "(file)", crate::input_file::Accept::RegularFile)?;
    Ok(InputFile {
        role,
        path: path.to_path_buf(),
        sha256: sha256_hex(&bytes),
    })
}

pub(crate) fn resolve(base: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}

/// Parses and validates a scenario file, loading its cohort and meal files.
pub fn load(path: &Path) -> Result<Scenario, InputError> {
    load_with(path, None, None)
}

/// As [`load`], with what a command puts in place of the file's own: the cohort CSV
/// `cohort` (`trial run --cohort`) and the world `world` (`trial run --world`, a calibration
/// protocol's `world`), which then joins the run's fingerprinted inputs.
pub fn load_with(
    path: &Path,
    cohort: Option<&Path>,
    world: Option<World>,
) -> Result<Scenario, InputError> {
    let text = crate::input_file::read_to_string(path, "(file)")?;
    let src = TomlSource::new(path, &text);
    let mut spec: ScenarioSpec = src.parse()?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mut inputs = vec![hashed("scenario", path)?];
    if let Some(world) = world {
        // A fault the world's settings cause is reported at the file's own `world` key, or
        // at the file's start when it has none.
        let span = spec.world.as_ref().map_or(0..0, |w| w.span());
        spec.world = Some(toml::Spanned::new(span, world));
        inputs.push(InputFile {
            role: "world",
            path: PathBuf::from(format!("(world {})", world.name())),
            sha256: sha256_hex(world.name().as_bytes()),
        });
    }
    let mut warnings = Vec::new();

    let cohort_path = cohort_path(&src, &spec, base, cohort)?;
    let patients = cohort::load(&cohort_path)?;
    inputs.push(hashed("cohort", &cohort_path)?);

    let meals = meal_log::meals(
        &meal_log::Context {
            toml: src,
            base,
            cohort_path: &cohort_path,
        },
        &spec.meals,
        &patients,
        &mut inputs,
        &mut warnings,
    )?;
    let settings = devices::loop_settings(path, &text, &spec, &patients, meals.max_days())?;

    let arms = arms_and_sweeps(&src, &spec, &mut inputs)?;
    let hazard_plan = hazards::plan(path, &text, &spec.hazards, &patients, meals.max_days())?;
    let arms = hazards::assign(path, &text, arms, &hazard_plan, spec.safety.as_ref())?;
    let faults = faults(path, &text, &spec.faults, &arms, &patients)?;

    let name = scenario_name(&src, &spec, path)?;
    Ok(Scenario {
        name,
        description: spec.description,
        path: path.to_path_buf(),
        seed: spec.seed,
        patients,
        meals,
        settings,
        arms,
        inputs,
        faults,
        warnings,
    })
}

/// The cohort file: `--cohort`'s, else the scenario's `cohort`, which must be a file.
fn cohort_path(
    src: &TomlSource<'_>,
    spec: &ScenarioSpec,
    base: &Path,
    cohort: Option<&Path>,
) -> Result<PathBuf, InputError> {
    let cohort_path = match cohort {
        Some(c) => {
            if let Some(why) = crate::input_file::not_a_file(c) {
                return Err(InputError::arg(
                    "--cohort",
                    format!("cohort file {} {why}", c.display()),
                ));
            }
            c.to_path_buf()
        }
        None => resolve(base, spec.cohort.get_ref()),
    };
    if let Some(why) = crate::input_file::not_a_file(&cohort_path) {
        bail_at!(
            src,
            &spec.cohort,
            "cohort",
            "cohort file {} {why}",
            cohort_path.display()
        );
    }
    Ok(cohort_path)
}

/// The `[[arms]]`, each built through the settings registry, then the `[[sweeps]]` expanded
/// (one sweep per arm).
fn arms_and_sweeps(
    src: &TomlSource<'_>,
    spec: &ScenarioSpec,
    inputs: &mut Vec<InputFile>,
) -> Result<Vec<Arm>, InputError> {
    if spec.arms.get_ref().is_empty() {
        return Err(src.error(
            &spec.arms,
            "arms",
            "a scenario needs at least one [[arms]]".into(),
        ));
    }
    let mut arms: Vec<Arm> = Vec::new();
    for a in spec.arms.get_ref() {
        let arm = arms::build(src, a, inputs)?;
        if arms.iter().any(|x| x.name == arm.name) {
            bail_at!(
                src,
                &a.name,
                "arms.name",
                "arm `{}` is defined twice",
                arm.name
            );
        }
        arms.push(arm);
    }
    let mut swept: Vec<&String> = Vec::new();
    for sweep in &spec.sweeps {
        let name = sweep.arm.get_ref();
        if swept.contains(&name) {
            bail_at!(
                src,
                &sweep.arm,
                "sweeps.arm",
                "arm `{name}` is swept by an earlier [[sweeps]] already: one arm takes one \
                 sweep (to vary a second setting, sweep a copy of the arm under another \
                 name, or give the values as separate arms)"
            );
        }
        swept.push(name);
        arms::expand_sweep(src, &mut arms, sweep)?;
    }
    Ok(arms)
}

/// The scenario's name: its `name`, else its file's stem made a valid name. It is the
/// default output directory (runs/<name>), so it must not be a path.
fn scenario_name(
    src: &TomlSource<'_>,
    spec: &ScenarioSpec,
    path: &Path,
) -> Result<String, InputError> {
    Ok(match &spec.name {
        Some(n) if arms::valid_name(n.get_ref()) => n.get_ref().clone(),
        Some(n) => {
            bail_at!(
                src,
                n,
                "name",
                "`{}`: use letters, digits, `_`, `-` or `.`, starting with a letter or \
                     digit (it names the output directory runs/<name>)",
                n.get_ref()
            );
        }
        None => {
            let stem = path
                .file_stem()
                .map_or("scenario".into(), |s| s.to_string_lossy().to_string());
            let clean: String = stem
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || "_-.".contains(c) {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
            if arms::valid_name(&clean) {
                clean
            } else {
                format!("s{clean}")
            }
        }
    })
}

/// An entry's `patients` list, checked: not empty, every id in the cohort (None: every
/// patient).
fn patient_ids(
    path: &Path,
    text: &str,
    ids: Option<&toml::Spanned<Vec<String>>>,
    field: &str,
    patients: &[VirtualPatient],
) -> Result<Option<Vec<String>>, InputError> {
    let src = TomlSource::new(path, text);
    let Some(ids) = ids else { return Ok(None) };
    if ids.get_ref().is_empty() {
        return Err(src.error(
            ids,
            field,
            "an empty list: leave the key out for every patient".into(),
        ));
    }
    if let Some(bad) = ids
        .get_ref()
        .iter()
        .find(|id| !patients.iter().any(|p| &p.id == *id))
    {
        bail_at!(src, ids, field, "patient `{bad}` is not in the cohort");
    }
    Ok(Some(ids.get_ref().clone()))
}

/// Checks the `[[faults]]` against the arms and the cohort.
fn faults(
    path: &Path,
    text: &str,
    specs: &[FaultSpec],
    arms: &[Arm],
    patients: &[VirtualPatient],
) -> Result<Vec<Fault>, InputError> {
    let src = TomlSource::new(path, text);
    let mut faults = Vec::new();
    for f in specs {
        let patient = f.patient.get_ref();
        if !patients.iter().any(|p| &p.id == patient) {
            bail_at!(
                src,
                &f.patient,
                "faults.patient",
                "patient `{patient}` is not in the cohort"
            );
        }
        let kind = *f.kind.get_ref();
        let is_mpc = |a: &Arm| matches!(a.controller, ControllerConfig::Mpc(_));
        let arm = match &f.arm {
            Some(name) => {
                let Some(arm) = arms.iter().find(|a| &a.name == name.get_ref()) else {
                    bail_at!(
                        src,
                        name,
                        "faults.arm",
                        "there is no arm `{}`",
                        name.get_ref()
                    );
                };
                if kind == FaultKind::QpUnsolvable && !is_mpc(arm) {
                    bail_at!(
                        src,
                        name,
                        "faults.arm",
                        "`qp_unsolvable` needs an MPC arm; `{}` is not",
                        arm.name
                    );
                }
                Some(arm.name.clone())
            }
            None => {
                if kind == FaultKind::QpUnsolvable && !arms.iter().any(is_mpc) {
                    return Err(src.error(
                        &f.kind,
                        "faults.kind",
                        "`qp_unsolvable` needs an MPC arm and this scenario has none".into(),
                    ));
                }
                None
            }
        };
        faults.push(Fault {
            patient: patient.clone(),
            arm,
            kind,
        });
    }
    Ok(faults)
}
