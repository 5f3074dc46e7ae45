//! `trial report RUN [RUN2]`: one self-contained HTML page of a run, or of two runs of one
//! cohort (inline CSS and SVG, no script or font from the network), for readers of trials
//! rather than of CSV. It shows:
//! - the scenario as run (`run.json`, and the scenario file when it is unchanged);
//! - per arm, the consensus time-in-ranges bar ([`tir`]) and the outcome table;
//! - `trial compare`'s paired differences as a forest plot ([`forest`]);
//! - with traces: each arm's ambulatory glucose profile ([`agp`]), one meal under every arm
//!   ([`meal`]), per-patient small multiples of daily TIR ([`daily`]), and each patient's
//!   trace ([`strip`]), linked from the patient's row;
//! - per `--calibration`, every published cell against that protocol's band ([`bands`]).
//!
//! [`plot`] draws the meal and profile figures as SVG, for this page and for `trial plot`.
//!
//! Every figure ([`figure::Figure`]) has a text alternative and a table of the numbers it
//! draws. A small inline script records script errors, each figure's drawn size and links
//! that lead nowhere in `#trial-selfcheck`, which the browser test reads (tests/suite/report.rs).

pub mod agp;
pub mod bands;
pub mod daily;
pub mod figure;
pub mod forest;
pub mod meal;
pub mod pdf;
pub mod plot;
pub mod strip;
pub mod tir;

use crate::closed_loop::OutcomeSignal;
use crate::error::InputError;
use crate::metrics::columns;
use crate::run::record::RunRecord;
use crate::run::trace_reader::{ArmTrace, Traces};
use crate::table::parquet::ParquetFile;
use figure::{Figure, cell, esc};
use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// The outcome table's rows (summary columns `<name>_mean`), labelled by their short labels
/// ([`crate::metrics::columns`]).
const OUTCOMES: [&str; 12] = [
    columns::BELOW_54,
    columns::BELOW_70,
    columns::TIR,
    columns::ABOVE_180,
    columns::ABOVE_250,
    "lbgi",
    "hbgi",
    "mean_mg_dl",
    "sd_mg_dl",
    "cv_pct",
    "insulin_u_per_day",
    "pramlintide_mcg_per_day",
];

/// A figure's numbers fold away from this many rows.
const FOLD_ROWS: usize = 13;

/// What to report.
#[derive(Clone, Debug, Default)]
pub struct Request {
    /// One run, or two runs of the same cohort (the second compared with the first).
    pub runs: Vec<PathBuf>,
    /// Calibration output directories (their predictions.csv).
    pub calibrations: Vec<PathBuf>,
    /// The meal figure's patient and meal minute (default: [`meal::default_meal`]).
    pub patient: Option<String>,
    pub meal_min: Option<f64>,
}

/// One run directory, read.
struct Run {
    dir: PathBuf,
    record: RunRecord,
    summary: ParquetFile,
    /// Its patients.parquet.
    patients: ParquetFile,
    /// Arms in the summary's order.
    arms: Vec<String>,
    /// Every trace's glucose (the columns the figures of every patient draw), or None for a
    /// run without traces.
    traces: Option<Traces>,
    /// The meals of every trace, for the meal figure's default (`meal::default_meal_of`).
    meals: meal::MealIndex,
}

impl Run {
    /// Reads a run; with `glucose_of` (the page's outcome signal), its traces' minutes, CGM
    /// and that signal's glucose, one trace at a time, with each trace's meal minutes. The
    /// other columns are read for the meal figure's patient alone ([`Runs::meal_traces`]),
    /// so that the page holds two or three numbers a step, not ten.
    fn read(dir: &Path, glucose_of: Option<OutcomeSignal>) -> Result<Run, InputError> {
        let record = RunRecord::load(dir)?;
        let summary = ParquetFile::read(&dir.join("summary.parquet"), "")?;
        let patients = ParquetFile::read(&dir.join("patients.parquet"), "")?;
        let arms = summary.text("arm")?;
        let mut meals: meal::MealIndex = Vec::new();
        let traces = match glucose_of {
            Some(signal) if crate::run::trace_reader::has_traces(dir) => {
                let mut columns = vec!["cgm_mg_dl", "carbs_g", "rescue_g"];
                if signal == OutcomeSignal::Plasma {
                    columns.push("plasma_glucose_mg_dl");
                }
                let mut traces: Traces = Vec::new();
                let file = crate::run::trace_reader::TraceFile::open(dir)?;
                file.each(&columns, &|_| true, &mut |arm, patient, mut t| {
                    if traces.last().is_none_or(|(a, _)| a != arm) {
                        traces.push((arm.to_string(), BTreeMap::new()));
                        meals.push((arm.to_string(), BTreeMap::new()));
                    }
                    let minutes = meal::meal_minutes(&t);
                    (t.carbs_g, t.rescue_g) = (Vec::new(), Vec::new());
                    let last = traces.len() - 1;
                    traces[last].1.insert(patient.to_string(), t);
                    meals[last].1.insert(patient.to_string(), minutes);
                    Ok(())
                })?;
                Some(traces)
            }
            _ => None,
        };
        Ok(Run {
            dir: dir.to_path_buf(),
            record,
            summary,
            patients,
            arms,
            traces,
            meals,
        })
    }

