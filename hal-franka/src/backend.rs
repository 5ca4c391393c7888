//! The `franka` backend: a [`Hal`] driving a Franka arm (Panda or FR3, or
//! `pliant franka-emulator`) in torque control over Franka's research
//! interface.
//!
//! Open ([`FrankaHal::open`]): a UDP socket for the states, then the TCP
//! command connection with the version checked ([`Services::connect`]), the
//! collision thresholds and the load set, and one state read. The arm is
//! not driven until the first command.
//!
//! The robot owns the clock: it sends a state every millisecond and takes
//! the command that answers it (the same `message_id`) if it comes within
//! the period. [`Hal::read_sensors`] takes the newest state queued (an
//! older one is counted skipped) or waits for one; the command answers it.
//!
//! The torque mapping. The robot adds its own gravity and friction
//! compensation to every torque it is sent; Pliant's τ_c is the whole joint
//! torque (the laws add g(q) themselves). So the backend sends
//! τ_J,d = τ_c − g(q), g of the robot package's model at the state's
//! link-side `q`, and leaves friction alone: the robot's compensation takes
//! most of it, and the law's friction observer (model-free) takes what is
//! left, as it does on any arm. Sensors: `q_s` ← θ (motor-side position),
//! `qd_s` ← θ̇, `tau_s` ← τ_J (the joint torque sensors).
//!
//! The first command starts a torque motion (`Move`, external controller);
//! the safe state ends it with the command's "finished" flag, and the robot
//! holds the arm itself ([`Sensors::BRAKES_ENGAGED`] while it does); a
//! hold in the safe state sends nothing. The next command starts a motion
//! again. A reflex (a late command, a limit, a collision) shows in the
//! states as the robot's reflex mode: the sample is flagged
//! [`Sensors::DEVICE_FAULT`] and the next write, hold or safe state returns
//! [`DeviceError::Fault`] naming the robot's errors. Stop: `StopMove` if a
//! motion runs, then the connection closes.
//!
//! Allocation: none per period (the state, the command and their buffers
//! are made at open; g(q) runs on preallocated data). The TCP calls at a
//! motion's start and end reuse the connection's buffer; error paths
//! format.

use core::time::Duration;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, UdpSocket};
use std::time::Instant;

use hal::actuator::Actuators;
use hal::gravity::Gravity;
use hal::{DeviceError, Hal, HalIdentity, ValidCommand};
use wire::{BackendKind, Sensors, monotonic_ns};

use crate::client::{FrankaError, Services};
use crate::protocol::command::{MAX_COMMAND_LEN, RobotCommand};
use crate::protocol::services::{CollisionBehavior, Load};
use crate::protocol::state::{self, MAX_STATE_LEN, RobotState, robot_mode};
use crate::protocol::{COMMAND_PORT, JOINTS, Version};

/// FCI's default robot address (the arm's control unit).
pub const DEFAULT_ADDRESS: IpAddr = IpAddr::V4(Ipv4Addr::new(172, 16, 0, 2));

/// The robot's state period: its `message_id` counts these.
const ROBOT_PERIOD_NS: u64 = 1_000_000;

/// How the backend reaches and sets up the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct FrankaConfig {
    /// The robot's address.
    pub address: IpAddr,
    /// The command port (Franka: 1337).
    pub port: u16,
    /// The protocol version to speak; `None`: the robot's own, if this
    /// backend speaks it (5 or 10).
    pub version: Option<Version>,
    /// The robot's collision thresholds.
    pub collision: CollisionBehavior,
    /// The payload the robot's own model adds (flange frame).
    pub load: Load,
    /// Silence of the state stream after which the robot counts as lost.
    pub device_timeout: Duration,
    /// Bound on each TCP call.
    pub tcp_timeout: Duration,
    /// Clear a reflex found at start (`AutomaticErrorRecovery`, logged);
    /// otherwise start fails naming it.
    pub recover: bool,
}

