//! `controller`: the compliant controller as its own process. A thin loop
//! that moves samples between iceoryx2 ports and a
//! [`controller_node::ControlNode`] (state machine and law, IPC-free):
//! one [`Torques`] answering each new [`Sensors`] sample, one [`Status`] per
//! command, setpoints taken without blocking once per cycle.
//!
//! Waiting for sensors: see `wait` (spin-then-block in real time).
//!
//! Exit codes: 0 clean stop (SIGINT/SIGTERM), 1 start-up or configuration
//! error (including a second controller for the same robot), 3 runtime
//! fault (the law produced a non-finite command, or iceoryx2 failed).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, ValueEnum};
use controller::Controller;
use controller_node::ControlNode;
use node::{CommonArgs, Exit, RunOptions};

mod run;
mod setup;
mod wait;
use run::{Fault, Loop, Ports};
use setup::{effective_config, load_model, start_line, summary};
use wait::WaitPlan;

/// Pliant's compliant controller process: reads the HAL's sensor samples,
/// runs the joint- or task-space law with the friction observer, and answers
/// every sample with a joint torque command.
#[derive(Debug, Parser)]
#[command(name = "controller", version)]
struct Cli {
    #[command(flatten)]
    common: CommonArgs,
    /// Robot description (URDF); the embedded Kinova Gen3 when omitted. A
    /// non-Gen3 robot needs a --config with gains of its size.
    #[arg(long, value_name = "FILE")]
    urdf: Option<PathBuf>,
    /// Friction observer (eq. 6): `off` sets K_l = 0, so f = 0 and the law is
    /// the plain compliance controller.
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

fn run(cli: &Cli) -> anyhow::Result<ExitCode> {
    let robot = cli.common.robot_name()?;
    let config = effective_config(cli)?;
    if cli.print_config {
        print!("{}", config.to_toml_string()?);
        return Ok(ExitCode::SUCCESS);
    }
    let model = load_model(cli)?;
    let ctl = Controller::new(&config, model).context("controller configuration")?;
    let cn = ControlNode::new(ctl, cli.sensor_timeout).context("--sensor-timeout")?;
    let node = cli.common.open_node("controller")?;
    let ports = Ports::open(&node, &robot)?;
    cli.common.apply_realtime()?;

    wire::log_line!(
        "{}",
        start_line(cli, &cn, &robot, ports.sensors.service_name())
    );

    let plan = WaitPlan::new(cli.common.busy_poll, cli.common.spin_us, cli.common.timing);
    let mut lp = Loop::new(ports, cn, plan);
    let outcome = node::run(&mut lp, &node, &RunOptions::new(cli.common.busy_poll)).outcome;
    let text = summary(lp.cn.stats(), &lp.ls, &lp.cn);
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
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(&cli) {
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
    use controller::{ControllerConfig, MatrixSpec};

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
