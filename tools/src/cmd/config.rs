//! `pliant config check FILE` and `pliant config show [FILE]`: the system
//! configuration loader ([`tools::config`]) on its own, without starting
//! anything.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Subcommand;

/// `pliant config`.
#[derive(Debug, Subcommand)]
pub enum ConfigCommand {
    /// Merge FILE over the defaults and validate the whole system (what
    /// `pliant up --config FILE` does before it starts anything): exit 0 and
    /// print OK, or exit 1 with the error (file, line, key, value, range).
    Check {
        /// System configuration file (tables `controller`, `plant`, `hal`).
        file: PathBuf,
    },
    /// Print the merged configuration as TOML, each key with its unit and
    /// range in a comment; without FILE, the embedded defaults.
    Show {
        /// System configuration file (tables `controller`, `plant`, `hal`).
        file: Option<PathBuf>,
    },
}

/// Run `pliant config`.
pub fn run(c: ConfigCommand) -> ExitCode {
    match c {
        ConfigCommand::Check { file } => match tools::config::load_file(&file) {
            Ok(_) => {
                println!(
                    "{}: OK (controller, plant and hal validated together)",
                    file.display()
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("pliant config check: error: {e}");
                ExitCode::from(1)
            }
        },
        ConfigCommand::Show { file } => {
            let system = match &file {
                Some(f) => match tools::config::load_file(f) {
                    Ok(s) => s,
                    Err(e) => {
                        eprintln!("pliant config show: error: {e}");
                        return ExitCode::from(1);
                    }
                },
                None => tools::config::defaults(),
            };
            print!("{}", system.to_annotated_toml());
            ExitCode::SUCCESS
        }
    }
}