impl FrankaConfig {
    /// Defaults for `address`, with the collision thresholds from the
    /// arm's torque limits (`actuators`): the robot's reflex at the limit
    /// (upper), contact reported at half of it (lower); forces 100 N / 30
    /// Nm and half. No load.
    pub fn new(address: IpAddr, actuators: &Actuators) -> Self {
        let mut upper = [0.0; JOINTS];
        for (j, u) in upper.iter_mut().enumerate().take(actuators.n_joints()) {
            *u = actuators.torque_limit(j);
        }
        let lower = upper.map(|u| 0.5 * u);
        let upper_force = [100.0, 100.0, 100.0, 30.0, 30.0, 30.0];
        Self {
            address,
            port: COMMAND_PORT,
            version: None,
            collision: CollisionBehavior::uniform(
                lower,
                upper,
                upper_force.map(|f| 0.5 * f),
                upper_force,
            ),
            load: Load {
                mass: 0.0,
                com: [0.0; 3],
                inertia: [0.0; 9],
            },
            device_timeout: Duration::from_millis(100),
            tcp_timeout: Duration::from_secs(5),
            recover: false,
        }
    }
}

/// Counters of the state/command exchange.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LinkStats {
    /// States taken.
    pub states: u64,
    /// States the robot sent that were never taken (a newer one was
    /// queued, or the message ids jumped).
    pub states_skipped: u64,
    /// Commands sent.
    pub commands: u64,
    /// Holds of a state already answered (nothing sent: a second answer
    /// would only be late).
    pub repeats: u64,
    /// Datagrams that were no state of this version.
    pub malformed: u64,
    /// Torque motions started.
    pub motions: u64,
    /// The robot's last `control_command_success_rate` in a motion.
    pub success_rate: f64,
    /// The lowest seen after a motion's first 100 commands.
    pub min_success_rate: f64,
}

/// Why open failed.
#[derive(Debug, thiserror::Error)]
pub enum FrankaStartError {
    /// The arm is no 7-joint Franka arm.
    #[error(
        "the franka backend drives {JOINTS} joints; the robot package has {0} (use --robot panda, or a package of a Franka arm)"
    )]
    Joints(usize),
    /// No g(q) was handed over.
    #[error(
        "the franka backend needs the arm's g(q) (the robot subtracts nothing itself): the hal process hands it from the robot package"
    )]
    NoGravity,
    /// The package carries a payload the backend cannot tell the robot
    /// of (the robot would not carry what the law's g(q) includes).
    #[error("{0}")]
    Payload(String),
    /// A step of the set-up failed.
    #[error("{step}: {source}")]
    Step {
        /// The step.
        step: &'static str,
        /// Why.
        source: FrankaError,
    },
    /// A socket call failed.
    #[error("{what}: {source}")]
    Io {
        /// The call.
        what: &'static str,
        /// Why.
        source: std::io::Error,
    },
    /// No state came.
    #[error("no robot state within {0} ms of connecting")]
    NoState(u64),
    /// The robot is in a reflex.
    #[error(
        "the robot is in a reflex ({0}): clear it (Desk, or `hal --franka-recover` for libfranka's automatic error recovery)"
    )]
    InReflex(String),
}

/// The Franka [`Hal`]; see the module docs.
pub struct FrankaHal {
    identity: HalIdentity,
    actuators: Actuators,
    config: FrankaConfig,
    v: Version,
    services: Services,
    udp: UdpSocket,
    /// Where the states come from (the commands go there).
    robot_udp: Option<SocketAddr>,
    rx: [u8; MAX_STATE_LEN + 64],
    tx: [u8; MAX_COMMAND_LEN],
    state: RobotState,
    scratch: RobotState,
    gravity: Box<dyn Gravity>,
    /// g(q) at the latest state, Nm.
    g: [f64; JOINTS],
    command: RobotCommand,
    /// The last τ_c commanded, Nm (a hold sends it again).
    tau_c: [f64; JOINTS],
    /// A torque motion runs (started by this backend).
    running: bool,
    /// The running motion's states have shown the robot's move mode.
    seen_move: bool,
    /// The robot reported a fault: what it named.
    fault: Option<String>,
    stopped: bool,
    /// The `message_id` of the latest state (0 before the first).
    device_seq: u64,
    /// The `message_id` the last command answered.
    answered: u64,
    last_state_at: Instant,
    link: LinkStats,
}

impl core::fmt::Debug for FrankaHal {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FrankaHal")
            .field("identity", &self.identity)
            .field("version", &self.v)
            .field("running", &self.running)
            .field("fault", &self.fault)
            .field("link", &self.link)
            .finish_non_exhaustive()
    }
}

fn step(step: &'static str) -> impl FnOnce(FrankaError) -> FrankaStartError {
    move |source| FrankaStartError::Step { step, source }
}

