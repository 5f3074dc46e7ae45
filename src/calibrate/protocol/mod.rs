//! A calibration protocol (TOML) as the user writes it, checked whole before anything runs:
//! the base scenario, the free parameters (arm settings from the one registry, with a range or
//! a list of values), the anchors (published cells, each with a tolerance), the search, and
//! the arms whose cells are predicted. Errors name the file, line and field.

use crate::bail_at;
use crate::error::InputError;
use crate::paper::{Published, load_published};
use crate::scenario::settings::Value;
use crate::scenario::settings::world_settings::WorldError;
use crate::scenario::spec::World;
use crate::scenario::{self, Scenario};
use crate::toml_input::TomlSource;
use std::path::{Path, PathBuf};
use toml::Spanned;

mod anchors;
mod parameters;
mod phases;
mod spec;

use anchors::anchors_or_objective;
use parameters::{check_identifiable, parameters};
pub use phases::MAX_BATCH_SETTINGS;
use phases::{predict, search, sensitivity};
use spec::ProtocolSpec;
pub use spec::Scale;

/// How one free parameter varies.
#[derive(Clone, Debug, PartialEq)]
pub enum Span {
    /// A continuous range, `grid` points for the grid phase, searched by the random and
    /// Nelder-Mead phases on this scale.
    Range {
        lo: f64,
        hi: f64,
        scale: Scale,
        grid: usize,
        whole: bool,
    },
    /// Exactly these values.
    Values(Vec<Value>),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Parameter {
    /// An arm setting key (`mpc.insulin_weight`).
    pub setting: String,
    pub span: Span,
}

impl Parameter {
    /// The value at unit coordinate `t` in [0, 1] of a range.
    pub fn at(&self, t: f64) -> Value {
        match &self.span {
            Span::Range {
                lo,
                hi,
                scale,
                whole,
                ..
            } => {
                let t = t.clamp(0.0, 1.0);
                let v = match scale {
                    Scale::Linear => lo + t * (hi - lo),
                    Scale::Log => (lo.ln() + t * (hi.ln() - lo.ln())).exp(),
                };
                Value::Number(if *whole { v.round() } else { round_sig(v, 4) })
            }
            Span::Values(v) => v[((t * v.len() as f64) as usize).min(v.len() - 1)].clone(),
        }
    }

    /// The unit coordinate of a range value.
    pub fn coordinate(&self, v: &Value) -> f64 {
        match (&self.span, v) {
            (Span::Range { lo, hi, scale, .. }, Value::Number(x)) => match scale {
                Scale::Linear => (x - lo) / (hi - lo),
                Scale::Log => (x.ln() - lo.ln()) / (hi.ln() - lo.ln()),
            },
            _ => 0.0,
        }
    }

    pub fn is_range(&self) -> bool {
        matches!(self.span, Span::Range { .. })
    }
}

/// `x` to `digits` significant digits, so that settings read as the numbers they are.
pub(crate) fn round_sig(x: f64, digits: i32) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let p = 10f64.powi(digits - 1 - x.abs().log10().floor() as i32);
    (x * p).round() / p
}

/// A published cell the calibration must reproduce.
#[derive(Clone, Debug, PartialEq)]
pub struct Anchor {
    pub table: String,
    pub arm: String,
    pub cell: String,
    pub published: f64,
    pub tolerance: f64,
}

impl Anchor {
    pub fn label(&self) -> String {
        format!("{}.{}.{}", self.table, self.arm, self.cell)
    }
}

/// A clinical objective: maximise `cell` of `arm` (cohort mean) while every limit's cell
/// stays below its bound. No published cell enters it.
#[derive(Clone, Debug, PartialEq)]
pub struct Objective {
    pub arm: String,
    pub cell: String,
    /// The ensemble admits feasible settings whose value is within this of the best.
    pub within: f64,
    /// (cell, upper bound), on the same arm.
    pub limits: Vec<(String, f64)>,
}

