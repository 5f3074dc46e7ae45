//! One patient in one arm, every 5 minutes: plant -> CGM -> (rescue) -> controller -> pumps
//! -> plant. [`simulation::Simulation`] is one period of the loop as a value to advance and
//! [`run_patient`] the whole loop over it; the devices and controllers live in the other
//! submodules, the body in [`crate::plant`], and they know nothing of each other.

pub mod cgm;
pub mod controller;
pub mod hazards;
pub mod meal_detector;
pub mod pump;
pub mod rescue;
pub mod simulation;
pub mod variability;

use crate::cohort::{Physiology, VirtualPatient};
use crate::meals::MealSchedule;
use crate::plant::circadian::Circadian;
use crate::plant::exercise::Session;
use crate::plant::steady_state::{SteadyStateError, steady_state};
use crate::plant::uva_padova::UvaPadovaPlant;
use crate::plant::{OhsuParams, OhsuPlant, Plant, PlantError, PlantSettings};
use crate::rng::{Rng, Stream};
use controller::{Announcement, Controller, PramlintidePlan};
use pump::PumpLimits;
use rescue::RescueSettings;
use simulation::Simulation;

/// Where every patient starts unless the scenario says (OHSU: 160 mg/dL), mg/dL.
pub(crate) const DEFAULT_START_GLUCOSE_MG_DL: f64 = 160.0;

/// Settings shared by every arm of a scenario. `Default` is a scenario that says nothing of
/// them; each part states its own defaults where it is defined.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopSettings {
    /// The plant starts at its steady state for this glucose (OHSU: 160 mg/dL).
    pub start_glucose_mg_dl: f64,
    pub plant: PlantSettings,
    pub sensor: cgm::SensorSettings,
    pub insulin_pump: PumpLimits,
    pub pramlintide_pump: PumpLimits,
    pub rescue: RescueSettings,
    pub exercise: ExercisePlan,
    /// The circadian insulin-sensitivity cycle (off by default).
    pub circadian: Circadian,
    /// Which glucose the outcome metrics are computed on.
    pub outcome_signal: OutcomeSignal,
    /// Free-living variability (`[variability]`; all off by default).
    pub variability: variability::Variability,
    /// What goes wrong (none by default). A scenario's hazards are its arms' (each arm may
    /// have its own: `Scenario::settings_of`), so this is empty in `Scenario::settings`.
    pub hazards: hazards::HazardPlan,
}

impl Default for LoopSettings {
    fn default() -> Self {
        LoopSettings {
            start_glucose_mg_dl: DEFAULT_START_GLUCOSE_MG_DL,
            plant: PlantSettings::default(),
            sensor: cgm::SensorSettings::default(),
            insulin_pump: PumpLimits::DEFAULT_INSULIN,
            pramlintide_pump: PumpLimits::DEFAULT_PRAMLINTIDE,
            rescue: RescueSettings::default(),
            exercise: ExercisePlan::default(),
            circadian: Circadian::default(),
            outcome_signal: OutcomeSignal::default(),
            variability: variability::Variability::default(),
            hazards: hazards::HazardPlan::default(),
        }
    }
}

/// The glucose signal behind the outcome metrics (TIR, LBGI, mean, ...; docs/model.md,
/// "Outcomes"). The controller and the detector always see the CGM.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OutcomeSignal {
    /// The sensor's readings (the paper reports "Mean CGM"): the default.
    #[default]
    Cgm,
    /// The plant's plasma glucose.
    Plasma,
}

impl OutcomeSignal {
    pub const ALL: [OutcomeSignal; 2] = [OutcomeSignal::Cgm, OutcomeSignal::Plasma];

    pub fn name(self) -> &'static str {
        match self {
            OutcomeSignal::Cgm => "cgm",
            OutcomeSignal::Plasma => "plasma",
        }
    }

    /// As a table header says it.
    pub fn label(self) -> &'static str {
        match self {
            OutcomeSignal::Cgm => "CGM",
            OutcomeSignal::Plasma => "plasma glucose",
        }
    }
}

/// A scenario's exercise sessions, each for every patient (`None`) or for the listed ids.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ExercisePlan {
    pub sessions: Vec<(Option<Vec<String>>, Session)>,
}

impl ExercisePlan {
    /// The sessions of one patient, by onset.
    pub fn for_patient(&self, id: &str) -> Vec<Session> {
        let mut out: Vec<Session> = self
            .sessions
            .iter()
            .filter(|(who, _)| who.as_ref().is_none_or(|ids| ids.iter().any(|i| i == id)))
            .map(|(_, s)| *s)
            .collect();
        out.sort_by_key(|s| s.onset_min);
        out
    }
}

/// Which meals the user announces, and how late.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnnounceSettings {
    /// Probability that a meal is announced (0 = none, 1 = all).
    pub fraction: f64,
    /// Minutes between the meal and its announcement.
    pub delay_min: u32,
}

impl Default for AnnounceSettings {
    /// Every meal announced, on time.
    fn default() -> Self {
        AnnounceSettings {
            fraction: 1.0,
            delay_min: 0,
        }
    }
}