fn link(e: FrankaError) -> DeviceError {
    DeviceError::Link(Box::new(e))
}

impl FrankaHal {
    /// Connects and sets the robot up (see the module docs); drives
    /// nothing.
    pub fn open(
        config: FrankaConfig,
        actuators: Actuators,
        instance_id: u64,
        gravity: Box<dyn Gravity>,
    ) -> Result<Self, FrankaStartError> {
        if actuators.n_joints() != JOINTS {
            return Err(FrankaStartError::Joints(actuators.n_joints()));
        }
        let io = |what| move |source| FrankaStartError::Io { what, source };
        let bind = match config.address {
            IpAddr::V4(_) => IpAddr::V4(Ipv4Addr::UNSPECIFIED),
            IpAddr::V6(_) => IpAddr::V6(std::net::Ipv6Addr::UNSPECIFIED),
        };
        let udp = UdpSocket::bind(SocketAddr::new(bind, 0)).map_err(io("UDP bind"))?;
        udp.set_nonblocking(true).map_err(io("UDP non-blocking"))?;
        let udp_port = udp.local_addr().map_err(io("UDP address"))?.port();
        let mut services = Services::connect(
            SocketAddr::new(config.address, config.port),
            config.version,
            udp_port,
            config.tcp_timeout,
        )
        .map_err(step("Connect"))?;
        services
            .set_collision_behavior(&config.collision)
            .map_err(step("SetCollisionBehavior"))?;
        services.set_load(&config.load).map_err(step("SetLoad"))?;
        let v = services.version();
        let mut h = Self {
            identity: HalIdentity {
                instance_id,
                backend: BackendKind::Real,
            },
            actuators,
            v,
            services,
            udp,
            robot_udp: None,
            rx: [0; MAX_STATE_LEN + 64],
            tx: [0; MAX_COMMAND_LEN],
            state: RobotState::default(),
            scratch: RobotState::default(),
            gravity,
            g: [0.0; JOINTS],
            command: RobotCommand::default(),
            tau_c: [0.0; JOINTS],
            running: false,
            seen_move: false,
            fault: None,
            stopped: false,
            device_seq: 0,
            answered: 0,
            last_state_at: Instant::now(),
            link: LinkStats {
                min_success_rate: 1.0,
                ..LinkStats::default()
            },
            config,
        };
        let wait = h.config.device_timeout.max(Duration::from_millis(100));
        let give_up = Instant::now() + wait;
        while !h.take_states() {
            if Instant::now() >= give_up {
                return Err(FrankaStartError::NoState(wait.as_millis() as u64));
            }
            h.poll(give_up - Instant::now());
        }
        Ok(h)
    }

    /// The protocol version spoken.
    pub fn version(&self) -> Version {
        self.v
    }

    /// State/command counters.
    pub fn link_stats(&self) -> LinkStats {
        self.link
    }

    /// The latest state, as the robot sent it.
    pub fn state(&self) -> &RobotState {
        &self.state
    }

    /// True once the backend stopped.
    pub fn is_stopped(&self) -> bool {
        self.stopped
    }

    /// Takes every queued datagram; whether a new state came.
    fn take_states(&mut self) -> bool {
        let mut new = false;
        // Until the queue is empty (WouldBlock) or the socket fails (the
        // device-lost clock then tells).
        while let Ok((n, from)) = self.udp.recv_from(&mut self.rx) {
            if RobotState::decode(self.v, &self.rx[..n], &mut self.scratch).is_err() {
                self.link.malformed += 1;
                continue;
            }
            if self.scratch.message_id <= self.state.message_id {
                continue;
            }
            if new {
                // A newer one replaces the one taken this call.
                self.link.states_skipped += 1;
            }
            std::mem::swap(&mut self.state, &mut self.scratch);
            self.robot_udp = Some(from);
            new = true;
        }
        if new {
            self.accept();
        }
        new
    }

