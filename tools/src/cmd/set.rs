//! `pliant set joint|pose`: send a validated setpoint to the running
//! controller and report whether it took it; `pliant set gains|law`:
//! change the running controller's configuration ([`tools::live`]).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use controller::ControllerConfig;
use model::Model;
use wire::Setpoint;

use crate::cmd::parse_vector;
use system::{Connect, SetpointAnswer, TargetArgs};
use tools::live::{self, ChangeAnswer, LiveConfig};

/// `pliant set`.
#[derive(Debug, Args)]
pub struct SetArgs {
    #[command(subcommand)]
    target: Target,
    #[command(flatten)]
    robot: TargetArgs,
    /// URDF the targets are checked against (the embedded Gen3 by default).
    #[arg(long, value_name = "PATH", global = true)]
    urdf: Option<PathBuf>,
    /// How long to wait for the controller's answer, s.
    #[arg(long, default_value_t = 3.0, global = true)]
    timeout: f64,
}

#[derive(Debug, Subcommand)]
enum Target {
    /// Joint-space goal: positions Q (rad or m, comma-separated), optional velocities.
    Joint {
        /// Joint positions, comma-separated.
        #[arg(allow_hyphen_values = true)]
        q: String,
        /// Joint velocities, comma-separated (default zero).
        #[arg(long, allow_hyphen_values = true)]
        qd: Option<String>,
    },
    /// Change law parameters while the arm runs: KEY=VALUE... with KEY a
    /// dotted key of the `[controller]` table (gains.kp, or kp alone for the
    /// gain matrices; null_space.stiffness; torque_rate_limit.max_rate...)
    /// and VALUE a TOML value in the key's unit (kp: Nm/rad, ktp: N/m and
    /// Nm/rad, max_rate: Nm/s...). Checked like a file; taken at a period
    /// boundary and blended in so that the torque step stays within the
    /// normal period-to-period step (printed).
    Gains {
        /// KEY=VALUE assignments, e.g. `kp=30 kd=[2,2,2,2,1,1,1]`.
        #[arg(required = true, value_name = "KEY=VALUE")]
        assignments: Vec<String>,
    },
    /// Switch the running controller to another built-in law (compliant,
    /// joint-impedance, cartesian-impedance), bumplessly; the goal must be
    /// one the new law takes (joint-impedance: joint setpoints,
    /// cartesian-impedance: task setpoints).
    Law {
        /// The law's name.
        name: String,
    },
    /// Task-space goal of the end frame: position (m, base frame) and unit quaternion (w, x, y, z).
    #[command(allow_negative_numbers = true)]
    Pose {
        /// x, m.
        x: f64,
        /// y, m.
        y: f64,
        /// z, m.
        z: f64,
        /// Quaternion w.
        qw: f64,
        /// Quaternion x.
        qx: f64,
        /// Quaternion y.
        qy: f64,
        /// Quaternion z.
        qz: f64,
    },
}

/// Build and check the setpoint locally (same rules as the controller), so a
/// bad one is refused before anything is sent.
fn build(target: &Target, model: &Model) -> Result<Setpoint> {
    match target {
        Target::Joint { q, qd } => {
            let q = parse_vector("q", q)?;
            model.check_vector("q", &q)?;
            for (i, (v, j)) in q.iter().zip(model.joints()).enumerate() {
                if *v < j.lower || *v > j.upper {
                    bail!(
                        "q[{i}] ({}) = {v} rad is outside its limits [{}, {}]",
                        j.name,
                        j.lower,
                        j.upper
                    );
                }
            }
            let qd = match qd {
                Some(s) => {
                    let v = parse_vector("qd", s)?;
                    model.check_vector("qd", &v)?;
                    Some(v)
                }
                None => None,
            };
            Ok(Setpoint::joint(&q, qd.as_deref())?)
        }
        Target::Pose {
            x,
            y,
            z,
            qw,
            qx,
            qy,
            qz,
        } => {
            let n = (qw * qw + qx * qx + qy * qy + qz * qz).sqrt();
            if (n - 1.0).abs() > 1e-6 || n.is_nan() {
                bail!(
                    "quaternion (w, x, y, z) = ({qw}, {qx}, {qy}, {qz}) has norm {n}; accepted: unit length within 1e-6"
                );
            }
            Ok(Setpoint::pose([*x, *y, *z], [*qw, *qx, *qy, *qz])?)
        }
        Target::Gains { .. } | Target::Law { .. } => {
            bail!("not a setpoint")
        }
    }
}

/// `pliant set gains|law`: check the change over the live configuration,
/// send it, print the handover's torque figures.
fn run_change(a: &SetArgs) -> ExitCode {
    let r = (|| -> Result<ChangeAnswer> {
        let change = match &a.target {
            Target::Gains { assignments } => live::parse_assignments(assignments)?,
            Target::Law { name } => live::parse_assignments(&[format!("law = {name:?}")])?,
            _ => unreachable!("setpoints are sent by run"),
        };
        if !(a.timeout.is_finite() && a.timeout > 0.0) {
            bail!("--timeout {} s: accepted > 0", a.timeout);
        }
        let timeout = Duration::from_secs_f64(a.timeout);
        let pkg = a.robot.package()?;
        let model = match a.urdf.as_deref() {
            Some(p) => Model::from_urdf_file(p)?,
            None => system::config::package_model(&pkg)?,
        };
        let system = system::config::package_config(&pkg, &model)?;
        let client = a.robot.connect("pliant-set")?;
        let live = ControllerConfig::from_toml_str(&client.live_config(timeout)?)
            .context("the controller's live configuration")?;
        live::precheck(&change, &live, &system, &model)?;
        client.change_config(&change, timeout)
    })();
    match r {
        Ok(ChangeAnswer::Accepted(reply)) => {
            print!("{}", live::describe(&reply));
            ExitCode::SUCCESS
        }
        Ok(ChangeAnswer::Refused(why)) => {
            eprintln!(
                "error: the controller refused the change: {why}; it keeps its configuration"
            );
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("error: {e:#}; nothing was changed");
            ExitCode::from(2)
        }
    }
}

/// Run `pliant set`.
pub fn run(a: SetArgs) -> ExitCode {
    if matches!(a.target, Target::Gains { .. } | Target::Law { .. }) {
        return run_change(&a);
    }
    let r = (|| -> Result<SetpointAnswer> {
        let model = match a.urdf.as_deref() {
            Some(p) => Model::from_urdf_file(p)?,
            None => crate_model(&a.robot)?,
        };
        let sp = build(&a.target, &model)?;
        if !(a.timeout.is_finite() && a.timeout > 0.0) {
            bail!("--timeout {} s: accepted > 0", a.timeout);
        }
        let client = a.robot.connect("pliant-set")?;
        client.send_setpoint(sp, Duration::from_secs_f64(a.timeout))
    })();
    match r {
        Ok(SetpointAnswer::Accepted) => {
            println!("setpoint accepted");
            ExitCode::SUCCESS
        }
        Ok(SetpointAnswer::Refused(why)) => {
            eprintln!(
                "error: the controller refused the setpoint: {why}; the robot keeps its previous goal"
            );
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// The model of the robot `--robot` names.
fn crate_model(robot: &TargetArgs) -> Result<Model> {
    Ok(system::config::package_model(&robot.package()?)?)
}
