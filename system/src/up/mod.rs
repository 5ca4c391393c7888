//! `pliant up`: start plant, HAL and controller as separate processes,
//! supervise them until a stop signal or until one dies, and serve hot
//! swaps of the HAL.
//!
//! Hot swap: a supervised system listens on `pliant/<ns>/tools/supervisor`.
//! On a swap request (from `pliant swap-hal`) it starts the new HAL as its
//! own child (the old HAL's arguments plus `--backend`, `--wait-for-port`
//! and the request's backend options), moves the old HAL to a retiring list
//! so that its exit is not a crash, and asks it to release its ports
//! ([`crate::swap::Handover`]). The new HAL is then the supervised `hal`
//! (restarted with the same arguments with [`UpOptions::restart`]).
//!
//! [`HalChoice::KortexEmulated`]: `pliant kortex-emulator --plant iceoryx2`
//! (ephemeral loopback ports, written to a `--ports-file`) runs in front of
//! `sim-plant`, and the HAL runs `--backend kortex` at those ports, in real
//! time. The emulator drives the same plant a sim HAL drives, so a swap goes
//! either way: `--to sim` talks to the plant directly, `--to kortex` through
//! the emulator. In a `--hal sim` system in real time, the first swap `--to
//! kortex` (without an `--address` of its own) starts the emulator.
//!
//! [`HalChoice::FrankaEmulated`] is the same with `pliant franka-emulator
//! --plant iceoryx2` (one ephemeral TCP port; the robot's own UDP) and
//! `--backend franka`; `--to franka` in a real-time system starts it.

mod serve;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use node::TimingMode;
use wire::ipc::Receiver;
use wire::service::{self, Buffer};
use wire::{Status, SupervisorRequest};

use crate::client::{Client, Connect};
use crate::plan::{
    FRANKA_EMULATOR, HalChoice, KORTEX_EMULATOR, SystemOptions, emulator_spec,
    franka_emulator_spec, plan_for, plant_config, sibling,
};
use crate::supervise::{Outcome, ProcessSpec, Supervisor, stop_flag};
use crate::swap::Handover;
use serve::{HalArgs, emulator_ports, franka_port, serve_swaps, start_gripper_node};

/// Gap between starting one process and the next.
const SETTLE: Duration = Duration::from_millis(150);

/// The timing of a `pliant up` system: lockstep unless asked for real time
/// (always real time with an emulated vendor arm); `--lockstep` with one is
/// refused.
pub fn timing(hal: HalChoice, lockstep: bool, realtime: bool) -> Result<TimingMode> {
    // A Kortex device is refreshed at 1 kHz whether or not a command is
    // ready (its session and the backend's device timeout expect that), so
    // the kortex backend runs in real time; the emulator still steps exactly
    // one period per refresh.
    // A Franka arm owns the clock: it sends a state every millisecond.
    let vendor = match hal {
        HalChoice::Sim => None,
        HalChoice::KortexEmulated => Some(("kortex-emulated", "kortex")),
        HalChoice::FrankaEmulated => Some(("franka-emulated", "franka")),
    };
    if let (Some((choice, backend)), true) = (vendor, lockstep) {
        bail!(
            "--lockstep with --hal {choice}: the {backend} backend runs only in real time (accepted: --realtime or no timing flag)"
        );
    }
    Ok(if realtime || vendor.is_some() {
        TimingMode::Realtime
    } else {
        TimingMode::Lockstep
    })
}

/// What a supervised system is made of.
#[derive(Debug, Clone)]
pub struct UpOptions {
    /// The processes' options.
    pub system: SystemOptions,
    /// The device behind the HAL.
    pub hal: HalChoice,
    /// The program run as the HAL (and for swaps) instead of the `hal` next
    /// to this program (checked: [`crate::plan::check_program`]).
    pub hal_cmd: Option<PathBuf>,
    /// Restart a process that exits instead of stopping the system.
    pub restart: bool,
}

/// A running, supervised system.
pub struct Up {
    sup: Supervisor,
    specs: Vec<ProcessSpec>,
    client: Client,
    status: Receiver<Status>,
    requests: Receiver<SupervisorRequest>,
    hal_args: HalArgs,
    stop: Arc<AtomicBool>,
    restart: bool,
    /// Holds the processes' configuration files and the emulator's ports.
    _scratch: tempfile::TempDir,
}

