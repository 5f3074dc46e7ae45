//! `trial._trial`, the native module of the Python package (python/trial/__init__.py wraps
//! it; python/README.md documents it). Everything goes through the library's own paths: a
//! run is `run::execute`, as `trial run` does it, so its tables are the command's bytes;
//! `Env` is the library's `Simulation` stepped from Python; a Python object is an arm's
//! controller through the `hosted` slot, speaking the messages of
//! `closed_loop::controller::protocol` (the same as an external program's).

use pyo3::create_exception;
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyList, PyTuple};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
use trial::closed_loop::controller::hosted::{ControllerFactory, Failed};
use trial::closed_loop::controller::mpc::IobCurve;
use trial::closed_loop::controller::{Command, Controller, Observation, PramlintidePlan, protocol};
use trial::closed_loop::simulation::Simulation;
use trial::cohort::VirtualPatient;
use trial::error::{Failure, InputError};
use trial::run::job::Job;
use trial::run::{Overrides, RunRequest};
use trial::scenario::ControllerConfig;
use trial::units::CONTROL_PERIOD_MIN;

create_exception!(
    _trial,
    TrialError,
    PyValueError,
    "Refused input: the message names the file, line and field, as the command line's does."
);

fn input_error(e: InputError) -> PyErr {
    TrialError::new_err(e.to_string())
}

fn failure(e: Failure) -> PyErr {
    match e {
        Failure::Input(e) => input_error(e),
        Failure::Io(e) => PyOSError::new_err(format!("{e:#}")),
    }
}

/// Runs a scenario file into `out` as `trial run` does; returns the number of failed
/// (arm, patient) rows. `controllers` maps each `controller = "python"` arm to its object.
#[pyfunction]
#[pyo3(signature = (scenario, out, threads=None, settings=None, cohort=None, traces=false, resume=false, controllers=None))]
#[allow(clippy::too_many_arguments)]
fn run(
    py: Python<'_>,
    scenario: PathBuf,
    out: PathBuf,
    threads: Option<usize>,
    settings: Option<PathBuf>,
    cohort: Option<PathBuf>,
    traces: bool,
    resume: bool,
    controllers: Option<Bound<'_, PyDict>>,
) -> PyResult<usize> {
    let t0 = Instant::now();
    let mut s = trial::run::load_scenario(
        &scenario,
        Overrides {
            settings: settings.as_deref(),
            cohort: cohort.as_deref(),
            ..Overrides::default()
        },
    )
    .map_err(input_error)?;
    let mut given: Vec<(String, Py<PyAny>)> = Vec::new();
    if let Some(c) = &controllers {
        for (k, v) in c.iter() {
            given.push((k.extract()?, v.unbind()));
        }
    }
    for (name, _) in &given {
        let hosted = s
            .arms
            .iter()
            .any(|a| &a.name == name && matches!(a.controller, ControllerConfig::Hosted(_)));
        if !hosted {
            return Err(TrialError::new_err(format!(
                "{}: controllers: `{name}` is not an arm with controller = \"python\"",
                scenario.display()
            )));
        }
    }
    for arm in &mut s.arms {
        if let ControllerConfig::Hosted(h) = &mut arm.controller
            && let Some((_, obj)) = given.iter().find(|(n, _)| *n == arm.name)
        {
            h.factory = Some(Arc::new(PythonFactory {
                object: obj.clone_ref(py),
            }));
        }
    }
    let pool = trial::cli::thread_pool(threads).map_err(failure)?;
    let request = RunRequest {
        out,
        traces,
        shard: None,
        resume,
        // A Python controller's code is not among the fingerprinted inputs: start afresh
        // unless asked to resume.
        restart: !resume,
        keep_parts: false,
        progress: false,
        shared: None,
        cancel: Some(Arc::new(AtomicBool::new(false))),
        builds: trial::build::Builds::ThisOnly,
    };
    // The run goes on in a thread of its own while this one, the interpreter's, looks for
    // Ctrl-C every SIGNAL_POLL: then no further job starts, the running ones finish into the
    // journal (resume=True continues), and KeyboardInterrupt is raised. Workers take the
    // interpreter in turn for Python controllers; the rest runs in parallel.
    let cancel = request.cancel.clone().expect("set above");
    let mut interrupt: Option<PyErr> = None;
    let report = py.detach(|| {
        std::thread::scope(|scope| {
            let run = scope.spawn(|| trial::run::execute(s, &request, &pool, t0));
            while !run.is_finished() {
                std::thread::sleep(SIGNAL_POLL);
                if interrupt.is_none()
                    && let Err(e) = Python::attach(|py| py.check_signals())
                {
                    cancel.store(true, Ordering::Relaxed);
                    interrupt = Some(e);
                }
            }
            run.join()
        })
    });
    let report = match report {
        Ok(r) => r,
        Err(panic) => std::panic::resume_unwind(panic),
    };
    if let Some(e) = interrupt {
        return Err(e);
    }
    Ok(report.map_err(failure)?.failed)
}

