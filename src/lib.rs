//! `trial`: in-silico clinical trials of automated insulin and pramlintide delivery for type 1
//! diabetes. The data flow, in module order:
//!
//! scenario (TOML) -> cohort (virtual patients) -> for each arm x patient, in parallel
//! ([`run::engine`]): plant ([`plant`]) -> CGM -> controller -> pumps -> plant every 5 min
//! ([`closed_loop`])
//! -> outcomes ([`metrics`]) -> tables ([`table`]: CSV, Parquet, Markdown). Each finished
//! (arm, patient) result is also journalled as a part file ([`run::parts`]), which makes runs
//! resumable and lets [`run::shard`]s of one run be merged. [`calibrate`] fits open constants to
//! declared published cells and predicts the rest with bands.
//!
//! The map (docs/architecture.md says where each recurring idea lives and the rules kept):
//!
//! | module | what it is |
//! |---|---|
//! | [`scenario`] | the scenario file, checked whole; the settings registry; hazards |
//! | [`cohort`] | virtual patients: the OHSU and UVA/Padova populations, import, generation |
//! | [`meals`] | meal schedules: generated, logged (CSV), T1DEXI |
//! | [`plant`] | the patient models (OHSU, UVA/Padova), integrators, pramlintide, circadian cycle |
//! | [`closed_loop`] | one patient's loop: sensor, controllers (the MPC), pumps, hazards |
//! | [`metrics`] | outcomes of one patient, their columns named once |
//! | [`run`] | a scenario run: jobs, the parallel engine, part files, journal, shards, outputs |
//! | [`patient_result`] | one (arm, patient) result, what the run produces |
//! | [`table`] | tables and their CSV, Parquet and Markdown writers |
//! | [`compare`] | paired statistics between arms |
//! | [`report`] | the HTML report and its figures |
//! | [`safety`] | hazards' effects against the same arm without them |
//! | [`calibrate`] | calibration protocols, their search and report |
//! | [`paper`], [`validate`] | our runs beside the paper's tables and the published trials |
//! | [`mdd`] | the meal detector's training data and training |
//! | [`twin`] | a person's own record, read and normalised, and a UVA/Padova twin fitted to it (MAP and ensemble MCMC) |
//! | [`plausibility`] | results checked against what physics allows |
//! | [`cli`] | the command line: arguments, printing, exit codes |
//! | [`error`], [`input_file`], [`csv_input`], [`toml_input`], [`output_guard`], [`atomic`] | reading the user's files with located errors; writing without harm |
//! | [`rng`], [`units`], [`stats`], [`calendar`], [`build`], [`shared_inputs`] | randomness, units, statistics, dates, the build's identity, test inputs beside the repository |

// The library says nothing on its own: what reaches the user goes through `cli` (or comes
// back as a value or an error).
#![deny(clippy::print_stdout, clippy::print_stderr)]

pub mod atomic;
pub mod build;
pub mod calendar;
pub mod calibrate;
// The command line is where the program talks to its user.
#[allow(clippy::print_stdout, clippy::print_stderr)]
pub mod cli;
pub mod closed_loop;
pub mod cohort;
pub mod compare;
pub mod csv_input;
pub mod error;
pub mod input_file;
pub mod mdd;
pub mod meals;
pub mod metrics;
pub mod output_guard;
pub mod paper;
pub mod patient_result;
pub mod plant;
pub mod plausibility;
pub mod report;
pub mod rng;
pub mod run;
pub mod safety;
pub mod scenario;
pub mod shared_inputs;
pub mod stats;
pub mod table;
pub mod toml_input;
pub mod twin;
pub mod units;
pub mod validate;