impl Up {
    /// Plans the system (checked whole: nothing starts on a bad
    /// configuration) and starts its processes in order.
    pub fn start(opts: &UpOptions) -> Result<Up> {
        let scratch = tempfile::tempdir()?;
        let mut specs = plan_for(&opts.system, opts.hal, scratch.path())?;
        if let Some(program) = &opts.hal_cmd {
            for p in specs.iter_mut().filter(|p| p.name == "hal") {
                p.program = program.clone();
            }
        }
        let stop = stop_flag()?;
        // The swap-request port exists before any child: a `swap-hal` that
        // sees the system running always finds its supervisor.
        let client = opts.system.robot.connect("pliant-up")?;
        let status = client.status()?;
        let requests = Receiver::create(
            &client.node,
            &service::supervisor(&client.ns),
            Buffer::Exactly(8),
        )?;
        // The HAL's arguments without backend options: a swap adds its own.
        let hal_base_args = specs
            .iter()
            .find(|p| p.name == "hal")
            .map(|p| p.args.clone())
            .unwrap_or_default();
        let (sup, device) = start_processes(
            &mut specs,
            opts.hal,
            scratch.path(),
            &opts.system.robot,
            (false, None),
        )?;
        let hal_args = HalArgs {
            program: match &opts.hal_cmd {
                Some(p) => p.clone(),
                None => sibling("hal")?,
            },
            custom: opts.hal_cmd.is_some(),
            base: hal_base_args,
            kortex: (opts.hal == HalChoice::KortexEmulated)
                .then(|| device.clone())
                .flatten(),
            franka: (opts.hal == HalChoice::FrankaEmulated)
                .then_some(device)
                .flatten(),
            emulator: emulator_spec(
                &opts.system,
                scratch.path(),
                plant_config(&opts.system, scratch.path()).as_deref(),
            )?,
            franka_emulator: franka_emulator_spec(
                &opts.system,
                scratch.path(),
                plant_config(&opts.system, scratch.path()).as_deref(),
            )?,
            scratch: scratch.path().to_path_buf(),
            robot: opts.system.robot.clone(),
            timing: opts.system.timing,
        };
        Ok(Up {
            sup,
            specs,
            client,
            status,
            requests,
            hal_args,
            stop,
            restart: opts.restart,
            _scratch: scratch,
        })
    }

    /// The running processes (name, PID), in start order.
    pub fn pids(&self) -> Vec<(String, u32)> {
        self.sup.pids()
    }

    /// The program run as process `name`, as planned.
    pub fn program(&self, name: &str) -> Option<&Path> {
        self.specs
            .iter()
            .find(|p| p.name == name)
            .map(|p| p.program.as_path())
    }

    /// Supervises until SIGINT/SIGTERM or a process's death (then every
    /// process is stopped), serving swap requests; `on_status` is called
    /// with the newest controller status every tick one arrived.
    pub fn run(&mut self, mut on_status: impl FnMut(&Status)) -> Result<Outcome> {
        let mut hal_id = 0u64;
        let mut handover: Option<(Handover, Instant)> = None;
        let mut served_seq = 0u64;
        let Up {
            sup,
            client,
            status,
            requests,
            hal_args,
            stop,
            restart,
            ..
        } = self;
        sup.run_until(stop, *restart, |sup| {
            let mut latest = None;
            while let Ok(Some(s)) = status.take_next() {
                latest = Some(s);
            }
            if let Some(s) = &latest {
                hal_id = s.hal_instance_id;
            }
            serve_swaps(
                sup,
                client,
                requests,
                hal_args,
                hal_id,
                &mut handover,
                &mut served_seq,
            );
            if let Some(s) = latest {
                on_status(&s);
            }
        })
    }
}

/// Starts the planned processes: all of them `SETTLE` apart, or for an
/// emulated vendor arm the plant and the emulator first, then the HAL at
/// the ports the emulator wrote (an emulated Franka Hand's node, `pliant
/// gripper serve`, before it), then the rest. The vendor HAL's device
/// options, if any. `output`: the children's stdout silenced (quiet), and
/// their output appended to a log file, as [`Supervisor::start_logged`].
pub(crate) fn start_processes(
    specs: &mut [ProcessSpec],
    hal: HalChoice,
    scratch: &Path,
    robot: &node::TargetArgs,
    output: (bool, Option<&Path>),
) -> Result<(Supervisor, Option<Vec<String>>)> {
    let (quiet, log) = output;
    match hal {
        HalChoice::Sim => Ok((Supervisor::start_logged(specs, SETTLE, quiet, log)?, None)),
        HalChoice::KortexEmulated | HalChoice::FrankaEmulated => {
            let (emulator, backend) = match hal {
                HalChoice::KortexEmulated => (KORTEX_EMULATOR, "kortex"),
                _ => (FRANKA_EMULATOR, "franka"),
            };
            // The emulator binds ephemeral ports; the HAL needs them, so it
            // starts only once the emulator (after the plant) has written them.
            let at = specs
                .iter()
                .position(|p| p.name == emulator)
                .expect("an emulated plan has the emulator");
            let mut sup = Supervisor::start_logged(&specs[..=at], SETTLE, quiet, log)?;
            let (device, gripper) = match hal {
                HalChoice::KortexEmulated => (emulator_ports(&mut sup, scratch)?, None),
                _ => franka_port(&mut sup, scratch)?,
            };
            // The hand's node before the HAL: up by the time the
            // controller runs, which is what a user (and the README test)
            // waits for before a `pliant gripper` command.
            if let Some(port) = gripper {
                start_gripper_node(&mut sup, robot, port, quiet)?;
            }
            for p in &mut specs[at + 1..] {
                if p.name == "hal" {
                    p.args
                        .extend(["--backend".to_string(), backend.to_string()]);
                    p.args.extend(device.iter().cloned());
                }
                sup.add(p, SETTLE, quiet)?;
            }
            Ok((sup, Some(device)))
        }
    }
}
