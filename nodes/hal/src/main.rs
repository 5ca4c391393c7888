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

use clap::{Parser, ValueEnum};

use hal::config::HalConfig;
use hal::owner::ArmOwnership;
use hal::runner::{HalLoop, LoopEnd, LoopSettings, LoopStats};
use hal::sim::SimHal;
use hal::{Actuators, Hal, HalIdentity, new_instance_id};
use hal_kortex::{AnyHal, EffortMode, KortexConfig, KortexHal};
use node::{CommonArgs, TimingMode};
use wire::BackendKind;
use wire::ipc::{Receiver, Sender};
use wire::service::{self, Buffer};

/// Which device the HAL drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Backend {
    /// The simulated plant (`sim-plant`) over the readings/currents services.
    Sim,
    /// A Kinova Gen3 (or `pliant kortex-emulator`) over the Kortex protocol:
    /// TCP --kortex-tcp-port and UDP --kortex-udp-port at --address.
    Kortex,
}

/// The actuator loop of the kortex backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum KortexMode {
    /// Motor current (A) = tau / k_t.
    Current,
    /// The actuator's own joint-torque loop (Nm).
    Torque,
}

/// Pliant HAL: device ↔ controller bridge with current loop and watchdog.
#[derive(Debug, Parser)]
#[command(
    name = "hal",
    version,
    about = "Pliant HAL: reads the device, publishes sensors, turns torque commands into motor currents, guards the arm with a watchdog"
)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
    /// Device backend.
    #[arg(long, value_enum, default_value_t = Backend::Sim)]
    backend: Backend,
    /// kortex: the robot's address (Gen3 factory default 192.168.1.10).
    #[arg(long, value_name = "IP", default_value_t = hal_kortex::DEFAULT_ADDRESS)]
    address: std::net::IpAddr,
    /// kortex: TCP port (sessions, configuration).
    #[arg(long, value_name = "PORT", default_value_t = hal_kortex::DEFAULT_TCP_PORT)]
    kortex_tcp_port: u16,
    /// kortex: UDP port (the cyclic refresh).
    #[arg(long, value_name = "PORT", default_value_t = hal_kortex::DEFAULT_UDP_PORT)]
    kortex_udp_port: u16,
    /// kortex: actuator control mode in low-level servoing.
    #[arg(long, value_enum, default_value_t = KortexMode::Current)]
    kortex_mode: KortexMode,
    /// Control period, µs: the real-time tick (1 kHz default); stamped on
    /// every sensor sample in both modes.
    #[arg(long, value_name = "US", default_value_t = 1000,
          value_parser = clap::value_parser!(u64).range(50..=1_000_000))]
    period_us: u64,
    /// Real time: fraction of the period, after the tick, that the HAL waits
    /// for the controller's answer (0 < F < 1).
    #[arg(long, value_name = "F", default_value_t = 0.8)]
    command_window: f64,
    /// Lockstep: wall time to wait for the controller's answer once it has
    /// answered once, ms (before that the HAL waits forever and the plant
    /// does not move).
    #[arg(long, value_name = "MS", default_value_t = 100,
          value_parser = clap::value_parser!(u64).range(1..=3_600_000))]
    lockstep_timeout: u64,
    /// Consecutive periods without a valid command before the safe state
    /// (brakes, zero current).
    #[arg(long, value_name = "PERIODS", default_value_t = 20,
          value_parser = clap::value_parser!(u32).range(1..))]
    watchdog: u32,
    /// Stop cleanly (exit 0) after this many periods.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    cycles: Option<u64>,
    /// Wall time without a new device measurement (after the first; counted
    /// from the first command after the latest one) before the device counts
    /// as lost (exit 3), ms.
    #[arg(long, value_name = "MS", default_value_t = 100,
          value_parser = clap::value_parser!(u64).range(1..=3_600_000))]
    device_timeout: u64,
    /// Joint-side torque per motor current, Nm/A, one per joint
    /// (comma-separated; overrides the config file; Gen3 by default).
    #[arg(long, value_name = "KT,..", value_delimiter = ',')]
    torque_constant: Option<Vec<f64>>,
    /// Motor current limit, A, one per joint (comma-separated; overrides
    /// the config file; Gen3 by default).
    #[arg(long, value_name = "A,..", value_delimiter = ',')]
    current_limit: Option<Vec<f64>>,
    /// Hot swap: while another HAL owns the arm (`hal/owner`) or holds the
    /// currents service, retry for up to this long, ms (0: fail at once,
    /// exit 1).
    #[arg(long, value_name = "MS", default_value_t = 0,
          value_parser = clap::value_parser!(u64).range(0..=600_000))]
    wait_for_port: u64,
}

