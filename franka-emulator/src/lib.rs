//! An emulated Franka arm: the robot side of Franka's research interface
//! (protocol 5 or 10, [`hal_franka::protocol`]) on real sockets, with
//! Pliant's plant behind it. What Franka's own libfranka is tested
//! against, and what the `franka` HAL backend drives without a robot.
//!
//! What it does, as the protocol facts say a robot does:
//! - TCP [`hal_franka::COMMAND_PORT`] (or any port for tests): `Connect`
//!   with the version checked (a client of another version is answered
//!   "incompatible" with the emulator's own number, as a robot does), the
//!   setters (collision thresholds and load are kept; every other setter is
//!   acknowledged), `Move` for torque control (the external controller;
//!   other controllers are refused as "not possible"), `StopMove`,
//!   `AutomaticErrorRecovery`, and protocol 10's `GetRobotModel` (a URDF
//!   written from the package's joints).
//! - UDP at 1 kHz from its own clock: a `RobotState` to the client's port
//!   each millisecond (`message_id` the robot's clock in ms); a
//!   `RobotCommand` answering the last state counts as in time when it is
//!   there at the next tick.
//! - The arm: during a torque motion the plant gets τ_J,d + g(q) + τ_f(θ̇)
//!   as motor current (τ / k_t): the robot's own gravity compensation (the
//!   package's model) and friction compensation (the plant's own slip
//!   friction, faded in over its stick band: the arm's kinetic friction
//!   cancelled, its stiction left). Idle or after a reflex the brakes hold
//!   it.
//! - Reflexes: [`EmulatorConfig::max_missed`] states in a row without a
//!   command stop the motion with `communication_constraints_violation`
//!   (Franka does not publish its own rule: this one is the emulator's); a
//!   measured torque beyond the upper collision threshold with
//!   `joint_reflex`. The motion's `Move` is answered "aborted by reflex";
//!   `AutomaticErrorRecovery` clears it.

mod arm;
pub mod hand;
mod tcp;
mod tick;
mod urdf;

use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;

use hal_franka::protocol::services::{CollisionBehavior, Load};
use hal_franka::protocol::state::ERRORS;
use hal_franka::protocol::{JOINTS, Version};
use model::Model;
use sim_plant::{Plant, PlantParams};

pub use urdf::robot_model_urdf;

/// Default for [`EmulatorConfig::max_missed`]: 20 periods (20 ms at 1 kHz).
pub const DEFAULT_MAX_MISSED: u32 = 20;

/// What to emulate.
#[derive(Debug, Clone)]
pub struct EmulatorConfig {
    /// Address to bind (loopback: every 127.0.0.X is one, so emulators run
    /// side by side on distinct addresses at libfranka's fixed port).
    pub address: IpAddr,
    /// TCP port: [`hal_franka::COMMAND_PORT`] for libfranka, 0 for any.
    pub tcp_port: u16,
    /// The protocol version served.
    pub protocol: Version,
    /// The arm's model (7 joints driven): the plant's.
    pub model: Model,
    /// The robot's own model, with which it compensates gravity: the arm
    /// as its controller knows it, without a payload (the package's model
    /// without `[robot.payload]`); `SetLoad` adds the load at `flange`.
    pub robot_model: Model,
    /// The frame `SetLoad`'s load is given in (Franka's F, the package's
    /// `robot.flange`); `None`: a load with a mass is refused.
    pub flange: Option<String>,
    /// The plant's parameters.
    pub params: PlantParams,
    /// Start pose, link side, rad.
    pub q0: Vec<f64>,
    /// Unanswered states in a row that stop a motion with
    /// `communication_constraints_violation`, ≥ 1.
    pub max_missed: u32,
    /// Where the arm's physics come from.
    pub physics: PhysicsSource,
    /// The Franka Hand's TCP port ([`hal_franka::GRIPPER_PORT`] for
    /// libfranka, 0 for any); `None`: no hand.
    pub gripper_port: Option<u16>,
    /// The width of an object between the fingers, m (`None`: nothing to
    /// grasp).
    pub object_width: Option<f64>,
    /// Commands kept in [`Emulator::log`] (preallocated; later ones are
    /// not kept). 0: none.
    pub log_capacity: usize,
}

