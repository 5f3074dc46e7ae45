//! `calibration.md`: the whole declaration (parameters, anchors or objective, search) and
//! the result (ensemble, best setting, effects, sensitivity ranking, predictions against
//! their bands), written from the protocol and the results only.

use super::super::protocol::Protocol;
use super::super::{Evaluation, Outcome, Phase, analysis};
use super::{best_toml, fmt, ranked_effects, span_text};
use crate::scenario::settings;
use crate::table::markdown;

/// The Morris ranking as a Markdown section: per output, every parameter by mu*.
fn sensitivity_section(p: &Protocol, o: &Outcome) -> String {
    let Some(sp) = &p.sensitivity else {
        return String::new();
    };
    let mut md = format!(
        "\n## Sensitivity (Morris elementary effects)\n\n{} trajectories, {} levels, seed {}, on {} \
         patients of each prediction scenario. mu* = mean |elementary effect|: the output's change \
         per unit of the parameter's range (moves of {:.3} of the range; a list by position), in \
         TIR percentage points; sigma (in `sensitivity.csv`) large against mu* means \
         interactions. Each row ranks every moved parameter, largest first.\n\n",
        sp.trajectories,
        sp.levels,
        sp.seed,
        sp.patients,
        crate::calibrate::sensitivity::delta(sp.levels)
    );
    let ranked = ranked_effects(o);
    let mut rows: Vec<Vec<String>> = Vec::new();
    for (e, rank) in &ranked {
        if *rank == 1 {
            rows.push(vec![e.output.clone(), String::new()]);
        }
        let row = rows.last_mut().expect("rank 1 comes first");
        if !row[1].is_empty() {
            row[1].push_str(", ");
        }
        row[1].push_str(&format!("`{}` {:.2}", e.parameter, e.mu_star));
    }
    md.push_str(&markdown::table(
        &["output".into(), "parameters by mu* (TIR points)".into()],
        &rows,
    ));
    md
}

/// Each arm's TIR gain over its table's first arm (insulin-only in the paper's tables), and
/// the insulin-only cells that separate the members
/// in which pramlintide helps from those in which it does not.
fn pramlintide_section(o: &Outcome) -> String {
    let gains = analysis::gains(o);
    if gains.is_empty() {
        return String::new();
    }
    let sign = |v: Option<f64>| match v {
        Some(x) if x > 0.0 => "+",
        Some(x) if x < 0.0 => "-",
        Some(_) => "0",
        None => "-",
    };
    let plural = if o.predicted_members.len() == 1 {
        ""
    } else {
        "s"
    };
    // The paper's tables ask whether pramlintide helps; other tables (the validation suite's)
    // set each arm against their first, control arm.
    let paper = gains.iter().any(|g| g.table == analysis::SPLIT_ARM.0);
    let mut md = if paper {
        format!(
            "\n## Does pramlintide help?\n\nEach arm's time in range minus insulin-only's, member by member \
             (percentage points): the best setting's, and [min, max] over the {} member{plural} run. The \
             clinical direction (Haidar et al. 2020 in people, the paper, Pons Torres et al. 2025 in \
             silico) is +.\n\n",
            o.predicted_members.len(),
        )
    } else {
        format!(
            "\n## Effects\n\nEach arm's time in range minus its table's first arm's, member by \
             member (percentage points): the best setting's, and [min, max] over the {} \
             member{plural} run, beside the published difference of the two arms' means.\n\n",
            o.predicted_members.len(),
        )
    };
    let rows: Vec<Vec<String>> = gains
        .iter()
        .map(|g| {
            vec![
                g.table.clone(),
                format!("`{}`", g.arm),
                g.best.map_or("-".into(), |v| format!("{v:+.2}")),
                format!(
                    "[{}, {}]",
                    g.min.map_or("-".into(), |v| format!("{v:+.2}")),
                    g.max.map_or("-".into(), |v| format!("{v:+.2}"))
                ),
                format!("{:+.2}", g.published),
                match analysis::agreed_sign(g) {
                    "mixed" => format!("{} (best; members disagree)", sign(g.best)),
                    s => format!("{s} (every member)"),
                },
            ]
        })
        .collect();
    md.push_str(&markdown::table(
        &[
            "table".into(),
            "arm".into(),
            "gain, best".into(),
            "[min, max]".into(),
            if paper { "paper's gain" } else { "published" }.into(),
            "sign".into(),
        ],
        &rows,
    ));
    md.push_str(&discriminants_text(o));
    md
}

