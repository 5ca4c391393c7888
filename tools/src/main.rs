//! `pliant`: one command for the whole runtime. Each subcommand is a module in
//! `cmd/` with an `Args` struct and a `run` that returns the exit code.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod cmd;

/// Pliant: compliant control for torque-controlled robot arms.
#[derive(Debug, Parser)]
#[command(name = "pliant", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Inspect the robot model: joints, frames, kinematics and dynamics.
    #[command(subcommand)]
    Model(cmd::model::ModelCommand),
    /// Run the simulated plant offline (no IPC) and write CSV.
    #[command(subcommand)]
    Sim(cmd::sim::SimCommand),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Model(c) => cmd::model::run(c),
        Command::Sim(c) => cmd::sim::run(c),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_definition_is_consistent() {
        Cli::command().debug_assert();
    }
}
