//! `pliant config check FILE` and `pliant config show [FILE]`: the system
//! configuration loader ([`system::config`]) on its own, without starting
//! anything.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Subcommand;
use system::{Connect, TargetArgs};
use tools::live::LiveConfig;

/// `pliant config`.
#[derive(Debug, Subcommand)]
pub enum ConfigCommand {
    /// Merge FILE over the robot package and validate the whole system
    /// (what `pliant up --config FILE` does before it starts anything): exit
    /// 0 and print OK, or exit 1 with the error (file, line, key, value,
    /// range).
    Check {
        /// System configuration file (tables `controller`, `plant`, `scene`, `hal`).
        file: PathBuf,
        /// The robot: a built-in name (gen3, panda) or a robot package folder.
        #[arg(long, default_value = robots::DEFAULT_ROBOT, value_name = "NAME|DIR")]
        robot: String,
    },
    /// Print the merged configuration as TOML, each key with its unit and
    /// range in a comment; without FILE, the robot package's. With --live,
    /// what the running controller of --robot/--ns runs now (its
    /// `[controller]` table, changes by `pliant set gains|law` included).
    Show {
        /// System configuration file (tables `controller`, `plant`, `scene`, `hal`).
        #[arg(conflicts_with = "live")]
        file: Option<PathBuf>,
        #[command(flatten)]
        robot: TargetArgs,
        /// Ask the running controller for its configuration.
        #[arg(long)]
        live: bool,
        /// How long to wait for the controller's answer (--live), s.
        #[arg(long, default_value_t = 3.0, value_name = "S")]
        timeout: f64,
    },
}

/// The system configuration of `robot`, merged with `file` if given.
fn load(robot: &str, file: Option<&PathBuf>) -> Result<system::config::SystemConfig, String> {
    let pkg = robots::Package::resolve(robot).map_err(|e| e.to_string())?;
    match file {
        Some(f) => system::config::load_file_for(f, &pkg).map_err(|e| e.to_string()),
        None => {
            let model = system::config::package_model(&pkg).map_err(|e| e.to_string())?;
            system::config::package_config(&pkg, &model).map_err(|e| e.to_string())
        }
    }
}

/// The running controller's configuration (its `[controller]` table, TOML).
fn show_live(robot: &TargetArgs, timeout: f64) -> anyhow::Result<String> {
    if !(timeout.is_finite() && timeout > 0.0) {
        anyhow::bail!("--timeout {timeout} s: accepted > 0");
    }
    let client = robot.connect("pliant-config")?;
    client.live_config(Duration::from_secs_f64(timeout))
}

/// The controller's own TOML (keys at its root) as the `[controller]`
/// table of a system file: sub-tables `[x]` become `[controller.x]`.
fn indent_tables(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 256);
    for line in text.lines() {
        match line.strip_prefix('[') {
            Some(rest) if !line.starts_with("[[") => {
                out.push_str("[controller.");
                out.push_str(rest);
            }
            _ => out.push_str(line),
        }
        out.push('\n');
    }
    out
}

/// Run `pliant config`.
pub fn run(c: ConfigCommand) -> ExitCode {
    match c {
        ConfigCommand::Check { file, robot } => match load(&robot, Some(&file)) {
            Ok(_) => {
                println!(
                    "{}: OK (controller, plant and hal validated together, robot {robot})",
                    file.display()
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("pliant config check: error: {e}");
                ExitCode::from(1)
            }
        },
        ConfigCommand::Show {
            robot,
            live: true,
            timeout,
            ..
        } => match show_live(&robot, timeout) {
            Ok(text) => {
                println!(
                    "# the running controller's configuration, namespace {}",
                    robot
                        .namespace()
                        .map(|n| n.as_str().to_string())
                        .unwrap_or_default()
                );
                println!("[controller]");
                print!("{}", indent_tables(&text));
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("pliant config show --live: error: {e:#}");
                ExitCode::from(1)
            }
        },
        ConfigCommand::Show { file, robot, .. } => match load(&robot.robot, file.as_ref()) {
            Ok(system) => {
                print!("{}", system.to_annotated_toml());
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("pliant config show: error: {e}");
                ExitCode::from(1)
            }
        },
    }
}