    /// Bookkeeping of a new state: ids, g(q), the robot's mode.
    fn accept(&mut self) {
        let id = self.state.message_id;
        if self.device_seq > 0 && id > self.device_seq + 1 {
            self.link.states_skipped += id - self.device_seq - 1;
        }
        self.device_seq = id;
        self.link.states += 1;
        self.last_state_at = Instant::now();
        self.gravity.gravity(&self.state.q, &mut self.g);
        let mode = self.state.robot_mode;
        if mode == robot_mode::MOVE {
            self.seen_move = true;
            if self.running {
                let r = self.state.control_command_success_rate;
                self.link.success_rate = r;
                if self.link.commands > 100 {
                    self.link.min_success_rate = self.link.min_success_rate.min(r);
                }
            }
        }
        let ended = self.running && self.seen_move && mode != robot_mode::MOVE;
        if (mode == robot_mode::REFLEX || ended) && self.fault.is_none() {
            self.running = false;
            // Error path: the names, once.
            let mut names = String::new();
            let flags = if self.state.reflex_reason.iter().any(|x| *x) {
                &self.state.reflex_reason
            } else {
                &self.state.errors
            };
            state::write_error_names(flags, &mut names);
            self.fault = Some(if names == "[]" {
                format!("motion ended by the robot (robot mode {mode})")
            } else {
                names
            });
        }
    }

    /// Takes the next state the robot sends (within two of its periods;
    /// else the newest there is).
    fn await_fresh_state(&mut self) {
        let give_up = Instant::now() + Duration::from_nanos(2 * ROBOT_PERIOD_NS);
        while !self.take_states() {
            let now = Instant::now();
            if now >= give_up {
                return;
            }
            self.poll(give_up - now);
        }
    }

    /// Waits up to `wait` for a datagram (ppoll: a high-resolution
    /// timeout, where a socket timeout is rounded up to scheduler ticks).
    fn poll(&self, wait: Duration) {
        use std::os::fd::AsRawFd;
        let mut pfd = libc::pollfd {
            fd: self.udp.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        let ts = libc::timespec {
            tv_sec: wait.as_secs().min(i32::MAX as u64) as libc::time_t,
            tv_nsec: wait.subsec_nanos() as libc::c_long,
        };
        // SAFETY: one valid pollfd and timespec, no signal mask; EINTR ends
        // the wait like a timeout.
        unsafe { libc::ppoll(&mut pfd, 1, &ts, core::ptr::null()) };
    }

    fn lost(&self) -> DeviceError {
        DeviceError::Lost {
            silent_ms: self.last_state_at.elapsed().as_millis() as u64,
            timeout_ms: self.config.device_timeout.as_millis() as u64,
        }
    }

    fn fault_error(&self) -> DeviceError {
        DeviceError::Fault {
            name: self.fault.clone().unwrap_or_default(),
            detail: format!(
                "the robot stopped the torque motion (robot mode {}, success rate {:.3}, message {})",
                self.state.robot_mode, self.link.success_rate, self.state.message_id
            ),
        }
    }

    /// Refuses to drive once stopped or faulted.
    fn check_driving(&self) -> Result<(), DeviceError> {
        if self.stopped {
            return Err(self.lost());
        }
        if self.fault.is_some() {
            return Err(self.fault_error());
        }
        Ok(())
    }

    /// Answers the latest state with τ_J,d = τ_c − g(q) (or the finishing
    /// command); a state already answered gets nothing.
    fn send(&mut self, finish: bool) -> Result<(), DeviceError> {
        if self.state.message_id == self.answered {
            self.link.repeats += 1;
            return Ok(());
        }
        let Some(to) = self.robot_udp else {
            return Ok(());
        };
        self.command.message_id = self.state.message_id;
        for j in 0..JOINTS {
            self.command.tau_j_d[j] = if finish {
                0.0
            } else {
                self.tau_c[j] - self.g[j]
            };
        }
        self.command.motion_generation_finished = finish;
        self.command.torque_command_finished = finish;
        let n = match self.command.encode(self.v, &mut self.tx) {
            Ok(n) => n,
            Err(e) => return Err(DeviceError::Link(Box::new(e))),
        };
        if let Err(e) = self.udp.send_to(&self.tx[..n], to) {
            // A lost datagram is the robot's to count; a socket that
            // cannot send is the link's end.
            if e.kind() != std::io::ErrorKind::WouldBlock {
                let _ = self.shutdown();
                return Err(DeviceError::Link(Box::new(e)));
            }
        }
        self.answered = self.state.message_id;
        self.link.commands += 1;
        Ok(())
    }

    /// Ends a running motion (`StopMove`) and closes the connection. Best
    /// effort; idempotent.
    pub fn shutdown(&mut self) -> Result<(), FrankaError> {
        if self.stopped {
            return Ok(());
        }
        self.stopped = true;
        let r = if self.running {
            self.running = false;
            self.services.stop_motion()
        } else {
            Ok(())
        };
        self.services.close();
        r
    }

    /// Clears a reflex (`AutomaticErrorRecovery`).
    pub fn recover(&mut self) -> Result<(), FrankaError> {
        self.services.recover()?;
        self.fault = None;
        Ok(())
    }
}

impl Hal for FrankaHal {
    fn identity(&self) -> HalIdentity {
        self.identity
    }

