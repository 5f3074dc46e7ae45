//! `trial mdd dataset | train | eval`: make training data from simulations, train the meal
//! detector, and score it on a held-out scenario.

use super::{Failure, check_output_file};
use crate::atomic;
use crate::closed_loop::meal_detector::network::Network;
use crate::error::InputError;
use crate::mdd::dataset::{self, Rows};
use crate::mdd::train::{self, TrainSettings};
use crate::metrics::COLUMNS;
use crate::patient_result::Status;
use crate::rng::patient_seed;
use crate::run::engine::{self, RunOptions};
use crate::scenario::{self, ControllerConfig, settings, sha256_hex};
use crate::table::parquet;
use anyhow::Context;
use clap::Subcommand;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

#[derive(Subcommand, Debug)]
pub enum MddCommand {
    /// Simulate one arm of a scenario and write labelled feature windows (Parquet).
    Dataset {
        /// The scenario whose simulated days become data (no detector needed in its arms).
        scenario: PathBuf,
        /// The arm whose days become training data (default: the first).
        #[arg(long)]
        arm: Option<String>,
        /// The Parquet file to write.
        #[arg(long)]
        out: PathBuf,
    },
    /// Train the detector on a dataset; writes the weights with their provenance.
    Train {
        /// A dataset written by `trial mdd dataset`.
        data: PathBuf,
        /// The weights file to write (JSON, with its provenance).
        #[arg(long)]
        out: PathBuf,
        /// Seed of the initial weights and of the batch order.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Passes over the training rows.
        #[arg(long, default_value_t = 12)]
        epochs: usize,
    },
    /// Run a scenario's MDD arms and report sensitivity, FP/day, units/day, delay, carb error.
    Eval {
        /// A scenario with at least one MDD arm.
        scenario: PathBuf,
        /// Use this weights file in every MDD arm instead of the scenario's.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Override every MDD arm's threshold.
        #[arg(long)]
        threshold: Option<f64>,
        /// Override every MDD arm's lock-out, minutes.
        #[arg(long)]
        lockout_min: Option<u32>,
    },
}

/// `trial mdd dataset`: labelled feature windows from the simulated days of one arm.
fn dataset(scenario: PathBuf, arm: Option<String>, out: PathBuf) -> Result<ExitCode, Failure> {
    check_output_file("--out", &out)?;
    let mut s = crate::run::load_scenario(&scenario, Default::default())?;
    crate::output_guard::refuse_overwriting_inputs(
        "--out",
        s.inputs.iter().map(|i| i.path.as_path()),
        std::slice::from_ref(&out),
    )?;
    if let Some(name) = &arm {
        let Some(a) = s.arms.iter().find(|a| &a.name == name).cloned() else {
            return Err(InputError::arg("--arm", format!("scenario has no arm `{name}`")).into());
        };
        s.arms = vec![a];
    } else {
        s.arms.truncate(1);
    }
    let results = engine::run(
        &s,
        &RunOptions {
            keep_traces: true,
            progress: true,
            ..Default::default()
        },
    );
    let mut rows = Rows::default();
    for r in results.iter().filter(|r| r.status == Status::Ok) {
        let p = s
            .patients
            .iter()
            .find(|p| p.id == r.patient_id)
            .expect("ran this patient");
        let schedule = s.meals.schedule(&p.id, patient_seed(s.seed, &p.id));
        rows.add(
            &p.id,
            r.trace.as_ref().expect("kept"),
            &schedule.events,
            p.therapy.tdir_u_per_day,
        );
    }
    let bytes = parquet::to_bytes(&rows.to_table()).context("encoding the dataset")?;
    atomic::write(&out, &bytes).with_context(|| format!("writing {}", out.display()))?;
    let positives = rows.label_meal.iter().sum::<f64>();
    eprintln!(
        "{} rows ({} with a meal in the last {} min) from arm `{}`; sha256 {}",
        rows.len(),
        positives,
        dataset::LABEL_WINDOW_MIN,
        s.arms[0].name,
        sha256_hex(&bytes)
    );
    Ok(ExitCode::SUCCESS)
}

