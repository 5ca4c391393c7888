//! The `kortex` backend: a [`Hal`] driving a Kinova Gen3 (or its emulator)
//! in low-level servoing over real sockets.
//!
//! Start-up ([`KortexHal::connect`]), in two steps so that a hot-swapped
//! HAL can connect while another still drives the arm:
//! [`KortexHal::open`]: TCP session, UDP session, `GetActuatorCount` (must
//! equal the configured joints); [`KortexHal::start_servoing`]:
//! `SetServoingMode(LOW_LEVEL_SERVOING)`, `RefreshFeedback`, one `Refresh`
//! whose positions are the measured ones, then `SetControlMode(CURRENT)` (or
//! `TORQUE`) on each actuator by device id 1..=n.
//!
//! Per period: every [`Hal::write_command`], [`Hal::hold`] or
//! [`Hal::safe_state`] sends one `Refresh(Command)` datagram whose positions
//! follow the latest measurement; [`Hal::read_sensors`] waits for the
//! `Feedback` answering it (same `frame_id`) and converts it (degrees →
//! rad, measured torque sign reversed). A reply that does not come within
//! `reply_timeout` is counted as dropped and the previous command is sent
//! again (new frame id, positions from the latest measurement); a reply to
//! an older frame is counted late and ignored; an undecodable datagram is
//! counted and ignored. No valid reply for `device_timeout` →
//! [`DeviceError::Lost`] and the backend stops.
//!
//! Keep-alive: while servoing, the TCP session carries nothing else, so
//! every [`KortexHal::keep_alive_interval`] the refresh path also sends a
//! `Session.KeepAlive` on TCP without waiting (its responses are taken,
//! again without blocking, on the next one): the robot must not stop what
//! this session started for want of traffic on it.
//!
//! Safe state: the actuators go back to POSITION mode (the robot has no
//! brake command in low-level servoing) holding the position measured when
//! the safe state began; the next valid command puts them back in
//! current/torque mode.
//!
//! Stop ([`KortexHal::shutdown`], also on drop and on any device error):
//! POSITION mode on each actuator, `SINGLE_LEVEL_SERVOING`, both sessions
//! closed. Best effort: each step is tried even if an earlier one failed.
//!
//! Allocation: none per period (buffers, the feedback messages and the
//! command are reused; the TCP calls of a safe-state transition reuse the
//! client's buffers too). Error paths allocate.

use core::time::Duration;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::time::Instant;

use hal::actuator::{Actuators, CommandRejected, check_torque};
use hal::{CommandError, DeviceError, Hal, HalIdentity, HalStats, new_instance_id};
use wire::{BackendKind, MAX_JOINTS, Sensors, Torques, monotonic_ns};

