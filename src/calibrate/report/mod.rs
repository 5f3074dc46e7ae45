//! What a calibration writes: every evaluated setting with its anchor cells and loss
//! (`evaluations.csv`/`.parquet`), the ensemble (`ensemble.csv`), the predicted cells with
//! their bands (`predictions.csv`/`.parquet`), the best setting as a scenario fragment
//! (`best.toml`) and `calibration.md`, which repeats the whole declaration. Every file is a
//! function of the protocol and the results only (no clock, no path of the machine), so a
//! second run writes the same bytes.

use super::protocol::{Protocol, Span};
use super::{Evaluation, Outcome, analysis};
use crate::scenario::settings;
use crate::table::{ColumnData, Table};
use std::collections::BTreeMap;

mod calibration_md;

pub use calibration_md::markdown_report;

pub(super) fn fmt(v: Option<f64>) -> String {
    v.map_or("-".into(), |x| format!("{x:.2}"))
}

/// `evaluations`: one row per evaluation.
pub fn evaluations(p: &Protocol, o: &Outcome) -> Table {
    table_of(p, &o.evaluations.iter().collect::<Vec<_>>())
}

/// `ensemble`: the ensemble's confirmation rows, best first.
pub fn ensemble(p: &Protocol, o: &Outcome) -> Table {
    table_of(p, &o.members())
}

fn table_of(p: &Protocol, rows: &[&Evaluation]) -> Table {
    let mut t = Table::default();
    t.push(
        "id",
        ColumnData::Int(rows.iter().map(|e| e.id as i64).collect()),
    );
    t.push(
        "phase",
        ColumnData::Text(rows.iter().map(|e| e.phase.name().to_string()).collect()),
    );
    t.push(
        "confirms",
        ColumnData::Int(
            rows.iter()
                .map(|e| e.confirms.map_or(0, |c| c as i64))
                .collect(),
        ),
    );
    t.push(
        "patients",
        ColumnData::Int(rows.iter().map(|e| e.patients as i64).collect()),
    );
    t.push(
        "failed",
        ColumnData::Int(rows.iter().map(|e| e.failed as i64).collect()),
    );
    for (k, param) in p.parameters.iter().enumerate() {
        // Numbers as numbers (a Parquet double; the CSV text is the same either way); a
        // parameter with words among its values (`none`, a sensor kind) stays text.
        let numeric = match &param.span {
            Span::Range { .. } => true,
            Span::Values(v) => v.iter().all(|x| matches!(x, settings::Value::Number(_))),
        };
        let data = if numeric {
            ColumnData::Float(
                rows.iter()
                    .map(|e| match e.setting[k] {
                        settings::Value::Number(v) => Some(v),
                        _ => None,
                    })
                    .collect(),
            )
        } else {
            ColumnData::Text(rows.iter().map(|e| e.setting[k].to_string()).collect())
        };
        t.push(&param.setting, data);
    }
    for (k, a) in p.anchors.iter().enumerate() {
        t.push(
            &a.label(),
            ColumnData::Float(rows.iter().map(|e| e.cells[k]).collect()),
        );
    }
    if let Some(o) = &p.objective {
        for (k, cell) in o.cells().iter().enumerate() {
            t.push(
                &format!("objective.{}.{cell}", o.arm),
                ColumnData::Float(rows.iter().map(|e| e.objective_cells[k]).collect()),
            );
        }
        t.push(
            "feasible",
            ColumnData::Int(rows.iter().map(|e| i64::from(e.feasible(p))).collect()),
        );
    } else {
        t.push(
            "anchors_met",
            ColumnData::Int(rows.iter().map(|e| e.met(p) as i64).collect()),
        );
    }
    t.push(
        "loss",
        ColumnData::Float(
            rows.iter()
                .map(|e| e.loss.is_finite().then_some(e.loss))
                .collect(),
        ),
    );
    t
}

/// `gains`: each predicted arm's TIR gain over insulin-only (best, [min, max] over the members
/// run), the paper's gain, and the sign every member agrees on ("+", "-", "0") or "mixed".
pub(crate) fn gains(o: &Outcome) -> Table {
    let g = analysis::gains(o);
    let mut t = Table::default();
    t.push(
        "table",
        ColumnData::Text(g.iter().map(|x| x.table.clone()).collect()),
    );
    t.push(
        "arm",
        ColumnData::Text(g.iter().map(|x| x.arm.clone()).collect()),
    );
    push_band(
        &mut t,
        &g.iter()
            .map(|x| (x.published, x.best, x.min, x.max))
            .collect::<Vec<_>>(),
    );
    t.push(
        "sign",
        ColumnData::Text(
            g.iter()
                .map(|x| analysis::agreed_sign(x).to_string())
                .collect(),
        ),
    );
    t
}

/// The columns of a band beside the paper: published, best, min, max.
type Band = (f64, Option<f64>, Option<f64>, Option<f64>);
fn push_band(t: &mut Table, rows: &[Band]) {
    t.push(
        "published",
        ColumnData::Float(rows.iter().map(|r| Some(r.0)).collect()),
    );
    t.push(
        "best",
        ColumnData::Float(rows.iter().map(|r| r.1).collect()),
    );
    t.push("min", ColumnData::Float(rows.iter().map(|r| r.2).collect()));
    t.push("max", ColumnData::Float(rows.iter().map(|r| r.3).collect()));
}

