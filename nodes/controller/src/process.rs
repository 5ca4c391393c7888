//! The controller process for any [`Law`]: [`run_process`] parses the
//! command line ([`Cli`]), builds the law, opens the ports and runs a thin
//! loop that moves samples between iceoryx2 ports and a [`ControlNode`]
//! (state machine and law, IPC-free): one [`Torques`] answering each new
//! [`Sensors`] sample, one [`Status`] per command, setpoints taken without
//! blocking once per cycle. The `controller` binary is
//! `run_process(Controller::new)`; a custom
//! law's binary is the same line with its own constructor, and runs in a
//! system with `pliant up --controller-cmd <binary>`.
//!
//! Waiting for sensors: see `wait` (spin-then-block in real time).
//!
//! Exit codes: 0 clean stop (SIGINT/SIGTERM), 1 start-up or configuration
//! error (including a second controller for the same robot), 3 runtime
//! fault (the law produced a non-finite command, or iceoryx2 failed).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::{Parser, ValueEnum};
use controller::{ControllerConfig, Law, MatrixSpec};
use model::Model;
use node::CommonArgs;
use wire::ipc::{IpcNode, Receiver, RecvError, Sender};
use wire::monotonic_ns;
use wire::service::{self, Buffer};
use wire::{Sensors, Setpoint, SetpointReply, Status, Torques};

use crate::wait::{MIN_WAIT, TickGrid, WaitPlan, next_sensors, spin_sensors};
use crate::{ControlNode, Cycle, NodeFault, NodeStats};

/// Pliant's controller process: reads the HAL's sensor samples, runs the
/// control law (the `controller` binary: the joint- or task-space law with
/// the friction observer), and answers every sample with a joint torque
/// command.
#[derive(Debug, Parser)]
#[command(name = "controller", version)]
pub struct Cli {
    #[command(flatten)]
    pub(crate) common: CommonArgs,
    /// Robot description (URDF); the embedded Kinova Gen3 when omitted. A
    /// non-Gen3 robot needs a --config with gains of its size.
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
    /// Print the effective configuration (defaults merged with --config and
    /// the switches above) as TOML and exit.
    #[arg(long)]
    print_config: bool,
}

/// An on/off switch on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Switch {
    On,
    Off,
}

/// The ports of the controller process, created on the loop's thread.
struct Ports {
    torques: Sender<Torques>,
    status: Sender<Status>,
    sensors: Receiver<Sensors>,
    setpoint: Receiver<Setpoint>,
    setpoint_reply: Sender<SetpointReply>,
}

/// Why the loop ended.
enum Stop {
    /// SIGINT or SIGTERM.
    Signal,
    /// The law failed.
    Fault(NodeFault),
    /// iceoryx2 failed (receive or send).
    Ipc(anyhow::Error),
}

/// Counts the loop keeps besides the node's.
#[derive(Default)]
struct LoopStats {
    malformed_sensors: u64,
    malformed_setpoints: u64,
}

/// Longest single wait while no sensor deadline is near: bounds how late a
/// termination request or a lost stream is seen.
const MAX_WAIT: Duration = Duration::from_millis(10);