/// How often a run looks for Ctrl-C (KeyboardInterrupt).
const SIGNAL_POLL: std::time::Duration = std::time::Duration::from_millis(50);

/// Makes one Python controller per patient: a deep copy of the user's object, reset with
/// the patient (patients run in parallel, each with its own state).
struct PythonFactory {
    object: Py<PyAny>,
}

impl ControllerFactory for PythonFactory {
    fn build(&self, patient: &VirtualPatient, plan: PramlintidePlan) -> Box<dyn Controller> {
        let made = Python::attach(|py| -> PyResult<Py<PyAny>> {
            let copy = py
                .import("copy")?
                .call_method1("deepcopy", (self.object.bind(py),))?;
            let reset = json_to_py(py, &protocol::reset_message(patient, plan))?;
            copy.call_method1("reset", (reset,))?;
            Ok(copy.unbind())
        });
        match made {
            Ok(object) => Box::new(PythonController {
                object,
                failure: None,
            }),
            Err(e) => Box::new(Failed(format!("python controller: reset: {e}"))),
        }
    }
}

fn json_to_py<'py>(py: Python<'py>, text: &str) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (text,))
}

/// A user's Python object as a controller: `step(observation: dict)` returns the insulin in
/// U, or `(insulin_u, pramlintide_mcg)`, or a dict with those keys.
struct PythonController {
    object: Py<PyAny>,
    failure: Option<String>,
}

/// The name of a value's type (`bool`, numpy's `bool_`, pandas' `NAType`).
fn type_name(v: &Bound<'_, PyAny>) -> String {
    v.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_default()
}

/// Python's bool or numpy's (`bool_`, named `bool` since numpy 2): a truth value, never a
/// number, though both convert to 1.
fn is_bool(v: &Bound<'_, PyAny>) -> bool {
    v.is_instance_of::<PyBool>() || matches!(type_name(v).as_str(), "bool" | "bool_")
}

/// A controller's answer as doses (a bool is not a dose, though Python counts True as 1).
fn doses(answer: &Bound<'_, PyAny>) -> Result<(f64, f64), String> {
    let number = |v: Bound<'_, PyAny>| -> Result<f64, String> {
        if is_bool(&v) {
            return Err(format!("`{v}` is a bool, not a number of units"));
        }
        v.extract::<f64>()
            .map_err(|_| format!("`{}` is not a number", trial::error::quoted(&v.to_string())))
    };
    if let Ok(d) = answer.cast::<PyDict>() {
        for key in d.keys() {
            let key = key.to_string();
            if key != "insulin_u" && key != "pramlintide_mcg" {
                return Err(format!(
                    "the dict has a key `{}`: an answer has only insulin_u and pramlintide_mcg",
                    trial::error::quoted(&key)
                ));
            }
        }
        let get = |k: &str| d.get_item(k).ok().flatten();
        let insulin = get("insulin_u").ok_or("the dict has no `insulin_u`")?;
        let pram = get("pramlintide_mcg");
        return Ok((
            number(insulin)?,
            pram.map(number).transpose()?.unwrap_or(0.0),
        ));
    }
    if let Ok(t) = answer.cast::<PyTuple>() {
        if t.len() != 2 {
            return Err("a tuple answer is (insulin_u, pramlintide_mcg)".into());
        }
        return Ok((
            number(t.get_item(0).expect("len 2"))?,
            number(t.get_item(1).expect("len 2"))?,
        ));
    }
    Ok((number(answer.clone())?, 0.0))
}

