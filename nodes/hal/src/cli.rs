//! The `hal` command line: options, their validation into loop settings
//! and actuators, the kortex backend's connection, the stop summary.

use std::time::Duration;

use clap::{Parser, ValueEnum};

use hal::config::HalConfig;
use hal::runner::{LoopSettings, LoopStats};
use hal::{Actuators, HalIdentity};
use hal_kortex::{EffortMode, KortexConfig, KortexHal};
use node::{CommonArgs, TimingMode};
use wire::service::RobotName;

/// Which device the HAL drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Backend {
    /// The simulated plant (`sim-plant`) over the readings/currents services.
    Sim,
    /// A Kinova Gen3 (or `pliant kortex-emulator`) over the Kortex protocol:
    /// TCP --kortex-tcp-port and UDP --kortex-udp-port at --address.
    Kortex,
}

/// The actuator loop of the kortex backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum KortexMode {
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
pub(crate) struct Cli {
    #[command(flatten)]
    pub(crate) common: CommonArgs,
    /// Device backend.
    #[arg(long, value_enum, default_value_t = Backend::Sim)]
    pub(crate) backend: Backend,
    /// kortex: the robot's address (Gen3 factory default 192.168.1.10).
    #[arg(long, value_name = "IP", default_value_t = hal_kortex::DEFAULT_ADDRESS)]
    pub(crate) address: std::net::IpAddr,
    /// kortex: TCP port (sessions, configuration).
    #[arg(long, value_name = "PORT", default_value_t = hal_kortex::DEFAULT_TCP_PORT)]
    pub(crate) kortex_tcp_port: u16,
    /// kortex: UDP port (the cyclic refresh).
    #[arg(long, value_name = "PORT", default_value_t = hal_kortex::DEFAULT_UDP_PORT)]
    pub(crate) kortex_udp_port: u16,
    /// kortex: actuator control mode in low-level servoing.
    #[arg(long, value_enum, default_value_t = KortexMode::Current)]
    pub(crate) kortex_mode: KortexMode,
    /// Control period, µs: the real-time tick (1 kHz default); stamped on
    /// every sensor sample in both modes.
    #[arg(long, value_name = "US", default_value_t = 1000,
          value_parser = clap::value_parser!(u64).range(50..=1_000_000))]
    pub(crate) period_us: u64,
    /// Real time: fraction of the period, after the tick, that the HAL waits
    /// for the controller's answer (0 < F < 1).
    #[arg(long, value_name = "F", default_value_t = 0.8)]
    pub(crate) command_window: f64,
    /// Lockstep: wall time to wait for the controller's answer once it has
    /// answered once, ms (before that the HAL waits forever and the plant
    /// does not move).
    #[arg(long, value_name = "MS", default_value_t = 100,
          value_parser = clap::value_parser!(u64).range(1..=3_600_000))]
    pub(crate) lockstep_timeout: u64,
    /// Consecutive periods without a valid command before the safe state
    /// (brakes, zero current).
    #[arg(long, value_name = "PERIODS", default_value_t = 20,
          value_parser = clap::value_parser!(u32).range(1..))]
    pub(crate) watchdog: u32,
    /// Stop cleanly (exit 0) after this many periods.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub(crate) cycles: Option<u64>,
    /// Wall time without a new device measurement (after the first; counted
    /// from the first command after the latest one) before the device counts
    /// as lost (exit 3), ms.
    #[arg(long, value_name = "MS", default_value_t = 100,
          value_parser = clap::value_parser!(u64).range(1..=3_600_000))]
    pub(crate) device_timeout: u64,
    /// Joint-side torque per motor current, Nm/A, one per joint
    /// (comma-separated; overrides the config file; Gen3 by default).
    #[arg(long, value_name = "KT,..", value_delimiter = ',')]
    pub(crate) torque_constant: Option<Vec<f64>>,
    /// Motor current limit, A, one per joint (comma-separated; overrides
    /// the config file; Gen3 by default).
    #[arg(long, value_name = "A,..", value_delimiter = ',')]
    pub(crate) current_limit: Option<Vec<f64>>,
    /// Hot swap: while another HAL owns the arm (`hal/owner`) or holds the
    /// currents service, retry for up to this long, ms (0: fail at once,
    /// exit 1).
    #[arg(long, value_name = "MS", default_value_t = 0,
          value_parser = clap::value_parser!(u64).range(0..=600_000))]
    pub(crate) wait_for_port: u64,
}

impl Cli {
    pub(crate) fn settings(&self) -> Result<LoopSettings, String> {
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

    pub(crate) fn actuators(&self) -> Result<Actuators, String> {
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

/// The kortex backend from the command line, sessions open, not yet servoing.
pub(crate) fn open_kortex(
    cli: &Cli,
    actuators: Actuators,
    instance_id: u64,
) -> Result<KortexHal, String> {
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

/// The counters of the stop line (tests and tools parse it).
pub(crate) fn summary(s: &LoopStats) -> String {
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

/// The start line: backend, robot, timing, watchdog, instance.
pub(crate) fn start_line(
    cli: &Cli,
    robot: &RobotName,
    n: usize,
    id: HalIdentity,
    owned_after: Duration,
) -> String {
    let timing = match cli.common.timing {
        TimingMode::Lockstep => format!("lockstep (answer timeout {} ms)", cli.lockstep_timeout),
        TimingMode::Realtime => format!(
            "realtime ({} us period, command window {})",
            cli.period_us, cli.command_window
        ),
    };
    format!(
        "hal: backend {} for robot {robot}, {n} joints, timing {timing}, watchdog {} periods, device timeout {} ms, instance {:#018x}, arm owned after {:.1} ms",
        id.backend.as_str(),
        cli.watchdog,
        cli.device_timeout,
        id.instance_id,
        owned_after.as_secs_f64() * 1e3,
    )
}

/// The kortex link's counters at stop.
pub(crate) fn kortex_link_line(k: &KortexHal) -> String {
    let l = k.link_stats();
    format!(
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
    )
}