    /// The mean of summary column `<name>_mean` per arm (NaN where empty).
    fn means(&self, name: &str) -> Result<Vec<f64>, InputError> {
        Ok(self
            .summary
            .numbers(&format!("{name}_mean"))?
            .into_iter()
            .map(|v| v.unwrap_or(f64::NAN))
            .collect())
    }
}

/// The runs of a page, with their arms labelled: the arm's name for one run, `arm (run N)`
/// for two.
struct Runs(Vec<Run>);

impl Runs {
    fn label(&self, run: usize, arm: &str) -> String {
        if self.0.len() == 1 {
            arm.to_string()
        } else {
            format!("{arm} (run {})", run + 1)
        }
    }

    /// Every (run, arm) in order, labelled.
    fn arms(&self) -> Vec<(usize, String, String)> {
        self.0
            .iter()
            .enumerate()
            .flat_map(|(r, run)| run.arms.iter().map(move |a| (r, a.clone())))
            .map(|(r, a)| (r, a.clone(), self.label(r, &a)))
            .collect()
    }

    /// Summary means of every labelled arm.
    fn means(&self, name: &str) -> Result<Vec<f64>, InputError> {
        let mut out = Vec::new();
        for run in &self.0 {
            out.extend(run.means(name)?);
        }
        Ok(out)
    }

    /// Every run's traces with labelled arms (moved out of the runs, not copied), or None
    /// when no run has any; and their meals, labelled alike.
    fn take_traces(&mut self) -> Option<(Traces, meal::MealIndex)> {
        let (mut out, mut meals): (Traces, meal::MealIndex) = (Vec::new(), Vec::new());
        for r in 0..self.0.len() {
            for (arm, by_patient) in self.0[r].traces.take().into_iter().flatten() {
                out.push((self.label(r, &arm), by_patient));
            }
            for (arm, by_patient) in std::mem::take(&mut self.0[r].meals) {
                meals.push((self.label(r, &arm), by_patient));
            }
        }
        (!out.is_empty()).then_some((out, meals))
    }

    /// Every column the meal figure draws of `patient`'s traces, arms as in `traces` (an arm
    /// without the patient's trace keeps no entry for it), read anew from each run's file.
    fn meal_traces(&self, traces: &Traces, patient: &str) -> Result<Traces, InputError> {
        // Not the hazards, which no figure shows.
        let drawn: Vec<&str> = crate::run::trace_reader::all_columns()
            .into_iter()
            .filter(|c| *c != "hazard")
            .collect();
        let mut found: BTreeMap<String, ArmTrace> = BTreeMap::new();
        for (r, run) in self.0.iter().enumerate() {
            if !crate::run::trace_reader::has_traces(&run.dir) {
                continue;
            }
            let file = crate::run::trace_reader::TraceFile::open(&run.dir)?;
            file.each(&drawn, &|_| true, &mut |arm, p, t| {
                if p == patient {
                    found.insert(self.label(r, arm), t);
                }
                Ok(())
            })?;
        }
        Ok(traces
            .iter()
            .map(|(label, _)| {
                let mut by = BTreeMap::new();
                if let Some(t) = found.remove(label) {
                    by.insert(patient.to_string(), t);
                }
                (label.clone(), by)
            })
            .collect())
    }

    /// The signal the outcomes are on, as a label ("CGM", or both runs' when they differ).
    fn signal_label(&self) -> String {
        let mut labels: Vec<&str> = self
            .0
            .iter()
            .map(|r| r.record.outcome_signal.label())
            .collect();
        labels.dedup();
        labels.join(" / ")
    }
}