impl Controller for PythonController {
    fn step(&mut self, obs: &Observation<'_>) -> Command {
        if self.failure.is_some() {
            return Command::default();
        }
        let answer = Python::attach(|py| -> Result<Command, String> {
            let message =
                json_to_py(py, &protocol::step_message(obs)).map_err(|e| e.to_string())?;
            let answer = self
                .object
                .bind(py)
                .call_method1("step", (message,))
                .map_err(|e| format!("step raised {e}"))?;
            let (insulin, pram) = doses(&answer)
                .map_err(|why| format!("its answer at minute {}: {why}", obs.time_min))?;
            protocol::checked_command(insulin, pram, obs.time_min)
        });
        match answer {
            Ok(c) => c,
            Err(why) => {
                self.failure = Some(format!("python controller: {why}"));
                Command::default()
            }
        }
    }

    fn failure(&self) -> Option<String> {
        self.failure.clone()
    }
}

/// `trial compare`: writes compare.csv and compare.md (into `out`, default the first run's
/// directory) and returns the Markdown.
#[pyfunction]
#[pyo3(signature = (run, run2=None, arms=None, metrics=None, out=None))]
fn compare(
    run: PathBuf,
    run2: Option<PathBuf>,
    arms: Option<Vec<String>>,
    metrics: Option<Vec<String>>,
    out: Option<PathBuf>,
) -> PyResult<String> {
    trial::compare::into_dir(
        &run,
        run2.as_deref(),
        arms.as_deref(),
        metrics.as_deref(),
        out.as_deref(),
    )
    .map_err(failure)
}

/// A scenario given as JSON (from a Python dict) as TOML, written by the TOML writer (any
/// string or key is quoted as TOML requires).
use trial::twin::fit::FitOptions;

/// Fits a twin to the record at `record` into `out`, as `trial twin fit` does; returns the
/// lines the command prints.
#[pyfunction]
#[pyo3(signature = (record, weight_kg, out, draws=None, walkers=None, burn_in=None, iterations=None, seed=1, days=None, base=None, population=None, threads=None))]
#[allow(clippy::too_many_arguments)]
fn twin_fit(
    record: PathBuf,
    weight_kg: f64,
    out: PathBuf,
    draws: Option<usize>,
    walkers: Option<usize>,
    burn_in: Option<usize>,
    iterations: Option<usize>,
    seed: u64,
    days: Option<f64>,
    base: Option<String>,
    population: Option<PathBuf>,
    threads: Option<usize>,
) -> PyResult<Vec<String>> {
    trial::cli::twin_cmd::fit_into(&trial::cli::twin_cmd::FitArgs {
        record,
        weight_kg,
        model: "uva_padova".into(),
        population,
        base,
        days,
        draws: draws.unwrap_or(FitOptions::DEFAULT_DRAWS),
        walkers: walkers.unwrap_or(FitOptions::DEFAULT_WALKERS),
        burn_in: burn_in.unwrap_or(FitOptions::DEFAULT_BURN_IN),
        iterations: iterations.unwrap_or(FitOptions::DEFAULT_ITERATIONS),
        seed,
        threads,
        out,
    })
    .map_err(failure)
}

#[pyfunction]
fn scenario_toml(json: &str) -> PyResult<String> {
    let value: serde_json::Value = serde_json::from_str(json)
        .map_err(|e| TrialError::new_err(format!("the scenario dict is not plain data: {e}")))?;
    toml::to_string(&value).map_err(|e| {
        TrialError::new_err(format!("the scenario dict cannot be written as TOML: {e}"))
    })
}