impl Objective {
    /// The cells an evaluation records for it: the objective's, then each limit's.
    pub fn cells(&self) -> Vec<&str> {
        std::iter::once(self.cell.as_str())
            .chain(self.limits.iter().map(|(c, _)| c.as_str()))
            .collect()
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Search {
    pub seed: u64,
    pub screen_patients: usize,
    pub grid: bool,
    /// (patients, fraction kept) of the successive-halving prescreen.
    pub prescreen: Option<(usize, f64)>,
    pub random: usize,
    pub nelder_mead_starts: usize,
    pub nelder_mead_evaluations: usize,
    pub confirm_slack: f64,
    /// The ensemble admits a setting whose every anchor is within this x its tolerance.
    pub ensemble_slack: f64,
    pub confirm_min: usize,
    pub confirm_max: usize,
}

/// A Morris screening (`sensitivity.rs`).
#[derive(Clone, Debug, PartialEq)]
pub struct Sensitivity {
    pub trajectories: usize,
    pub patients: usize,
    pub levels: usize,
    pub seed: u64,
}

#[derive(Clone, Debug)]
pub struct Predict {
    pub scenarios: Vec<Scenario>,
    pub tables: Vec<String>,
    pub max_members: Option<usize>,
}

/// A checked protocol with its scenarios loaded.
#[derive(Clone, Debug)]
pub struct Protocol {
    pub name: String,
    pub description: Option<String>,
    pub path: PathBuf,
    pub scenario: Scenario,
    pub published_path: PathBuf,
    pub published: Published,
    /// The protocol's `world`, in place of its scenarios' own.
    pub world: Option<World>,
    pub parameters: Vec<Parameter>,
    pub anchors: Vec<Anchor>,
    pub objective: Option<Objective>,
    pub search: Search,
    pub predict: Option<Predict>,
    pub sensitivity: Option<Sensitivity>,
    /// SHA-256 of the protocol file.
    pub sha256: String,
}

impl Protocol {
    /// The arms of the base scenario that carry anchors, in scenario order.
    pub fn anchor_arms(&self) -> Vec<usize> {
        (0..self.scenario.arms.len())
            .filter(|&i| self.is_anchored(&self.scenario.arms[i].name))
            .collect()
    }

    /// Does an anchor, or the objective, sit on this arm?
    pub fn is_anchored(&self, arm: &str) -> bool {
        self.anchors.iter().any(|a| a.arm == arm)
            || self.objective.as_ref().is_some_and(|o| o.arm == arm)
    }
}

fn positive_count(
    src: TomlSource<'_>,
    v: &Spanned<i64>,
    field: &str,
    min: i64,
) -> Result<usize, InputError> {
    let n = *v.get_ref();
    if n < min || n > 1_000_000 {
        bail_at!(src, v, field, "{n} is outside [{min}, 1000000]");
    }
    Ok(n as usize)
}

/// The protocol file being read: where errors point, and where its relative paths start.
struct Src<'a> {
    toml: TomlSource<'a>,
    base: &'a Path,
    /// The protocol's `world`, if it names one.
    world: Option<World>,
}

impl<'a> std::ops::Deref for Src<'a> {
    type Target = TomlSource<'a>;
    fn deref(&self) -> &TomlSource<'a> {
        &self.toml
    }
}

impl Src<'_> {
    /// A file the protocol names, which must exist and be a file.
    fn file(&self, p: &Spanned<PathBuf>, field: &str) -> Result<PathBuf, InputError> {
        let file = scenario::resolve(self.base, p.get_ref());
        match crate::input_file::not_a_file(&file) {
            Some(why) => Err(self.error(p, field, format!("{} {why}", file.display()))),
            None => Ok(file),
        }
    }

    /// A scenario the protocol names, loaded.
    fn scenario(&self, p: &Spanned<PathBuf>, field: &str) -> Result<Scenario, InputError> {
        scenario::load_with(&self.file(p, field)?, None, self.world)
    }
}

