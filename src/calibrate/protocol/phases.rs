//! The calibration's phases as the protocol sets them: the `[search]` (screen, prescreen,
//! grid, random draws, Nelder-Mead, confirmation), the `[predict]` arms and the
//! `[sensitivity]` ranking.

use super::spec::{PredictSpec, SearchSpec, SensitivitySpec};
use super::*;
use crate::bail_at;
use crate::error::InputError;
use crate::scenario::Scenario;
use toml::Spanned;

/// The `[search]` table.
pub(super) fn search(
    src: &Src<'_>,
    s: &SearchSpec,
    scenario: &Scenario,
    parameters: &[Parameter],
) -> Result<Search, InputError> {
    let screen = positive_count(src.toml, &s.screen_patients, "search.screen_patients", 1)?;
    let search = Search {
        seed: s.seed,
        screen_patients: screen.min(scenario.patients.len()),
        grid: s.grid,
        prescreen: prescreen(src, s, screen)?,
        random: positive_count(src.toml, &s.random, "search.random", 0)?,
        nelder_mead_starts: positive_count(
            src.toml,
            &s.nelder_mead_starts,
            "search.nelder_mead_starts",
            0,
        )?,
        nelder_mead_evaluations: positive_count(
            src.toml,
            &s.nelder_mead_evaluations,
            "search.nelder_mead_evaluations",
            0,
        )?,
        confirm_slack: slack(src, &s.confirm_slack, "search.confirm_slack")?,
        ensemble_slack: slack(src, &s.ensemble_slack, "search.ensemble_slack")?,
        confirm_min: positive_count(src.toml, &s.confirm_min, "search.confirm_min", 1)?,
        confirm_max: positive_count(src.toml, &s.confirm_max, "search.confirm_max", 1)?,
    };
    if search.confirm_min > search.confirm_max {
        bail_at!(
            src,
            &s.confirm_min,
            "search.confirm_min",
            "{} is above confirm_max ({})",
            search.confirm_min,
            search.confirm_max
        );
    }
    if search.nelder_mead_evaluations > 0
        && (search.nelder_mead_starts == 0 || !parameters.iter().any(Parameter::is_range))
    {
        return Err(src.error(
            &s.nelder_mead_evaluations,
            "search.nelder_mead_evaluations",
            "Nelder-Mead needs nelder_mead_starts >= 1 and at least one parameter with a range"
                .into(),
        ));
    }

    check_batch_size(&search, parameters).map_err(|m| src.error(&s.random, "search", m))?;
    Ok(search)
}

/// The search's optional prescreen: (patients, fraction kept), on fewer patients than the
/// screen's.
fn prescreen(
    src: &Src<'_>,
    s: &SearchSpec,
    screen: usize,
) -> Result<Option<(usize, f64)>, InputError> {
    Ok(match (&s.prescreen_patients, &s.prescreen_keep) {
        (None, None) => None,
        (Some(n), Some(k)) => {
            let n = positive_count(src.toml, n, "search.prescreen_patients", 1)?;
            let keep = *k.get_ref();
            if !(keep > 0.0 && keep < 1.0) {
                bail_at!(
                    src,
                    k,
                    "search.prescreen_keep",
                    "{keep} must be a fraction in (0, 1)"
                );
            }
            if n >= screen {
                bail_at!(
                    src,
                    &s.screen_patients,
                    "search.prescreen_patients",
                    "a prescreen of {n} patients must be smaller than the screen ({screen})"
                );
            }
            Some((n, keep))
        }
        (Some(n), None) => {
            return Err(src.error(
                n,
                "search.prescreen_keep",
                "a prescreen needs prescreen_keep (the fraction kept)".into(),
            ));
        }
        (None, Some(k)) => {
            return Err(src.error(
                k,
                "search.prescreen_patients",
                "prescreen_keep needs prescreen_patients".into(),
            ));
        }
    })
}

/// A slack: a multiple of each anchor's tolerance, at least 1.
fn slack(src: &Src<'_>, v: &Spanned<f64>, field: &str) -> Result<f64, InputError> {
    let x = *v.get_ref();
    if !(x.is_finite() && x >= 1.0) {
        bail_at!(
            src,
            v,
            field,
            "{x} must be at least 1 (a multiple of each tolerance)"
        );
    }
    Ok(x)
}

/// The most settings a protocol's batch phases (the grid and the random draws, before any
/// screening) may hold. Each costs a simulation of the screened patients, so a batch this
/// large already runs for days on 2 cores; more is a mistake in the protocol (a grid of 8
/// parameters at 10 points is 10^8), refused before any work or allocation.
pub const MAX_BATCH_SETTINGS: usize = 100_000;