/// The settings registry, as `trial settings` shows it: one dict per key.
#[pyfunction]
fn settings(py: Python<'_>) -> PyResult<Bound<'_, PyList>> {
    let out = PyList::empty(py);
    let arms = trial::scenario::default_arms();
    let world = trial::closed_loop::LoopSettings::default();
    for s in trial::scenario::settings::all() {
        let d = PyDict::new(py);
        d.set_item("key", s.key)?;
        d.set_item(
            "scope",
            if s.is_scenario_wide() {
                "scenario"
            } else {
                "arm"
            },
        )?;
        d.set_item("values", s.domain.describe())?;
        d.set_item("unit", s.unit)?;
        d.set_item("default", s.value_in(&world, &arms).map(|v| v.toml()))?;
        d.set_item("meaning", s.doc)?;
        out.append(d)?;
    }
    Ok(out)
}

/// The outcome metrics of a CGM series sampled every `sample_min` minutes. A gap is None or
/// NaN (pandas' missing value), as an empty cell is in a CGM file; a bool, an infinity or
/// a reading outside the CLI's plausible range is refused, as in a file.
#[pyfunction]
#[pyo3(signature = (cgm, sample_min=5.0))]
fn metrics<'py>(
    py: Python<'py>,
    cgm: &Bound<'py, PyAny>,
    sample_min: f64,
) -> PyResult<Bound<'py, PyDict>> {
    if !(sample_min.is_finite() && sample_min > 0.0) {
        return Err(TrialError::new_err(format!(
            "sample_min: {} is not a positive number of minutes",
            trial::error::number(sample_min)
        )));
    }
    let (low, high) = trial::metrics::cgm_file::PLAUSIBLE_MG_DL;
    let mut samples = Vec::new();
    for (i, item) in cgm.try_iter()?.enumerate() {
        let item = item?;
        // None, and pandas' NA, are gaps (NaN too, below).
        if item.is_none() || type_name(&item) == "NAType" {
            samples.push(None);
            continue;
        }
        if is_bool(&item) {
            return Err(TrialError::new_err(format!(
                "cgm[{i}]: `{item}` is a bool, not a glucose reading"
            )));
        }
        let v: f64 = item.extract().map_err(|_| {
            TrialError::new_err(format!(
                "cgm[{i}]: `{}` is not a number",
                trial::error::quoted(&item.to_string())
            ))
        })?;
        if v.is_nan() {
            samples.push(None);
        } else if (low..=high).contains(&v) {
            samples.push(Some(v));
        } else {
            return Err(TrialError::new_err(format!(
                "cgm[{i}]: {} mg/dL is outside [{low}, {high}], the readings a CGM file may hold",
                trial::error::number(v)
            )));
        }
    }
    let outcome = trial::metrics::from_cgm(&samples, sample_min);
    let d = PyDict::new(py);
    for (name, v) in trial::metrics::COLUMNS.iter().zip(outcome.values) {
        d.set_item(*name, v)?;
    }
    Ok(d)
}

/// One patient of a scenario, stepped from Python every 5 minutes with the scenario's own
/// sensor, pumps, meals, rescue, exercise and circadian cycle (python/README.md).
#[pyclass(unsendable)]
struct Env {
    sim: Option<Simulation>,
    scenario: trial::scenario::Scenario,
    arm_index: usize,
    patient_index: usize,
    /// The trial seed the patient's random streams come from (the scenario's, or the last
    /// given to `reset(seed=)`).
    trial_seed: u64,
    /// The insulin-on-board curve `info` reports: the arm's ([`Job::iob_curve`]).
    iob_curve: IobCurve,
    /// Control periods of the simulation under the current trial seed.
    periods: usize,
}

#[pymethods]
impl Env {
    #[new]
    #[pyo3(signature = (scenario, patient, arm=None, cohort=None, seed=None))]
    fn new(
        scenario: PathBuf,
        patient: String,
        arm: Option<String>,
        cohort: Option<PathBuf>,
        seed: Option<u64>,
    ) -> PyResult<Self> {
        let s = trial::run::load_scenario(
            &scenario,
            Overrides {
                cohort: cohort.as_deref(),
                seed,
                ..Overrides::default()
            },
        )
        .map_err(input_error)?;
        let patient_index = s
            .patients
            .iter()
            .position(|p| p.id == patient)
            .ok_or_else(|| {
                TrialError::new_err(format!("patient: `{patient}` is not in the cohort"))
            })?;
        let arm_index = match &arm {
            Some(name) => s.arms.iter().position(|a| &a.name == name).ok_or_else(|| {
                TrialError::new_err(format!(
                    "arm: `{name}` is not an arm of {}",
                    scenario.display()
                ))
            })?,
            None => 0,
        };
        let mut env = Env {
            sim: None,
            trial_seed: s.seed,
            scenario: s,
            arm_index,
            patient_index,
            iob_curve: IobCurve::Linear4h,
            periods: 0,
        };
        let job = env.job();
        (env.iob_curve, env.periods) = (job.iob_curve(), periods_of(&job));
        Ok(env)
    }

