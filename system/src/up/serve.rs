//! Swap requests to a supervised system: each served once, one handover
//! at a time (see the module docs of [`crate::up`]).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Result;
use node::TimingMode;
use wire::SupervisorRequest;
use wire::ipc::Receiver;

use super::SETTLE;
use crate::client::Client;
use crate::plan::{
    FRANKA_EMULATOR, GRIPPER_NODE, KORTEX_EMULATOR, franka_hal_args, franka_ports_file,
    gripper_node_spec, kortex_hal_args, ports_file, wait_for_franka_port, wait_for_ports,
};
use crate::supervise::{Outcome, ProcessSpec, Supervisor};
use crate::swap::{Handover, HandoverState, backend, new_hal_args};

/// A handover that takes longer than this is abandoned (old HAL stopped).
const HANDOVER_TIMEOUT: Duration = Duration::from_secs(15);

/// How long the emulator may take to bind and write its ports.
const PORTS_TIMEOUT: Duration = Duration::from_secs(15);

/// What a swapped-in HAL is started with.
pub(super) struct HalArgs {
    /// The HAL program (`hal`, or `--hal-cmd`).
    pub(super) program: PathBuf,
    /// `--hal-cmd` given: its backends are its own (not checked here).
    pub(super) custom: bool,
    /// The HAL's arguments without backend options.
    pub(super) base: Vec<String>,
    /// `--address`/ports of the running emulator (none yet: not started).
    pub(super) kortex: Option<Vec<String>>,
    /// How to start the emulator in front of the plant when a swap needs it.
    pub(super) emulator: ProcessSpec,
    /// The running Franka emulator's `--address`/port (none yet: not
    /// started).
    pub(super) franka: Option<Vec<String>>,
    /// How to start the Franka emulator when a swap needs it.
    pub(super) franka_emulator: ProcessSpec,
    /// Where the emulator writes its ports.
    pub(super) scratch: PathBuf,
    /// The system's robot and namespace (for the hand's node).
    pub(super) robot: node::TargetArgs,
    /// The system's timing mode.
    pub(super) timing: TimingMode,
}

/// Waits for the just-started emulator's ports: the kortex HAL options.
pub(super) fn emulator_ports(sup: &mut Supervisor, scratch: &Path) -> Result<Vec<String>> {
    let (tcp, udp) = wait_for_ports(&ports_file(scratch), PORTS_TIMEOUT, || {
        match sup.poll()? {
            Some(Outcome::Died { name, status }) => {
                anyhow::bail!("{name} exited before it served ({status})")
            }
            _ => Ok(()),
        }
    })?;
    Ok(kortex_hal_args(tcp, udp))
}

/// Waits for the just-started Franka emulator's ports: the franka HAL
/// options, and the hand's port when it serves one.
pub(super) fn franka_port(
    sup: &mut Supervisor,
    scratch: &Path,
) -> Result<(Vec<String>, Option<u16>)> {
    let ports = wait_for_franka_port(&franka_ports_file(scratch), PORTS_TIMEOUT, || {
        match sup.poll()? {
            Some(Outcome::Died { name, status }) => {
                anyhow::bail!("{name} exited before it served ({status})")
            }
            _ => Ok(()),
        }
    })?;
    Ok((franka_hal_args(ports.tcp), ports.gripper))
}

/// Starts the hand's node (`pliant gripper serve`) for an emulated hand
/// on loopback `port`.
pub(super) fn start_gripper_node(
    sup: &mut Supervisor,
    robot: &node::TargetArgs,
    port: u16,
    quiet: bool,
) -> Result<()> {
    sup.add(&gripper_node_spec(robot, port)?, SETTLE, quiet)?;
    wire::log_line!("pliant up: started {GRIPPER_NODE} (the emulated hand at 127.0.0.1:{port})");
    Ok(())
}

