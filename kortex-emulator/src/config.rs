//! What to emulate: the physics source, the injected faults, the sockets.

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::time::Duration;

use model::Model;
use sim_plant::PlantParams;
use wire::iceoryx2::config::Config as Iceoryx2Config;
use wire::service::Namespace;

/// Longest wait of a bridged refresh for the plant's answer (readings with
/// a higher seq than the ones the currents answer), s: three 1 kHz periods.
pub const PLANT_REPLY_WAIT: Duration = hal::plant_link::PLANT_REPLY_WAIT;

/// Which replies to spoil, by refresh count (1-based); `None`: never.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Faults {
    /// Send no reply to every k-th refresh.
    pub drop_every: Option<u64>,
    /// Hold back the reply to every k-th refresh and send it just before
    /// the next reply (a late reply).
    pub late_every: Option<u64>,
    /// Send only the first half of the reply to every k-th refresh.
    pub corrupt_every: Option<u64>,
    /// Answer no refresh after this many (the device goes silent).
    pub stop_after: Option<u64>,
}

/// The running `sim-plant` a bridged emulator fronts.
#[derive(Debug, Clone)]
pub struct PlantBridge {
    /// Robot namespace of the plant (`pliant/<robot>/plant/readings`).
    pub robot: Namespace,
    /// iceoryx2 config of that system (its prefix must match the plant's);
    /// build it as `system::TargetArgs::iceoryx2` does.
    pub iceoryx2: Iceoryx2Config,
    /// How long [`Emulator::start`](super::Emulator::start) waits for the plant's first readings, s.
    pub startup_timeout: Duration,
}

impl PlantBridge {
    /// The plant of `robot` in the system of `iceoryx2`, waiting up to 5 s
    /// for its first readings.
    pub fn new(robot: Namespace, iceoryx2: Iceoryx2Config) -> Self {
        Self {
            robot,
            iceoryx2,
            startup_timeout: Duration::from_secs(5),
        }
    }
}

/// Where the emulated arm's physics come from.
#[derive(Debug, Clone, Default)]
pub enum PhysicsSource {
    /// A [`Plant`](sim_plant::Plant) inside the emulator, built from
    /// [`EmulatorConfig::model`], [`EmulatorConfig::params`] and
    /// [`EmulatorConfig::q0`]; one period per refresh.
    #[default]
    Embedded,
    /// The running `sim-plant` process of a robot namespace. The joint
    /// count comes from its readings; [`EmulatorConfig::params`] gives the
    /// torque constants only (torque mode: current = `torque_joint` / k_t);
    /// `model` and `q0` are not used (the plant has its own). Boxed: the
    /// iceoryx2 config is large.
    PlantBridge(Box<PlantBridge>),
}

impl std::fmt::Display for PhysicsSource {
    /// What the emulator serves, as a phrase for its start-up line.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Embedded => f.write_str("embedded sim-plant physics, one period per refresh"),
            Self::PlantBridge(b) => write!(
                f,
                "bridge to the running sim-plant of robot '{}' over iceoryx2",
                b.robot
            ),
        }
    }
}

impl PhysicsSource {
    /// [`PhysicsSource::PlantBridge`] to the plant of `robot` in the system
    /// of `iceoryx2` ([`PlantBridge::new`]).
    pub fn bridge(robot: Namespace, iceoryx2: Iceoryx2Config) -> Self {
        Self::PlantBridge(Box::new(PlantBridge::new(robot, iceoryx2)))
    }
}

/// How to build and expose the emulated arm.
#[derive(Debug, Clone)]
pub struct EmulatorConfig {
    /// Address to bind (loopback by default).
    pub address: IpAddr,
    /// TCP port (0: any free port).
    pub tcp_port: u16,
    /// UDP port (0: any free port).
    pub udp_port: u16,
    /// Where the physics come from (default: embedded).
    pub physics: PhysicsSource,
    /// The arm's model (embedded physics).
    pub model: Model,
    /// The plant's parameters (embedded physics; for the bridge only the
    /// per-joint torque constants, which must match the plant's joint count).
    pub params: PlantParams,
    /// Start pose, rad (at rest, springs carrying gravity; embedded physics).
    pub q0: Vec<f64>,
    /// Injected faults.
    pub faults: Faults,
    /// Following-error safety threshold, degrees.
    pub following_error_limit_deg: f32,
    /// Most refreshes kept for [`Emulator::log`](super::Emulator::log) (oldest dropped beyond;
    /// 0: no log). The log's entries are reused once it is full.
    pub log_capacity: usize,
}

/// Default of [`EmulatorConfig::log_capacity`].
pub const LOG_CAPACITY: usize = 200_000;

impl EmulatorConfig {
    /// The Gen3 at its package's home pose on 127.0.0.1 with ephemeral ports, embedded
    /// physics, no faults, 10° following-error limit.
    pub fn gen3_loopback() -> Self {
        Self {
            address: IpAddr::V4(Ipv4Addr::LOCALHOST),
            tcp_port: 0,
            udp_port: 0,
            physics: PhysicsSource::Embedded,
            model: Model::gen3(),
            params: PlantParams::gen3(),
            q0: robots::Package::gen3().robot.home,
            faults: Faults::default(),
            following_error_limit_deg: 10.0,
            log_capacity: LOG_CAPACITY,
        }
    }
}

/// Why the emulator did not start.
#[derive(Debug, thiserror::Error)]
pub enum EmulatorError {
    /// A socket could not be bound.
    #[error("kortex-emulator: cannot bind {what} {addr}: {source}")]
    Bind {
        /// "TCP" or "UDP".
        what: &'static str,
        /// The address.
        addr: SocketAddr,
        /// The OS error.
        source: std::io::Error,
    },
    /// The plant refused its model, parameters or start pose.
    #[error("kortex-emulator: plant: {0}")]
    Plant(String),
    /// Bridge: no readings arrived from the plant in time.
    #[error(
        "kortex-emulator: no sim-plant publishes readings for robot '{robot}' (service {service:?}, none within {waited:?}); start `sim-plant --robot {robot}` with the same iceoryx2 prefix first"
    )]
    NoPlant {
        /// The robot namespace.
        robot: String,
        /// The readings service name.
        service: String,
        /// How long it waited.
        waited: Duration,
    },
    /// Bridge: the iceoryx2 node or a port could not be opened.
    #[error("kortex-emulator: iceoryx2: {0}")]
    Ipc(String),
    /// Bridge: the torque constants do not cover the plant's joints.
    #[error(
        "kortex-emulator: plant parameters have {params} joints (torque constants), the plant of robot '{robot}' has {readings}: accepted only equal counts"
    )]
    JointCount {
        /// The robot namespace.
        robot: String,
        /// Joints in the parameters.
        params: usize,
        /// Joints in the plant's readings.
        readings: usize,
    },
}