    /// Starts the patient afresh; returns the first observation. With `seed`, the patient's
    /// random streams (meals, sensor, ...) are drawn from that trial seed, as `trial run
    /// --seed` would draw them; without, from the last seed given (or the scenario's).
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyAny>> {
        if let Some(seed) = seed {
            self.trial_seed = seed;
        }
        let job = self.job();
        let sim = job
            .simulation()
            .map_err(|e| TrialError::new_err(e.to_string()))?;
        self.periods = periods_of(&job);
        self.sim = Some(sim);
        self.observe(py)
    }

    /// Gives this period's doses; returns (observation, info, done). The observation is of
    /// the next period (None when done).
    #[pyo3(signature = (insulin_u, pramlintide_mcg=0.0))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        insulin_u: f64,
        pramlintide_mcg: f64,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyDict>, bool)> {
        let sim = self
            .sim
            .as_mut()
            .ok_or_else(|| TrialError::new_err("call reset() before step()"))?;
        if sim.is_done() {
            return Err(TrialError::new_err("the simulation is over: call reset()"));
        }
        let time = sim.time_min();
        let command = protocol::checked_command(insulin_u, pramlintide_mcg, time)
            .map_err(TrialError::new_err)?;
        let info = PyDict::new(py);
        info.set_item("time_min", time)?;
        info.set_item("plasma_glucose_mg_dl", sim.plasma_glucose_mg_dl())?;
        info.set_item("carbs_g", sim.carbs_g())?;
        info.set_item("rescue_g", sim.rescue_g())?;
        let delivered = sim
            .deliver(command)
            .map_err(|e| TrialError::new_err(e.to_string()))?;
        info.set_item("insulin_u", delivered.insulin_u)?;
        info.set_item("pramlintide_mcg", delivered.pramlintide_mcg)?;
        // Insulin on board above the patient's basal, as the arm's MPC counts it (its
        // `iob_curve`; `linear_4h` for other controllers).
        let basal_step_u = self.scenario.patients[self.patient_index]
            .therapy
            .basal_u_per_h
            * f64::from(CONTROL_PERIOD_MIN)
            / 60.0;
        info.set_item(
            "insulin_on_board_u",
            self.iob_curve
                .on_board_u(&sim.history().insulin_u, basal_step_u),
        )?;
        let done = sim.is_done();
        let obs = if done {
            py.None().into_bound(py)
        } else {
            self.observe(py)?
        };
        Ok((obs, info, done))
    }

    /// Control periods in the whole simulation.
    #[getter]
    fn periods(&self) -> usize {
        self.periods
    }
}

/// Control periods in a job's whole simulation.
fn periods_of(job: &Job<'_>) -> usize {
    (job.schedule.duration_min() / CONTROL_PERIOD_MIN) as usize
}

impl Env {
    /// The patient's job under the current trial seed: the one set-up the engine uses.
    fn job(&self) -> Job<'_> {
        Job::with_trial_seed(
            &self.scenario,
            &self.scenario.arms[self.arm_index],
            &self.scenario.patients[self.patient_index],
            self.trial_seed,
        )
    }

    fn observe<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let sim = self.sim.as_mut().expect("reset");
        sim.begin();
        let message = protocol::step_message(&sim.observation());
        json_to_py(py, &message)
    }
}

#[pymodule]
fn _trial(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("TrialError", m.py().get_type::<TrialError>())?;
    m.add("PROTOCOL_VERSION", protocol::PROTOCOL_VERSION)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(settings, m)?)?;
    m.add_function(wrap_pyfunction!(metrics, m)?)?;
    m.add_function(wrap_pyfunction!(compare, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_toml, m)?)?;
    m.add_function(wrap_pyfunction!(twin_fit, m)?)?;
    m.add_class::<Env>()?;
    Ok(())
}