fn effective_config(cli: &Cli) -> anyhow::Result<ControllerConfig> {
    let mut config = ControllerConfig::gen3_default();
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

fn load_model(cli: &Cli) -> anyhow::Result<Model> {
    match &cli.urdf {
        None => Ok(Model::gen3()),
        Some(path) => {
            Model::from_urdf_file(path).with_context(|| format!("--urdf {}", path.display()))
        }
    }
}

fn open_ports(node: &IpcNode, robot: &service::RobotName) -> anyhow::Result<Ports> {
    // Torques first: a second controller for this robot is refused here
    // (one publisher), before it subscribes to anything.
    let torques = Sender::create(node, &service::torques(robot))?;
    let status = Sender::create(node, &service::status(robot))?;
    let sensors = Receiver::create(node, &service::sensors(robot), Buffer::Latest)?;
    let setpoint = Receiver::create(node, &service::setpoint(robot), Buffer::Latest)?;
    let setpoint_reply = Sender::create(node, &service::setpoint_reply(robot))?;
    Ok(Ports {
        torques,
        status,
        sensors,
        setpoint,
        setpoint_reply,
    })
}

/// True once SIGINT or SIGTERM arrived (iceoryx2's handlers record them).
fn termination_requested(node: &IpcNode) -> bool {
    node.wait(Duration::ZERO).is_err()
}

/// Takes the newest setpoint, if one arrived, into the node.
fn take_setpoint<L: Law>(
    ports: &Ports,
    cn: &mut ControlNode<L>,
    ls: &mut LoopStats,
) -> Result<(), Stop> {
    match ports.setpoint.take_latest() {
        Ok(Some(sp)) => {
            cn.on_setpoint(&sp);
            // Its wake-up event is not waited on: drain it so the listener
            // never fills.
            drain(&ports.setpoint)
        }
        Ok(None) => Ok(()),
        Err(RecvError::Malformed { source, .. }) => {
            ls.malformed_setpoints += 1;
            cn.on_malformed_setpoint(source);
            Ok(())
        }
        Err(e) => Err(Stop::Ipc(e.into())),
    }
}

fn drain<T: wire::WireSample>(rx: &Receiver<T>) -> Result<(), Stop> {
    match rx.drain_events() {
        Ok(_) | Err(RecvError::Wait { .. }) => Ok(()),
        Err(e) => Err(Stop::Ipc(e.into())),
    }
}

/// Publishes the command (if `command`) and the status. With `yield_cpu`
/// the CPU is offered between the two: a HAL spinning for the command on
/// this CPU takes it before the status is written (see `--spin-us`).
fn publish<L: Law>(
    ports: &Ports,
    cn: &mut ControlNode<L>,
    command: bool,
    yield_cpu: bool,
) -> Result<(), Stop> {
    if command {
        cn.stamp_sent(monotonic_ns());
        ports
            .torques
            .send(cn.torques())
            .map_err(|e| Stop::Ipc(e.into()))?;
        if yield_cpu {
            std::thread::yield_now();
        }
    }
    ports
        .status
        .send(cn.status())
        .map_err(|e| Stop::Ipc(e.into()))?;
    Ok(())
}

/// The loop: wait for sensors (on the event, polling around the expected
/// sample in real time, or spinning with --busy-poll), answer each new
/// sample, detect a lost stream, stop on a signal. The per-cycle path
/// allocates nothing beyond iceoryx2's own work per send.
fn control_loop<L: Law>(
    node: &IpcNode,
    ports: &Ports,
    cn: &mut ControlNode<L>,
    plan: WaitPlan,
    ls: &mut LoopStats,
) -> Stop {
    let WaitPlan {
        busy_poll, spin_ns, ..
    } = plan;
    let mut grid = TickGrid::default();
    loop {
        if termination_requested(node) {
            return Stop::Signal;
        }
        let window = match grid.window(spin_ns) {
            Some((from, until)) if plan.realtime && spin_ns > 0 && monotonic_ns() < until => {
                Some((from, until))
            }
            _ => None,
        };
        let wait = if busy_poll {
            Duration::ZERO
        } else {
            match cn.sensor_deadline_ns() {
                // Wake just after the deadline so the loss is seen on time.
                Some(d) => (Duration::from_nanos(d.saturating_sub(monotonic_ns())) + MIN_WAIT)
                    .min(MAX_WAIT),
                None => MAX_WAIT,
            }
        };
        let got = match window {
            Some((from, until)) => spin_sensors(&ports.sensors, from, until),
            None => next_sensors(&ports.sensors, wait),
        };
        let sample = match got {
            Ok(s) => s,
            // Interrupted by a signal: the check at the top decides.
            Err(RecvError::Wait { .. }) => continue,
            Err(RecvError::Malformed { .. }) => {
                ls.malformed_sensors += 1;
                None
            }
            Err(e) => return Stop::Ipc(e.into()),
        };
        // The take stamp (Torques::sensor_taken_ns), read before the
        // setpoint queue is looked at so that it is the sensor hop's alone.
        let taken_ns = if sample.is_some() { monotonic_ns() } else { 0 };
        if let Err(stop) = take_setpoint(ports, cn, ls) {
            return stop;
        }
        if let Some(s) = &sample {
            grid.on_sample(s.stamp_ns, s.period_ns, s.hal_instance_id);
        }
        let commanded = match sample {
            Some(s) => match cn.on_sensors(&s, taken_ns) {
                Ok(Cycle::Command) => true,
                Ok(Cycle::Ignored(_)) => false,
                Err(fault) => {
                    // Tell tools why the commands stopped, then exit.
                    let _ = publish(ports, cn, false, false);
                    return Stop::Fault(fault);
                }
            },
            None => false,
        };
        let result = if commanded {
            publish(ports, cn, true, spin_ns > 0)
        } else {
            // Samples that are all ignored (a retired HAL) must not hide a
            // lost stream: check the deadline whenever nothing was answered.
            match drain(&ports.setpoint) {
                Ok(()) if cn.on_idle(monotonic_ns()) => publish(ports, cn, false, false),
                other => other,
            }
        };
        if let Err(stop) = result {
            return stop;
        }
        // After the command: a setpoint's answer never delays the loop's
        // output. At most one per setpoint taken.
        if let Some(reply) = cn.take_reply()
            && let Err(e) = ports.setpoint_reply.send(reply)
        {
            return Stop::Ipc(e.into());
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

fn run<L, E>(
    cli: &Cli,
    make: impl FnOnce(&ControllerConfig, Model) -> Result<L, E>,
) -> anyhow::Result<ExitCode>
where
    L: Law,
    E: std::error::Error + Send + Sync + 'static,
{
    let robot = cli.common.robot_name()?;
    let config = effective_config(cli)?;
    if cli.print_config {
        print!("{}", config.to_toml_string()?);
        return Ok(ExitCode::SUCCESS);
    }
    let model = load_model(cli)?;
    let ctl = make(&config, model).context("controller configuration")?;
    let mut cn = ControlNode::new(ctl, cli.sensor_timeout).context("--sensor-timeout")?;
    let node = cli.common.open_node("controller")?;
    let ports = open_ports(&node, &robot)?;
    cli.common.apply_realtime()?;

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

    let mut ls = LoopStats::default();
    let plan = WaitPlan::new(cli.common.busy_poll, cli.common.spin_us, cli.common.timing);
    let stop = control_loop(&node, &ports, &mut cn, plan, &mut ls);
    let text = summary(cn.stats(), &ls, &cn);
    // Ports before the node: release the torque service cleanly.
    drop(ports);
    drop(node);
    Ok(match stop {
        Stop::Signal => {
            wire::log_line!("controller: stopped on request: {text}");
            ExitCode::SUCCESS
        }
        Stop::Fault(fault) => {
            wire::log_line!("controller: stopped by a fault: {fault}; {text}");
            ExitCode::from(3)
        }
        Stop::Ipc(e) => {
            wire::log_line!("controller: stopped by an iceoryx2 failure: {e:#}; {text}");
            ExitCode::from(3)
        }
    })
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
pub fn run_process<L, E>(make: impl FnOnce(&ControllerConfig, Model) -> Result<L, E>) -> ExitCode
where
    L: Law,
    E: std::error::Error + Send + Sync + 'static,
{
    let cli = Cli::parse();
    match run(&cli, make) {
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

    #[global_allocator]
    static GLOBAL: alloc_count::Counting = alloc_count::Counting;

    #[test]
    fn cli_definition_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn friction_observer_off_zeroes_kl_only() {
        let cli = Cli::parse_from(["controller", "--friction-observer", "off"]);
        let c = effective_config(&cli).unwrap();
        let d = ControllerConfig::gen3_default();
        assert_eq!(c.gains.kl, MatrixSpec::Scalar(0.0));
        assert_eq!(c.gains.klp, d.gains.klp);
        assert_eq!(c.gains.kp, d.gains.kp);
        let on = effective_config(&Cli::parse_from(["controller"])).unwrap();
        assert_eq!(on, d);
    }
}
