//! The controller from the command line: the effective configuration, the
//! model, and the lines printed at start and stop.

use anyhow::Context;
use controller::{ControllerConfig, MatrixSpec};
use controller_node::{ControlNode, NodeStats};
use model::Model;
use wire::service::RobotName;

use crate::run::LoopStats;
use crate::{Cli, Switch};

pub(crate) fn effective_config(cli: &Cli) -> anyhow::Result<ControllerConfig> {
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

pub(crate) fn load_model(cli: &Cli) -> anyhow::Result<Model> {
    match &cli.urdf {
        None => Ok(Model::gen3()),
        Some(path) => {
            Model::from_urdf_file(path).with_context(|| format!("--urdf {}", path.display()))
        }
    }
}

/// The counters of the stop line (tests and tools parse it).
pub(crate) fn summary(stats: &NodeStats, ls: &LoopStats, cn: &ControlNode) -> String {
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

/// The start line: robot, timing, law settings, where sensors come from.
pub(crate) fn start_line(cli: &Cli, cn: &ControlNode, robot: &RobotName, sensors: &str) -> String {
    let ctl = cn.controller();
    let frame = &ctl.model().frames()[ctl.params().frame.0].name;
    format!(
        "controller: robot {robot} ({} joints, task frame {frame}), timing {}{}, dt {} ms, friction observer {}, \
         sensor timeout {} periods ({} ms); waiting for sensors on {}",
        ctl.model().nq(),
        cli.common.timing.as_str(),
        if cli.common.busy_poll {
            " (busy-poll)"
        } else {
            ""
        },
        ctl.params().dt * 1e3,
        if cli.friction_observer == Switch::On {
            "on"
        } else {
            "off"
        },
        cli.sensor_timeout,
        cn.sensor_timeout_ns() as f64 / 1e6,
        sensors,
    )
}
