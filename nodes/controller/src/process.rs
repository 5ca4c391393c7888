//! The controller process for any [`Law`]: [`run_process`] parses the
//! command line ([`Cli`]), builds the law, opens the ports and runs a thin
//! loop that moves samples between iceoryx2 ports and a [`ControlNode`]
//! (state machine and law, IPC-free): one [`wire::Torques`] answering each new
//! [`wire::Sensors`] sample, one [`wire::Status`] per command, setpoints taken without
//! blocking once per cycle. The `controller` binary is
//! `run_process(Controller::new)`; a custom
//! law's binary is the same line with its own constructor, and runs in a
//! system with `pliant up --controller-cmd <binary>`.
//!
//! The loop is `run`'s [`node::Node`], run by [`node::run()`]; waiting for
//! sensors: see `wait` (spin-then-block in real time).
//!
//! Exit codes: 0 clean stop (SIGINT/SIGTERM), 1 start-up or configuration
//! error (including a second controller for the same robot), 3 runtime
//! fault (the law produced a non-finite command, or iceoryx2 failed).

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use clap::{Parser, ValueEnum};
use controller::{ControllerConfig, Law, MatrixSpec};
use model::Model;
use node::{CommonArgs, Exit, RunOptions};
use recording::black_box::{self, BlackBox, BlackBoxArgs, FaultKind};

use crate::live;
use crate::run::{Fault, Loop, LoopStats, Ports};
use crate::wait::WaitPlan;
use crate::{ControlNode, NodeStats};

/// Pliant's controller process: reads the HAL's sensor samples, runs the
/// control law (the `controller` binary: the joint- or task-space law with
/// the friction observer), and answers every sample with a joint torque
/// command.
#[derive(Debug, Parser)]
#[command(name = "controller", version)]
pub struct Cli {
    #[command(flatten)]
    pub(crate) common: CommonArgs,
    /// Robot description (URDF) in place of the robot package's (its
    /// locked joints and end frame are not applied then); the package's
    /// gains must fit it, or a --config gives gains of its size.
    #[arg(long, value_name = "FILE")]
    urdf: Option<PathBuf>,
    /// Friction observer (eq. 6): `off` sets K_l = 0 in the configuration
    /// the law is built from, so f = 0 and the formulation's law is the plain
    /// compliance controller.
    #[arg(long, value_enum, default_value_t = Switch::On, value_name = "ON|OFF")]
    friction_observer: Switch,
    /// Sensors count as lost after this many control periods (dt of the
    /// configuration) without a new sample; the controller then stops
    /// commanding until sensors return. 1..=1000000.
    #[arg(long, default_value_t = 50, value_name = "PERIODS")]
    sensor_timeout: u32,
    /// Setpoints to take at given device times (JSON Lines of
    /// `wire::schedule::ScheduledSetpoint`: at_device_time_ns (ns), seq,
    /// mode joint|task, q_d (rad), qd_d (rad/s), x_d_position (m),
    /// x_d_orientation (w, x, y, z)); each is taken in the period whose
    /// sensor sample reaches its time, as if it had arrived on
    /// `tools/setpoint` then. `pliant replay` writes these.
    #[arg(long, value_name = "FILE")]
    setpoints: Option<PathBuf>,
    /// Print the effective configuration (defaults merged with --config and
    /// the switches above) as TOML and exit.
    #[arg(long)]
    print_config: bool,
    #[command(flatten)]
    black_box: BlackBoxArgs,
}

/// An on/off switch on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Switch {
    On,
    Off,
}

fn effective_config(cli: &Cli, pkg: &robots::Package) -> anyhow::Result<ControllerConfig> {
    let mut config =
        ControllerConfig::for_package(pkg).with_context(|| format!("{} [controller]", pkg.file))?;
    if let Some(path) = &cli.common.config {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("--config {}: cannot read the file", path.display()))?;
        config = config
            .merged_with_toml(&text)
            .with_context(|| format!("--config {}", path.display()))?;
    }
    if cli.friction_observer == Switch::Off {
        config.gains.kl = MatrixSpec::Scalar(0.0);
    }
    Ok(config)
}

fn load_model(cli: &Cli, pkg: &robots::Package) -> anyhow::Result<Model> {
    match &cli.urdf {
        None => Ok(Model::from_package(pkg)?),
        Some(path) => {
            Model::from_urdf_file(path).with_context(|| format!("--urdf {}", path.display()))
        }
    }
}