/// One command the robot took, as the arm got it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Applied {
    /// The state it answered.
    pub message_id: u64,
    /// The joint torque the arm was given, τ_J,d + g(q), Nm (zero for a
    /// command that ended the motion).
    pub tau: [f64; JOINTS],
    /// The command ended the motion: the robot holds the arm.
    pub finished: bool,
}

/// The emulated arm's physics.
#[derive(Debug, Clone)]
pub enum PhysicsSource {
    /// A plant of its own, in this process.
    Embedded,
    /// The running `sim-plant` of `robot` in the system of `iceoryx2`
    /// (its prefix must match the plant's), waited for up to `startup`:
    /// the plant a `sim` HAL drives, so that the two swap.
    PlantBridge {
        /// The robot namespace of the plant.
        robot: wire::service::Namespace,
        /// That system's iceoryx2 configuration.
        iceoryx2: Box<wire::iceoryx2::config::Config>,
        /// How long to wait for the plant's first readings.
        startup: std::time::Duration,
    },
}

impl EmulatorConfig {
    /// The built-in Panda package on loopback, any TCP port, protocol
    /// `v`, at its home pose; the default reflex rule; a log of 100 000
    /// commands.
    pub fn panda_loopback(v: Version) -> Result<Self, EmulatorError> {
        let pkg = robots::Package::builtin("panda")
            .ok_or_else(|| EmulatorError::Plant("no built-in panda package".into()))?;
        let model = Model::from_package(&pkg).map_err(|e| EmulatorError::Plant(e.to_string()))?;
        let params =
            PlantParams::for_package(&pkg).map_err(|e| EmulatorError::Plant(e.to_string()))?;
        Ok(Self {
            address: IpAddr::V4(Ipv4Addr::LOCALHOST),
            tcp_port: 0,
            protocol: v,
            robot_model: model.clone(),
            flange: pkg.robot.flange.clone(),
            model,
            params,
            q0: pkg.robot.home.clone(),
            max_missed: DEFAULT_MAX_MISSED,
            physics: PhysicsSource::Embedded,
            gripper_port: Some(0),
            object_width: None,
            log_capacity: 100_000,
        })
    }
}

/// Why the emulator could not start.
#[derive(Debug, thiserror::Error)]
pub enum EmulatorError {
    /// The model is not a 7-joint arm (the protocol's arrays are 7 long).
    #[error("the Franka protocol carries 7 joints; the model has {0}")]
    JointCount(usize),
    /// [`EmulatorConfig::max_missed`] out of range.
    #[error("max_missed = {0}: accepted >= 1")]
    MaxMissed(u32),
    /// The plant could not be built.
    #[error("franka-emulator: plant: {0}")]
    Plant(String),
    /// A socket could not be bound.
    #[error("franka-emulator: cannot bind {what} {addr}: {source}")]
    Bind {
        /// TCP or UDP.
        what: &'static str,
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
}

/// Counters since start.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EmulatorStats {
    /// States sent.
    pub states_sent: u64,
    /// Commands that answered the latest state in time.
    pub commands_in_time: u64,
    /// Commands that came after a newer state was out (ignored).
    pub commands_late: u64,
    /// Datagrams that were no command of the served version.
    pub commands_malformed: u64,
    /// States of a running motion that no command answered in time.
    pub states_missed: u64,
    /// Torque motions started.
    pub motions: u64,
    /// Motions ended by a reflex.
    pub reflexes: u64,
    /// Successful recoveries.
    pub recoveries: u64,
    /// Clients connected (version accepted).
    pub connects: u64,
    /// Clients refused for their version.
    pub refused_versions: u64,
    /// Lowest success rate reported during a motion (1 before any).
    pub min_success_rate: f64,
    /// Bridge: periods the running `sim-plant`'s currents port was held by
    /// another process (a HAL not yet gone in a swap).
    pub plant_port_busy: u64,
    /// Bridge: periods whose readings came later than the link's wait.
    pub plant_late: u64,
}

/// The motion the robot runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Motion {
    /// Brakes on (idle).
    Idle,
    /// A torque motion: the `Move`'s command id and the state's generator
    /// mode.
    Running {
        command_id: u32,
        state_mgm: u8,
        /// A command of this motion has come (the first states of a
        /// motion go out before the client knows it runs).
        answered: bool,
    },
    /// Stopped by a reflex; recovery clears it.
    Reflex,
}