fn check_batch_size(search: &Search, parameters: &[Parameter]) -> Result<(), String> {
    let axes: Vec<usize> = parameters
        .iter()
        .map(|p| match &p.span {
            Span::Range { grid, .. } => *grid,
            Span::Values(v) => v.len(),
        })
        .collect();
    let grid = if search.grid {
        axes.iter().try_fold(1usize, |n, &a| n.checked_mul(a))
    } else {
        Some(0)
    };
    let total = grid.and_then(|g| g.checked_add(search.random));
    match total {
        Some(n) if n <= MAX_BATCH_SETTINGS => Ok(()),
        _ => Err(format!(
            "the batch holds {} settings (grid {} plus {} random), above the limit of \
             {MAX_BATCH_SETTINGS}: lower parameters.grid, list fewer values, set \
             [search] grid = false, or draw fewer random settings",
            total.map_or("more than 2^64".to_string(), |n| n.to_string()),
            if search.grid {
                axes.iter()
                    .map(|a| a.to_string())
                    .collect::<Vec<_>>()
                    .join(" x ")
            } else {
                "off".to_string()
            },
            search.random
        )),
    }
}

/// The `[predict]` table: scenarios on the base scenario's cohort, published tables whose
/// every arm one of them has.
pub(super) fn predict(
    src: &Src<'_>,
    spec: Option<&PredictSpec>,
    scenario: &Scenario,
    published: &Published,
) -> Result<Option<Predict>, InputError> {
    let predict = match spec {
        None => None,
        Some(p) => {
            let mut scenarios = Vec::new();
            for s in p.scenarios.get_ref() {
                let sc = src.scenario(s, "predict.scenarios")?;
                if sc
                    .patients
                    .iter()
                    .map(|x| &x.id)
                    .ne(scenario.patients.iter().map(|x| &x.id))
                {
                    bail_at!(
                        src,
                        s,
                        "predict.scenarios",
                        "{} has another cohort than the base scenario: predictions must be \
                             made for the patients the anchors were fitted on",
                        sc.path.display()
                    );
                }
                // A table's arm is run from the first scenario with an arm of its name
                // (calibration/README.md): a later arm of that name must be the same arm.
                for (b, arm) in sc.arms.iter().enumerate() {
                    let earlier = scenarios.iter().find_map(|e: &Scenario| {
                        let a = e.arms.iter().position(|x| x.name == arm.name)?;
                        Some((e, a))
                    });
                    if let Some((e, a)) = earlier
                        && !crate::run::shared_results::same_arm(e, a, &sc, b)
                    {
                        bail_at!(
                            src,
                            s,
                            "predict.scenarios",
                            "{} and {} both have an arm `{}`, but not the same arm (other \
                             settings, meals or seed): a prediction takes an arm from the first \
                             scenario with its name, so name them apart",
                            e.path.display(),
                            sc.path.display(),
                            arm.name
                        );
                    }
                }
                scenarios.push(sc);
            }
            let mut tables = Vec::new();
            for t in p.tables.get_ref() {
                let Some(table) = published.tables.get(t.get_ref()) else {
                    bail_at!(
                        src,
                        t,
                        "predict.tables",
                        "no published table `{}`",
                        t.get_ref()
                    );
                };
                for arm in &table.arms {
                    if !scenarios
                        .iter()
                        .any(|s| s.arms.iter().any(|a| &a.name == arm))
                    {
                        bail_at!(
                            src,
                            t,
                            "predict.tables",
                            "no prediction scenario has the arm `{arm}` of {}",
                            t.get_ref()
                        );
                    }
                }
                tables.push(t.get_ref().clone());
            }
            let max_members = match &p.max_members {
                Some(m) => Some(positive_count(src.toml, m, "predict.max_members", 1)?),
                None => None,
            };
            Some(Predict {
                scenarios,
                tables,
                max_members,
            })
        }
    };
    Ok(predict)
}

/// The `[sensitivity]` table (Morris), which runs on the prediction arms.
pub(super) fn sensitivity(
    src: &Src<'_>,
    spec: Option<&SensitivitySpec>,
    has_predict: bool,
    n_parameters: usize,
) -> Result<Option<Sensitivity>, InputError> {
    let sensitivity = match (spec, has_predict) {
        (None, _) => None,
        (Some(s), false) => {
            return Err(src.error(
                &s.trajectories,
                "sensitivity",
                "a sensitivity screening runs on the prediction arms: add [predict]".into(),
            ));
        }
        (Some(s), true) => {
            let levels = positive_count(src.toml, &s.levels, "sensitivity.levels", 2)?;
            if levels % 2 != 0 {
                bail_at!(
                    src,
                    &s.levels,
                    "sensitivity.levels",
                    "{levels} must be even (the step is half the levels)"
                );
            }
            let trajectories =
                positive_count(src.toml, &s.trajectories, "sensitivity.trajectories", 2)?;
            // Each trajectory is one setting per parameter, plus its start.
            let settings = trajectories.saturating_mul(n_parameters + 1);
            if settings > MAX_BATCH_SETTINGS {
                bail_at!(
                    src,
                    &s.trajectories,
                    "sensitivity.trajectories",
                    "{trajectories} trajectories of {} settings each are {settings} \
                         settings, above the limit of {MAX_BATCH_SETTINGS}",
                    n_parameters + 1
                );
            }
            Some(Sensitivity {
                trajectories,
                patients: positive_count(src.toml, &s.patients, "sensitivity.patients", 1)?,
                levels,
                seed: s.seed,
            })
        }
    };
    Ok(sensitivity)
}
