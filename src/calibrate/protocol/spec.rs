//! A protocol file's shape as serde reads it, with its defaults; `load` (mod.rs) turns it into
//! a checked [`super::Protocol`].

use crate::scenario::spec::World;
use serde::Deserialize;
use std::path::PathBuf;
use toml::Spanned;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ProtocolSpec {
    pub(super) name: Option<String>,
    pub(super) description: Option<String>,
    /// The scenario whose arms carry the anchors (relative to the protocol file).
    pub(super) scenario: Spanned<PathBuf>,
    /// The published cells (default: the scenario directory's `published/jacobs2025.toml`).
    pub(super) published: Option<Spanned<PathBuf>>,
    /// The world every scenario of the protocol (anchored and predicted) runs in, in place
    /// of the one it names (protocol D in the free-living world).
    pub(super) world: Option<World>,
    pub(super) parameters: Spanned<Vec<ParameterSpec>>,
    #[serde(default = "no_anchors")]
    pub(super) anchors: Spanned<Vec<AnchorSpec>>,
    /// A clinical objective in place of anchors (protocol D).
    pub(super) objective: Option<ObjectiveSpec>,
    #[serde(default)]
    pub(super) search: SearchSpec,
    pub(super) predict: Option<PredictSpec>,
    pub(super) sensitivity: Option<SensitivitySpec>,
}

/// `[sensitivity]`: a Morris screening of every free parameter on the prediction arms.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SensitivitySpec {
    pub(super) trajectories: Spanned<i64>,
    /// Patients per prediction scenario, spread evenly over its cohort.
    pub(super) patients: Spanned<i64>,
    #[serde(default = "default_levels")]
    pub(super) levels: Spanned<i64>,
    #[serde(default = "default_seed")]
    pub(super) seed: u64,
}

fn default_levels() -> Spanned<i64> {
    Spanned::new(0..0, 4)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ParameterSpec {
    pub(super) setting: Spanned<String>,
    pub(super) range: Option<Spanned<[f64; 2]>>,
    pub(super) scale: Option<Spanned<Scale>>,
    pub(super) grid: Option<Spanned<i64>>,
    pub(super) values: Option<Spanned<Vec<toml::Value>>>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scale {
    Linear,
    Log,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct AnchorSpec {
    pub(super) table: Spanned<String>,
    pub(super) arm: Spanned<String>,
    pub(super) cell: Spanned<String>,
    pub(super) tolerance: Spanned<f64>,
}

fn no_anchors() -> Spanned<Vec<AnchorSpec>> {
    Spanned::new(0..0, Vec::new())
}

/// `[objective]`: maximise one arm's cell subject to upper limits on others.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ObjectiveSpec {
    pub(super) arm: Spanned<String>,
    pub(super) maximise: Spanned<String>,
    /// The ensemble: feasible confirmed settings within this of the best value.
    pub(super) within: Spanned<f64>,
    #[serde(default)]
    pub(super) limits: Vec<LimitSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct LimitSpec {
    pub(super) cell: Spanned<String>,
    pub(super) below: Spanned<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct SearchSpec {
    #[serde(default = "default_seed")]
    pub(super) seed: u64,
    #[serde(default = "default_screen")]
    pub(super) screen_patients: Spanned<i64>,
    /// Cross every parameter's grid points (default true); false leaves the grid phase out.
    #[serde(default = "yes")]
    pub(super) grid: bool,
    /// Successive halving: grid and random settings first on this many patients, and only
    /// the best `prescreen_keep` of them on the screening cohort (default: no prescreen).
    pub(super) prescreen_patients: Option<Spanned<i64>>,
    pub(super) prescreen_keep: Option<Spanned<f64>>,
    #[serde(default = "zero")]
    pub(super) random: Spanned<i64>,
    #[serde(default = "zero")]
    pub(super) nelder_mead_starts: Spanned<i64>,
    #[serde(default = "zero")]
    pub(super) nelder_mead_evaluations: Spanned<i64>,
    #[serde(default = "default_slack")]
    pub(super) confirm_slack: Spanned<f64>,
    #[serde(default = "default_ensemble_slack")]
    pub(super) ensemble_slack: Spanned<f64>,
    #[serde(default = "default_confirm_min")]
    pub(super) confirm_min: Spanned<i64>,
    #[serde(default = "default_confirm_max")]
    pub(super) confirm_max: Spanned<i64>,
}

impl Default for SearchSpec {
    fn default() -> Self {
        SearchSpec {
            seed: default_seed(),
            screen_patients: default_screen(),
            grid: true,
            prescreen_patients: None,
            prescreen_keep: None,
            random: zero(),
            nelder_mead_starts: zero(),
            nelder_mead_evaluations: zero(),
            confirm_slack: default_slack(),
            ensemble_slack: default_ensemble_slack(),
            confirm_min: default_confirm_min(),
            confirm_max: default_confirm_max(),
        }
    }
}

fn yes() -> bool {
    true
}
fn zero() -> Spanned<i64> {
    Spanned::new(0..0, 0)
}
fn default_seed() -> u64 {
    1
}
fn default_screen() -> Spanned<i64> {
    Spanned::new(0..0, 25)
}
fn default_slack() -> Spanned<f64> {
    Spanned::new(0..0, 2.0)
}
fn default_ensemble_slack() -> Spanned<f64> {
    Spanned::new(0..0, 1.0)
}
fn default_confirm_min() -> Spanned<i64> {
    Spanned::new(0..0, 5)
}
fn default_confirm_max() -> Spanned<i64> {
    Spanned::new(0..0, 20)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct PredictSpec {
    /// Scenarios whose arms are predicted (relative to the protocol file).
    pub(super) scenarios: Spanned<Vec<Spanned<PathBuf>>>,
    /// Published tables whose cells are predicted.
    pub(super) tables: Spanned<Vec<Spanned<String>>>,
    /// Run at most this many ensemble members (evenly spread over the ensemble's loss order).
    pub(super) max_members: Option<Spanned<i64>>,
}
