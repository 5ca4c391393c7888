//! `hal`: the hardware abstraction process. Reads the device (the simulated
//! plant for `--backend sim`), publishes sensor samples to the controller,
//! turns its torque commands into motor currents, and guards the arm with a
//! watchdog. See `hal --help` and the `hal::runner` docs.
//!
//! Exit codes: 0 clean stop (SIGINT/SIGTERM, `--cycles` done, or released
//! to a successor by a `pliant/HalControl/v1` release request), 1 start-up
//! or configuration error, 3 runtime fault (device lost).
//!
//! Hot swap (`pliant swap-hal`): the new HAL starts with `--wait-for-port MS`
//! and opens everything but the arm's ownership token (`hal/owner`, every
//! backend) and the one-publisher currents service (sim), which it retries
//! until the old HAL, asked to release, has stopped driving and dropped its
//! ports. A kortex HAL opens its sessions first and starts servoing only once
//! it owns the arm; the old one has put the arm back in position mode by then.

use std::process::ExitCode;

use clap::Parser;

use hal::owner::ArmOwnership;
use hal::runner::{HalLoop, LoopEnd};
use hal::sim::SimHal;
use hal::{Hal, HalIdentity, new_instance_id};
use hal_kortex::AnyHal;
use node::TimingMode;
use wire::BackendKind;
use wire::ipc::{Receiver, Sender};
use wire::service::{self, Buffer};

mod cli;
use cli::{Backend, Cli, kortex_link_line, open_kortex, start_line, summary};

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // Usage errors are start-up errors (exit 1); --help/--version exit 0.
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 1 } else { 0 });
        }
    };
    // As in `pliant`: only parse (the README test's check of the commands
    // that need a real Gen3).
    if std::env::var_os("PLIANT_CHECK_ARGS").is_some() {
        eprintln!("hal: the arguments parse (PLIANT_CHECK_ARGS is set: nothing run)");
        return ExitCode::SUCCESS;
    }
    match run(&cli) {
        Ok(code) => code,
        Err(message) => {
            wire::log_line!("hal: {message}");
            ExitCode::from(1)
        }
    }
}

/// Start-up errors come back as `Err` (exit 1); the loop's outcome as the code.
fn run(cli: &Cli) -> Result<ExitCode, String> {
    let settings = cli.settings()?;
    if cli.backend == Backend::Kortex && settings.timing == TimingMode::Lockstep {
        // A Kortex arm is refreshed at 1 kHz and watches its sessions for
        // silence; a lockstep HAL waits for the controller as long as it
        // takes and would leave both without traffic.
        return Err(
            "--backend kortex with --timing lockstep: the kortex backend runs only in real time (accepted: --timing realtime)"
                .into(),
        );
    }
    let actuators = cli.actuators()?;
    let robot = cli.common.robot_name().map_err(|e| e.to_string())?;
    let instance_id = new_instance_id();
    // The robot first: a refused connection is a start-up error before any
    // IPC resource exists. Only sessions: the arm is driven once it is ours.
    let mut kortex = match cli.backend {
        Backend::Kortex => Some(open_kortex(cli, actuators.clone(), instance_id)?),
        Backend::Sim => None,
    };
    let node = cli.common.open_node("hal").map_err(|e| e.to_string())?;
    cli.common.apply_realtime().map_err(|e| e.to_string())?;

    let n = actuators.n_joints();
    // Everything that admits two HALs first; the arm's ownership token and
    // the one-publisher currents service last, so that during a hot swap the
    // wait for the old HAL to release them is the only gap.
    let sensors_tx = Sender::create(&node, &service::sensors(&robot)).map_err(|e| e.to_string())?;
    let torques_rx = Receiver::create(&node, &service::torques(&robot), Buffer::Latest)
        .map_err(|e| e.to_string())?;
    let control_rx = Receiver::create(&node, &service::hal_control(&robot), Buffer::Latest)
        .map_err(|e| e.to_string())?;
    let wait = std::time::Duration::from_millis(cli.wait_for_port);
    let identity = HalIdentity {
        instance_id,
        backend: match cli.backend {
            Backend::Sim => BackendKind::Sim,
            Backend::Kortex => BackendKind::Real,
        },
    };
    // Declared before the backend so that it is dropped after it: the arm is
    // handed on only once this HAL has stopped driving it.
    let ownership = ArmOwnership::acquire(&node, &robot, identity, wait).map_err(|e| {
        format!("{e} (another HAL drives robot {robot}; a swapped-in HAL needs --wait-for-port)")
    })?;
    let wait = wait.saturating_sub(ownership.waited());
    let hal = match cli.backend {
        Backend::Sim => AnyHal::Sim(
            SimHal::waiting_for_port(&node, &robot, actuators, instance_id, wait)
                .map_err(|e| e.to_string())?,
        ),
        Backend::Kortex => {
            let mut k = kortex.take().expect("opened above");
            k.start_servoing().map_err(|e| e.to_string())?;
            AnyHal::Kortex(k)
        }
    };
    let id = hal.identity();

    wire::log_line!("{}", start_line(cli, &robot, n, id, ownership.waited()));

    let mut hal_loop = HalLoop::new(&node, hal, sensors_tx, torques_rx, settings)
        .with_control(control_rx)
        .with_spin_ns(cli.common.spin_us * 1_000);
    let outcome = hal_loop.run();
    let stats = hal_loop.stats();
    if let AnyHal::Kortex(k) = hal_loop.hal() {
        wire::log_line!("{}", kortex_link_line(k));
    }
    drop(hal_loop); // the device is let go (a Kortex arm back in position mode) …
    drop(ownership); // … before the arm is handed on; ports go before the node
    let code = match outcome {
        Ok(end) => {
            let why = match end {
                LoopEnd::Signal => "stop requested",
                LoopEnd::CyclesDone => "cycles done",
                LoopEnd::Released => "released to a successor",
            };
            wire::log_line!("hal: stopped ({why}): {}", summary(&stats));
            ExitCode::SUCCESS
        }
        Err(fault) => {
            wire::log_line!("hal: {fault}");
            wire::log_line!("hal: stopped (fault): {}", summary(&stats));
            ExitCode::from(3)
        }
    };
    Ok(code)
}