/// What happened at every control period (index k is minute 5k).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trace {
    pub cgm_mg_dl: Vec<f64>,
    pub plasma_glucose_mg_dl: Vec<f64>,
    /// Delivered during the period, U.
    pub insulin_u: Vec<f64>,
    /// Delivered during the period, mcg.
    pub pramlintide_mcg: Vec<f64>,
    /// Meal carbohydrate eaten during the period, g.
    pub carbs_g: Vec<f64>,
    /// Rescue carbohydrate eaten during the period, g.
    pub rescue_g: Vec<f64>,
    /// Meal bolus chosen by the detector at this period, U (0 when it did not fire or
    /// there is no detector).
    pub mdd_bolus_u: Vec<f64>,
    /// Intensity of the exercise session in progress at this period, % VO2max (0 = none).
    pub exercise_pct_vo2max: Vec<f64>,
    /// The arm's hazards by name (empty: none), and per period those in effect, as bits of
    /// their positions in `hazards`.
    pub hazards: Vec<String>,
    pub hazard_mask: Vec<u64>,
}

impl Trace {
    /// How many per-period series a trace has (the part files and traces.parquet keep them in
    /// [`Trace::series`] order).
    pub const SERIES: usize = 8;

    /// The per-period series' columns in traces.parquet, in [`Trace::series`] order.
    pub const SERIES_COLUMNS: [&'static str; Trace::SERIES] = [
        "cgm_mg_dl",
        "plasma_glucose_mg_dl",
        "insulin_u",
        "pramlintide_mcg",
        "carbs_g",
        "rescue_g",
        "mdd_bolus_u",
        "exercise_pct_vo2max",
    ];

    /// The per-period series, in the order of [`Trace::SERIES_COLUMNS`].
    pub fn series(&self) -> [&Vec<f64>; Trace::SERIES] {
        [
            &self.cgm_mg_dl,
            &self.plasma_glucose_mg_dl,
            &self.insulin_u,
            &self.pramlintide_mcg,
            &self.carbs_g,
            &self.rescue_g,
            &self.mdd_bolus_u,
            &self.exercise_pct_vo2max,
        ]
    }

    /// The hazards in effect in period `k`, joined by `+` ("" for none).
    pub fn hazard_label(&self, k: usize) -> String {
        let mask = self.hazard_mask.get(k).copied().unwrap_or(0);
        self.hazards
            .iter()
            .enumerate()
            .filter(|(i, _)| mask & (1 << i) != 0)
            .map(|(_, n)| n.as_str())
            .collect::<Vec<_>>()
            .join("+")
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct LoopResult {
    pub days: u32,
    pub trace: Trace,
    pub rescues: u32,
    /// Periods in which the controller fell back to a safe action.
    pub fallbacks: u32,
    /// Meal detections, if the controller has a detector (`None` otherwise).
    pub detections: Option<Vec<meal_detector::Detection>>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LoopError {
    #[error("cannot start: {0}")]
    Start(#[from] SteadyStateError),
    #[error(transparent)]
    Plant(#[from] PlantError),
    #[error("{0}")]
    Setting(String),
    #[error("{0}")]
    Controller(String),
}

/// Meals the user will announce, in announcement order (drawn from the patient's own stream,
/// one draw per meal whatever the fraction, so arms with different fractions stay paired).
pub(crate) fn announcements(
    schedule: &MealSchedule,
    a: AnnounceSettings,
    patient_seed: u64,
) -> Vec<(u32, Announcement)> {
    let mut rng = Rng::stream(patient_seed, Stream::Announcements);
    let mut out: Vec<(u32, Announcement)> = schedule
        .events
        .iter()
        .filter_map(|e| {
            let announced = rng.uniform() < a.fraction;
            announced.then(|| {
                (
                    e.minutes + a.delay_min,
                    Announcement {
                        meal_time_min: e.minutes,
                        carbs_g: e.carbs_g,
                    },
                )
            })
        })
        .collect();
    out.sort_by_key(|(t, _)| *t);
    out
}

/// The patient's body at its starting state: an OHSU patient at its steady state for
/// `start_glucose_mg_dl`, a UVA/Padova patient at its own basal steady state.
pub(crate) fn build_plant(
    patient: &VirtualPatient,
    settings: &LoopSettings,
) -> Result<Box<dyn Plant>, LoopError> {
    Ok(match &patient.physiology {
        Physiology::Ohsu(p) => {
            let params = OhsuParams::from_physiology(p);
            let start = steady_state(&params, settings.start_glucose_mg_dl)?;
            Box::new(OhsuPlant::new(params, settings.plant, start.state))
        }
        Physiology::UvaPadova(p) => Box::new(UvaPadovaPlant::new(
            (**p).clone(),
            settings.plant.gut_slowing,
            settings.plant.rk4_substep_min,
        )),
    })
}

/// Simulates one patient under one controller for the schedule's days: a loop over
/// [`Simulation::step`].
///
/// Carbohydrate eaten at any minute of a period is given at the period's start (the control
/// grid is 5 min); doses are delivered evenly across the period.
pub fn run_patient(
    patient: &VirtualPatient,
    schedule: &MealSchedule,
    settings: &LoopSettings,
    announce: AnnounceSettings,
    pram: PramlintidePlan,
    controller: &mut dyn Controller,
    patient_seed: u64,
) -> Result<LoopResult, LoopError> {
    let mut sim = Simulation::new(patient, schedule, settings, announce, pram, patient_seed)?;
    while !sim.is_done() {
        sim.step(controller)?;
    }
    Ok(sim.finish(Some(controller)))
}
