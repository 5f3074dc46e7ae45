//! `trial validate`: our runs of the clinical validation suite (`validation/`) beside the
//! published trials they mirror. The published numbers are data (`validation/trials.toml`),
//! never constants in code. Per arm: the published mean, SD and n with the 95% interval of
//! the mean (mean +- 1.96 SD / sqrt n), ours (mean with its 95% t interval over patients,
//! and the SD across patients beside the published SD), time below 70 mg/dL and rescue
//! treatments; per published effect, ours paired by patient, with its interval. Verdicts:
//! an arm "inside" when our mean lies in the published interval of the mean; an effect
//! "same sign" when ours and the published one agree in sign, "inside" when ours lies in the
//! published confidence interval. Which arms are controls (anchors a calibration may use)
//! and which are treatments (predictions) each trial says (validation/README.md).

use crate::compare::Run;
use crate::compare::paired::{paired, t_critical};
use crate::error::InputError;
use crate::table::{ColumnData, Table, markdown};
use crate::toml_input::TomlSource;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// The whole trials file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialsFile {
    #[serde(rename = "trials")]
    pub trials: Vec<Trial>,
}

/// One published comparison and the scenario that mirrors it.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trial {
    /// Short id, e.g. `brown2019`.
    pub name: String,
    /// The citation.
    pub source: String,
    /// The scenario file, relative to the trials file; its run is RUNS/<its stem>.
    pub scenario: Spanned<PathBuf>,
    pub arms: Vec<TrialArm>,
    #[serde(default)]
    pub effects: Vec<Effect>,
}

/// Whether a calibration may anchor on an arm.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// A control arm (usual care, insulin alone): a calibration may anchor on it.
    Control,
    /// A treatment arm: always a prediction.
    Treatment,
}

impl Role {
    fn name(self) -> &'static str {
        match self {
            Role::Control => "control",
            Role::Treatment => "treatment",
        }
    }
}

/// One published arm.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialArm {
    /// The arm's name in the scenario.
    pub arm: Spanned<String>,
    /// What the trial calls it.
    pub label: String,
    pub role: Role,
    /// Participants analysed.
    pub n: u32,
    /// Time in range 70-180 mg/dL, % (mean, SD).
    pub tir: [f64; 2],
    /// Time below 70 mg/dL, % as published (a mean or a median), if published.
    pub below_70: Option<f64>,
}

/// One published between-arm effect on time in range, `arm - versus`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Effect {
    pub arm: Spanned<String>,
    pub versus: Spanned<String>,
    /// The published difference, percentage points.
    pub tir: f64,
    /// Its published 95% confidence interval, if given.
    pub ci95: Option<[f64; 2]>,
}

/// Reads and checks the trials file: every arm an effect names is one of its trial's arms.
pub fn load(path: &Path) -> Result<TrialsFile, InputError> {
    let text = crate::input_file::read_to_string(path, "(file)")?;
    let src = TomlSource::new(path, &text);
    let file: TrialsFile = src.parse()?;
    for t in &file.trials {
        let known = |a: &Spanned<String>| t.arms.iter().any(|x| x.arm.get_ref() == a.get_ref());
        for e in &t.effects {
            for side in [&e.arm, &e.versus] {
                if !known(side) {
                    return Err(src.error(
                        side,
                        "effects.arm",
                        format!(
                            "`{}` is not an arm of trial {} (its arms: {})",
                            side.get_ref(),
                            t.name,
                            arm_names(t)
                        ),
                    ));
                }
            }
        }
    }
    Ok(file)
}