use super::client::{ClientError, SessionSettings, TcpClient, UdpLink};
use super::messages::{
    ActuatorInformation, ArmState, ControlMode, ControlModeInformation, Empty, Feedback,
    ServoingMode, ServoingModeInformation,
};
use super::units::{
    deg_s_to_rad_s, measured_torque_to_joint, position_deg_to_rad_wrapped, unwrap_near,
};
use super::{FrameType, RefreshBuilder, decode_frame, decode_payload, rpc};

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
    fn control_mode(self) -> ControlMode {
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

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Last {
    /// Effort command `last_tau`.
    Effort,
    /// Position hold at `hold` (safe state, or before the first command).
    Hold,
}

/// The Kortex [`Hal`]; see the module docs.
#[derive(Debug)]
pub struct KortexHal {
    identity: HalIdentity,
    actuators: Actuators,
    config: KortexConfig,
    tcp: TcpClient,
    udp: UdpLink,
    builder: RefreshBuilder,
    /// Latest accepted feedback (robot units).
    feedback: Feedback,
    /// Decode target, swapped with `feedback` on acceptance.
    scratch: Feedback,
    /// Positions held in the safe state (the feedback when it began).
    hold: Feedback,
    last_tau: [f64; MAX_JOINTS],
    last: Last,
    /// Frame id awaiting its reply, and when it was sent.
    pending: Option<(u32, Instant)>,
    /// Last valid reply (or start), for the device timeout.
    last_reply_at: Instant,
    /// CLOCK_MONOTONIC when servoing started, ns (device time zero).
    servoing_since_ns: u64,
    /// When the next TCP keep-alive is due while servoing.
    next_keep_alive: Instant,
    /// Unwrapped positions of the last delivered measurement, rad.
    q_prev: [f64; MAX_JOINTS],
    device_seq: u64,
    effort_mode_on: bool,
    /// This instance set low-level servoing (so stopping must undo it).
    servoing: bool,
    in_safe_state: bool,
    stopped: bool,
    stats: HalStats,
    link: LinkStats,
}

fn step(step: &'static str) -> impl FnOnce(ClientError) -> KortexStartError {
    move |source| KortexStartError::Step { step, source }
}

fn link(e: ClientError) -> DeviceError {
    DeviceError::Link(Box::new(e))
}

impl KortexHal {
    /// Connects and configures low-level servoing (see the module docs),
    /// with a fresh instance id: [`KortexHal::open`] then
    /// [`KortexHal::start_servoing`].
    pub fn connect(config: KortexConfig, actuators: Actuators) -> Result<Self, KortexStartError> {
        Self::connect_with_id(config, actuators, new_instance_id())
    }

    /// [`KortexHal::connect`] with a given instance id.
    pub fn connect_with_id(
        config: KortexConfig,
        actuators: Actuators,
        instance_id: u64,
    ) -> Result<Self, KortexStartError> {
        let mut hal = Self::open_with_id(config, actuators, instance_id)?;
        hal.start_servoing()?;
        Ok(hal)
    }

    /// Connects without driving: TCP and UDP sessions, `GetActuatorCount`
    /// (must equal the configured joints). The arm's modes are untouched, so
    /// this is safe while another client still servos it (a hot swap opens
    /// first, waits for the arm's ownership, then starts servoing). Dropping
    /// an opened-only backend closes its sessions and nothing else.
    pub fn open(config: KortexConfig, actuators: Actuators) -> Result<Self, KortexStartError> {
        Self::open_with_id(config, actuators, new_instance_id())
    }

    /// [`KortexHal::open`] with a given instance id.
    pub fn open_with_id(
        config: KortexConfig,
        actuators: Actuators,
        instance_id: u64,
    ) -> Result<Self, KortexStartError> {
        if config.reply_timeout.is_zero() || config.reply_timeout >= config.device_timeout {
            return Err(KortexStartError::Timeouts {
                reply_ms: config.reply_timeout.as_secs_f64() * 1e3,
                device_ms: config.device_timeout.as_secs_f64() * 1e3,
            });
        }
        let n = actuators.n_joints();
        let tcp_addr = SocketAddr::new(config.address, config.tcp_port);
        let udp_addr = SocketAddr::new(config.address, config.udp_port);
        let mut tcp = TcpClient::connect(tcp_addr, config.call_timeout).map_err(step("connect"))?;
        tcp.create_session(&config.session)
            .map_err(step("TCP CreateSession"))?;
        let udp = match UdpLink::connect(udp_addr) {
            Ok(u) => u,
            Err(e) => {
                let _ = tcp.close_session();
                return Err(step("UDP socket")(e));
            }
        };
        let empty_feedback = Feedback {
            frame_id: 0,
            base: None,
            actuators: vec![Default::default(); n],
        };
        let mut hal = Self {
            identity: HalIdentity {
                instance_id,
                backend: BackendKind::Real,
            },
            builder: RefreshBuilder::new(actuators.clone()),
            actuators,
            tcp,
            udp,
            feedback: empty_feedback.clone(),
            scratch: empty_feedback.clone(),
            hold: empty_feedback,
            last_tau: [0.0; MAX_JOINTS],
            last: Last::Hold,
            pending: None,
            last_reply_at: Instant::now(),
            next_keep_alive: Instant::now(),
            servoing_since_ns: monotonic_ns(),
            q_prev: [0.0; MAX_JOINTS],
            device_seq: 0,
            effort_mode_on: false,
            servoing: false,
            in_safe_state: false,
            stopped: false,
            stats: HalStats::default(),
            link: LinkStats::default(),
            config,
        };
        // From here on, a failure undoes the set-up (Drop runs shutdown).
        let t = hal.config.call_timeout;
        hal.udp
            .create_session(&hal.config.session, t)
            .map_err(step("UDP CreateSession"))?;
        let mut count = ActuatorInformation::default();
        hal.tcp
            .call(rpc::GET_ACTUATOR_COUNT, 0, &Empty {}, &mut count)
            .map_err(step("GetActuatorCount"))?;
        if count.count as usize != n {
            return Err(KortexStartError::ActuatorCount {
                expected: n,
                got: count.count as usize,
            });
        }
        Ok(hal)
    }

    /// Takes the arm: `SetServoingMode(LOW_LEVEL_SERVOING)`,
    /// `RefreshFeedback`, one `Refresh` holding the measured positions, then
    /// the effort mode on every actuator. From the first of these calls on,
    /// [`KortexHal::shutdown`] (and drop) puts the arm back in position mode
    /// and single-level servoing. Call once, before the loop.
    pub fn start_servoing(&mut self) -> Result<(), KortexStartError> {
        let n = self.actuators.n_joints();
        let t = self.config.call_timeout;
        self.servoing = true;
        self.servoing_since_ns = monotonic_ns();
        self.set_servoing(ServoingMode::LowLevel)
            .map_err(step("SetServoingMode(LOW_LEVEL_SERVOING)"))?;
        let mut fb = Feedback::default();
        self.udp
            .call(rpc::REFRESH_FEEDBACK, &Empty {}, &mut fb, t)
            .map_err(step("RefreshFeedback"))?;
        if fb.actuators.len() != n {
            return Err(KortexStartError::ActuatorCount {
                expected: n,
                got: fb.actuators.len(),
            });
        }
        self.builder.set_frame_id(fb.frame_id);
        // The first refresh holds the measured positions, before any
        // actuator leaves position mode.
        let cmd = self.builder.hold_position(&fb).map_err(|e| {
            step("first Refresh")(ClientError::Io {
                what: "building the first refresh",
                source: std::io::Error::other(e.to_string()),
            })
        })?;
        let mut reply = Feedback::default();
        self.udp
            .call(rpc::REFRESH, cmd, &mut reply, t)
            .map_err(step("first Refresh"))?;
        if reply.actuators.len() != n {
            return Err(KortexStartError::ActuatorCount {
                expected: n,
                got: reply.actuators.len(),
            });
        }
        self.accept(reply);
        self.latch_hold();
        self.set_effort_mode(true)
            .map_err(step("SetControlMode(effort)"))?;
        self.last_reply_at = Instant::now();
        self.next_keep_alive = self.last_reply_at + self.keep_alive_interval();
        Ok(())
    }

    fn set_servoing(&mut self, mode: ServoingMode) -> Result<(), ClientError> {
        let info = ServoingModeInformation {
            servoing_mode: mode as i32,
        };
        self.tcp
            .call(rpc::SET_SERVOING_MODE, 0, &info, &mut Empty {})
    }

    /// Sets every actuator (device 1..=n) to the effort mode (`on`) or to
    /// POSITION. All are tried; the first error is returned.
    fn set_effort_mode(&mut self, on: bool) -> Result<(), ClientError> {
        let mode = if on {
            self.config.effort_mode.control_mode()
        } else {
            ControlMode::Position
        };
        let info = ControlModeInformation {
            control_mode: mode as i32,
        };
        let mut first_err = None;
        for device in 1..=self.actuators.n_joints() as u8 {
            if let Err(e) = self
                .tcp
                .call(rpc::SET_CONTROL_MODE, device, &info, &mut Empty {})
            {
                first_err.get_or_insert(e);
            }
        }
        self.effort_mode_on = on && first_err.is_none();
        first_err.map_or(Ok(()), Err)
    }

    /// Copies the latest measurement into the safe-state hold, reusing its
    /// buffer (derived `clone_from` would allocate).
    fn latch_hold(&mut self) {
        self.hold.frame_id = self.feedback.frame_id;
        self.hold.base = self.feedback.base;
        self.hold.actuators.clear();
        self.hold
            .actuators
            .extend_from_slice(&self.feedback.actuators);
    }

    /// Makes `fb` the latest measurement (to be delivered).
    fn accept(&mut self, fb: Feedback) {
        self.feedback = fb;
        self.mark_accepted();
    }

    fn mark_accepted(&mut self) {
        self.device_seq += 1;
        self.pending = None;
        self.last_reply_at = Instant::now();
        self.link.replies += 1;
    }

    /// Back to the robot's own control: POSITION on each actuator,
    /// single-level servoing, both sessions closed. A backend that was only
    /// [opened](KortexHal::open) never touched the modes and only closes its
    /// sessions (another client may be servoing). Idempotent; every step is
    /// tried; the first failure is returned.
    pub fn shutdown(&mut self) -> Result<(), ClientError> {
        if self.stopped {
            return Ok(());
        }
        self.stopped = true;
        let t = self.config.call_timeout;
        let (r1, r2) = if self.servoing {
            (
                self.set_effort_mode(false),
                self.set_servoing(ServoingMode::SingleLevel),
            )
        } else {
            (Ok(()), Ok(()))
        };
        let r3 = self.udp.close_session(t);
        let r4 = self.tcp.close_session();
        r1.and(r2).and(r3).and(r4)
    }

    /// Interval of the TCP keep-alive while servoing: a quarter of the
    /// shorter of the session's two inactivity timeouts (500 ms with the
    /// defaults), so that three may be lost before the robot gives up.
    pub fn keep_alive_interval(&self) -> Duration {
        let s = &self.config.session;
        let ms = match (
            s.connection_inactivity_timeout_ms,
            s.session_inactivity_timeout_ms,
        ) {
            (0, 0) => 60_000,
            (0, t) | (t, 0) => t,
            (a, b) => a.min(b),
        };
        Duration::from_millis(u64::from(ms / 4).max(1))
    }

    /// Cyclic link counters.
    pub fn link_stats(&self) -> LinkStats {
        self.link
    }

    /// The latest accepted feedback, robot units (degrees, reversed torque).
    pub fn last_feedback(&self) -> &Feedback {
        &self.feedback
    }

    /// True once the backend stopped (shutdown or device lost).
    pub fn is_stopped(&self) -> bool {
        self.stopped
    }

    /// Stops after a device error: best-effort shutdown, then the error.
    fn fail(&mut self, e: DeviceError) -> DeviceError {
        let _ = self.shutdown();
        e
    }

    fn lost(&self) -> DeviceError {
        DeviceError::Lost {
            silent_ms: self.last_reply_at.elapsed().as_millis() as u64,
            timeout_ms: self.config.device_timeout.as_millis() as u64,
        }
    }

    /// Sends the refresh for what `last` says, positions from the latest
    /// measurement (hold: from the safe-state latch).
    fn send_refresh(&mut self) -> Result<(), DeviceError> {
        if self.stopped {
            return Err(self.lost());
        }
        if self.pending.is_some() {
            // Its reply never came: this refresh replaces it.
            self.link.replies_dropped += 1;
        }
        let n = self.actuators.n_joints();
        let built = match self.last {
            Last::Effort => self.builder.torque(&self.feedback, &self.last_tau[..n]),
            Last::Hold => self.builder.hold_position(&self.hold),
        };
        let cmd = match built {
            Ok(c) => c,
            // Validated on arrival (torques) and on acceptance (feedback).
            Err(e) => {
                let err = DeviceError::Link(e.to_string().into());
                return Err(self.fail(err));
            }
        };
        let frame_id = cmd.frame_id;
        if let Err(e) = self.udp.send(rpc::REFRESH, cmd) {
            return Err(self.fail(link(e)));
        }
        self.link.refreshes_sent += 1;
        let now = Instant::now();
        self.pending = Some((frame_id, now));
        if now >= self.next_keep_alive {
            self.next_keep_alive = now + self.keep_alive_interval();
            match self.tcp.keep_alive_nonblocking() {
                Ok(answered) => {
                    self.link.keep_alives_sent += 1;
                    self.link.keep_alive_replies += u64::from(answered);
                }
                Err(e) => return Err(self.fail(link(e))),
            }
        }
        Ok(())
    }

    /// Writes the latest measurement into `out` (SI, joint convention).
    fn fill(&mut self, out: &mut Sensors) {
        let n = self.actuators.n_joints();
        let now = monotonic_ns();
        out.n_joints = n as u32;
        out.hal_instance_id = self.identity.instance_id;
        out.backend_kind = self.identity.backend.code();
        // The Gen3's feedback carries no clock: device time is this
        // backend's own, from the start of servoing.
        out.device_time_ns = now.saturating_sub(self.servoing_since_ns);
        out.source_stamp_ns = now;
        let first = self.device_seq == 1;
        let mut fault = false;
        for (j, a) in self.feedback.actuators.iter().enumerate() {
            let wrapped = position_deg_to_rad_wrapped(a.position);
            // Continuous across the 0/360° seam after the first reading.
            let q = if first {
                wrapped
            } else {
                unwrap_near(self.q_prev[j], wrapped)
            };
            self.q_prev[j] = q;
            out.q_s_mut()[j] = q;
            out.qd_s_mut()[j] = deg_s_to_rad_s(a.velocity);
            out.tau_s_mut()[j] = measured_torque_to_joint(a.torque);
            fault |= a.fault_bank_a != 0 || a.fault_bank_b != 0;
        }
        if let Some(b) = &self.feedback.base {
            fault |= b.fault_bank_a != 0
                || b.fault_bank_b != 0
                || b.active_state == ArmState::InFault as i32;
        }
        let mut flags = 0;
        if fault {
            flags |= Sensors::DEVICE_FAULT;
        }
        if self.in_safe_state {
            flags |= Sensors::SAFE_STATE;
        }
        out.flags = flags;
        out.commands_rejected = self.stats.commands_rejected;
        out.deadline_misses = self.stats.deadline_misses;
        out.last_command_sensor_seq = self.stats.last_command_sensor_seq;
        out.last_command_arrival_ns = self.stats.last_command_arrival_ns;
    }
}

/// What one received datagram turned out to be.
enum Datagram {
    Reply,
    Late,
    Malformed,
    Unexpected,
}

/// Classifies `bytes` against the awaited `frame_id`, decoding a reply into
/// `scratch` (n actuators, finite positions required).
fn classify(bytes: &[u8], frame_id: u32, n: usize, scratch: &mut Feedback) -> Datagram {
    let Ok((info, payload)) = decode_frame(bytes) else {
        return Datagram::Malformed;
    };
    if info.frame_type != FrameType::Response || info.rpc != rpc::REFRESH || info.error().is_some()
    {
        return Datagram::Unexpected;
    }
    if decode_payload(payload, "BaseCyclic.Feedback", scratch).is_err()
        || scratch.actuators.len() != n
        || scratch
            .actuators
            .iter()
            .any(|a| !(a.position.is_finite() && a.velocity.is_finite() && a.torque.is_finite()))
    {
        return Datagram::Malformed;
    }
    if scratch.frame_id != frame_id {
        return Datagram::Late;
    }
    Datagram::Reply
}

impl Hal for KortexHal {
    fn identity(&self) -> HalIdentity {
        self.identity
    }

    fn actuators(&self) -> &Actuators {
        &self.actuators
    }

    /// [`KortexHal::start_servoing`]: the arm enters low-level servoing.
    fn start(&mut self) -> Result<(), DeviceError> {
        self.start_servoing()
            .map_err(|e| DeviceError::Link(Box::new(e)))
    }

    /// [`KortexHal::shutdown`]: the arm back in position mode and
    /// single-level servoing, sessions closed.
    fn stop(&mut self) -> Result<(), DeviceError> {
        self.shutdown().map_err(link)
    }

    fn read_sensors(&mut self, timeout: Duration, out: &mut Sensors) -> Result<bool, DeviceError> {
        if self.stopped {
            return Err(self.lost());
        }
        let give_up = Instant::now() + timeout;
        loop {
            let Some((frame_id, sent_at)) = self.pending else {
                // Nothing outstanding: the latest measurement, new or repeat.
                self.fill(out);
                self.stats.readings += 1;
                return Ok(true);
            };
            let now = Instant::now();
            let device_deadline = self.last_reply_at + self.config.device_timeout;
            let n = self.actuators.n_joints();
            let received = if now >= device_deadline {
                // Past the deadline, look at what is queued before giving
                // up: it may be this process that stalled (descheduled,
                // a slow call), with the device's replies waiting.
                match self.udp.try_recv() {
                    Ok(None) => {
                        let e = self.lost();
                        return Err(self.fail(e));
                    }
                    r => r,
                }
            } else {
                let resend_at = sent_at + self.config.reply_timeout;
                if now >= resend_at {
                    // Dropped: the previous command again (counted in send).
                    self.send_refresh()?;
                    continue;
                }
                if now >= give_up {
                    return Ok(false);
                }
                let wait = give_up.min(resend_at).min(device_deadline) - now;
                self.udp.recv(wait)
            };
            let kind = match received {
                Ok(None) => continue,
                Ok(Some(bytes)) => classify(bytes, frame_id, n, &mut self.scratch),
                Err(e) => return Err(self.fail(link(e))),
            };
            match kind {
                Datagram::Reply => {
                    std::mem::swap(&mut self.feedback, &mut self.scratch);
                    self.mark_accepted();
                    if self.feedback.base.is_some_and(|b| b.fault_bank_a != 0)
                        || self
                            .feedback
                            .actuators
                            .iter()
                            .any(|a| a.fault_bank_a != 0 || a.fault_bank_b != 0)
                    {
                        self.link.faulted_replies += 1;
                    }
                }
                Datagram::Late => self.link.replies_late += 1,
                Datagram::Malformed => self.link.malformed += 1,
                Datagram::Unexpected => self.link.unexpected += 1,
            }
        }
    }

    fn device_seq(&self) -> Option<u64> {
        (self.device_seq > 0).then_some(self.device_seq)
    }

    fn write_command(&mut self, command: &Torques, arrival_ns: u64) -> Result<(), CommandError> {
        if self.stopped {
            return Err(CommandError::Device(self.lost()));
        }
        let n = self.actuators.n_joints();
        let checked = if command.hal_instance_id != self.identity.instance_id {
            Err(CommandRejected::OtherInstance {
                expected: self.identity.instance_id,
                got: command.hal_instance_id,
            })
        } else {
            command
                .control_mode()
                .map_err(CommandRejected::from)
                .and_then(|_| check_torque(&self.actuators, command.tau_c()))
        };
        if let Err(why) = checked {
            self.stats.count_rejection(&why);
            return Err(why.into());
        }
        if !self.effort_mode_on {
            // Leaving the safe state: back to current/torque mode.
            if let Err(e) = self.set_effort_mode(true) {
                return Err(self.fail(link(e)).into());
            }
        }
        self.in_safe_state = false;
        self.last_tau[..n].copy_from_slice(command.tau_c());
        self.last = Last::Effort;
        self.stats.commands += 1;
        self.stats.last_command_sensor_seq = command.sensor_seq;
        self.stats.last_command_arrival_ns = arrival_ns;
        self.send_refresh()?;
        Ok(())
    }

    fn hold(&mut self) -> Result<(), DeviceError> {
        self.stats.deadline_misses += 1;
        self.send_refresh()
    }

    fn safe_state(&mut self) -> Result<(), DeviceError> {
        if self.stopped {
            return Err(self.lost());
        }
        self.stats.safe_states += 1;
        if !self.in_safe_state {
            self.in_safe_state = true;
            self.latch_hold();
            self.last = Last::Hold;
        }
        if self.effort_mode_on
            && let Err(e) = self.set_effort_mode(false)
        {
            return Err(self.fail(link(e)));
        }
        self.send_refresh()
    }

    fn stats(&self) -> HalStats {
        self.stats
    }
}

impl Drop for KortexHal {
    fn drop(&mut self) {
        let _ = self.shutdown();
    }
}
