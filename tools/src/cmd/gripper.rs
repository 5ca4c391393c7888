//! `pliant gripper`: one command to the Franka Hand over the hand's own
//! protocol (TCP 1338 at the arm's address), its answer printed as one
//! JSON line when the hand has done it. The command line waits for that
//! answer only (a move takes up to about a second); the arm's loop never
//! waits for the hand: this is a process of its own.
//!
//! `pliant gripper serve --address IP` is the hand's node: it publishes
//! every state the hand sends (width, grasp, temperature; 100 Hz on a
//! Franka Hand) on `pliant/<ns>/gripper/state`, which `pliant record`,
//! `status` and `view` show like the loop's services, and names the hand
//! there, so that a command without `--address` goes to the namespace's
//! hand (`pliant up --robot panda --hal franka-emulated` starts one).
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
use system::{Connect, TargetArgs};
use wire::iceoryx2::prelude::{MessagingPattern, ServiceName};
use wire::iceoryx2::service::Service as _;
use wire::ipc::{Receiver, Sender, Service};
use wire::service::{self, Buffer};

/// Command the Franka Hand (move, grasp, homing, stop, state), or serve
/// its state to the namespace (serve).
#[derive(Debug, Args)]
pub struct GripperArgs {
    /// The hand's address: the arm's (FCI's default 172.16.0.2; an
    /// emulator's loopback address). Without it a command goes to the hand
    /// that `pliant gripper serve` names in the namespace (`--ns`).
    #[arg(long, value_name = "IP", global = true)]
    pub address: Option<IpAddr>,
    /// The hand's TCP port (with --address).
    #[arg(long, value_name = "PORT", default_value_t = hal_franka::GRIPPER_PORT, global = true)]
    pub port: u16,
    /// Longest wait for the hand's answer (serve: for each state), s (0 < S <= 60).
    #[arg(long, value_name = "S", default_value_t = 10.0, global = true)]
    pub timeout: f64,
    #[command(flatten)]
    pub robot: TargetArgs,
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
    /// Publish every state of the hand at --address on
    /// `pliant/<ns>/gripper/state` until stopped (SIGINT, SIGTERM); one
    /// per namespace.
    Serve,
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
    let timeout = Duration::from_secs_f64(args.timeout);
    if let GripperCommand::Serve = args.command {
        let Some(ip) = args.address else {
            return Err(
                "serve needs the hand's --address (a Franka arm's, FCI's default 172.16.0.2; an emulator's loopback address)"
                    .into(),
            );
        };
        return publish(args, SocketAddr::new(ip, args.port), timeout);
    }
    let addr = match args.address {
        Some(ip) => SocketAddr::new(ip, args.port),
        None => namespace_hand(&args.robot)?,
    };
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
        GripperCommand::Serve => unreachable!("serve returned above"),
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

/// The hand the namespace's `pliant gripper serve` speaks to, from its
/// newest state.
fn namespace_hand(target: &TargetArgs) -> Result<SocketAddr, String> {
    let e = |e: &dyn std::fmt::Display| e.to_string();
    let ns = target.namespace().map_err(|x| e(&x))?;
    let spec = service::gripper(&ns);
    let cfg = target.iceoryx2().map_err(|x| e(&x))?;
    let name = ServiceName::new(&spec.name).map_err(|x| e(&x))?;
    let none = || {
        format!(
            "no --address given and no gripper node in namespace '{ns}' (service {} absent): give the hand's --address, or start `pliant gripper serve --address IP --ns {ns}`",
            spec.name
        )
    };
    if !Service::does_exist(&name, &cfg, MessagingPattern::PublishSubscribe).unwrap_or(false) {
        return Err(none());
    }
    let client = target
        .connect("pliant-gripper")
        .map_err(|x| format!("{x:#}"))?;
    let rx = Receiver::create(&client.node, &spec, Buffer::Latest).map_err(|x| e(&x))?;
    let s = rx
        .recv_timeout(Duration::from_secs(1))
        .map_err(|x| e(&x))?
        .ok_or_else(none)?;
    let text = s.address().map_err(|x| e(&x))?;
    text.parse::<SocketAddr>()
        .map_err(|x| format!("{}: hand_address {text:?} is not IP:PORT ({x})", spec.name))
}

/// `serve`: every state the hand at `addr` sends, as a
/// [`wire::GripperState`] on the namespace's gripper service, until a
/// signal stops it (exit 0) or the hand goes silent for `timeout` (exit 1).
fn publish(args: &GripperArgs, addr: SocketAddr, timeout: Duration) -> Result<ExitCode, String> {
    let e = |e: &dyn std::fmt::Display| e.to_string();
    let ns = args.robot.namespace().map_err(|x| e(&x))?;
    let cfg = args.robot.iceoryx2().map_err(|x| e(&x))?;
    let node = wire::ipc::open_node(&node::node_name("gripper", &ns), &cfg).map_err(|x| e(&x))?;
    wire::ipc::cleanup_dead_nodes(&node);
    let spec = service::gripper(&ns);
    let tx = Sender::create(&node, &spec).map_err(|x| e(&x))?;
    let mut hand = GripperClient::connect(addr, timeout).map_err(|x| e(&x))?;
    wire::log_line!(
        "pliant gripper serve: the hand at {addr} on {} (its every state)",
        spec.name
    );
    let mut out = wire::GripperState::ZERO;
    out.set_address(&addr.to_string()).map_err(|x| e(&x))?;
    while !node::stop_requested(&node) {
        let s = match hand.next_state() {
            Ok(s) => s,
            // A stop signal interrupted the wait: the loop's check decides.
            Err(hal_franka::FrankaError::Io { source, .. })
                if source.kind() == std::io::ErrorKind::Interrupted =>
            {
                continue;
            }
            Err(x) => return Err(e(&x)),
        };
        out.seq += 1;
        out.stamp_ns = wire::monotonic_ns();
        out.hand_time_ns = u64::from(s.message_id) * 1_000_000;
        out.width = s.width;
        out.max_width = s.max_width;
        out.temperature = f64::from(s.temperature) + 273.15;
        out.is_grasped = u32::from(s.is_grasped);
        out.hand_seq = s.message_id;
        tx.send(&out).map_err(|x| e(&x))?;
    }
    wire::log_line!("pliant gripper serve: stopped after {} states", out.seq);
    Ok(ExitCode::SUCCESS)
}