fn arm_names(t: &Trial) -> String {
    t.arms
        .iter()
        .map(|a| a.arm.get_ref().as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The scenario files of a trials file, resolved against its folder.
pub fn scenarios(path: &Path, file: &TrialsFile) -> Vec<PathBuf> {
    let dir = path.parent().unwrap_or(Path::new("."));
    file.trials
        .iter()
        .map(|t| dir.join(t.scenario.get_ref()))
        .collect()
}

/// The run directory of a trial: RUNS/<the scenario's stem>.
pub(crate) fn run_dir(runs: &Path, trial: &Trial) -> PathBuf {
    let stem = trial
        .scenario
        .get_ref()
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    runs.join(stem)
}

/// Mean with its 95% t interval over patients, and the SD across them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ours {
    pub n: usize,
    pub mean: f64,
    pub ci95: (f64, f64),
    pub sd: f64,
}

pub fn ours(xs: &[f64]) -> Ours {
    let n = xs.len();
    let mean = crate::stats::mean(xs);
    let sd = crate::stats::sd(xs);
    let half = if n >= 2 {
        t_critical(0.05, n as f64 - 1.0) * sd / (n as f64).sqrt()
    } else {
        f64::NAN
    };
    Ours {
        n,
        mean,
        ci95: (mean - half, mean + half),
        sd,
    }
}

/// The published 95% interval of a mean from its SD and n (normal approximation).
pub(crate) fn published_interval(mean: f64, sd: f64, n: u32) -> (f64, f64) {
    let half = 1.96 * sd / f64::from(n).sqrt();
    (mean - half, mean + half)
}

/// One row of the validation table.
struct Row {
    trial: String,
    kind: &'static str,
    name: String,
    role: String,
    published_n: Option<u32>,
    published: f64,
    published_sd: Option<f64>,
    published_lo: Option<f64>,
    published_hi: Option<f64>,
    ours: Ours,
    published_below_70: Option<f64>,
    ours_below_70: Option<f64>,
    ours_rescues_per_day: Option<f64>,
    verdict: String,
}

const METRICS: [&str; 3] = [
    crate::metrics::columns::TIR,
    crate::metrics::columns::BELOW_70,
    "rescues_per_day",
];

/// Builds the table and its Markdown from the runs in `runs`.
pub fn validate(trials: &TrialsFile, runs: &Path) -> Result<(Table, String), InputError> {
    let metrics: Vec<String> = METRICS.iter().map(|m| m.to_string()).collect();
    let mut rows = Vec::new();
    for t in &trials.trials {
        let dir = run_dir(runs, t);
        let run = Run::read(&dir, &metrics)?;
        for a in &t.arms {
            let arm = a.arm.get_ref();
            if !run.arms.contains(arm) {
                return Err(InputError::new(
                    &dir.join("patients.parquet"),
                    "arm",
                    format!(
                        "trial {} names arm `{arm}`, which this run does not have",
                        t.name
                    ),
                ));
            }
            let tir = ours(&values(&run, crate::metrics::columns::TIR, arm));
            let (lo, hi) = published_interval(a.tir[0], a.tir[1], a.n);
            let inside = (lo..=hi).contains(&tir.mean);
            rows.push(Row {
                trial: t.name.clone(),
                kind: "arm",
                name: format!("{} ({arm})", a.label),
                role: a.role.name().into(),
                published_n: Some(a.n),
                published: a.tir[0],
                published_sd: Some(a.tir[1]),
                published_lo: Some(lo),
                published_hi: Some(hi),
                ours: tir,
                published_below_70: a.below_70,
                ours_below_70: Some(crate::stats::mean(&values(
                    &run,
                    crate::metrics::columns::BELOW_70,
                    arm,
                ))),
                ours_rescues_per_day: Some(crate::stats::mean(&values(
                    &run,
                    "rescues_per_day",
                    arm,
                ))),
                verdict: if inside { "inside" } else { "outside" }.into(),
            });
        }
        for e in &t.effects {
            let (b, a) = (e.arm.get_ref(), e.versus.get_ref());
            let diffs = paired_diffs(&run, crate::metrics::columns::TIR, a, b);
            let p = paired(&diffs);
            let effect = Ours {
                n: p.n,
                mean: p.mean_diff,
                ci95: p.ci95,
                sd: crate::stats::sd(&diffs),
            };
            let sign = effect.mean.signum() == e.tir.signum();
            let mut verdict = if sign { "same sign" } else { "opposite sign" }.to_string();
            if let Some([lo, hi]) = e.ci95 {
                let inside = (lo..=hi).contains(&effect.mean);
                verdict.push_str(if inside { ", inside" } else { ", outside" });
            }
            rows.push(Row {
                trial: t.name.clone(),
                kind: "effect",
                name: format!("{b} - {a}"),
                role: "prediction".into(),
                published_n: None,
                published: e.tir,
                published_sd: None,
                published_lo: e.ci95.map(|c| c[0]),
                published_hi: e.ci95.map(|c| c[1]),
                ours: effect,
                published_below_70: None,
                ours_below_70: None,
                ours_rescues_per_day: None,
                verdict,
            });
        }
    }
    Ok((table(&rows), markdown_of(&rows)))
}

fn values(run: &Run, metric: &str, arm: &str) -> Vec<f64> {
    run.arm_values(metric, arm)
        .into_iter()
        .map(|(_, v)| v)
        .collect()
}

/// `b - a` for every patient with a result in both arms.
fn paired_diffs(run: &Run, metric: &str, a: &str, b: &str) -> Vec<f64> {
    run.paired_with(a, run, b, metric)
        .iter()
        .map(|(x, y)| y - x)
        .collect()
}

fn table(rows: &[Row]) -> Table {
    let mut t = Table::default();
    let text = |f: fn(&Row) -> String| ColumnData::Text(rows.iter().map(f).collect());
    let num = |f: fn(&Row) -> Option<f64>| ColumnData::Float(rows.iter().map(f).collect());
    t.push("trial", text(|r| r.trial.clone()));
    t.push("kind", text(|r| r.kind.into()));
    t.push("name", text(|r| r.name.clone()));
    t.push("role", text(|r| r.role.clone()));
    t.push("published_n", num(|r| r.published_n.map(f64::from)));
    t.push("published_tir", num(|r| Some(r.published)));
    t.push("published_sd", num(|r| r.published_sd));
    t.push("published_ci_low", num(|r| r.published_lo));
    t.push("published_ci_high", num(|r| r.published_hi));
    t.push("ours_n", num(|r| Some(r.ours.n as f64)));
    t.push("ours_tir", num(|r| Some(r.ours.mean)));
    t.push("ours_ci_low", num(|r| Some(r.ours.ci95.0)));
    t.push("ours_ci_high", num(|r| Some(r.ours.ci95.1)));
    t.push("ours_sd", num(|r| Some(r.ours.sd)));
    t.push("published_below_70", num(|r| r.published_below_70));
    t.push("ours_below_70", num(|r| r.ours_below_70));
    t.push("ours_rescues_per_day", num(|r| r.ours_rescues_per_day));
    t.push("verdict", text(|r| r.verdict.clone()));
    t
}

fn markdown_of(rows: &[Row]) -> String {
    let f = |x: f64| format!("{x:.1}");
    let opt = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.2}"));
    let header: Vec<String> = [
        "trial",
        "",
        "role",
        "published TIR, % (SD; 95% CI; n)",
        "ours (SD; 95% CI; n)",
        "< 70 %, published / ours",
        "rescues / day",
        "verdict",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let body: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let published = match (r.published_sd, r.published_lo, r.published_hi) {
                (Some(sd), Some(lo), Some(hi)) => format!(
                    "{} ({}; {} to {}; {})",
                    f(r.published),
                    f(sd),
                    f(lo),
                    f(hi),
                    r.published_n.unwrap_or(0)
                ),
                (None, Some(lo), Some(hi)) => {
                    format!("{:+.1} ({} to {})", r.published, f(lo), f(hi))
                }
                _ => format!("{:+.1} (no CI published)", r.published),
            };
            let ours = if r.kind == "effect" {
                format!(
                    "{:+.1} ({} to {}; {} pairs)",
                    r.ours.mean,
                    f(r.ours.ci95.0),
                    f(r.ours.ci95.1),
                    r.ours.n
                )
            } else {
                format!(
                    "{} ({}; {} to {}; {})",
                    f(r.ours.mean),
                    f(r.ours.sd),
                    f(r.ours.ci95.0),
                    f(r.ours.ci95.1),
                    r.ours.n
                )
            };
            let below = if r.kind == "effect" {
                "-".into()
            } else {
                format!("{} / {}", opt(r.published_below_70), opt(r.ours_below_70))
            };
            vec![
                r.trial.clone(),
                r.name.clone(),
                r.role.clone(),
                published,
                ours,
                below,
                opt(r.ours_rescues_per_day),
                r.verdict.clone(),
            ]
        })
        .collect();
    let count = |kind: &str, what: &str| {
        rows.iter()
            .filter(|r| r.kind == kind && r.verdict.contains(what))
            .count()
    };
    let arms = rows.iter().filter(|r| r.kind == "arm").count();
    let effects = rows.iter().filter(|r| r.kind == "effect").count();
    let with_ci = rows
        .iter()
        .filter(|r| r.kind == "effect" && r.published_lo.is_some())
        .count();
    format!(
        "# Clinical validation\n\nTime in range 70-180 mg/dL. An arm is *inside* when our mean lies in \
         the published 95% interval of the mean (mean +- 1.96 SD / sqrt n); an effect (paired \
         by patient here) has the *same sign* as the published one, and is *inside* its \
         published CI where one is given. Control arms may anchor a calibration; treatment \
         arms and effects are predictions (validation/README.md).\n\n{}\n{} of {arms} arms \
         inside the published interval; {} of {effects} effects of the published sign, {} of \
         {with_ci} inside a published CI.\n",
        markdown::table(&header, &body),
        count("arm", "inside"),
        count("effect", "same"),
        count("effect", "inside"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_published_interval_and_ours_are_the_textbook_ones() {
        // 59 +- 1.96 x 14 / sqrt 56 = 59 +- 3.667.
        let (lo, hi) = published_interval(59.0, 14.0, 56);
        assert!((lo - 55.3331).abs() < 1e-3 && (hi - 62.6669).abs() < 1e-3);
        // Four values 1, 2, 3, 4: mean 2.5, SD 1.291, t(0.975, 3) = 3.182.
        let o = ours(&[1.0, 2.0, 3.0, 4.0]);
        assert_eq!(o.mean, 2.5);
        assert!((o.sd - 1.290_994).abs() < 1e-5);
        let half = 3.182_446 * 1.290_994 / 2.0;
        assert!((o.ci95.0 - (2.5 - half)).abs() < 1e-4, "{:?}", o.ci95);
    }

    #[test]
    fn an_effect_naming_an_arm_its_trial_lacks_is_refused_at_its_line() {
        let dir = std::env::temp_dir().join(format!("trial-validate-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("trials.toml");
        std::fs::write(
            &path,
            "[[trials]]\nname = \"x\"\nsource = \"s\"\nscenario = \"x.toml\"\n\
             [[trials.arms]]\narm = \"a\"\nlabel = \"A\"\nrole = \"control\"\nn = 10\n\
             tir = [50, 10]\n[[trials.effects]]\narm = \"b\"\nversus = \"a\"\ntir = 5.0\n",
        )
        .unwrap();
        let e = load(&path).unwrap_err().to_string();
        assert!(
            e.contains("trials.toml:12:7") && e.contains("`b` is not an arm"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
