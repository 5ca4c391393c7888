//! `pliant model`: inspect the robot model and evaluate its algorithms, so
//! that anyone can check Pliant's numbers against another library.

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use model::math::{Jacobian, JointVector};
use model::{
    Data, Model, ReferenceFrame, aba, crba, forward_kinematics, frame_jacobian, frame_placement,
    gravity, rnea,
};
use serde_json::json;
use std::path::PathBuf;
use std::process::ExitCode;

use crate::cmd::parse_vector;

/// Model subcommands.
#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Joints with types and limits, frames, total mass.
    Info(InfoArgs),
    /// Evaluate FK, Jacobians, gravity, RNEA, CRBA and ABA at one state and
    /// print one JSON object.
    Eval(EvalArgs),
}

/// The model source shared by the subcommands.
#[derive(Debug, Args)]
pub struct UrdfArg {
    /// The robot: a built-in name (gen3, panda) or a robot package folder.
    #[arg(long, default_value = robots::DEFAULT_ROBOT, value_name = "NAME|DIR")]
    pub robot: String,
    /// A bare URDF file instead of the robot package's model.
    #[arg(long, value_name = "PATH")]
    pub urdf: Option<PathBuf>,
}

impl UrdfArg {
    /// Load the model this argument names.
    pub fn load(&self) -> Result<Model> {
        match &self.urdf {
            Some(p) => Model::from_urdf_file(p).context("loading the robot model"),
            None => Ok(system::config::package_model(&robots::Package::resolve(
                &self.robot,
            )?)?),
        }
    }
}

/// `pliant model info`.
#[derive(Debug, Args)]
pub struct InfoArgs {
    #[command(flatten)]
    urdf: UrdfArg,
}

/// `pliant model eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    #[command(flatten)]
    urdf: UrdfArg,
    /// Frame for position, rotation and Jacobians (default: last frame of the chain).
    #[arg(long, value_name = "NAME")]
    frame: Option<String>,
    /// Joint positions, rad or m, comma-separated (required).
    #[arg(long, value_name = "Q", allow_hyphen_values = true)]
    q: String,
    /// Joint velocities, rad/s or m/s (default zero).
    #[arg(long, value_name = "QD", allow_hyphen_values = true)]
    qd: Option<String>,
    /// Joint accelerations for RNEA, rad/s² or m/s² (default zero).
    #[arg(long, value_name = "QDD", allow_hyphen_values = true)]
    qdd: Option<String>,
    /// Joint torques for ABA, Nm or N (default zero).
    #[arg(long, value_name = "TAU", allow_hyphen_values = true)]
    tau: Option<String>,
}

/// Run a model subcommand.
pub fn run(c: ModelCommand) -> ExitCode {
    let r = match c {
        ModelCommand::Info(a) => info(&a),
        ModelCommand::Eval(a) => eval(&a).map(|v| println!("{v}")),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn info(a: &InfoArgs) -> Result<()> {
    let m = a.urdf.load()?;
    println!("robot: {}", m.name());
    println!("joints: {}", m.nq());
    println!(
        "{:<4} {:<16} {:<11} {:>10} {:>10} {:>10} {:>9}",
        "#", "name", "type", "lower", "upper", "velocity", "effort"
    );
    for (i, j) in m.joints().iter().enumerate() {
        println!(
            "{:<4} {:<16} {:<11} {:>10.4} {:>10.4} {:>10.4} {:>9.3}",
            i + 1,
            j.name,
            j.kind.as_str(),
            j.lower,
            j.upper,
            j.velocity,
            j.effort
        );
    }
    println!("frames ({}):", m.frames().len());
    for f in m.frames() {
        println!("  {} (body {}: {})", f.name, f.body, m.body_names()[f.body]);
    }
    println!("end frame: {}", m.frames()[m.end_frame().0].name);
    println!("total mass: {:.4} kg", m.total_mass());
    Ok(())
}

fn vector_arg(m: &Model, name: &str, v: Option<&str>) -> Result<JointVector> {
    let v = match v {
        Some(s) => parse_vector(name, s)?,
        None => vec![0.0; m.nq()],
    };
    m.check_vector(name, &v)?;
    Ok(JointVector::from_vec(v))
}

/// Evaluate every algorithm at one state; the JSON object `pliant model eval` prints.
pub fn eval(a: &EvalArgs) -> Result<serde_json::Value> {
    let m = a.urdf.load()?;
    let frame = match &a.frame {
        Some(name) => m.frame_id(name)?,
        None => m.end_frame(),
    };
    let q = vector_arg(&m, "q", Some(&a.q))?;
    let qd = vector_arg(&m, "qd", a.qd.as_deref())?;
    let qdd = vector_arg(&m, "qdd", a.qdd.as_deref())?;
    let tau = vector_arg(&m, "tau", a.tau.as_deref())?;
    let n = m.nq();
    let mut d = Data::new(&m);
    forward_kinematics(&m, &mut d, &q);
    let x = frame_placement(&m, &d, frame);
    let mut jw = Jacobian::zeros(n);
    let mut jl = Jacobian::zeros(n);
    frame_jacobian(&m, &d, frame, ReferenceFrame::LocalWorldAligned, &mut jw);
    frame_jacobian(&m, &d, frame, ReferenceFrame::Local, &mut jl);
    let r = x.rotation.to_rotation_matrix();
    let rows = |j: &Jacobian| {
        (0..6)
            .map(|i| (0..n).map(|k| j[(i, k)]).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    };
    let g: Vec<f64> = gravity(&m, &mut d, &q).iter().copied().collect();
    let t: Vec<f64> = rnea(&m, &mut d, &q, &qd, &qdd).iter().copied().collect();
    let mm = crba(&m, &mut d, &q).clone();
    let acc: Vec<f64> = aba(&m, &mut d, &q, &qd, &tau).iter().copied().collect();
    Ok(json!({
        "frame": m.frames()[frame.0].name,
        "position": [x.translation.x, x.translation.y, x.translation.z],
        "rotation": (0..3).map(|i| (0..3).map(|k| r[(i, k)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "jacobian_world_aligned": rows(&jw),
        "jacobian_local": rows(&jl),
        "gravity": g,
        "rnea": t,
        "mass_matrix": (0..n).map(|i| (0..n).map(|k| mm[(i, k)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "aba": acc,
    }))
}
