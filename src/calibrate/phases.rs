//! A calibration's phases on one [`Calibration`]: each setting screened (after an optional
//! prescreen), Nelder-Mead from the best, the best confirmed on the whole cohort, the ensemble
//! run on the prediction arms, and the Morris ranking (the module docs of `calibrate` say
//! what each phase decides).

use super::evaluate::{self, Evaluator, cell_mean, failures, screen_patients};
use super::protocol::Protocol;
use super::search::{self, Setting};
use super::{
    Evaluation, Phase, Prediction, Progress, analysis, batch_settings, loss, protocol, sensitivity,
};

pub(super) struct Calibration<'a> {
    pub(super) p: &'a Protocol,
    pub(super) ev: &'a mut Evaluator,
    pub(super) evaluations: Vec<Evaluation>,
    pub(super) screen: Vec<usize>,
    /// The successive-halving prescreen's patients (a subset of `screen`'s spread).
    pub(super) prescreen: Vec<usize>,
    pub(super) anchor_arms: Vec<usize>,
}

impl Calibration<'_> {
    /// The search: the grid, the random draws and Nelder-Mead on the screen's patients,
    /// then the best settings confirmed on every patient.
    pub(super) fn search(&mut self, progress: &dyn Progress) -> anyhow::Result<()> {
        let s = &self.p.search;
        let (grid, random) = batch_settings(self.p);
        progress.phase(&format!(
            "grid: {} settings on {} patients",
            grid.len(),
            self.screen.len()
        ));
        self.screen_batch(&grid, Phase::Grid)?;
        if !random.is_empty() {
            progress.phase(&format!(
                "random: {} Latin-hypercube settings (seed {})",
                random.len(),
                s.seed
            ));
            self.screen_batch(&random, Phase::Random)?;
        }
        if s.nelder_mead_evaluations > 0 {
            progress.phase(&format!(
                "Nelder-Mead: {} evaluations from the {} best settings",
                s.nelder_mead_evaluations, s.nelder_mead_starts
            ));
            self.nelder_mead()?;
        }
        let chosen = self.to_confirm();
        progress.phase(&format!(
            "confirm: {} settings on all {} patients",
            chosen.len(),
            self.p.scenario.patients.len()
        ));
        self.confirm(&chosen)?;
        Ok(())
    }

    pub(super) fn record(
        &mut self,
        phase: Phase,
        setting: &Setting,
        results: &[evaluate::ArmResults],
        confirms: Option<usize>,
    ) -> usize {
        let p = self.p;
        let cells: Vec<Option<f64>> = p
            .anchors
            .iter()
            .map(|a| {
                let k = self
                    .anchor_arms
                    .iter()
                    .position(|&i| p.scenario.arms[i].name == a.arm)
                    .expect("anchor arms are in the scenario");
                cell_mean(&results[k], &a.cell)
            })
            .collect();
        let objective_cells: Vec<Option<f64>> = match &p.objective {
            None => Vec::new(),
            Some(o) => {
                let k = self
                    .anchor_arms
                    .iter()
                    .position(|&i| p.scenario.arms[i].name == o.arm)
                    .expect("the objective's arm is in the scenario");
                o.cells()
                    .iter()
                    .map(|c| cell_mean(&results[k], c))
                    .collect()
            }
        };
        let failed = results.iter().map(|r| failures(r)).sum();
        let loss = loss(p, &cells, &objective_cells, failed);
        let id = self.evaluations.len() + 1;
        self.evaluations.push(Evaluation {
            id,
            phase,
            setting: setting.clone(),
            patients: results.first().map_or(0, Vec::len),
            failed,
            cells,
            objective_cells,
            loss,
            confirms,
        });
        id
    }

    /// The screening evaluation of `setting`, if there is one.
    pub(super) fn screened(&self, setting: &Setting) -> Option<&Evaluation> {
        self.evaluations.iter().find(|e| {
            !matches!(e.phase, Phase::Confirm | Phase::Prescreen) && &e.setting == setting
        })
    }

    pub(super) fn screen_batch(
        &mut self,
        settings: &[Setting],
        phase: Phase,
    ) -> anyhow::Result<()> {
        let mut new: Vec<Setting> = settings
            .iter()
            .filter(|s| self.screened(s).is_none())
            .cloned()
            .collect();
        if let (Some((_, keep)), Phase::Grid | Phase::Random) = (self.p.search.prescreen, phase) {
            new = self.prescreen(new, keep)?;
        }
        let results = self
            .ev
            .run(0, &self.p.scenario, &new, &self.anchor_arms, &self.screen)?;
        for (s, r) in new.iter().zip(&results) {
            self.record(phase, s, r, None);
        }
        Ok(())
    }

    /// Successive halving: every setting on the prescreen patients, and the best `keep` of
    /// them (at least one; ties by order) returned for the screen.
    pub(super) fn prescreen(
        &mut self,
        settings: Vec<Setting>,
        keep: f64,
    ) -> anyhow::Result<Vec<Setting>> {
        if settings.is_empty() {
            return Ok(settings);
        }
        let results = self.ev.run(
            0,
            &self.p.scenario,
            &settings,
            &self.anchor_arms,
            &self.prescreen,
        )?;
        let ids: Vec<usize> = settings
            .iter()
            .zip(&results)
            .map(|(s, r)| self.record(Phase::Prescreen, s, r, None))
            .collect();
        let mut order: Vec<usize> = (0..settings.len()).collect();
        let loss = |k: usize| self.evaluations[ids[k] - 1].loss;
        order.sort_by(|&a, &b| loss(a).total_cmp(&loss(b)).then(a.cmp(&b)));
        let n = ((keep * settings.len() as f64).ceil() as usize).clamp(1, settings.len());
        let mut kept: Vec<usize> = order[..n].to_vec();
        kept.sort();
        Ok(kept.into_iter().map(|k| settings[k].clone()).collect())
    }

    /// The screening loss of one setting (evaluating it when new).
    pub(super) fn screen_one(&mut self, setting: &Setting) -> anyhow::Result<f64> {
        if let Some(e) = self.screened(setting) {
            return Ok(e.loss);
        }
        self.screen_batch(std::slice::from_ref(setting), Phase::NelderMead)?;
        Ok(self.evaluations.last().expect("just recorded").loss)
    }

    pub(super) fn nelder_mead(&mut self) -> anyhow::Result<()> {
        let s = &self.p.search;
        let params = &self.p.parameters;
        // Starts: the best screened settings, distinct.
        let starts: Vec<Setting> = self
            .ranked()
            .iter()
            .take(s.nelder_mead_starts)
            .map(|e| e.setting.clone())
            .collect();
        if starts.is_empty() {
            return Ok(());
        }
        let per_start = s.nelder_mead_evaluations / starts.len();
        let mut extra = s.nelder_mead_evaluations % starts.len();
        for start in starts {
            let budget = per_start + usize::from(extra > 0);
            extra = extra.saturating_sub(1);
            let x0 = search::coordinates(params, &start);
            let mut failure: Option<anyhow::Error> = None;
            let mut f = |x: &[f64]| -> f64 {
                if failure.is_some() {
                    return f64::INFINITY;
                }
                let setting = search::at_coordinates(params, &start, x);
                match self.screen_one(&setting) {
                    Ok(l) => l,
                    Err(e) => {
                        failure = Some(e);
                        f64::INFINITY
                    }
                }
            };
            search::nelder_mead(&x0, 0.15, budget, &mut f);
            if let Some(e) = failure {
                return Err(e);
            }
        }
        Ok(())
    }

    /// The evaluations so far without a failure, best loss first (ties: the earlier).
    pub(super) fn ranked(&self) -> Vec<&Evaluation> {
        let mut ranked: Vec<&Evaluation> = self
            .evaluations
            .iter()
            .filter(|e| e.loss.is_finite() && e.phase != Phase::Prescreen)
            .collect();
        ranked.sort_by(|a, b| a.loss.total_cmp(&b.loss).then(a.id.cmp(&b.id)));
        ranked
    }

    /// Screening evaluations to confirm, best loss first.
    pub(super) fn to_confirm(&self) -> Vec<usize> {
        let s = &self.p.search;
        let n = self.p.anchors.len();
        self.ranked()
            .iter()
            .enumerate()
            .filter(|(i, e)| {
                *i < s.confirm_min || (e.within(self.p, s.confirm_slack) == n && e.feasible(self.p))
            })
            .take(s.confirm_max)
            .map(|(_, e)| e.id)
            .collect()
    }

    pub(super) fn confirm(&mut self, ids: &[usize]) -> anyhow::Result<()> {
        let settings: Vec<Setting> = ids
            .iter()
            .map(|&id| self.evaluations[id - 1].setting.clone())
            .collect();
        let everyone: Vec<usize> = (0..self.p.scenario.patients.len()).collect();
        let results = self
            .ev
            .run(0, &self.p.scenario, &settings, &self.anchor_arms, &everyone)?;
        for ((s, r), &id) in settings.iter().zip(&results).zip(ids) {
            self.record(Phase::Confirm, s, r, Some(id));
        }
        Ok(())
    }

    /// Results of `settings` on every arm of the prediction tables, by arm name, from the
    /// first prediction scenario that has it; on each scenario's whole cohort, or on
    /// `subset` patients spread evenly over it.
    pub(super) fn run_prediction_arms(
        &mut self,
        settings: &[Setting],
        subset: Option<usize>,
    ) -> anyhow::Result<std::collections::BTreeMap<String, Vec<evaluate::ArmResults>>> {
        let p = self.p;
        let pr = p.predict.as_ref().expect("called with predictions");
        let mut by_arm: std::collections::BTreeMap<String, Vec<evaluate::ArmResults>> =
            Default::default();
        for (si, sc) in pr.scenarios.iter().enumerate() {
            let arms: Vec<usize> = (0..sc.arms.len())
                .filter(|&a| {
                    let name = &sc.arms[a].name;
                    !by_arm.contains_key(name)
                        && pr
                            .tables
                            .iter()
                            .any(|t| p.published.tables[t].arms.iter().any(|x| x == name))
                })
                .collect();
            if arms.is_empty() {
                continue;
            }
            let patients: Vec<usize> = match subset {
                Some(n) => screen_patients(sc, n),
                None => (0..sc.patients.len()).collect(),
            };
            // Scenario index 1 + si: the base scenario is 0 in the journal.
            let index = if sc.path == p.scenario.path {
                0
            } else {
                1 + si
            };
            let results = self.ev.run(index, sc, settings, &arms, &patients)?;
            for (k, &a) in arms.iter().enumerate() {
                by_arm.insert(
                    sc.arms[a].name.clone(),
                    results
                        .iter()
                        .map(|per_setting| per_setting[k].clone())
                        .collect(),
                );
            }
        }
        Ok(by_arm)
    }

    /// The Morris screening: every design point on every prediction arm (on a patient
    /// subset), then the effects on each arm's TIR and each arm's gain over its table's
    /// first arm.
    pub(super) fn sensitivity(
        &mut self,
        sp: &protocol::Sensitivity,
    ) -> anyhow::Result<Vec<sensitivity::Effect>> {
        let params = &self.p.parameters;
        let design = sensitivity::design(params, sp.trajectories, sp.levels, sp.seed);
        let settings: Vec<Setting> = design
            .iter()
            .flat_map(|t| t.points.iter().map(|x| sensitivity::setting_at(params, x)))
            .collect();
        let by_arm = self.run_prediction_arms(&settings, Some(sp.patients))?;
        let tir = |arm: &str, k: usize| {
            by_arm
                .get(arm)
                .and_then(|r| cell_mean(&r[k], analysis::GAIN_CELL))
        };
        let mut outputs = Vec::new();
        let mut y: Vec<Vec<Vec<Option<f64>>>> = Vec::new();
        let per_point = |f: &dyn Fn(usize) -> Option<f64>| -> Vec<Vec<Option<f64>>> {
            let mut k = 0;
            design
                .iter()
                .map(|t| {
                    t.points
                        .iter()
                        .map(|_| {
                            k += 1;
                            f(k - 1)
                        })
                        .collect()
                })
                .collect()
        };
        for arm in by_arm.keys() {
            outputs.push(format!("{arm} TIR"));
            y.push(per_point(&|k| tir(arm, k)));
        }
        // Each arm's gain over the first arm of the table that predicts it.
        let pr = self.p.predict.as_ref().expect("called with predictions");
        let base_of: std::collections::BTreeMap<&str, &str> = pr
            .tables
            .iter()
            .flat_map(|t| {
                let arms = &self.p.published.tables[t].arms;
                arms.iter().skip(1).map(|a| (a.as_str(), arms[0].as_str()))
            })
            .collect();
        for (arm, base) in by_arm
            .keys()
            .filter_map(|a| base_of.get(a.as_str()).map(|b| (a, *b)))
        {
            outputs.push(format!("{arm} gain"));
            y.push(per_point(&|k| Some(tir(arm, k)? - tir(base, k)?)));
        }
        Ok(sensitivity::effects(
            params, &design, sp.levels, &outputs, &y,
        ))
    }

    pub(super) fn predict(
        &mut self,
        members: &[usize],
        best: usize,
    ) -> anyhow::Result<Vec<Prediction>> {
        let p = self.p;
        let pr = p.predict.as_ref().expect("called with predictions");
        let settings: Vec<Setting> = members
            .iter()
            .map(|&id| self.evaluations[id - 1].setting.clone())
            .collect();
        let best_setting = self.evaluations[best - 1].setting.clone();
        let by_arm = self.run_prediction_arms(&settings, None)?;
        let best_k = settings
            .iter()
            .position(|s| *s == best_setting)
            .expect("the best setting is always run");
        let mut out = Vec::new();
        for t in &pr.tables {
            let table = &p.published.tables[t];
            for (ai, arm) in table.arms.iter().enumerate() {
                // In the order of our outcome columns (the paper's row order).
                let cells = crate::metrics::COLUMNS
                    .iter()
                    .filter_map(|c| table.cells.get_key_value(*c));
                for (cell, values) in cells {
                    let anchor = p.anchors.iter().any(|a| &a.arm == arm && &a.cell == cell);
                    let per_member: Vec<Option<f64>> =
                        by_arm[arm].iter().map(|r| cell_mean(r, cell)).collect();
                    let known: Vec<f64> = per_member.iter().flatten().copied().collect();
                    out.push(Prediction {
                        table: t.clone(),
                        arm: arm.clone(),
                        cell: cell.clone(),
                        published: values[ai][0],
                        best: per_member[best_k],
                        min: known.iter().copied().reduce(f64::min),
                        max: known.iter().copied().reduce(f64::max),
                        members: known.len(),
                        anchor,
                        per_member: per_member.clone(),
                    });
                }
            }
        }
        Ok(out)
    }
}