    fn actuators(&self) -> &Actuators {
        &self.actuators
    }

    /// A reflex found at start is cleared if so configured, else refused.
    fn start(&mut self) -> Result<(), DeviceError> {
        if self.state.robot_mode != robot_mode::REFLEX {
            return Ok(());
        }
        let mut names = String::new();
        state::write_error_names(&self.state.errors, &mut names);
        if !self.config.recover {
            return Err(DeviceError::Link(Box::new(FrankaStartError::InReflex(
                names,
            ))));
        }
        wire::log_line!("hal: franka: the robot is in a reflex {names}: automatic error recovery");
        self.recover().map_err(link)
    }

    fn stop(&mut self) -> Result<(), DeviceError> {
        self.shutdown().map_err(link)
    }

    /// The robot sends a state every millisecond and takes the answer only
    /// within that millisecond.
    fn paced_by_device(&self) -> bool {
        true
    }

    fn read_sensors(&mut self, timeout: Duration, out: &mut Sensors) -> Result<bool, DeviceError> {
        if self.stopped {
            return Err(self.lost());
        }
        let give_up = Instant::now() + timeout;
        loop {
            if self.take_states() {
                self.fill(out);
                return Ok(true);
            }
            let now = Instant::now();
            let lost_at = self.last_state_at + self.config.device_timeout;
            if now >= lost_at {
                let e = self.lost();
                let _ = self.shutdown();
                return Err(e);
            }
            if now >= give_up {
                return Ok(false);
            }
            self.poll(give_up.min(lost_at) - now);
        }
    }

    fn device_seq(&self) -> Option<u64> {
        (self.device_seq > 0).then_some(self.device_seq)
    }

    /// Starts a torque motion if none runs, then answers the latest state.
    fn write_command(&mut self, command: &ValidCommand) -> Result<(), DeviceError> {
        self.check_driving()?;
        if !self.running {
            if let Err(e) = self.services.start_torque_motion() {
                let _ = self.shutdown();
                return Err(link(e));
            }
            self.running = true;
            self.seen_move = false;
            self.link.motions += 1;
            // The call took time: answer a state the robot has just sent,
            // not one it may be replacing (the answer would be late). A
            // motion's start is a transition, like the call itself.
            self.await_fresh_state();
        }
        self.tau_c.copy_from_slice(&command.tau_c()[..JOINTS]);
        self.send(false)
    }

    fn hold(&mut self) -> Result<(), DeviceError> {
        self.check_driving()?;
        if self.running {
            self.send(false)
        } else {
            // The robot holds the arm itself; there is no motion to answer.
            Ok(())
        }
    }

    fn safe_state(&mut self) -> Result<(), DeviceError> {
        self.check_driving()?;
        if self.running {
            self.running = false;
            self.send(true)?;
        }
        Ok(())
    }
}

impl FrankaHal {
    /// Writes the latest state into `out` (SI, Pliant's joint convention).
    fn fill(&mut self, out: &mut Sensors) {
        let s = &self.state;
        out.device_time_ns = s.message_id * ROBOT_PERIOD_NS;
        out.source_stamp_ns = monotonic_ns();
        out.q_s_mut().copy_from_slice(&s.theta);
        out.qd_s_mut().copy_from_slice(&s.dtheta);
        out.tau_s_mut().copy_from_slice(&s.tau_j);
        let mut flags = 0;
        if s.robot_mode == robot_mode::REFLEX || self.fault.is_some() {
            flags |= Sensors::DEVICE_FAULT;
        }
        if !(self.running && s.robot_mode == robot_mode::MOVE) {
            // The robot holds the arm (idle, or a motion not yet begun).
            flags |= Sensors::BRAKES_ENGAGED;
        }
        out.flags = flags;
    }
}

impl Drop for FrankaHal {
    fn drop(&mut self) {
        let _ = self.shutdown();
    }
}