/// Takes swap requests and advances a running handover.
pub(super) fn serve_swaps(
    sup: &mut Supervisor,
    client: &Client,
    requests: &Receiver<SupervisorRequest>,
    hal_args: &mut HalArgs,
    hal_id: u64,
    handover: &mut Option<(Handover, Instant)>,
    served_seq: &mut u64,
) {
    loop {
        let req = match requests.take_next() {
            Ok(Some(r)) => r,
            Ok(None) => break,
            Err(e) => {
                wire::log_line!("pliant up: ignored a supervisor request: {e}");
                continue;
            }
        };
        // A requester repeats its request until served: serve each seq once.
        if req.seq == *served_seq {
            continue;
        }
        if handover.is_some() {
            // Not served yet: the requester's next repeat is, once the
            // running handover is done (a request that arrives while the
            // previous swap's old HAL is still exiting is not lost).
            continue;
        }
        *served_seq = req.seq;
        match start_swap(sup, client, &req, hal_args, hal_id) {
            Ok(h) => *handover = Some((h, Instant::now())),
            Err(e) => wire::log_line!("pliant up: swap refused: {e:#}"),
        }
    }
    let Some((h, since)) = handover else {
        return;
    };
    match h.poll() {
        Ok(HandoverState::Done(new)) => {
            wire::log_line!(
                "pliant up: HAL handed over: {:#018x} -> {new:#018x} ({} release requests)",
                h.old_instance_id(),
                h.releases_sent()
            );
            *handover = None;
        }
        Ok(_) if since.elapsed() > HANDOVER_TIMEOUT => {
            wire::log_line!(
                "pliant up: handover from HAL {:#018x} did not complete within {HANDOVER_TIMEOUT:?}; stopping the old HAL",
                h.old_instance_id()
            );
            sup.stop_retiring();
            *handover = None;
        }
        Ok(_) => {}
        Err(e) => {
            wire::log_line!("pliant up: handover failed: {e:#}");
            *handover = None;
        }
    }
}

/// Starts the HAL a request asks for beside the old one and the handover
/// to it.
fn start_swap(
    sup: &mut Supervisor,
    client: &Client,
    req: &SupervisorRequest,
    hal_args: &mut HalArgs,
    hal_id: u64,
) -> Result<Handover> {
    let name = req.backend_name()?.to_string();
    // A `--hal-cmd` program knows its own backends (and refuses others).
    if !hal_args.custom {
        let b = backend(&name)?;
        if !b.lockstep() && hal_args.timing == TimingMode::Lockstep {
            anyhow::bail!(
                "--to {name}: this system runs in lockstep; the {name} backend runs only in real time (start it with `pliant up --realtime`)"
            );
        }
    }
    let mut extra = req.arg_list()?;
    let own_device = extra
        .iter()
        .any(|a| a == "--address" || a == "--kortex-tcp-port" || a == "--franka-port");
    // The emulator stands in for an arm the request names no address of.
    if name == "kortex" && !own_device {
        extra.extend(kortex_device(sup, hal_args)?);
    }
    if name == "franka" && !own_device {
        extra.extend(franka_device(sup, hal_args)?);
    }
    let old = if req.old_instance_id != 0 {
        req.old_instance_id
    } else {
        hal_id
    };
    if old == 0 {
        anyhow::bail!("no HAL instance is known yet (the controller has not reported one)");
    }
    let mut args = hal_args.base.clone();
    args.extend(new_hal_args(&name, &extra));
    let spec = ProcessSpec {
        name: "hal".into(),
        program: hal_args.program.clone(),
        args,
    };
    // Before the new HAL starts, so that its joining is seen.
    let h = Handover::new(&client.node, &client.ns, old)?;
    let pid = sup.hand_over("hal", &spec)?;
    wire::log_line!(
        "pliant up: swap: started hal pid {pid} (backend {name}), releasing HAL {old:#018x}"
    );
    Ok(h)
}

/// The running emulator's HAL options, the emulator started first if none
/// runs yet.
fn kortex_device(sup: &mut Supervisor, hal_args: &mut HalArgs) -> Result<Vec<String>> {
    if let Some(k) = &hal_args.kortex {
        return Ok(k.clone());
    }
    // The emulator goes in before the HAL, so that a stop signals it after
    // the HAL (which needs it to let go).
    sup.add_before("hal", &hal_args.emulator, SETTLE, false)?;
    let k = emulator_ports(sup, &hal_args.scratch)?;
    wire::log_line!(
        "pliant up: started {KORTEX_EMULATOR} in front of the plant ({})",
        k.join(" ")
    );
    hal_args.kortex = Some(k.clone());
    Ok(k)
}

/// The running Franka emulator's HAL options, the emulator started first
/// if none runs yet.
fn franka_device(sup: &mut Supervisor, hal_args: &mut HalArgs) -> Result<Vec<String>> {
    if let Some(f) = &hal_args.franka {
        return Ok(f.clone());
    }
    sup.add_before("hal", &hal_args.franka_emulator, SETTLE, false)?;
    let (f, gripper) = franka_port(sup, &hal_args.scratch)?;
    wire::log_line!(
        "pliant up: started {FRANKA_EMULATOR} in front of the plant ({})",
        f.join(" ")
    );
    if let Some(port) = gripper {
        start_gripper_node(sup, &hal_args.robot, port, false)?;
    }
    hal_args.franka = Some(f.clone());
    Ok(f)
}
