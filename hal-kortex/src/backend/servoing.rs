//! The `kortex` backend's lifecycle around the periods: open (sessions,
//! actuator count), start (low-level servoing, the first refresh, the
//! effort mode) and shutdown (position mode, single-level servoing,
//! sessions closed); see the module docs of [`super`].

use core::time::Duration;
use std::net::SocketAddr;
use std::time::Instant;

use hal::actuator::Actuators;
use hal::{HalIdentity, new_instance_id};
use wire::{BackendKind, MAX_JOINTS, monotonic_ns};

use super::{KortexConfig, KortexHal, KortexStartError, Last, LinkStats, step};
use crate::client::{ClientError, TcpClient, UdpLink};
use crate::messages::{
    ActuatorInformation, ControlMode, ControlModeInformation, Empty, Feedback, ServoingMode,
    ServoingModeInformation,
};
use crate::{RefreshBuilder, rpc};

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

    pub(super) fn set_servoing(&mut self, mode: ServoingMode) -> Result<(), ClientError> {
        let info = ServoingModeInformation {
            servoing_mode: mode as i32,
        };
        self.tcp
            .call(rpc::SET_SERVOING_MODE, 0, &info, &mut Empty {})
    }

    /// Sets every actuator (device 1..=n) to the effort mode (`on`) or to
    /// POSITION. All are tried; the first error is returned.
    pub(super) fn set_effort_mode(&mut self, on: bool) -> Result<(), ClientError> {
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
    pub(super) fn latch_hold(&mut self) {
        self.hold.frame_id = self.feedback.frame_id;
        self.hold.base = self.feedback.base;
        self.hold.actuators.clear();
        self.hold
            .actuators
            .extend_from_slice(&self.feedback.actuators);
    }

    /// Makes `fb` the latest measurement (to be delivered).
    pub(super) fn accept(&mut self, fb: Feedback) {
        self.feedback = fb;
        self.mark_accepted();
    }

    pub(super) fn mark_accepted(&mut self) {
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
}