/// The connected client.
pub(crate) struct Client {
    /// Where states go: the client's address, its `Connect` UDP port.
    pub(crate) udp: SocketAddr,
    /// The TCP stream, for the answers the tick thread sends (a motion's
    /// end).
    pub(crate) writer: TcpStream,
}

/// What the TCP and tick threads share (locked once per tick, briefly).
pub(crate) struct Shared {
    pub(crate) client: Option<Client>,
    pub(crate) motion: Motion,
    pub(crate) errors: [bool; ERRORS],
    pub(crate) reflex_reason: [bool; ERRORS],
    pub(crate) collision: CollisionBehavior,
    pub(crate) load: Load,
    /// The robot model with the last `SetLoad`'s load, for the clock
    /// thread to take.
    pub(crate) loaded_model: Option<Box<(Model, model::Data)>>,
    pub(crate) stats: EmulatorStats,
    /// True link position, rad (for tests and the summary).
    pub(crate) true_q: [f64; JOINTS],
    /// The clock thread runs at SCHED_FIFO.
    pub(crate) realtime: bool,
    /// The commands taken (bounded by its capacity).
    pub(crate) log: Vec<Applied>,
}

pub(crate) fn lock(s: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    // A panicking thread must not take the emulator down with it.
    s.lock().unwrap_or_else(|e| e.into_inner())
}

