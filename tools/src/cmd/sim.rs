//! `pliant sim`: the simulated plant without IPC (`run`), and batches of
//! whole lockstep systems (`batch`, [`super::sim_batch`]).
//!
//! `pliant sim run --duration S` runs the Gen3 plant alone (lockstep, no HAL)
//! and writes a CSV with one row per control period (1 ms), taken after each
//! step, from the plant's true state: `t` (s), `q_i` (rad), `qd_i` (rad/s),
//! `theta_i` (rad), `thetad_i` (rad/s), `tau_j_i` (Nm), i = 1..n.
//!
//! - Start: at rest at `--q0` (default all zeros) with the springs deflected
//!   to carry gravity (θ = q0 + Ks⁻¹ g(q0)).
//! - Current: `--current C` (A, one per joint, comma-separated) held for the
//!   whole run, or `--zero-current`; with neither the default is zero current
//!   (the arm falls under gravity against its friction).
//! - Brakes: the runner feeds the current command every period, so the
//!   plant's no-command timeout (10 ms) never engages the brakes, even with
//!   zero current.

use super::parse_vector;
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use sim_plant::{Command, Plant};
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

/// Simulation subcommands.
#[derive(Debug, Subcommand)]
pub enum SimCommand {
    /// Run the plant alone and write its true state as CSV, one row per period.
    Run(RunArgs),
    /// Sweep gains: configuration variants x plant seeds, each run a whole
    /// lockstep system (sim-plant, hal, controller) in its own namespace,
    /// `--jobs` at once, through the demo's phases; one CSV per run and a
    /// summary table (summary.csv, summary.json).
    Batch(super::sim_batch::BatchArgs),
}

/// `pliant sim run` arguments.
#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    /// The robot: a built-in name (gen3, panda) or a robot package folder.
    #[arg(long, default_value = robots::DEFAULT_ROBOT, value_name = "NAME|DIR")]
    pub robot: String,
    /// Simulated time to run, s.
    #[arg(long)]
    pub duration: f64,
    /// Initial link position per joint, rad, comma-separated (default: zeros).
    #[arg(long, allow_hyphen_values = true)]
    pub q0: Option<String>,
    /// Motor current per joint, A, comma-separated, held for the whole run.
    #[arg(long, allow_hyphen_values = true, conflicts_with = "zero_current")]
    pub current: Option<String>,
    /// Zero motor current (the default when --current is not given).
    #[arg(long)]
    pub zero_current: bool,
    /// Motor and link as one body (rotor inertia added to the joint).
    #[arg(long)]
    pub rigid: bool,
    /// No motor friction.
    #[arg(long)]
    pub frictionless: bool,
    /// No rotor inertia. Implies --rigid: a massless motor on an elastic
    /// joint has no dynamics of its own, so motor and link move as one body.
    #[arg(long)]
    pub no_rotor_inertia: bool,
    /// No end stops.
    #[arg(long)]
    pub no_limits: bool,
    /// Sensor-noise seed (default: the parameter file's, 0).
    #[arg(long)]
    pub seed: Option<u64>,
    /// CSV file to write (default: standard output).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Run a sim subcommand.
pub fn run(c: SimCommand) -> ExitCode {
    let args = match c {
        SimCommand::Run(args) => args,
        SimCommand::Batch(args) => return super::sim_batch::run(args),
    };
    let result = match &args.out {
        Some(path) => std::fs::File::create(path)
            .with_context(|| format!("cannot create --out {}", path.display()))
            .and_then(|f| run_to(&args, BufWriter::new(f))),
        None => run_to(&args, BufWriter::new(std::io::stdout().lock())),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pliant sim run: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// Build the plant `args` describe and write the CSV to `out`.
pub fn run_to(args: &RunArgs, mut out: impl Write) -> Result<()> {
    let pkg = robots::Package::resolve(&args.robot)?;
    let model = system::config::package_model(&pkg)?;
    let n = model.nq();
    let mut params = system::config::package_config(&pkg, &model)?.plant;
    params.switches.rigid = args.rigid || args.no_rotor_inertia;
    params.switches.frictionless = args.frictionless;
    params.switches.no_rotor_inertia = args.no_rotor_inertia;
    params.switches.no_limits = args.no_limits;
    if let Some(seed) = args.seed {
        params.seed = seed;
    }
    let dt = params.control_period;
    if !(args.duration.is_finite() && args.duration > 0.0) {
        bail!("--duration {} s: accepted finite and > 0", args.duration);
    }
    let periods = (args.duration / dt).round() as u64;
    if periods == 0 {
        bail!(
            "--duration {} s is shorter than one control period ({dt} s)",
            args.duration
        );
    }
    let vector = |name: &str, s: &Option<String>| -> Result<Vec<f64>> {
        match s {
            None => Ok(vec![0.0; n]),
            Some(s) => {
                let v = parse_vector(name, s)?;
                if v.len() != n {
                    bail!("--{name} has {} values, the robot has {n} joints", v.len());
                }
                Ok(v)
            }
        }
    };
    let q0 = vector("q0", &args.q0)?;
    let current = if args.zero_current {
        vec![0.0; n]
    } else {
        vector("current", &args.current)?
    };
    let mut plant = Plant::new(model, params)?;
    plant.reset_at_rest(&q0)?;

    let mut header = String::from("t");
    for name in ["q", "qd", "theta", "thetad", "tau_j"] {
        for i in 1..=n {
            header.push_str(&format!(",{name}_{i}"));
        }
    }
    writeln!(out, "{header}")?;
    let cmd = Command {
        current: &current,
        brake: false,
    };
    for _ in 0..periods {
        plant.step(Some(&cmd))?;
        let s = plant.true_state();
        write!(out, "{}", s.t)?;
        for v in [&s.q, &s.qd, &s.theta, &s.theta_dot, &s.tau_j] {
            for x in v.iter() {
                write!(out, ",{x:e}")?;
            }
        }
        writeln!(out)?;
    }
    out.flush()?;
    Ok(())
}

#[cfg(test)]
mod tests;