impl Cli {
    fn settings(&self) -> Result<LoopSettings, String> {
        let w = self.command_window;
        if !(w.is_finite() && w > 0.0 && w < 1.0) {
            return Err(format!(
                "--command-window {w} is out of range: accepted 0 < F < 1 (fraction of the period)"
            ));
        }
        let period_ns = self.period_us * 1_000;
        Ok(LoopSettings {
            timing: self.common.timing,
            period_ns,
            command_window_ns: ((period_ns as f64) * w) as u64,
            lockstep_timeout_ns: self.lockstep_timeout * 1_000_000,
            watchdog_periods: self.watchdog,
            device_timeout_ns: self.device_timeout * 1_000_000,
            cycles: self.cycles,
            busy_poll: self.common.busy_poll,
        })
    }

    fn actuators(&self) -> Result<Actuators, String> {
        let file = match &self.common.config {
            Some(path) => HalConfig::from_file(path).map_err(|e| e.to_string())?,
            None => HalConfig::default(),
        };
        let cli = HalConfig {
            torque_constant: self.torque_constant.clone(),
            current_limit: self.current_limit.clone(),
        };
        file.overridden_by(cli)
            .actuators()
            .map_err(|e| e.to_string())
    }
}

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

    let timing = match settings.timing {
        TimingMode::Lockstep => format!("lockstep (answer timeout {} ms)", cli.lockstep_timeout),
        TimingMode::Realtime => format!(
            "realtime ({} us period, command window {})",
            cli.period_us, cli.command_window
        ),
    };
    wire::log_line!(
        "hal: backend {} for robot {robot}, {n} joints, timing {timing}, watchdog {} periods, device timeout {} ms, instance {:#018x}, arm owned after {:.1} ms",
        id.backend.as_str(),
        cli.watchdog,
        cli.device_timeout,
        id.instance_id,
        ownership.waited().as_secs_f64() * 1e3,
    );

    let mut hal_loop = HalLoop::new(&node, hal, sensors_tx, torques_rx, settings)
        .with_control(control_rx)
        .with_spin_ns(cli.common.spin_us * 1_000);
    let outcome = hal_loop.run();
    let stats = hal_loop.stats();
    if let AnyHal::Kortex(k) = hal_loop.hal() {
        let l = k.link_stats();
        wire::log_line!(
            "hal: kortex link: {} refreshes sent, {} replies, {} dropped, {} late, {} malformed, {} unexpected, {} with a fault bank set, {} keep-alives ({} answered)",
            l.refreshes_sent,
            l.replies,
            l.replies_dropped,
            l.replies_late,
            l.malformed,
            l.unexpected,
            l.faulted_replies,
            l.keep_alives_sent,
            l.keep_alive_replies
        );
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

/// The kortex backend from the command line, sessions open, not yet servoing.
fn open_kortex(cli: &Cli, actuators: Actuators, instance_id: u64) -> Result<KortexHal, String> {
    let device_timeout = std::time::Duration::from_millis(cli.device_timeout);
    let mut config = KortexConfig {
        tcp_port: cli.kortex_tcp_port,
        udp_port: cli.kortex_udp_port,
        effort_mode: match cli.kortex_mode {
            KortexMode::Current => EffortMode::Current,
            KortexMode::Torque => EffortMode::Torque,
        },
        device_timeout,
        ..KortexConfig::new(cli.address)
    };
    // The re-send of an unanswered refresh must come before the device
    // counts as lost.
    config.reply_timeout = config.reply_timeout.min(device_timeout / 2);
    KortexHal::open_with_id(config, actuators, instance_id).map_err(|e| e.to_string())
}

fn summary(s: &LoopStats) -> String {
    format!(
        "{} cycles, {} misses, {} rejections, {} safe-state entries ({} commands applied, {} stale ignored, {} malformed, {} overruns, {} readings)",
        s.cycles,
        s.misses,
        s.rejections,
        s.safe_state_entries,
        s.hal.commands,
        s.stale,
        s.malformed,
        s.overruns,
        s.hal.readings,
    )
}