/// Which insulin-only cells separate the members where pramlintide gains time in range from
/// those where it does not (empty when the members do not split).
fn discriminants_text(o: &Outcome) -> String {
    let Some(((helps, not), rows)) = analysis::discriminants(o) else {
        return String::new();
    };
    let mut md = format!(
        "\nWhich insulin-only cells separate the members where the `{}` arm gains TIR ({helps}) \
         from those where it does not ({not}): each cell's mean in both groups, beside the \
         paper's value (anchors marked *).\n\n",
        analysis::SPLIT_ARM.1
    );
    let f = |v: Option<f64>| v.map_or("-".into(), |x| format!("{x:.3}"));
    let rows: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            vec![
                format!(
                    "{}{}",
                    crate::table::schema::label(&r.cell),
                    if r.anchor { " *" } else { "" }
                ),
                f(r.helps),
                f(r.does_not),
                format!("{:.3}", r.published),
            ]
        })
        .collect();
    md.push_str(&markdown::table(
        &[
            "insulin-only cell".into(),
            "pramlintide helps".into(),
            "does not".into(),
            "paper".into(),
        ],
        &rows,
    ));
    md
}

/// The objective, its limits, and the best setting's and the ensemble's values.
fn objective_section(
    p: &Protocol,
    obj: &crate::calibrate::protocol::Objective,
    o: &Outcome,
) -> String {
    let mut md = format!(
        "\n## Objective\n\nNo published cell: maximise `{}` of `{}` (cohort mean) subject to the \
         limits below; loss = -value + {} x the excess over each limit. The ensemble is every \
         feasible confirmed setting within {} of the best feasible value.\n\n",
        obj.cell,
        obj.arm,
        crate::calibrate::LIMIT_PENALTY,
        obj.within
    );
    let best = o.best_evaluation();
    let members = o.members();
    let goals = std::iter::once("maximise".to_string())
        .chain(obj.limits.iter().map(|(_, b)| format!("< {b}")));
    let rows: Vec<Vec<String>> = obj
        .cells()
        .iter()
        .zip(goals)
        .enumerate()
        .map(|(k, (cell, goal))| {
            let band = band_text(members.iter().filter_map(|e| e.objective_cells[k]), 3);
            vec![
                format!("`{}.{cell}`", obj.arm),
                goal,
                best.and_then(|b| b.objective_cells[k])
                    .map_or("-".into(), |v| format!("{v:.3}")),
                band,
            ]
        })
        .collect();
    md.push_str(&markdown::table(
        &[
            "cell".into(),
            "goal".into(),
            "best".into(),
            "ensemble [min, max]".into(),
        ],
        &rows,
    ));
    let feasible = o
        .evaluations
        .iter()
        .filter(|e| e.phase == Phase::Confirm && e.loss.is_finite() && e.feasible(p))
        .count();
    md.push_str(&format!(
        "\n{feasible} confirmed setting{} feasible on the whole cohort{}.\n",
        if feasible == 1 { " is" } else { "s are" },
        match best {
            Some(b) if !b.feasible(p) =>
                "; **the best setting breaks a limit** (no confirmed setting is feasible)",
            _ => "",
        }
    ));
    md.push_str(&insulin_against_cohort(p, &obj.arm, o));
    md
}

/// The insulin the objective's arm delivers (its predicted `insulin_u_per_day`, when the
/// predictions have it) beside the cohort's programmed total daily insulin: a loop that
/// reaches its TIR with far more insulin than the patients need leans on rescue carbohydrate.
fn insulin_against_cohort(p: &Protocol, arm: &str, o: &Outcome) -> String {
    let Some(tdi) = o
        .predictions
        .iter()
        .find(|c| c.arm == arm && c.cell == "insulin_u_per_day")
    else {
        return String::new();
    };
    let (Some(best), Some(lo), Some(hi)) = (tdi.best, tdi.min, tdi.max) else {
        return String::new();
    };
    let patients = &p.scenario.patients;
    let programmed = crate::stats::mean(
        &patients
            .iter()
            .map(|v| v.therapy.tdir_u_per_day)
            .collect::<Vec<f64>>(),
    );
    format!(
        "\nInsulin delivered by `{arm}`: {best:.1} U/day at the best setting, [{lo:.1}, \
         {hi:.1}] over the members run, against the cohort's programmed total daily insulin \
         (`tdir_u_per_day`, mean over its {} patients) of {programmed:.1} U/day.\n",
        patients.len()
    )
}

/// `[min, max]` of `values` to `digits` decimals, or "-" when there are none.
fn band_text(values: impl Iterator<Item = f64>, digits: usize) -> String {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if lo > hi {
        "-".into()
    } else {
        format!("[{lo:.digits$}, {hi:.digits$}]")
    }
}

