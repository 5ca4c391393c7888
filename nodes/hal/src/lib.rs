//! The `hal` process as a library: [`main`] runs a HAL with one of the
//! backends it is given, so that the `hal` binary is `hal_node::main(BACKENDS)`
//! and a lab's own HAL binary, with a backend of its own crate, is one line:
//! `hal_node::main(&[&hal::sim::SimBackend, &MyBackend])`. [`BACKENDS`] is the
//! one list of Pliant's backends, which the tools also check names against.
//!
//! The hardware abstraction process reads the device (the simulated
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

#![forbid(unsafe_code)]
#![warn(missing_docs)]

use std::process::ExitCode;

pub mod gravity;

use clap::{Args, CommandFactory, FromArgMatches, Parser};

use hal::config::HalConfig;
use hal::owner::ArmOwnership;
use hal::registry::{Backend, OpenContext};
use hal::runner::{
    HalLoop, LoopEnd, LoopEvent, LoopFault, LoopSettings, LoopStats, PeriodObserver,
};
use hal::{DeviceError, Hal, new_instance_id};
use node::{CommonArgs, TimingMode};
use recording::black_box::{self, BlackBox, BlackBoxArgs, FaultKind, Period};
use wire::BackendKind;
use wire::ipc::{Receiver, Sender};
use wire::service::{self, Buffer};

/// Pliant's backends, the default first: the `hal` binary's list. Register
/// a backend by adding it here (or, for a lab's own binary, in its own
/// `hal_node::main` list).
pub static BACKENDS: &[&dyn Registered] = &[
    &hal::sim::SimBackend,
    &hal_kortex::KortexBackend,
    &hal_franka::FrankaBackend,
];

/// The backend of `name` in `backends`; the error names the accepted ones.
pub fn find<'a>(backends: &[&'a dyn Registered], name: &str) -> Result<&'a dyn Registered, String> {
    backends
        .iter()
        .copied()
        .find(|b| b.name() == name)
        .ok_or_else(|| {
            format!(
                "unknown HAL backend '{name}' (accepted: {})",
                names(backends).join(", ")
            )
        })
}

/// The names of `backends`, in order.
pub fn names(backends: &[&dyn Registered]) -> Vec<&'static str> {
    backends.iter().map(|b| b.name()).collect()
}

/// A registered backend as a list entry: every [`hal::registry::Backend`]
/// is one (the HAL loop is instantiated per backend behind [`Registered::run`]).
pub trait Registered: Sync {
    /// The `--backend` value.
    fn name(&self) -> &'static str;
    /// One line for `--help`.
    fn about(&self) -> &'static str;
    /// The category stamped on its samples.
    fn kind(&self) -> BackendKind;
    /// Runs in lockstep too (else real time only).
    fn lockstep(&self) -> bool;
    /// Adds the backend's own options to the `hal` command line.
    fn augment(&self, cmd: clap::Command) -> clap::Command;
    /// Runs the HAL process with this backend: start-up errors come back as
    /// `Err` (exit 1), the loop's outcome as the exit code.
    fn run(&self, common: &HalArgs, matches: &clap::ArgMatches) -> Result<ExitCode, String>;
}

impl<B: Backend> Registered for B {
    fn name(&self) -> &'static str {
        Backend::name(self)
    }
    fn about(&self) -> &'static str {
        Backend::about(self)
    }
    fn kind(&self) -> BackendKind {
        Backend::kind(self)
    }
    fn lockstep(&self) -> bool {
        Backend::lockstep(self)
    }
    fn augment(&self, cmd: clap::Command) -> clap::Command {
        B::Options::augment_args(cmd)
    }
    fn run(&self, common: &HalArgs, matches: &clap::ArgMatches) -> Result<ExitCode, String> {
        let options = B::Options::from_arg_matches(matches).map_err(|e| e.to_string())?;
        run(self, &options, common)
    }
}