/// `sensitivity`: one row per (output, parameter), each output's parameters by mu*.
pub fn sensitivity(o: &Outcome) -> Table {
    let rows = ranked_effects(o);
    let mut t = Table::default();
    t.push(
        "output",
        ColumnData::Text(rows.iter().map(|(e, _)| e.output.clone()).collect()),
    );
    t.push(
        "rank",
        ColumnData::Int(rows.iter().map(|(_, r)| *r as i64).collect()),
    );
    t.push(
        "parameter",
        ColumnData::Text(rows.iter().map(|(e, _)| e.parameter.clone()).collect()),
    );
    let num = |f: &dyn Fn(&super::sensitivity::Effect) -> f64| {
        ColumnData::Float(
            rows.iter()
                .map(|(e, _)| Some(f(e)).filter(|v| v.is_finite()))
                .collect(),
        )
    };
    t.push("mu_star", num(&|e| e.mu_star));
    t.push("mu", num(&|e| e.mu));
    t.push("sigma", num(&|e| e.sigma));
    t.push(
        "trajectories",
        ColumnData::Int(rows.iter().map(|(e, _)| e.n as i64).collect()),
    );
    t
}

/// `predictions`: one row per predicted cell.
pub fn predictions(o: &Outcome) -> Table {
    let ps = &o.predictions;
    let mut t = Table::default();
    let text =
        |f: &dyn Fn(&super::Prediction) -> String| ColumnData::Text(ps.iter().map(f).collect());
    t.push("table", text(&|x| x.table.clone()));
    t.push("arm", text(&|x| x.arm.clone()));
    t.push("cell", text(&|x| x.cell.clone()));
    push_band(
        &mut t,
        &ps.iter()
            .map(|x| (x.published, x.best, x.min, x.max))
            .collect::<Vec<_>>(),
    );
    t.push(
        "members",
        ColumnData::Int(ps.iter().map(|x| x.members as i64).collect()),
    );
    t.push(
        "anchor",
        text(&|x| if x.anchor { "yes" } else { "no" }.into()),
    );
    t.push(
        "published_outside_by",
        ColumnData::Float(ps.iter().map(|x| x.outside_by()).collect()),
    );
    t.push(
        "published_inside",
        text(&|x| match x.inside() {
            Some(true) => "yes".into(),
            Some(false) => "no".into(),
            None => "-".into(),
        }),
    );
    t
}

/// The best setting as a fragment to paste into a scenario's arms.
pub(crate) fn best_toml(p: &Protocol, o: &Outcome) -> String {
    let Some(best) = o.best_evaluation() else {
        return format!(
            "# Calibration `{}`: no setting was evaluated without failures.\n",
            p.name
        );
    };
    let in_ensemble = o.ensemble.contains(&best.id);
    let mut tables: BTreeMap<&str, Vec<String>> = BTreeMap::new();
    for (param, v) in p.parameters.iter().zip(&best.setting) {
        let s = settings::find(&param.setting).expect("checked");
        tables
            .entry(s.table())
            .or_default()
            .push(format!("{} = {}", s.name(), v.toml()));
    }
    let mut out = format!(
        "# The best setting of calibration `{}` (evaluation {}, loss {:.3}, {} of {} anchors \
         within tolerance{}).\n# Paste under the [[arms]] it applies to; `trial run --settings \
         best.toml` applies it to every arm it acts on.\n",
        p.name,
        best.id,
        best.loss,
        best.met(p),
        p.anchors.len(),
        if in_ensemble {
            ""
        } else {
            "; not in the ensemble"
        }
    );
    for (table, lines) in tables {
        let scenario_wide = settings::all().any(|s| s.table() == table && s.is_scenario_wide());
        out.push_str(&if scenario_wide {
            format!("[{table}]\n")
        } else {
            format!("[arms.{table}]\n")
        });
        for l in lines {
            out.push_str(&l);
            out.push('\n');
        }
    }
    out
}

pub(super) fn span_text(span: &Span) -> String {
    match span {
        Span::Range {
            lo,
            hi,
            scale,
            grid,
            ..
        } => format!(
            "[{lo}, {hi}], {} scale, {grid} grid point{}",
            match scale {
                super::protocol::Scale::Linear => "linear",
                super::protocol::Scale::Log => "log",
            },
            if *grid == 1 { "" } else { "s" }
        ),
        Span::Values(v) => v
            .iter()
            .map(|x| format!("`{}`", x.toml()))
            .collect::<Vec<_>>()
            .join(", "),
    }
}

/// The effects, grouped by output in their order, ranked by mu* within each (1 = largest;
/// ties and unknowns by parameter order).
pub(super) fn ranked_effects(o: &Outcome) -> Vec<(&super::sensitivity::Effect, usize)> {
    let mut outputs: Vec<&str> = Vec::new();
    for e in &o.sensitivity {
        if !outputs.contains(&e.output.as_str()) {
            outputs.push(&e.output);
        }
    }
    let mut out = Vec::new();
    for name in outputs {
        let mut group: Vec<&super::sensitivity::Effect> =
            o.sensitivity.iter().filter(|e| e.output == name).collect();
        group.sort_by(|a, b| {
            let key = |e: &super::sensitivity::Effect| {
                if e.mu_star.is_finite() {
                    e.mu_star
                } else {
                    -1.0
                }
            };
            key(b).total_cmp(&key(a))
        });
        out.extend(group.into_iter().enumerate().map(|(i, e)| (e, i + 1)));
    }
    out
}