/// `## Free parameters`: each with its range or values and its default.
fn parameters_section(p: &Protocol) -> String {
    let mut md = String::new();
    md.push_str("## Free parameters\n\nApplied to every arm they act on (anchored and predicted alike).\n\n");
    let defaults = crate::scenario::default_arms();
    let world = crate::closed_loop::LoopSettings::default();
    let rows: Vec<Vec<String>> = p
        .parameters
        .iter()
        .map(|q| {
            let setting = settings::find(&q.setting).expect("checked");
            let default = setting
                .value_in(&world, &defaults)
                .map_or("-".into(), |v| format!("`{}`", v.toml()));
            vec![format!("`{}`", q.setting), span_text(&q.span), default]
        })
        .collect();
    md.push_str(&markdown::table(
        &[
            "setting".into(),
            "searched over".into(),
            "default today".into(),
        ],
        &rows,
    ));

    md
}

/// `## Anchors`: each anchored cell, the best setting's value and the ensemble's band.
fn anchors_section(p: &Protocol, best: Option<&Evaluation>, members: &[&Evaluation]) -> String {
    let mut md = String::new();
    if !p.anchors.is_empty() {
        md.push_str("\n## Anchors\n\nThe only published cells any constant was fitted to; loss = sum of ((ours - published) / tolerance)^2.\n\n");
        let rows: Vec<Vec<String>> = p
            .anchors
            .iter()
            .enumerate()
            .map(|(k, a)| {
                let band = band_text(members.iter().filter_map(|e| e.cells[k]), 2);
                let bv = best.and_then(|b| b.cells[k]);
                vec![
                    format!("`{}`", a.label()),
                    format!("{:.2}", a.published),
                    format!("±{}", a.tolerance),
                    fmt(bv),
                    band,
                    match bv {
                        Some(v) if (v - a.published).abs() <= a.tolerance => "yes".into(),
                        Some(_) => "no".into(),
                        None => "-".into(),
                    },
                ]
            })
            .collect();
        md.push_str(&markdown::table(
            &[
                "anchor".into(),
                "published".into(),
                "tolerance".into(),
                "best".into(),
                "ensemble [min, max]".into(),
                "best within tolerance".into(),
            ],
            &rows,
        ));
    }
    md
}

/// `## Search`: what each phase evaluated, the best setting and the ensemble.
fn search_section(p: &Protocol, o: &Outcome) -> String {
    let mut md = String::new();
    let s = &p.search;
    let count = |ph: Phase| o.evaluations.iter().filter(|e| e.phase == ph).count();
    md.push_str(&format!(
        "\n## Search\n\nScreening cohort: {} patients spread evenly over the id-sorted cohort ({}). \
         Grid {}, Latin hypercube {} (seed {}), Nelder-Mead {} (from the {} best, budget {}). \
         Confirmed on all {} patients: {} settings ({} on the screen, at least {}, at most {}, \
         best loss first).{}\n",
        o.screen.len(),
        o.screen.join(", "),
        count(Phase::Grid),
        count(Phase::Random),
        s.seed,
        count(Phase::NelderMead),
        s.nelder_mead_starts,
        s.nelder_mead_evaluations,
        p.scenario.patients.len(),
        count(Phase::Confirm),
        if p.objective.is_some() {
            "feasible".to_string()
        } else {
            format!("every anchor within {} x tolerance", s.confirm_slack)
        },
        s.confirm_min,
        s.confirm_max,
        match s.prescreen {
            Some((n, keep)) => format!(
                " Successive halving: {} grid and random settings first on {n} patients, the best \
                 {keep} of each batch then on the screening cohort.",
                count(Phase::Prescreen)
            ),
            None => String::new(),
        },
    ));

    md
}

/// `## Result`: the ensemble, the best setting as TOML, and the members' settings.
fn result_section(
    p: &Protocol,
    o: &Outcome,
    best: Option<&Evaluation>,
    members: &[&Evaluation],
) -> String {
    let mut md = String::new();
    let s = &p.search;
    let all_met = o
        .evaluations
        .iter()
        .filter(|e| e.phase == Phase::Confirm && e.met(p) == p.anchors.len())
        .count();
    let slack = s.ensemble_slack;
    if let Some(obj) = &p.objective {
        md.push_str(&format!(
            "\n## Result\n\n**Ensemble: {} setting{}**: feasible on the whole cohort and within {} of \
             the best feasible `{}`.\n",
            o.ensemble.len(),
            if o.ensemble.len() == 1 { "" } else { "s" },
            obj.within,
            obj.cell
        ));
    } else {
        md.push_str(&format!(
        "\n## Result\n\nOn the whole cohort, {all_met} confirmed setting{} meet{} every anchor within its tolerance. **Ensemble: {} setting{}** whose every anchor is within {}its tolerance.\n",
        if all_met == 1 { "" } else { "s" },
        if all_met == 1 { "s" } else { "" },
        o.ensemble.len(),
        if o.ensemble.len() == 1 { "" } else { "s" },
        if slack == 1.0 { String::new() } else { format!("{slack} x ") },
    ));
    }
    if let Some(b) = best {
        md.push_str(&format!(
            "\nBest setting (evaluation {}, loss {:.3}{}{}):\n\n```toml\n{}```\n",
            b.id,
            b.loss,
            if p.anchors.is_empty() {
                String::new()
            } else {
                format!(
                    ", {} of {} anchors within tolerance",
                    b.met(p),
                    p.anchors.len()
                )
            },
            if o.ensemble.contains(&b.id) {
                ""
            } else {
                ", outside the ensemble"
            },
            best_toml(p, o)
                .lines()
                .filter(|l| !l.starts_with('#'))
                .map(|l| format!("{l}\n"))
                .collect::<String>()
        ));
    }
    if !members.is_empty() {
        md.push_str("\nEnsemble members, best first:\n\n");
        let mut header = vec!["evaluation".to_string()];
        header.extend(p.parameters.iter().map(|q| format!("`{}`", q.setting)));
        header.push("loss".into());
        let rows: Vec<Vec<String>> = members
            .iter()
            .map(|e| {
                let mut r = vec![e.id.to_string()];
                r.extend(e.setting.iter().map(|v| v.toml()));
                r.push(format!("{:.3}", e.loss));
                r
            })
            .collect();
        md.push_str(&markdown::table(&header, &rows));
    }

    md
}

