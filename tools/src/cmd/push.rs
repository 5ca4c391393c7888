//! `pliant push`: an external wrench on a link of the simulated robot.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Result, bail};
use clap::Args;
use model::Model;
use wire::Wrench;

use crate::cmd::parse_vector;
use system::TargetArgs;

/// `pliant push`.
#[derive(Debug, Args)]
pub struct PushArgs {
    #[command(flatten)]
    robot: TargetArgs,
    /// Frame the wrench acts at (its origin), e.g. end_effector_link.
    #[arg(long)]
    frame: String,
    /// Force FX,FY,FZ in N, base-frame axes.
    #[arg(long, allow_hyphen_values = true)]
    force: String,
    /// Torque TX,TY,TZ in Nm, base-frame axes (default zero).
    #[arg(long, allow_hyphen_values = true)]
    torque: Option<String>,
    /// How long the wrench acts, s of simulated time.
    #[arg(long)]
    duration: f64,
    /// URDF the frame is checked against (default: the --robot package's).
    #[arg(long, value_name = "PATH")]
    urdf: Option<PathBuf>,
}

fn three(name: &str, s: &str) -> Result<[f64; 3]> {
    let v = parse_vector(name, s)?;
    match v.as_slice() {
        [a, b, c] => Ok([*a, *b, *c]),
        _ => bail!(
            "argument '{name}' has {} values; accepted: 3 (x,y,z)",
            v.len()
        ),
    }
}

/// Build the wrench sample from the arguments, checked: the frame against
/// `pkg`'s model unless `urdf` is given.
pub fn build(
    frame: &str,
    force: &str,
    torque: Option<&str>,
    duration: f64,
    urdf: Option<&std::path::Path>,
    pkg: &robots::Package,
) -> Result<Wrench> {
    let model = match urdf {
        Some(p) => Model::from_urdf_file(p)?,
        None => system::config::package_model(pkg)?,
    };
    model.frame_id(frame)?;
    let f = three("force", force)?;
    let t = match torque {
        Some(s) => three("torque", s)?,
        None => [0.0; 3],
    };
    if !(duration.is_finite() && duration > 0.0 && duration <= 3600.0) {
        bail!("--duration {duration} s: accepted 0 < duration <= 3600");
    }
    Ok(Wrench::new(frame, f, t, (duration * 1e9).round() as u64)?)
}

/// Run `pliant push`: the wrench checked, then applied
/// ([`system::client::push_wrench`]).
pub fn run(a: PushArgs) -> ExitCode {
    let r = (|| -> Result<usize> {
        let w = build(
            &a.frame,
            &a.force,
            a.torque.as_deref(),
            a.duration,
            a.urdf.as_deref(),
            &a.robot.package()?,
        )?;
        system::client::push_wrench(&a.robot, w)
    })();
    match r {
        Ok(_) => {
            println!("wrench applied to {} for {} s", a.frame, a.duration);
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