/// Pliant HAL: device ↔ controller bridge with current loop and watchdog.
#[derive(Debug, Parser)]
#[command(
    name = "hal",
    version,
    about = "Pliant HAL: reads the device, publishes sensors, turns torque commands into motor currents, guards the arm with a watchdog"
)]
pub struct HalArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Device backend (the registered ones; the first by default).
    #[arg(long, value_name = "NAME")]
    backend: Option<String>,
    /// The robot's network address, for the network backends (kortex:
    /// the Gen3's factory default 192.168.1.10; franka: FCI's
    /// 172.16.0.2).
    #[arg(long, value_name = "IP")]
    address: Option<std::net::IpAddr>,
    /// Control period, µs: the real-time tick, stamped on every sensor
    /// sample in both modes. Default: the configuration's `control_period`
    /// (the `--config` file's, else the robot package's; `pliant up` writes
    /// the system file's there), else 1000 (1 kHz). A value that
    /// contradicts the configuration's is refused naming both.
    #[arg(long, value_name = "US",
          value_parser = clap::value_parser!(u64).range(50..=1_000_000))]
    period_us: Option<u64>,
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
    #[command(flatten)]
    black_box: BlackBoxArgs,
}

impl HalArgs {
    fn settings(&self, config: &HalConfig) -> Result<LoopSettings, String> {
        let w = self.command_window;
        if !(w.is_finite() && w > 0.0 && w < 1.0) {
            return Err(format!(
                "--command-window {w} is out of range: accepted 0 < F < 1 (fraction of the period)"
            ));
        }
        let period_ns = self.period_ns(config)?;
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

    /// The control period, ns: one value for the whole system. The
    /// configuration's (file over package) when it has one, and then
    /// `--period-us` may only repeat it; else `--period-us`, else 1 ms.
    fn period_ns(&self, config: &HalConfig) -> Result<u64, String> {
        let cli_ns = self.period_us.map(|us| us * 1_000);
        match (config.period_ns(), cli_ns) {
            (Some(c), Some(l)) if c != l => Err(format!(
                "--period-us {} contradicts the configuration's control_period = {} s ({}): accepted equal (the control period is the system's one; give it once)",
                l / 1_000,
                config.control_period.unwrap_or_default(),
                match &self.common.config {
                    Some(path) => path.display().to_string(),
                    None => format!("robot package {}", self.common.target.robot),
                },
            )),
            (Some(c), _) => Ok(c),
            (None, Some(l)) => Ok(l),
            (None, None) => Ok(DEFAULT_PERIOD_NS),
        }
    }

    /// The configuration: the package's `[hal]` under the `--config` file,
    /// under the command line's actuator constants.
    fn config(&self) -> Result<HalConfig, String> {
        let pkg = self.common.target.package().map_err(|e| e.to_string())?;
        let base = HalConfig::for_package(&pkg).map_err(|e| format!("{} [hal]: {e}", pkg.file))?;
        let file = match &self.common.config {
            Some(path) => HalConfig::from_file(path).map_err(|e| e.to_string())?,
            None => HalConfig::default(),
        };
        let cli = HalConfig {
            torque_constant: self.torque_constant.clone(),
            current_limit: self.current_limit.clone(),
            control_period: None,
        };
        Ok(base.overridden_by(file).overridden_by(cli))
    }
}

/// The control period without a configured one or `--period-us`, ns (1 kHz).
const DEFAULT_PERIOD_NS: u64 = 1_000_000;

/// The `hal` process with `backends` (the first is the default): parses the
/// command line (the common options and every backend's own), runs the
/// chosen backend, returns the exit code (0 clean stop, 1 start-up error,
/// 3 device lost).
pub fn main(backends: &[&dyn Registered]) -> ExitCode {
    let mut cmd = HalArgs::command();
    let help: Vec<String> = backends
        .iter()
        .map(|b| format!("{}: {}", b.name(), b.about()))
        .collect();
    let list = names(backends);
    cmd = cmd.mut_arg("backend", |a| {
        let a = a
            .value_parser(clap::builder::PossibleValuesParser::new(list.clone()))
            .long_help(format!("Device backend:\n{}", help.join("\n")));
        match list.first() {
            Some(first) => a.default_value(*first),
            None => a,
        }
    });
    for b in backends {
        cmd = b.augment(cmd);
    }
    let parsed = cmd
        .try_get_matches()
        .and_then(|m| HalArgs::from_arg_matches(&m).map(|a| (a, m)));
    let (args, matches) = match parsed {
        Ok(x) => x,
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
    let result = args
        .backend
        .as_deref()
        .ok_or_else(|| "no HAL backend registered".to_string())
        .and_then(|name| find(backends, name))
        .and_then(|b| b.run(&args, &matches));
    match result {
        Ok(code) => code,
        Err(message) => {
            wire::log_line!("hal: {message}");
            // The node is opened before the backend (which may need it), so
            // a device that refused us (or any start-up error) may have
            // created the prefix's global segment: give it back if this HAL
            // was the prefix's only user (a no-op while any node is alive).
            if let Ok(config) = args.common.target.iceoryx2() {
                wire::ipc::release_prefix(&config);
            }
            ExitCode::from(1)
        }
    }
}

/// Start-up errors come back as `Err` (exit 1); the loop's outcome as the code.
///
/// Long on purpose: the start-up order is the hot-swap protocol (the ports
/// that admit two HALs, then the backend's open, the arm's ownership token,
/// start) and the shutdown order is its mirror (the loop's ports, the black
/// box, stop, the backend, the token); one function keeps both orders
/// readable top to bottom.
fn run<B: Backend>(backend: &B, options: &B::Options, cli: &HalArgs) -> Result<ExitCode, String> {
    let config = cli.config()?;
    let settings = cli.settings(&config)?;
    if !backend.lockstep() && settings.timing == TimingMode::Lockstep {
        return Err(format!(
            "--backend {name} with --timing lockstep: the {name} backend runs only in real time (accepted: --timing realtime)",
            name = backend.name()
        ));
    }
    let actuators = config.actuators().map_err(|e| e.to_string())?;
    let robot = cli.common.target.namespace().map_err(|e| e.to_string())?;
    let black_box_periods = cli.black_box.periods(settings.period_ns)?;
    let instance_id = new_instance_id();
    // The package's model, once: its joint names for the black box, its
    // g(q) for a backend whose device compensates gravity itself.
    let pkg = cli.common.target.package().map_err(|e| e.to_string())?;
    let model = model::Model::from_package(&pkg).map_err(|e| e.to_string())?;
    let node = cli.common.open_node("hal").map_err(|e| e.to_string())?;
    // Before the real-time settings: the writer thread must not inherit
    // the loop's SCHED_FIFO priority and CPU.
    let black_box = if black_box_periods == 0 {
        BlackBox::disabled()
    } else {
        BlackBox::new(
            black_box_periods,
            black_box_context(cli, &robot, &settings, &model),
        )
        .map_err(|e| e.to_string())?
    };
    cli.common.apply_realtime().map_err(|e| e.to_string())?;

    let n = actuators.n_joints();
    // Everything that admits two HALs first; the backend's one-owner device
    // port (sim: the currents service) and the arm's ownership token last,
    // so that during a hot swap the wait for the old HAL to release them is
    // the only gap (and the swap tool sees this HAL's sensors publisher join).
    let sensors_tx = Sender::create(&node, &service::sensors(&robot)).map_err(|e| e.to_string())?;
    let torques_rx = Receiver::create(&node, &service::torques(&robot), Buffer::Latest)
        .map_err(|e| e.to_string())?;
    let control_rx = Receiver::create(&node, &service::hal_control(&robot), Buffer::Latest)
        .map_err(|e| e.to_string())?;
    let wait = std::time::Duration::from_millis(cli.wait_for_port);
    let gravity = gravity::PackageGravity::new(model, &pkg, &cli.common.target.robot);
    let started = std::time::Instant::now();
    // Open: the device is reached, not driven.
    let ctx = OpenContext {
        node: &node,
        robot: &robot,
        actuators,
        instance_id,
        timing: settings.timing,
        device_timeout: std::time::Duration::from_millis(cli.device_timeout),
        port_wait: wait,
        address: cli.address,
        gravity: Some(&gravity),
    };
    let mut hal = backend.open(options, &ctx).map_err(|e| e.to_string())?;
    let id = hal.identity();
    if id.instance_id != instance_id || id.backend != backend.kind() {
        return Err(format!(
            "backend {} stamps instance {:#x} kind {}; expected instance {instance_id:#x} kind {}",
            backend.name(),
            id.instance_id,
            id.backend.as_str(),
            backend.kind().as_str()
        ));
    }
    // Declared after the backend's open, dropped after its stop: the arm is
    // handed on only once this HAL has stopped driving it.
    let ownership =
        ArmOwnership::acquire(&node, &robot, id, wait.saturating_sub(started.elapsed())).map_err(
            |e| {
                format!(
                    "{e} (another HAL drives robot {robot}; a swapped-in HAL needs --wait-for-port)"
                )
            },
        )?;
    hal.start().map_err(|e| e.to_string())?;

    let timing = match settings.timing {
        TimingMode::Lockstep => format!("lockstep (answer timeout {} ms)", cli.lockstep_timeout),
        TimingMode::Realtime => format!(
            "realtime ({} us period, command window {})",
            settings.period_ns / 1_000,
            cli.command_window
        ),
    };
    wire::log_line!(
        "hal: backend {} ({}) for robot {robot}, {n} joints, timing {timing}, watchdog {} periods, device timeout {} ms, instance {:#018x}, arm owned after {:.1} ms",
        backend.name(),
        id.backend.as_str(),
        cli.watchdog,
        cli.device_timeout,
        id.instance_id,
        ownership.waited().as_secs_f64() * 1e3,
    );

    let mut recorder = Recorder(black_box);
    let mut hal_loop = HalLoop::new(&node, &mut hal, sensors_tx, torques_rx, settings)
        .with_control(control_rx)
        .with_spin_ns(cli.common.spin_us * 1_000)
        .with_observer(&mut recorder);
    let outcome = hal_loop.run();
    let stats = hal_loop.stats();
    let fault_time_ns = hal_loop.sample().device_time_ns;
    drop(hal_loop); // the loop's ports go …
    // The process stops: a fault's black box is written before exit.
    let mut black_box = recorder.0;
    if let Err(fault) = &outcome {
        let kind = match fault {
            LoopFault::Device(DeviceError::Fault { .. }) => FaultKind::DeviceFault,
            LoopFault::DeviceLost { .. } | LoopFault::Device(_) => FaultKind::DeviceLost,
            LoopFault::Send(_) | LoopFault::Receive(_) => FaultKind::Ipc,
        };
        black_box.trigger(kind, fault_time_ns, fault.to_string());
    }
    black_box.close();
    // … the device is let go (a Kortex arm back in position mode) …
    let stopped = hal.stop();
    if let Some(line) = backend.report(&hal) {
        wire::log_line!("hal: {line}");
    }
    drop(hal);
    drop(ownership); // … before the arm is handed on; ports go before the node
    if let Err(e) = stopped {
        wire::log_line!("hal: stop: {e}");
    }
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

/// The black box seen from the HAL loop: every period's sensor sample and
/// the answer taken, a trigger on each fault the loop survives.
struct Recorder(BlackBox);

impl PeriodObserver for Recorder {
    fn period(&mut self, sensors: &wire::Sensors, command: Option<&wire::Torques>) {
        self.0.push(&Period {
            sensors: *sensors,
            torques: command.copied(),
            status: None,
        });
    }

    fn event(&mut self, event: LoopEvent, sensors: &wire::Sensors) {
        let (kind, detail) = match event {
            LoopEvent::CommandRejected => (
                FaultKind::CommandRejected,
                "the HAL's checks refused the controller's answer",
            ),
            LoopEvent::Watchdog => (
                FaultKind::Watchdog,
                "no valid command for the watchdog's periods: safe state",
            ),
        };
        self.0.trigger(kind, sensors.device_time_ns, detail);
    }
}

/// What the black box's writer needs: the robot's joint names (from its
/// package's model), the namespace, the period, the directory.
fn black_box_context(
    cli: &HalArgs,
    robot: &wire::service::Namespace,
    settings: &LoopSettings,
    model: &model::Model,
) -> black_box::Context {
    black_box::Context {
        role: "hal".into(),
        robot: cli.common.target.robot.clone(),
        ns: robot.clone(),
        joints: model.joints().iter().map(|j| j.name.clone()).collect(),
        period_ns: settings.period_ns,
        timing: settings.timing.as_str().into(),
        dir: cli.black_box.dir(robot.as_str()),
    }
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