/// A running emulator; stops when dropped.
pub struct Emulator {
    tcp_addr: SocketAddr,
    hand: Option<hand::HandServer>,
    protocol: Version,
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl Emulator {
    /// Builds the plant, binds TCP and UDP, starts the 1 kHz clock.
    pub fn start(config: EmulatorConfig) -> Result<Self, EmulatorError> {
        if config.model.nq() != JOINTS {
            return Err(EmulatorError::JointCount(config.model.nq()));
        }
        if config.max_missed == 0 {
            return Err(EmulatorError::MaxMissed(0));
        }
        let robot = tcp::RobotModel {
            urdf: robot_model_urdf(&config.model, &config.params),
            base: config.robot_model.clone(),
            flange: config.flange.clone(),
        };
        let tcp_addr = SocketAddr::new(config.address, config.tcp_port);
        let listener = TcpListener::bind(tcp_addr).map_err(|source| EmulatorError::Bind {
            what: "TCP",
            addr: tcp_addr,
            source,
        })?;
        let tcp_addr = listener.local_addr().unwrap_or(tcp_addr);
        let udp_addr = SocketAddr::new(config.address, 0);
        let udp = UdpSocket::bind(udp_addr).map_err(|source| EmulatorError::Bind {
            what: "UDP",
            addr: udp_addr,
            source,
        })?;
        let shared = Arc::new(Mutex::new(Shared {
            client: None,
            motion: Motion::Idle,
            errors: [false; ERRORS],
            reflex_reason: [false; ERRORS],
            collision: tcp::default_collision(),
            load: Load {
                mass: 0.0,
                com: [0.0; 3],
                inertia: [0.0; 9],
            },
            loaded_model: None,
            stats: EmulatorStats {
                min_success_rate: 1.0,
                ..EmulatorStats::default()
            },
            true_q: [0.0; JOINTS],
            realtime: false,
            log: Vec::with_capacity(config.log_capacity),
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let v = config.protocol;
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let tick = {
            let (shared, stop) = (Arc::clone(&shared), Arc::clone(&stop));
            let config = config.clone();
            std::thread::Builder::new()
                .name("franka-emulator-tick".into())
                .spawn(move || {
                    // Before the start is reported: `Emulator::realtime`
                    // reads it.
                    lock(&shared).realtime = tick::realtime();
                    let arm = match build_arm(&config) {
                        Ok(a) => a,
                        Err(e) => {
                            let _ = ready_tx.send(Err(e));
                            return;
                        }
                    };
                    arm.q(&mut lock(&shared).true_q);
                    let _ = ready_tx.send(Ok(()));
                    let model = config.robot_model.clone();
                    tick::Tick::new(v, arm, model, &config.params, udp, config.max_missed)
                        .run(&shared, &stop);
                })
                .map_err(|e| EmulatorError::Plant(format!("thread: {e}")))?
        };
        let ready = ready_rx
            .recv()
            .unwrap_or_else(|_| Err(EmulatorError::Plant("the clock thread ended".into())));
        if let Err(e) = ready {
            let _ = tick.join();
            return Err(e);
        }
        let tcp = {
            let (shared, stop) = (Arc::clone(&shared), Arc::clone(&stop));
            std::thread::Builder::new()
                .name("franka-emulator-tcp".into())
                .spawn(move || tcp::serve(listener, v, &robot, &shared, &stop))
                .map_err(|e| EmulatorError::Plant(format!("thread: {e}")))?
        };
        let hand = match config.gripper_port {
            Some(port) => {
                let addr = SocketAddr::new(config.address, port);
                Some(
                    hand::HandServer::start(addr, config.object_width).map_err(|source| {
                        EmulatorError::Bind {
                            what: "gripper TCP",
                            addr,
                            source,
                        }
                    })?,
                )
            }
            None => None,
        };
        Ok(Self {
            tcp_addr,
            hand,
            protocol: v,
            shared,
            stop,
            threads: vec![tick, tcp],
        })
    }

    /// The bound TCP address.
    pub fn tcp_addr(&self) -> SocketAddr {
        self.tcp_addr
    }

    /// The hand's bound TCP address, if it has one.
    pub fn gripper_addr(&self) -> Option<SocketAddr> {
        self.hand.as_ref().map(hand::HandServer::addr)
    }

    /// The protocol version served.
    pub fn protocol(&self) -> Version {
        self.protocol
    }

    /// The load of the last `SetLoad` (none before one).
    pub fn load(&self) -> Load {
        lock(&self.shared).load
    }

    /// Counters so far.
    pub fn stats(&self) -> EmulatorStats {
        lock(&self.shared).stats
    }

    /// The commands taken so far (up to [`EmulatorConfig::log_capacity`]).
    pub fn log(&self) -> Vec<Applied> {
        lock(&self.shared).log.clone()
    }

    /// Whether a torque motion runs.
    pub fn running(&self) -> bool {
        matches!(lock(&self.shared).motion, Motion::Running { .. })
    }

    /// Whether a client is connected.
    pub fn connected(&self) -> bool {
        lock(&self.shared).client.is_some()
    }

    /// The arm's true link position, rad.
    pub fn true_q(&self) -> [f64; JOINTS] {
        lock(&self.shared).true_q
    }

    /// Whether the 1 kHz clock thread runs at SCHED_FIFO (permitted to the
    /// process); without it a loaded machine delays states.
    pub fn realtime(&self) -> bool {
        lock(&self.shared).realtime
    }

    /// Whether a reflex holds the arm.
    pub fn in_reflex(&self) -> bool {
        lock(&self.shared).motion == Motion::Reflex
    }

    /// Stops the threads and closes the sockets.
    pub fn stop(mut self) {
        self.shut();
    }

    fn shut(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        self.hand = None;
    }
}

/// The arm's physics (on the thread that runs it: iceoryx2's ports stay
/// on the thread that made them).
fn build_arm(config: &EmulatorConfig) -> Result<arm::Arm, EmulatorError> {
    Ok(match &config.physics {
        PhysicsSource::Embedded => {
            let mut plant = Plant::new(config.model.clone(), config.params.clone())
                .map_err(|e| EmulatorError::Plant(e.to_string()))?;
            plant
                .reset_at_rest(&config.q0)
                .map_err(|e| EmulatorError::Plant(format!("q0: {e}")))?;
            plant.engage_brakes();
            arm::Arm::Embedded(Box::new(plant))
        }
        PhysicsSource::PlantBridge {
            robot,
            iceoryx2,
            startup,
        } => {
            let link =
                hal::plant_link::PlantLink::connect("franka-emulator", robot, iceoryx2, *startup)
                    .map_err(|e| EmulatorError::Plant(e.to_string()))?;
            if link.last().n_joints() != JOINTS {
                return Err(EmulatorError::JointCount(link.last().n_joints()));
            }
            let mut stiffness = [0.0; JOINTS];
            for (k, j) in stiffness.iter_mut().zip(&config.params.joint) {
                *k = j.stiffness;
            }
            arm::Arm::Bridge {
                link: Box::new(link),
                stiffness,
            }
        }
    })
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.shut();
    }
}

/// Loopback, libfranka's port: what `pliant franka-emulator` binds by
/// default.
pub const DEFAULT_ADDRESS: IpAddr = IpAddr::V4(Ipv4Addr::LOCALHOST);