/// The report page of `request`.
pub fn page(request: &Request) -> Result<String, InputError> {
    // The first run's outcome signal is the one the patients' figures draw.
    let signal = match request.runs.first() {
        Some(d) => RunRecord::load(d)?.outcome_signal,
        None => OutcomeSignal::default(),
    };
    let mut runs = Runs(
        request
            .runs
            .iter()
            .map(|d| Run::read(d, Some(signal)))
            .collect::<Result<_, _>>()?,
    );
    // The pairing checks (same cohort, same patients) come first: a page of two unrelated
    // runs is refused whole.
    let dirs: Vec<&Path> = runs.0.iter().map(|r| r.dir.as_path()).collect();
    let forest = if dirs.len() == 2 || runs.0[0].arms.len() > 1 {
        Some(forest::figure(&dirs)?)
    } else {
        None
    };
    let (traces, meals) = match runs.take_traces() {
        Some((t, m)) => (Some(t), m),
        None => (None, Vec::new()),
    };
    if traces.is_none() {
        let asked = [
            ("--patient", request.patient.is_some()),
            ("--meal-min", request.meal_min.is_some()),
        ];
        if let Some((flag, _)) = asked.iter().find(|(_, given)| *given) {
            return Err(InputError::arg(
                *flag,
                format!(
                    "{} has no traces.parquet, and the meal figure is drawn from traces: run \
                     the scenario with --traces",
                    runs.0[0].dir.display()
                ),
            ));
        }
    }
    let bands: Vec<Figure> = request
        .calibrations
        .iter()
        .enumerate()
        .map(|(i, c)| bands::figure(c, i))
        .collect::<Result<_, _>>()?;
    let patients = patient_ids(&runs.0[0])?;

    let title = runs
        .0
        .iter()
        .map(|r| r.record.scenario.as_str())
        .collect::<Vec<_>>()
        .join(" vs ");
    let mut html = String::new();
    let _ = write!(
        html,
        "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>trial report: \
         {t}</title><style>{CSS}</style></head><body><h1>{t}</h1>",
        t = esc(&title)
    );
    for (i, run) in runs.0.iter().enumerate() {
        html.push_str(&scenario_section(run, (runs.0.len() > 1).then_some(i + 1)));
    }
    section(
        &mut html,
        &format!("Time in ranges ({})", runs.signal_label()),
        &tir_figure(&runs)?.html(FOLD_ROWS),
    );
    html.push_str(&outcome_section(&runs)?);
    if let Some(f) = forest {
        section(
            &mut html,
            "Paired differences in time in range",
            &f.html(FOLD_ROWS),
        );
    }
    if let Some(traces) = &traces {
        let mut body = String::new();
        for (i, f) in agp_figures(traces).iter().enumerate() {
            let _ = write!(body, "<h3>{}</h3>", esc(&traces[i].0));
            body.push_str(&f.html(FOLD_ROWS));
        }
        section(&mut html, "Ambulatory glucose profiles", &body);
        let chosen = match (&request.patient, request.meal_min) {
            (Some(p), Some(m)) => Some((p.clone(), m)),
            (None, Some(m)) => patients.first().map(|p| (p.clone(), m)),
            (Some(p), None) => Some(
                meal::default_meal_of(&meals, std::slice::from_ref(p)).ok_or_else(|| {
                    InputError::arg(
                        "--patient",
                        format!(
                            "the run has no trace of patient `{p}` with a meal an hour or more \
                             into the run"
                        ),
                    )
                })?,
            ),
            (None, None) => meal::default_meal_of(&meals, &patients),
        };
        if let Some((p, m)) = chosen {
            section(
                &mut html,
                "One meal under every arm",
                &meal::figure(&runs.meal_traces(traces, &p)?, &p, m)?.html(FOLD_ROWS),
            );
        }
    }
    html.push_str(&patients_section(&runs, &patients, traces.as_ref())?);
    for (f, dir) in bands.iter().zip(&request.calibrations) {
        section(
            &mut html,
            &format!("Calibration {}: predicted bands", dir.display()),
            &f.html(FOLD_ROWS),
        );
    }
    html.push_str("<pre id=\"trial-selfcheck\" hidden></pre>");
    html.push_str(SELF_CHECK);
    html.push_str("</body></html>\n");
    Ok(html)
}

/// The time-in-ranges bars of the run in `dir` (`trial plot --figure tir-bars`).
pub(crate) fn tir_bars(dir: &Path) -> Result<Figure, InputError> {
    tir_figure(&Runs(vec![Run::read(dir, None)?]))
}

