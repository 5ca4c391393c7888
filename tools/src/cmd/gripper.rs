//! `pliant gripper`: one command to the Franka Hand over the hand's own
//! protocol (TCP 1338 at the arm's address), its answer printed as one
//! JSON line when the hand has done it. The command line waits for that
//! answer only (a move takes up to about a second); the arm's loop never
//! waits for the hand: this is a process of its own.
//!
//! Exit 0: done (`success`, or the state read); 2: the hand ran the command
//! but did not reach its goal (`unsuccessful`: nothing grasped within the
//! tolerances) or another command aborted it; 1: refused or unreachable.

use std::net::{IpAddr, SocketAddr};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Args, Subcommand};
use hal_franka::gripper_client::{GripperClient, status_name};
use hal_franka::protocol::gripper::{self, Grasp, GripperState, GripperStatus};

/// Command the Franka Hand (move, grasp, homing, stop, state).
#[derive(Debug, Args)]
pub struct GripperArgs {
    /// The hand's address: the arm's (FCI's default 172.16.0.2; an
    /// emulator's loopback address).
    #[arg(long, value_name = "IP", default_value = "172.16.0.2", global = true)]
    pub address: IpAddr,
    /// The hand's TCP port.
    #[arg(long, value_name = "PORT", default_value_t = hal_franka::GRIPPER_PORT, global = true)]
    pub port: u16,
    /// Longest wait for the hand's answer, s (0 < S <= 60).
    #[arg(long, value_name = "S", default_value_t = 10.0, global = true)]
    pub timeout: f64,
    #[command(subcommand)]
    pub command: GripperCommand,
}

/// What the hand is to do.
#[derive(Debug, Subcommand)]
pub enum GripperCommand {
    /// Open or close the fingers to WIDTH, m (0 ..= the hand's max width,
    /// 0.08 on a Franka Hand).
    Move {
        /// Opening between the fingers, m.
        width: f64,
        /// Speed of the opening, m/s (0 < V <= 0.1).
        #[arg(long, value_name = "V", default_value_t = 0.05)]
        speed: f64,
    },
    /// Grasp an object of WIDTH, m, with --force F, N: succeeds when the
    /// fingers stop within WIDTH - epsilon-inner ..= WIDTH + epsilon-outer.
    Grasp {
        /// Expected width of the object, m.
        width: f64,
        /// Grasping force, N (0 < F <= 140).
        #[arg(long, value_name = "F")]
        force: f64,
        /// Closing speed, m/s (0 < V <= 0.1).
        #[arg(long, value_name = "V", default_value_t = 0.05)]
        speed: f64,
        /// Tolerance below WIDTH, m (>= 0).
        #[arg(long, value_name = "M", default_value_t = 0.005)]
        epsilon_inner: f64,
        /// Tolerance above WIDTH, m (>= 0).
        #[arg(long, value_name = "M", default_value_t = 0.005)]
        epsilon_outer: f64,
    },
    /// Close and open fully: the hand learns its width.
    Homing,
    /// Stop what the hand does (the stopped command is answered "aborted").
    Stop,
    /// Print the hand's state: width, max width, whether it holds an object.
    State,
}

/// Runs one hand command.
pub fn run(args: GripperArgs) -> ExitCode {
    match serve(&args) {
        Ok(code) => code,
        Err(e) => {
            wire::log_line!("pliant gripper: {e}");
            ExitCode::from(1)
        }
    }
}

/// Refuses what the hand would refuse, naming the value and the range
/// (nothing is sent then).
fn check(args: &GripperArgs) -> Result<(), String> {
    if !(args.timeout > 0.0 && args.timeout <= 60.0) {
        return Err(format!(
            "--timeout {} s: accepted 0 < S <= 60",
            args.timeout
        ));
    }
    let (width, speed) = match &args.command {
        GripperCommand::Move { width, speed } => (*width, *speed),
        GripperCommand::Grasp { width, speed, .. } => (*width, *speed),
        _ => return Ok(()),
    };
    if !(0.0..=gripper::MAX_WIDTH).contains(&width) {
        return Err(format!(
            "WIDTH {width} m: accepted 0 ..= {} m",
            gripper::MAX_WIDTH
        ));
    }
    if !(speed > 0.0 && speed <= gripper::MAX_SPEED) {
        return Err(format!(
            "--speed {speed} m/s: accepted 0 < V <= {} m/s",
            gripper::MAX_SPEED
        ));
    }
    if let GripperCommand::Grasp {
        force,
        epsilon_inner,
        epsilon_outer,
        ..
    } = &args.command
    {
        if !(*force > 0.0 && *force <= gripper::MAX_FORCE) {
            return Err(format!(
                "--force {force} N: accepted 0 < F <= {} N",
                gripper::MAX_FORCE
            ));
        }
        if !(epsilon_inner.is_finite() && *epsilon_inner >= 0.0) {
            return Err(format!("--epsilon-inner {epsilon_inner} m: accepted >= 0"));
        }
        if !(epsilon_outer.is_finite() && *epsilon_outer >= 0.0) {
            return Err(format!("--epsilon-outer {epsilon_outer} m: accepted >= 0"));
        }
    }
    Ok(())
}

fn serve(args: &GripperArgs) -> Result<ExitCode, String> {
    check(args)?;
    let addr = SocketAddr::new(args.address, args.port);
    let timeout = Duration::from_secs_f64(args.timeout);
    let mut hand = GripperClient::connect(addr, timeout).map_err(|e| e.to_string())?;
    let started = Instant::now();
    let (name, status) = match &args.command {
        GripperCommand::State => {
            let s = hand.read_state().map_err(|e| e.to_string())?;
            println!("{}", state_json("state", None, None, &s));
            return Ok(ExitCode::SUCCESS);
        }
        GripperCommand::Move { width, speed } => ("move", hand.move_to(*width, *speed)),
        GripperCommand::Grasp {
            width,
            force,
            speed,
            epsilon_inner,
            epsilon_outer,
        } => (
            "grasp",
            hand.grasp(&Grasp {
                width: *width,
                epsilon_inner: *epsilon_inner,
                epsilon_outer: *epsilon_outer,
                speed: *speed,
                force: *force,
            }),
        ),
        GripperCommand::Homing => ("homing", hand.homing()),
        GripperCommand::Stop => ("stop", hand.stop()),
    };
    let status = status.map_err(|e| e.to_string())?;
    let reply_s = started.elapsed().as_secs_f64();
    let state = hand.read_state().map_err(|e| e.to_string())?;
    println!("{}", state_json(name, Some(status), Some(reply_s), &state));
    Ok(match status {
        GripperStatus::Success => ExitCode::SUCCESS,
        GripperStatus::Fail => ExitCode::from(1),
        GripperStatus::Unsuccessful | GripperStatus::Aborted => ExitCode::from(2),
    })
}

/// One JSON line: the command, its status and reply time, the state after.
fn state_json(
    command: &str,
    status: Option<GripperStatus>,
    reply_s: Option<f64>,
    s: &GripperState,
) -> String {
    let mut v = serde_json::json!({
        "command": command,
        "width_m": s.width,
        "max_width_m": s.max_width,
        "is_grasped": s.is_grasped,
        "temperature_c": s.temperature,
        "time_ms": s.message_id,
    });
    if let Some(st) = status {
        v["status"] = status_name(st).into();
    }
    if let Some(r) = reply_s {
        v["reply_s"] = r.into();
    }
    v.to_string()
}