/// `## Predictions`: every published cell that is not an anchor, against its band.
fn predictions_section(o: &Outcome) -> String {
    let mut md = String::new();
    if !o.predictions.is_empty() {
        let predicted: Vec<&crate::calibrate::Prediction> =
            o.predictions.iter().filter(|x| !x.anchor).collect();
        let n_in = predicted
            .iter()
            .filter(|x| x.inside() == Some(true))
            .count();
        let n_known = predicted.iter().filter(|x| x.inside().is_some()).count();
        md.push_str(&format!(
            "\n## Predictions\n\nEvery published cell that is not an anchor, as the best setting's value and [min, max] over {} ensemble member{} run{}. A published value outside its band is a finding about the model (or about what the paper did that we do not know), not a number to tune away. **{} of {} published cells fall inside their band**{}.\n\n",
            o.predicted_members.len(),
            if o.predicted_members.len() == 1 { "" } else { "s" },
            if o.ensemble.is_empty() { " (the ensemble is empty: the best setting alone, no band)" } else { "" },
            n_in,
            n_known,
            if n_known < predicted.len() {
                format!("; {} published cells have no counterpart in these arms (no meal detector)", predicted.len() - n_known)
            } else {
                String::new()
            }
        ));
        let rows: Vec<Vec<String>> = predicted
            .iter()
            .filter(|x| x.inside().is_some())
            .map(|x| {
                vec![
                    x.table.clone(),
                    format!("`{}`", x.arm),
                    crate::table::schema::label(&x.cell).to_string(),
                    format!("{:.2}", x.published),
                    fmt(x.best),
                    format!("[{}, {}]", fmt(x.min), fmt(x.max)),
                    match x.outside_by() {
                        Some(0.0) => "inside".into(),
                        Some(d) => format!("**outside** by {d:+.2}"),
                        None => "-".into(),
                    },
                ]
            })
            .collect();
        md.push_str(&markdown::table(
            &[
                "table".into(),
                "arm".into(),
                "cell".into(),
                "published".into(),
                "best".into(),
                "[min, max]".into(),
                "published is".into(),
            ],
            &rows,
        ));
    }
    md
}

/// `calibration.md`.
pub fn markdown_report(p: &Protocol, o: &Outcome, protocol_display: &str) -> String {
    let mut md = format!("# Calibration `{}`\n\n", p.name);
    if let Some(d) = &p.description {
        md.push_str(d.trim());
        md.push_str("\n\n");
    }
    md.push_str(&format!(
        "Protocol `{protocol_display}` (SHA-256 `{}`). Base scenario `{}`: {} patients, arms {}. \
         Published cells: {}.\n\n",
        &p.sha256[..16],
        p.scenario.name,
        p.scenario.patients.len(),
        p.anchor_arms()
            .iter()
            .map(|&i| format!("`{}`", p.scenario.arms[i].name))
            .collect::<Vec<_>>()
            .join(", "),
        p.published.source
    ));
    if let Some(world) = p.world {
        md.push_str(&format!(
            "World: `{}`, the protocol's, for every scenario it runs (anchored and predicted) \
             in place of the one each names.\n\n",
            world.name()
        ));
    }

    md.push_str(&parameters_section(p));
    let best = o.best_evaluation();
    let members = o.members();
    md.push_str(&anchors_section(p, best, &members));
    if let Some(obj) = &p.objective {
        md.push_str(&objective_section(p, obj, o));
    }
    md.push_str(&search_section(p, o));
    md.push_str(&result_section(p, o, best, &members));
    md.push_str(&pramlintide_section(o));
    md.push_str(&sensitivity_section(p, o));
    md.push_str(&predictions_section(o));
    md
}