fn summary<L: Law>(stats: &NodeStats, ls: &LoopStats, cn: &ControlNode<L>) -> String {
    let mean_us = if stats.commands > 0 {
        stats.compute_ns_sum as f64 / stats.commands as f64 / 1e3
    } else {
        0.0
    };
    let mut s = format!(
        "{} commands, {} starts, {} HAL switches, {} sensor losses; setpoints {} accepted, {} rejected ({} malformed); \
         step time mean {:.1} us, max {:.1} us; sensor samples ignored: {} stale, {} from retired HALs, {} device lost, {} invalid, {} malformed",
        stats.commands,
        stats.starts,
        stats.hal_switches,
        stats.sensor_losses,
        stats.setpoints_accepted,
        stats.setpoints_rejected,
        ls.malformed_setpoints,
        mean_us,
        stats.compute_ns_max as f64 / 1e3,
        stats.stale_sensors,
        stats.retired_sensors,
        stats.device_lost_sensors,
        stats.invalid_sensors,
        ls.malformed_sensors,
    );
    if let Some(r) = cn.last_rejection() {
        s.push_str(&format!("; last rejected setpoint: {r}"));
    }
    s
}

// Long because it is the controller process's start-up in order
// (configuration, model, law, ports, black box, loop); each step uses
// what the previous one made.
fn run<L, E, F>(cli: &Cli, laws: &'static [&'static str], make: F) -> anyhow::Result<ExitCode>
where
    L: Law + Send + 'static,
    E: std::error::Error + Send + Sync + 'static,
    F: Fn(&ControllerConfig, Model) -> Result<L, E> + Send + 'static,
{
    let pkg = cli.common.target.package()?;
    let robot = cli.common.target.namespace()?;
    let mut config = effective_config(cli, &pkg)?;
    if cli.print_config {
        print!("{}", config.to_toml_string()?);
        return Ok(ExitCode::SUCCESS);
    }
    let model = load_model(cli, &pkg)?;
    let ctl = make(&config, model.clone()).context("controller configuration")?;
    let schedule = match &cli.setpoints {
        Some(path) => wire::schedule::load_setpoints(path).context("--setpoints")?,
        None => wire::schedule::Schedule::new(Vec::new()),
    };
    if laws.is_empty() {
        // A custom law's binary: the live configuration names what it runs.
        config.law = ctl.name().to_string();
    }
    let black_box = open_black_box(cli, &model, ctl.dt())?;
    let cn = ControlNode::new(ctl, cli.sensor_timeout).context("--sensor-timeout")?;
    let node = cli.common.open_node("controller")?;
    let ports = Ports::open(&node, &robot)?;

    // The live-configuration thread, on its own node and ports.
    let stop = Arc::new(AtomicBool::new(false));
    let (loop_lanes, worker_lanes) = live::lanes::<L>();
    let worker = live::Worker {
        make,
        model,
        config,
        laws,
        stop: stop.clone(),
        _law: core::marker::PhantomData,
    };
    let common = cli.common.clone();
    let worker = worker
        .spawn(worker_lanes, move || {
            let node = common.open_node("controller.live")?;
            Ok((node, common.target.namespace()?))
        })
        .context("--live configuration")?;
    // After the second thread exists: --pin and --fifo are the loop's.
    cli.common.apply_realtime()?;
    log_start(cli, &robot, &cn, &ports);

    let plan = WaitPlan::new(cli.common.busy_poll, cli.common.spin_us, cli.common.timing);
    let mut lp = Loop::new(ports, cn, loop_lanes, plan, black_box, schedule);
    let outcome = node::run(&mut lp, &node, &RunOptions::new(cli.common.busy_poll)).outcome;
    let text = summary(lp.cn.stats(), &lp.ls, &lp.cn);
    stop.store(true, Ordering::Relaxed);
    let _ = worker.join();
    // The process stops: a fault's black box is written before exit.
    let fault_time_ns = lp.cn.status().device_time_ns;
    let mut black_box = std::mem::replace(&mut lp.black_box, BlackBox::disabled());
    match &outcome {
        Err(Fault::Law(fault)) => {
            black_box.trigger(FaultKind::LawFault, fault_time_ns, fault.to_string());
        }
        Err(Fault::Ipc(e)) => {
            black_box.trigger(FaultKind::Ipc, fault_time_ns, format!("{e:#}"));
        }
        // Refused on the first sample: nothing was commanded to record.
        Err(Fault::Period { .. }) | Ok(_) => {}
    }
    black_box.close();
    // Ports before the node: release the torque service cleanly.
    drop(lp);
    drop(node);
    Ok(match outcome {
        Ok(Exit::Signal) => {
            wire::log_line!("controller: stopped on request: {text}");
            ExitCode::SUCCESS
        }
        Ok(Exit::Node(never)) => match never {},
        Err(Fault::Law(fault)) => {
            wire::log_line!("controller: stopped by a fault: {fault}; {text}");
            ExitCode::from(3)
        }
        Err(Fault::Ipc(e)) => {
            wire::log_line!("controller: stopped by an iceoryx2 failure: {e:#}; {text}");
            ExitCode::from(3)
        }
        Err(Fault::Period {
            sensor_period_ns,
            dt_ns,
            hal_instance_id,
        }) => {
            wire::log_line!(
                "controller: refused: the HAL (instance {hal_instance_id:#x}) ticks every {} µs but dt = {} s: accepted equal (the system has one control period: give it in one system file, `pliant up --config`); {text}",
                sensor_period_ns as f64 / 1e3,
                dt_ns as f64 / 1e9
            );
            ExitCode::from(1)
        }
    })
}

