//! `pliant model`: placeholder filled below.
use clap::Subcommand;
use std::process::ExitCode;

/// Model subcommands.
#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Joints, frames and total mass.
    Info,
}

/// Run a model subcommand.
pub fn run(_c: ModelCommand) -> ExitCode {
    ExitCode::SUCCESS
}
