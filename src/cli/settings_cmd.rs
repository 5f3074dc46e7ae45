//! `trial settings`: every arm setting (`[arms.<table>] key`) with its values, unit, default
//! and meaning, from the one registry (`scenario::settings`); the README's table is this
//! output (a test compares them).

use super::Failure;
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct SettingsArgs {}

pub fn run(_args: SettingsArgs) -> Result<ExitCode, Failure> {
    print!("{}", crate::scenario::settings::markdown_table());
    Ok(ExitCode::SUCCESS)
}