/// The black box of the last `--black-box-seconds` of control periods of
/// `dt` s (disabled at 0).
fn open_black_box(cli: &Cli, model: &Model, dt: f64) -> anyhow::Result<BlackBox> {
    let robot = cli.common.target.namespace()?;
    let period_ns = (dt * 1e9).round() as u64;
    let black_box_periods = cli
        .black_box
        .periods(period_ns)
        .map_err(anyhow::Error::msg)?;
    if black_box_periods == 0 {
        return Ok(BlackBox::disabled());
    }
    BlackBox::new(
        black_box_periods,
        black_box::Context {
            role: "controller".into(),
            robot: cli.common.target.robot.clone(),
            ns: robot.clone(),
            joints: model.joints().iter().map(|j| j.name.clone()).collect(),
            period_ns,
            timing: cli.common.timing.as_str().into(),
            dir: cli.black_box.dir(robot.as_str()),
        },
    )
}

/// The start-up line: law, robot, timing, period, observer, timeout and
/// the sensor service waited on.
fn log_start<L: Law>(cli: &Cli, robot: impl std::fmt::Display, cn: &ControlNode<L>, ports: &Ports) {
    let ctl = cn.controller();
    let frame = &ctl.model().frames()[ctl.task_frame().0].name;
    wire::log_line!(
        "controller: law {}, robot {robot} ({} joints, task frame {frame}), timing {}{}, dt {} ms, friction observer {}, \
         sensor timeout {} periods ({} ms); waiting for sensors on {}",
        ctl.name(),
        ctl.model().nq(),
        cli.common.timing.as_str(),
        if cli.common.busy_poll {
            " (busy-poll)"
        } else {
            ""
        },
        ctl.dt() * 1e3,
        if cli.friction_observer == Switch::On {
            "on"
        } else {
            "off"
        },
        cli.sensor_timeout,
        cn.sensor_timeout_ns() as f64 / 1e6,
        ports.sensors.service_name(),
    );
}

/// The whole controller process around the law `make` builds from the
/// effective configuration (the Gen3 defaults merged with `--config`, and
/// `--friction-observer`) and the model (`--urdf`, else the Gen3): parse
/// the command line ([`Cli`]), build, open the ports, run until SIGINT or
/// SIGTERM. Returns the process's exit code (module docs); call it from
/// `main`:
///
/// ```no_run
/// use controller::Controller;
/// use std::process::ExitCode;
///
/// fn main() -> ExitCode {
///     controller_node::run_process(Controller::new)
/// }
/// ```
pub fn run_process<L, E>(
    make: impl Fn(&ControllerConfig, Model) -> Result<L, E> + Send + 'static,
) -> ExitCode
where
    L: Law + Send + 'static,
    E: std::error::Error + Send + Sync + 'static,
{
    run_process_with_laws(&[], make)
}

/// [`run_process`] for a binary that runs several laws, chosen by
/// `controller.law` among `laws` (the `controller` binary:
/// [`controller::LAW_NAMES`] with [`controller::AnyLaw`]): `pliant set law`
/// switches between them while running. `make` builds the law the
/// configuration names; it is called again, on the live-configuration
/// thread, for every accepted change.
pub fn run_process_with_laws<L, E>(
    laws: &'static [&'static str],
    make: impl Fn(&ControllerConfig, Model) -> Result<L, E> + Send + 'static,
) -> ExitCode
where
    L: Law + Send + 'static,
    E: std::error::Error + Send + Sync + 'static,
{
    let cli = Cli::parse();
    match run(&cli, laws, make) {
        Ok(code) => code,
        Err(e) => {
            wire::log_line!("controller: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_definition_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn friction_observer_off_zeroes_kl_only() {
        let cli = Cli::parse_from(["controller", "--friction-observer", "off"]);
        let c = effective_config(&cli, &robots::Package::gen3()).unwrap();
        let d = ControllerConfig::gen3_default();
        assert_eq!(c.gains.kl, MatrixSpec::Scalar(0.0));
        assert_eq!(c.gains.klp, d.gains.klp);
        assert_eq!(c.gains.kp, d.gains.kp);
        let on =
            effective_config(&Cli::parse_from(["controller"]), &robots::Package::gen3()).unwrap();
        assert_eq!(on, d);
    }
}