/// Reads and checks a protocol, loading its scenarios and the published table.
pub fn load(path: &Path) -> Result<Protocol, InputError> {
    let text = crate::input_file::read_to_string(path, "(file)")?;
    let toml = TomlSource::new(path, &text);
    let spec: ProtocolSpec = toml.parse()?;
    let base = path.parent().unwrap_or(Path::new("."));
    let src = Src {
        toml,
        base,
        world: spec.world,
    };
    let scenario = src.scenario(&spec.scenario, "scenario")?;
    let published_path = match &spec.published {
        Some(p) => src.file(p, "published")?,
        None => scenario
            .path
            .parent()
            .unwrap_or(Path::new("."))
            .join("published/jacobs2025.toml"),
    };
    let published = load_published(&published_path)?;
    let parameters = parameters(&src, &spec.parameters, &scenario)?;
    let (anchors, objective) =
        anchors_or_objective(&src, &spec, &scenario, &published, &published_path)?;
    check_identifiable(
        &src,
        &spec,
        &parameters,
        &scenario,
        &anchors,
        objective.as_ref(),
    )?;
    let search = search(&src, &spec.search, &scenario, &parameters)?;
    let predict = predict(&src, spec.predict.as_ref(), &scenario, &published)?;
    let sensitivity = sensitivity(
        &src,
        spec.sensitivity.as_ref(),
        predict.is_some(),
        parameters.len(),
    )?;
    let name = spec.name.clone().unwrap_or_else(|| {
        path.file_stem()
            .map_or("calibration".into(), |s| s.to_string_lossy().to_string())
    });
    if !scenario::arms::valid_name(&name) {
        return Err(InputError::new(
            path,
            "name",
            format!(
                "`{name}`: use letters, digits, `_`, `-` or `.`, starting with a letter or digit"
            ),
        ));
    }
    Ok(Protocol {
        name,
        description: spec.description,
        path: path.to_path_buf(),
        scenario,
        published_path,
        published,
        world: spec.world,
        parameters,
        anchors,
        objective,
        search,
        sensitivity,
        predict,
        sha256: scenario::sha256_hex(text.as_bytes()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range(lo: f64, hi: f64, scale: Scale, whole: bool) -> Parameter {
        Parameter {
            setting: "mpc.insulin_weight".into(),
            span: Span::Range {
                lo,
                hi,
                scale,
                grid: 3,
                whole,
            },
        }
    }

    #[test]
    fn a_log_range_maps_the_unit_interval_to_decades_and_back() {
        let p = range(30.0, 100_000.0, Scale::Log, false);
        assert_eq!(p.at(0.0), Value::Number(30.0));
        assert_eq!(p.at(1.0), Value::Number(100_000.0));
        // The middle of a log range is the geometric mean, to 4 significant digits.
        assert_eq!(p.at(0.5), Value::Number(1732.0));
        // Outside [0, 1] is clamped.
        assert_eq!(p.at(-1.0), p.at(0.0));
        for t in [0.1, 0.37, 0.9] {
            let back = p.coordinate(&p.at(t));
            assert!((back - t).abs() < 1e-4, "{t} -> {back}");
        }
    }

    #[test]
    fn a_linear_range_of_a_whole_number_setting_gives_whole_numbers() {
        let p = range(1.0, 10.0, Scale::Linear, true);
        assert_eq!(p.at(0.5), Value::Number(6.0));
        assert_eq!(p.coordinate(&Value::Number(5.5)), 0.5);
        let q = range(0.3, 0.9, Scale::Linear, false);
        assert_eq!(q.at(0.25), Value::Number(0.45));
    }

    #[test]
    fn a_list_is_cut_in_equal_parts_of_the_unit_interval() {
        let p = Parameter {
            setting: "mpc.iob_curve".into(),
            span: Span::Values(vec![
                Value::Word("a".into()),
                Value::Word("b".into()),
                Value::Word("c".into()),
            ]),
        };
        let at = |t: f64| p.at(t);
        assert_eq!(at(0.0), Value::Word("a".into()));
        assert_eq!(at(0.34), Value::Word("b".into()));
        assert_eq!(at(0.99), Value::Word("c".into()));
        assert_eq!(at(1.0), Value::Word("c".into()));
        assert!(!p.is_range());
    }

    #[test]
    fn significant_digits_round_as_written() {
        assert_eq!(round_sig(1732.0508, 4), 1732.0);
        assert_eq!(round_sig(0.0037494, 4), 0.003749);
        assert_eq!(round_sig(-95634.2, 4), -95630.0);
        assert_eq!(round_sig(0.0, 4), 0.0);
        assert!(round_sig(f64::NAN, 4).is_nan());
    }

    /// The committed free-living protocol D: its world, its objective with the treatment
    /// limit, and its parameters in file order.
    #[test]
    fn the_committed_free_living_protocol_d_loads_as_written() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let p = load(&root.join("calibration/protocol_d_free_living.toml")).unwrap();
        assert_eq!(p.world, Some(World::FreeLiving));
        assert_ne!(
            p.scenario.settings,
            scenario::load(&root.join("scenarios/table3.toml"))
                .unwrap()
                .settings
        );
        let o = p.objective.as_ref().unwrap();
        assert_eq!(
            (o.arm.as_str(), o.cell.as_str()),
            ("insulin_only", "pct_70_180")
        );
        assert_eq!(
            o.limits,
            vec![
                ("pct_below_70".to_string(), 4.0),
                ("pct_below_54".to_string(), 1.0),
                ("rescues_per_day".to_string(), 1.0)
            ]
        );
        assert_eq!(
            o.cells(),
            [
                "pct_70_180",
                "pct_below_70",
                "pct_below_54",
                "rescues_per_day"
            ]
        );
        assert!(p.anchors.is_empty());
        let keys: Vec<&str> = p.parameters.iter().map(|q| q.setting.as_str()).collect();
        assert_eq!(keys[0], "mpc.insulin_weight");
        assert_eq!(keys.len(), 9);
        assert_eq!(p.anchor_arms().len(), 1);
        assert!(p.is_anchored("insulin_only") && !p.is_anchored("fixed_ratio_6_aware"));
    }
}
