//! What a calibration fits to: the `[[anchors]]` (published cells the scenario computes, each
//! with a tolerance) or an `[objective]`, never both.

use super::spec::{AnchorSpec, ObjectiveSpec, ProtocolSpec};
use super::*;
use crate::bail_at;
use crate::error::InputError;
use crate::paper::Published;
use crate::scenario::{ControllerConfig, Scenario};
use std::path::Path;
use toml::Spanned;

/// The `[objective]`, checked: an arm of the scenario, outcome cells, a positive `within`
/// and finite limits.
pub(super) fn objective(
    src: TomlSource<'_>,
    spec: Option<&ObjectiveSpec>,
    scenario: &Scenario,
) -> Result<Option<Objective>, InputError> {
    let Some(o) = spec else { return Ok(None) };
    let arm = o.arm.get_ref();
    if !scenario.arms.iter().any(|a| &a.name == arm) {
        bail_at!(
            src,
            &o.arm,
            "objective.arm",
            "the scenario {} has no arm `{arm}`",
            scenario.path.display()
        );
    }
    let cell = |c: &Spanned<String>, field: &str| -> Result<String, InputError> {
        if crate::metrics::COLUMNS.contains(&c.get_ref().as_str()) {
            Ok(c.get_ref().clone())
        } else {
            Err(src.error(
                c,
                field,
                format!(
                    "`{}` is not an outcome column ({})",
                    c.get_ref(),
                    crate::metrics::COLUMNS.join(", ")
                ),
            ))
        }
    };
    let within = *o.within.get_ref();
    if !(within.is_finite() && within > 0.0) {
        bail_at!(
            src,
            &o.within,
            "objective.within",
            "{within} must be a positive number (in the cell's unit)"
        );
    }
    let mut limits = Vec::new();
    for l in &o.limits {
        let below = *l.below.get_ref();
        if !below.is_finite() {
            bail_at!(
                src,
                &l.below,
                "objective.limits.below",
                "{below} is not a number"
            );
        }
        limits.push((cell(&l.cell, "objective.limits.cell")?, below));
    }
    Ok(Some(Objective {
        arm: arm.clone(),
        cell: cell(&o.maximise, "objective.maximise")?,
        within,
        limits,
    }))
}

/// The `[[anchors]]` (published cells the scenario computes) or the `[objective]`, not both.
pub(super) fn anchors_or_objective(
    src: &Src<'_>,
    spec: &ProtocolSpec,
    scenario: &Scenario,
    published: &Published,
    published_path: &Path,
) -> Result<(Vec<Anchor>, Option<Objective>), InputError> {
    let objective = objective(src.toml, spec.objective.as_ref(), scenario)?;
    match (spec.anchors.get_ref().is_empty(), &spec.objective) {
        (true, None) => {
            return Err(src.error(
                &spec.anchors,
                "anchors",
                "a calibration needs at least one [[anchors]] or an [objective]".into(),
            ));
        }
        (false, Some(o)) => {
            return Err(src.error(
                &o.arm,
                "objective",
                "give [[anchors]] or an [objective], not both".into(),
            ));
        }
        _ => {}
    }
    let mut anchors: Vec<Anchor> = Vec::new();
    for a in spec.anchors.get_ref() {
        let anchor = anchor(src, a, scenario, published, published_path)?;
        if anchors
            .iter()
            .any(|x| x.arm == anchor.arm && x.cell == anchor.cell)
        {
            bail_at!(
                src,
                &a.cell,
                "anchors.cell",
                "{}.{} is anchored twice",
                anchor.arm,
                anchor.cell
            );
        }
        anchors.push(anchor);
    }
    Ok((anchors, objective))
}

/// One `[[anchors]]` entry: a published cell of a table, of an arm the scenario has, that
/// the scenario can compute.
fn anchor(
    src: &Src<'_>,
    a: &AnchorSpec,
    scenario: &Scenario,
    published: &Published,
    published_path: &Path,
) -> Result<Anchor, InputError> {
    let table_name = a.table.get_ref();
    let Some(table) = published.tables.get(table_name) else {
        bail_at!(
            src,
            &a.table,
            "anchors.table",
            "{} has no table `{table_name}` (it has {})",
            published_path.display(),
            published.table_names()
        );
    };
    let arm = a.arm.get_ref();
    let Some(arm_pos) = table.arms.iter().position(|x| x == arm) else {
        bail_at!(
            src,
            &a.arm,
            "anchors.arm",
            "{table_name} has no arm `{arm}` ({})",
            table.arms.join(", ")
        );
    };
    if !scenario.arms.iter().any(|x| &x.name == arm) {
        bail_at!(
            src,
            &a.arm,
            "anchors.arm",
            "the scenario {} has no arm `{arm}`",
            scenario.path.display()
        );
    }
    let cell = a.cell.get_ref();
    let has_detector = scenario.arms.iter().any(|x| {
        &x.name == arm && matches!(&x.controller, ControllerConfig::Mpc(m) if m.mdd.is_some())
    });
    if cell.starts_with("mdd_") && !has_detector {
        bail_at!(
            src,
            &a.cell,
            "anchors.cell",
            "`{cell}` measures the meal detector, and arm `{arm}` of {} has none \
                 ([arms.mdd]): the scenario cannot compute this anchor",
            scenario.path.display()
        );
    }
    let Some(cells) = table.cells.get(cell) else {
        bail_at!(
            src,
            &a.cell,
            "anchors.cell",
            "{table_name} has no cell `{cell}` ({})",
            table.cells.keys().cloned().collect::<Vec<_>>().join(", ")
        );
    };
    let tolerance = *a.tolerance.get_ref();
    if !(tolerance.is_finite() && tolerance > 0.0) {
        bail_at!(
            src,
            &a.tolerance,
            "anchors.tolerance",
            "{tolerance} must be a positive number (in the cell's unit)"
        );
    }
    Ok(Anchor {
        table: table_name.clone(),
        arm: arm.clone(),
        cell: cell.clone(),
        published: cells[arm_pos][0],
        tolerance,
    })
}
