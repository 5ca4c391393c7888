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
//! follow the latest measurement (the command comes checked and converted
//! by the HAL loop: [`hal::ValidCommand`]); [`Hal::read_sensors`] waits for the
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
use std::time::Instant;

mod config;
mod servoing;

pub use config::{
    DEFAULT_ADDRESS, DEFAULT_TCP_PORT, DEFAULT_UDP_PORT, EffortMode, KortexConfig,
    KortexStartError, LinkStats,
};

use hal::actuator::Actuators;
use hal::{DeviceError, Hal, HalIdentity, ValidCommand};
use wire::{MAX_JOINTS, Sensors, monotonic_ns};

use crate::client::{ClientError, TcpClient, UdpLink};
use crate::messages::{ArmState, Feedback};
use crate::units::{
    deg_s_to_rad_s, measured_torque_to_joint, position_deg_to_rad_wrapped, unwrap_near,
};
use crate::{FrameType, RefreshBuilder, decode_frame, decode_payload, rpc};

/// What the refreshes send. One field of the backend, copied once per
/// command: its size is no cost, and boxing the command would allocate on
/// the loop's path.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
enum Last {
    /// The effort command.
    Effort(ValidCommand),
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
    /// What each refresh sends until the next command or safe state.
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
    link: LinkStats,
}

fn step(step: &'static str) -> impl FnOnce(ClientError) -> KortexStartError {
    move |source| KortexStartError::Step { step, source }
}

fn link(e: ClientError) -> DeviceError {
    DeviceError::Link(Box::new(e))
}

impl KortexHal {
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
        let built = match &self.last {
            Last::Effort(command) => self.builder.effort(&self.feedback, command),
            Last::Hold => self.builder.hold_position(&self.hold),
        };
        let cmd = match built {
            Ok(c) => c,
            // Checked by the loop (the command) and on acceptance (feedback).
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
        let now = monotonic_ns();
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
        out.flags = if fault { Sensors::DEVICE_FAULT } else { 0 };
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

    /// Leaves the safe state if in it (the effort mode on every actuator),
    /// then refreshes with the command.
    fn write_command(&mut self, command: &ValidCommand) -> Result<(), DeviceError> {
        if self.stopped {
            return Err(self.lost());
        }
        if !self.effort_mode_on {
            // Leaving the safe state: back to current/torque mode.
            if let Err(e) = self.set_effort_mode(true) {
                return Err(self.fail(link(e)));
            }
        }
        self.in_safe_state = false;
        self.last = Last::Effort(*command);
        self.send_refresh()
    }

    fn hold(&mut self) -> Result<(), DeviceError> {
        self.send_refresh()
    }

    fn safe_state(&mut self) -> Result<(), DeviceError> {
        if self.stopped {
            return Err(self.lost());
        }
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
}

impl Drop for KortexHal {
    fn drop(&mut self) {
        let _ = self.shutdown();
    }
}