fn tir_figure(runs: &Runs) -> Result<Figure, InputError> {
    let (b54, b70, tir, a180, a250) = (
        runs.means(crate::metrics::columns::BELOW_54)?,
        runs.means(crate::metrics::columns::BELOW_70)?,
        runs.means(crate::metrics::columns::TIR)?,
        runs.means(crate::metrics::columns::ABOVE_180)?,
        runs.means(crate::metrics::columns::ABOVE_250)?,
    );
    let labelled: Vec<(String, [f64; 5])> = runs
        .arms()
        .into_iter()
        .enumerate()
        .map(|(i, (_, _, label))| (label, tir::ranges(b54[i], b70[i], tir[i], a180[i], a250[i])))
        .collect();
    Ok(tir::figure(&labelled, &runs.signal_label()))
}

/// Each arm's AGP, in the order of `traces`.
pub(crate) fn agp_figures(traces: &Traces) -> Vec<Figure> {
    traces
        .iter()
        .enumerate()
        .map(|(i, (arm, by_patient))| {
            agp::figure(i, arm, &crate::report::plot::arm_profile(by_patient))
        })
        .collect()
}

fn section(html: &mut String, heading: &str, body: &str) {
    let _ = write!(html, "<section><h2>{}</h2>{body}</section>", esc(heading));
}

/// The patient ids of a run, in its patients table's order.
fn patient_ids(run: &Run) -> Result<Vec<String>, InputError> {
    let mut ids: Vec<String> = Vec::new();
    for p in run.patients.text("patient_id")? {
        if !ids.contains(&p) {
            ids.push(p);
        }
    }
    Ok(ids)
}

fn scenario_section(run: &Run, number: Option<usize>) -> String {
    let r = &run.record;
    let mut rows = vec![
        ("scenario", r.scenario.clone()),
        ("run directory", run.dir.display().to_string()),
        ("trial version", r.trial_version.clone()),
        ("seed", r.seed.map_or("-".into(), |s| s.to_string())),
        ("arms", r.arms.join(", ")),
        ("patients", r.patients.to_string()),
        ("patient-days", r.patient_days.to_string()),
        ("failed rows", r.failed.to_string()),
        ("outcomes on", r.outcome_signal.label().to_string()),
        ("fingerprint", r.fingerprint.clone()),
    ];
    if let Some(t) = &r.timings_s {
        rows.push(("simulation, s", format!("{:.2}", t.simulate)));
    }
    for i in &r.inputs {
        rows.push(("input", format!("{} ({})", i.path.display(), i.role)));
    }
    let heading = match number {
        Some(n) => format!("Run {n}: the scenario as run"),
        None => "The scenario as run".to_string(),
    };
    let mut out = format!("<section><h2>{heading}</h2><table class=\"about\">");
    for (k, v) in rows {
        let _ = write!(out, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(&v));
    }
    out.push_str("</table>");
    // The arms with their settings: the scenario file itself, when it still is the one run.
    for i in r.inputs.iter().filter(|i| i.role == "scenario") {
        match crate::input_file::read(&i.path, "(file)", crate::input_file::Accept::RegularFile) {
            Ok(bytes) if crate::scenario::sha256_hex(&bytes) == i.sha256 => {
                let _ = write!(
                    out,
                    "<details><summary>{} as run (its SHA-256 matches run.json)</summary>\
                     <pre class=\"file\">{}</pre></details>",
                    esc(&i.path.display().to_string()),
                    esc(&String::from_utf8_lossy(&bytes))
                );
            }
            Ok(_) => {
                let _ = write!(
                    out,
                    "<p>{} has changed since the run: its arms' settings are not shown.</p>",
                    esc(&i.path.display().to_string())
                );
            }
            Err(_) => {}
        }
    }
    out.push_str("</section>");
    out
}

fn outcome_section(runs: &Runs) -> Result<String, InputError> {
    let mut out =
        String::from("<section><h2>Outcomes (mean over patients)</h2><table><tr><th></th>");
    for (_, _, label) in runs.arms() {
        let _ = write!(out, "<th>{}</th>", esc(&label));
    }
    out.push_str("</tr>");
    for column in OUTCOMES {
        let Ok(values) = runs.means(column) else {
            continue;
        };
        let label = columns::short_label(column);
        let _ = write!(out, "<tr><th>{}</th>", esc(label));
        for v in values {
            let _ = write!(out, "<td>{}</td>", cell(v, 2));
        }
        out.push_str("</tr>");
    }
    out.push_str("</table></section>");
    Ok(out)
}

