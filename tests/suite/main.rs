//! The integration tests, one binary (one link instead of one per suite): each module is a
//! suite (tests/README.md lists them), run through the built `trial` binary or the library.
//! `cargo test --release --test suite <module>::` runs one suite.

mod common;

mod architecture;
mod calibrate;
mod cli;
mod cohort_distribution;
mod corpus_files;
mod external_controller;
mod fuzz_inputs;
mod golden_trace;
mod hazards;
mod hostile_input;
mod input_defects;
mod mdd;
mod mechanisms;
mod mpc_acceptance;
mod newcomer;
mod ohsu_code;
mod outputs;
mod readings;
mod report;
mod robustness;
mod settings_routes;
mod step_api;
mod t1dexi;
mod twin;
mod uva_padova;
mod validation;