pub fn run(cmd: MddCommand) -> Result<ExitCode, Failure> {
    match cmd {
        MddCommand::Dataset { scenario, arm, out } => dataset(scenario, arm, out),
        MddCommand::Train {
            data,
            out,
            seed,
            epochs,
        } => {
            check_output_file("--out", &out)?;
            crate::output_guard::refuse_overwriting_inputs(
                "--out",
                [data.as_path()],
                std::slice::from_ref(&out),
            )?;
            if epochs == 0 {
                return Err(InputError::arg("--epochs", "must be at least 1").into());
            }
            let rows = dataset::read_parquet(&data)?;
            if rows.is_empty() {
                return Err(InputError::new(&data, "(rows)", "the dataset is empty").into());
            }
            let bytes = std::fs::read(&data).context("reading the dataset")?;
            let settings = TrainSettings {
                seed,
                epochs,
                ..Default::default()
            };
            let (mut net, report) = train::train(&rows, &settings);
            net.training = serde_json::json!({
                "command": format!("trial mdd train {} --out {} --seed {seed} --epochs {epochs}", data.display(), out.display()),
                "data_sha256": sha256_hex(&bytes),
                "trial_version": env!("CARGO_PKG_VERSION"),
                "settings": settings,
                "report": report,
            });
            atomic::write(&out, net.to_json().as_bytes())
                .with_context(|| format!("writing {}", out.display()))?;
            eprintln!(
                "trained on {} rows ({:.1}% positive): loss {:.4} -> {:.4}, validation {:.4}",
                report.train_rows,
                100.0 * report.positive_fraction,
                report.train_loss[0],
                report.train_loss.last().copied().unwrap_or(f64::NAN),
                report.validation_loss
            );
            Ok(ExitCode::SUCCESS)
        }
        MddCommand::Eval {
            scenario,
            model,
            threshold,
            lockout_min,
        } => {
            let mut s = scenario::load(&scenario)?;
            let network = match &model {
                Some(p) => Some(Arc::new(Network::load(p)?)),
                None => None,
            };
            s.arms
                .retain(|a| matches!(&a.controller, ControllerConfig::Mpc(m) if m.mdd.is_some()));
            if s.arms.is_empty() {
                return Err(
                    InputError::new(&scenario, "arms.mdd", "no arm has a meal detector").into(),
                );
            }
            // The flags go through the registry like any other route (domain, arm checks).
            let flags = [
                ("--threshold", "mdd.threshold", threshold),
                (
                    "--lockout-min",
                    "mdd.lockout_min",
                    lockout_min.map(f64::from),
                ),
            ];
            for a in &mut s.arms {
                for (flag, key, value) in flags {
                    if let Some(v) = value {
                        *a = a
                            .with_setting(key, &settings::Value::Number(v))
                            .map_err(|m| InputError::arg(flag, m))?;
                    }
                }
                if let (ControllerConfig::Mpc(m), Some(n)) = (&mut a.controller, &network)
                    && let Some(mdd) = &mut m.mdd
                {
                    mdd.detector.network = n.clone();
                }
            }
            let results = engine::run(
                &s,
                &RunOptions {
                    keep_traces: false,
                    progress: true,
                    ..Default::default()
                },
            );
            let table = crate::table::schema::summary(&results);
            let cols = [
                crate::metrics::columns::TIR,
                "mdd_sensitivity",
                "mdd_fp_per_day",
                "mdd_u_per_day",
                "mdd_delay_min",
                "mdd_carb_error_g",
                "mdd_carb_rel_rmse",
            ];
            println!("| arm | {} |", cols.join(" | "));
            println!("|---|{}", "---|".repeat(cols.len()));
            for (i, a) in s.arms.iter().enumerate() {
                let cell = |c: &str| match (
                    table.column(&format!("{c}_mean")),
                    table.column(&format!("{c}_sd")),
                ) {
                    (
                        Some(crate::table::ColumnData::Float(m)),
                        Some(crate::table::ColumnData::Float(sd)),
                    ) => crate::table::markdown::mean_sd(
                        m[i].unwrap_or(f64::NAN),
                        sd[i].unwrap_or(f64::NAN),
                    ),
                    _ => "-".into(),
                };
                println!(
                    "| {} | {} |",
                    a.name,
                    cols.iter().map(|c| cell(c)).collect::<Vec<_>>().join(" | ")
                );
            }
            debug_assert!(cols.iter().all(|c| COLUMNS.contains(c)));
            Ok(ExitCode::SUCCESS)
        }
    }
}
