//! What the `kortex` backend is told (where the robot is, the effort mode,
//! the timeouts), why its start-up fails, and the cyclic link's counters.

use core::time::Duration;
use std::net::{IpAddr, Ipv4Addr};

use crate::client::{ClientError, SessionSettings};
use crate::messages::ControlMode;

/// Kortex TCP port (sessions, configuration).
pub const DEFAULT_TCP_PORT: u16 = 10_000;
/// Kortex UDP port (the 1 kHz `BaseCyclic` refresh).
pub const DEFAULT_UDP_PORT: u16 = 10_001;
/// The Gen3's factory address.
pub const DEFAULT_ADDRESS: IpAddr = IpAddr::V4(Ipv4Addr::new(192, 168, 1, 10));

/// The actuator loop the backend drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EffortMode {
    /// `CURRENT`: the actuator tracks `current_motor` (A) = tau / k_t.
    Current,
    /// `TORQUE`: the actuator closes its own joint-torque loop on
    /// `torque_joint` (Nm).
    Torque,
}

impl EffortMode {
    pub(super) fn control_mode(self) -> ControlMode {
        match self {
            Self::Current => ControlMode::Current,
            Self::Torque => ControlMode::Torque,
        }
    }
}

/// Where and how to reach the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct KortexConfig {
    /// The robot's address (default 192.168.1.10).
    pub address: IpAddr,
    /// TCP port, default 10000.
    pub tcp_port: u16,
    /// UDP port, default 10001.
    pub udp_port: u16,
    /// Credentials and robot-side timeouts of both sessions.
    pub session: SessionSettings,
    /// Current (default) or torque mode.
    pub effort_mode: EffortMode,
    /// Bound on each configuration call and the TCP connect, s.
    pub call_timeout: Duration,
    /// A refresh not answered within this long is counted as dropped and
    /// the previous command is sent again, s (default 5 ms).
    pub reply_timeout: Duration,
    /// No valid reply for this long → device lost, s (default 100 ms).
    pub device_timeout: Duration,
}

impl KortexConfig {
    /// Defaults for the robot at `address`: ports 10000/10001, current
    /// mode, 1 s calls, 5 ms reply timeout, 100 ms device timeout.
    pub fn new(address: IpAddr) -> Self {
        Self {
            address,
            tcp_port: DEFAULT_TCP_PORT,
            udp_port: DEFAULT_UDP_PORT,
            session: SessionSettings::default(),
            effort_mode: EffortMode::Current,
            call_timeout: Duration::from_secs(1),
            reply_timeout: Duration::from_millis(5),
            device_timeout: Duration::from_millis(100),
        }
    }
}

/// Why the backend could not start (nothing is left configured: the
/// start-up undoes what it did, best effort).
#[derive(Debug, thiserror::Error)]
pub enum KortexStartError {
    /// A start-up step failed.
    #[error("kortex start-up: {step}: {source}")]
    Step {
        /// The step.
        step: &'static str,
        /// Why.
        source: ClientError,
    },
    /// The robot has another actuator count than configured.
    #[error(
        "kortex start-up: the robot reports {got} actuators, the HAL is configured for {expected}"
    )]
    ActuatorCount {
        /// Configured joints.
        expected: usize,
        /// Reported by `GetActuatorCount` or in the feedback.
        got: usize,
    },
    /// `reply_timeout` must be > 0 and below `device_timeout`.
    #[error(
        "kortex: reply_timeout = {reply_ms} ms must be > 0 and < device_timeout = {device_ms} ms"
    )]
    Timeouts {
        /// reply_timeout, ms.
        reply_ms: f64,
        /// device_timeout, ms.
        device_ms: f64,
    },
}

/// Counters of the cyclic link since start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Refresh datagrams sent (re-sends included).
    pub refreshes_sent: u64,
    /// Valid feedback replies accepted.
    pub replies: u64,
    /// Refreshes not answered in time; each was followed by another
    /// refresh carrying the previous command.
    pub replies_dropped: u64,
    /// Replies to an older frame (arrived after the next refresh left).
    pub replies_late: u64,
    /// Datagrams that did not decode, or decoded to an invalid feedback.
    pub malformed: u64,
    /// Error frames or frames of another kind/method.
    pub unexpected: u64,
    /// Feedback with a fault bank set or the arm in fault.
    pub faulted_replies: u64,
    /// `Session.KeepAlive` requests sent on TCP while servoing.
    pub keep_alives_sent: u64,
    /// Their responses taken.
    pub keep_alive_replies: u64,
}