/// Per patient, TIR under every arm (its id linking to its trace when the runs have traces),
/// then, with traces, the daily small multiples and each patient's trace.
fn patients_section(
    runs: &Runs,
    patients: &[String],
    traces: Option<&Traces>,
) -> Result<String, InputError> {
    let mut tir: Vec<std::collections::BTreeMap<(String, String), f64>> = Vec::new();
    for run in &runs.0 {
        let file = &run.patients;
        let (arm, pid, status, v) = (
            file.text("arm")?,
            file.text("patient_id")?,
            file.text("status")?,
            file.numbers(crate::metrics::columns::TIR)?,
        );
        tir.push(
            (0..arm.len())
                .filter(|&i| status[i] == "ok")
                .filter_map(|i| Some(((arm[i].clone(), pid[i].clone()), v[i]?)))
                .collect(),
        );
    }
    let arms = runs.arms();
    let mut out = format!(
        "<section><h2>Patients</h2><p>% time 70-180 mg/dL ({}) per patient and arm{}.</p>\
         <table class=\"patients\"><tr><th>patient</th>",
        runs.signal_label(),
        if traces.is_some() {
            "; a patient's id leads to its daily TIR and its trace"
        } else {
            " (the run has no traces: run with --traces for each patient's trace)"
        }
    );
    for (_, _, label) in &arms {
        let _ = write!(out, "<th>{}</th>", esc(label));
    }
    out.push_str("</tr>");
    for (k, pid) in patients.iter().enumerate() {
        let id = if traces.is_some() {
            format!("<a href=\"#trace-{k}\">{}</a>", esc(pid))
        } else {
            esc(pid)
        };
        let _ = write!(out, "<tr><td>{id}</td>");
        for (r, arm, _) in &arms {
            let v = tir[*r].get(&(arm.clone(), pid.clone()));
            let _ = write!(
                out,
                "<td>{}</td>",
                v.map_or("failed".into(), |v| cell(*v, 1))
            );
        }
        out.push_str("</tr>");
    }
    out.push_str("</table>");
    if let Some(traces) = traces {
        let signal = runs.0[0].record.outcome_signal;
        out.push_str("<h3>Daily time in range</h3>");
        out.push_str(&daily::figure(traces, patients, signal).html(FOLD_ROWS));
        let width = strip::bin_width_min(traces);
        out.push_str("<h3>Each patient's trace</h3>");
        for (k, pid) in patients.iter().enumerate() {
            out.push_str(&strip::figure(traces, pid, k, signal, width).html(0));
        }
    }
    out.push_str("</section>");
    Ok(out)
}

const CSS: &str = "body{font-family:system-ui,sans-serif;max-width:900px;margin:2em auto;\
    color:#222}table{border-collapse:collapse;margin:0.5em 0 1.5em}td,th{border:1px solid \
    #ccc;padding:2px 8px;text-align:right}th{background:#f4f4f4;white-space:nowrap}\
    table.about td{text-align:left;word-break:break-all}pre.file{font-size:85%;\
    background:#f8f8f8;padding:0.5em;overflow-x:auto}svg{max-width:100%;height:auto}\
    figure{margin:0}figcaption{font-size:90%;color:#555}section{overflow-x:auto}";

/// Records script errors, each figure's drawn size, the TIR cells, and in-page links whose
/// target is missing (read by tests/suite/report.rs).
const SELF_CHECK: &str = "<script>\
    var trialErrors=[];window.addEventListener('error',function(e){trialErrors.push(String(e.message));});\
    window.addEventListener('load',function(){var f=[].map.call(document.querySelectorAll('figure svg'),\
    function(s){var r=s.getBoundingClientRect();return {id:s.id,width:r.width,height:r.height};});\
    var t=[].map.call(document.querySelectorAll('table[data-figure=\"fig-tir\"] td[data-col=\"pct_70_180\"]'),function(e){return e.dataset.v;});\
    var b=[].filter.call(document.querySelectorAll('a[href^=\"#\"]'),function(a){return !document.getElementById(a.getAttribute('href').slice(1));}).map(function(a){return a.getAttribute('href');});\
    document.getElementById('trial-selfcheck').textContent=JSON.stringify({errors:trialErrors,figures:f,tir:t,broken_links:b});});\
    </script>";
