//! The controller process's per-cycle logic, without IPC: the state machine
//! of issue 6 around any [`controller::Law`] (the `controller` binary runs
//! the formulation's [`Controller`]), the conversion between the wire
//! samples of [`wire`] and the law's types, and the command and status
//! samples it answers with. [`run_process`] is the whole controller
//! process (command line, ports, loop) for a law: the `controller` binary
//! and a custom law's binary are each one call of it. Tests drive a
//! [`ControlNode`] directly (no shared memory, deterministic clock).
//!
//! ```
//! use controller::{Controller, ControllerConfig};
//! use controller_node::{Cycle, ControlNode};
//! use wire::{BackendKind, ControllerState, Sensors};
//! use model::Model;
//!
//! let ctl = Controller::new(&ControllerConfig::gen3_default(), Model::gen3())?;
//! let mut node = ControlNode::new(ctl, 50)?; // sensors lost after 50 periods
//! assert_eq!(node.state(), ControllerState::WaitingForSensors);
//!
//! let mut s = Sensors::new(7, BackendKind::Sim)?;
//! s.seq = 1;
//! s.hal_instance_id = 42;
//! let now_ns = 1_000_000;
//! assert_eq!(node.on_sensors(&s, now_ns)?, Cycle::Command);
//! assert_eq!(node.torques().sensor_seq, 1); // answers that sample
//! assert_eq!(node.state(), ControllerState::Running);
//! // 51 ms without sensors (dt = 1 ms): stop commanding.
//! assert!(node.on_idle(now_ns + 51_000_000));
//! assert_eq!(node.state(), ControllerState::SensorsLost);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! State machine ([`ControllerState`]):
//! - `WaitingForSensors` → `Running` on the first valid sensor sample:
//!   [`Law::start`] from it (q_n = q_s, q̇_n = 0, τ_s^f = τ_s), then the
//!   goal (below), then one step answering that sample.
//! - `Running`: one [`Law::step`] and one [`Torques`] per new sensor
//!   sample (`seq` greater than the last one of the followed HAL instance;
//!   older ones are stale and ignored). A sample from another HAL instance
//!   while the stream never broke is a hot swap of the same arm: the node
//!   follows the new instance and the law keeps its nominal state (no
//!   re-initialisation, so no torque step); the instance it left is
//!   *retired* and its samples are ignored
//!   while running, so two HALs overlapping during a hot swap cannot make it
//!   flip back and forth.
//! - `Running` → `SensorsLost` when no accepted sample arrived for
//!   `sensor_timeout_periods × dt`: the law stops and nothing is commanded.
//!   Samples flagged [`Sensors::DEVICE_LOST`] (the HAL has no fresh device
//!   readings) are not accepted: a stale measurement is no measurement.
//! - `SensorsLost` → `Running` on a sample from any instance (retired ones
//!   included): start again from the measurement.
//! - `Fault` when the law produced a non-finite command from a finite
//!   reading (unstable gains) or failed otherwise: terminal, the binary
//!   exits with code 3. The node checks τ_c itself, so no law can send a
//!   non-finite command.
//!
//! The goal across restarts: the last accepted setpoint is re-applied after
//! every start, so a hot swap or a sensor outage never changes what the arm
//! is asked to do; with no setpoint ever accepted the arm holds where the
//! measurement says it is. A setpoint that arrives while not running is kept
//! and validated at the next start (the joint limits need the law).
//!
//! Every setpoint applied (at once, or at the start that takes a kept one)
//! is answered: [`ControlNode::take_reply`] gives a [`SetpointReply`],
//! accepted or refused with the [`SetpointRejected`] text (the bound broken,
//! its value and accepted range), which the binary publishes for the tool
//! that sent it. A refused setpoint changes nothing: the goal stays.

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod process;
mod run;
mod wait;

pub use process::run_process;

use controller::{Controller, Law, Mode, Reading, Setpoint, SetpointError, StepError};
use model::math::{Isometry3, JointVector, Real, Vector3};
use model::{Data, forward_kinematics, frame_placement};
use nalgebra::Quaternion;
use wire::{
    self, ControlMode, ControllerState, MAX_JOINTS, Sensors, SetpointReply, Status, Torques,
    monotonic_ns,
};

/// While not running, a status is published at most this often, ns (tools
/// see a waiting controller without the controller publishing per loop).
pub const IDLE_STATUS_INTERVAL_NS: u64 = 100_000_000;

/// How many HAL instances the node remembers as retired.
const RETIRED_CAPACITY: usize = 4;

/// What one sensor sample led to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cycle {
    /// A command answers the sample: publish [`ControlNode::torques`] and
    /// [`ControlNode::status`].
    Command,
    /// The sample was not answered; nothing to publish.
    Ignored(Ignored),
}

/// Why a sensor sample was not answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ignored {
    /// Its `seq` is not newer than the last accepted one of its HAL instance.
    Stale,
    /// It comes from a HAL instance the node left while running (hot swap).
    Retired,
    /// Wrong joint count or a non-finite value.
    Invalid,
    /// The HAL flagged it [`Sensors::DEVICE_LOST`]: the measurement is
    /// stale, so it neither gets a command nor keeps the stream alive.
    DeviceLost,
    /// The node is in [`ControllerState::Fault`].
    Fault,
}

/// Why a node could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NodeError {
    /// The sensor timeout must be at least one period.
    #[error("sensor timeout = {value} periods: accepted 1..=1000000")]
    SensorTimeout {
        /// The value given.
        value: u32,
    },
    /// The robot has more joints than a wire sample carries.
    #[error("the robot has {value} joints: wire samples carry 1..={MAX_JOINTS}")]
    TooManyJoints {
        /// The model's joint count.
        value: usize,
    },
}

/// The law failed in a way the node cannot recover from alone.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("controller fault on sensor sample {sensor_seq} of HAL {hal_instance_id}: {source}")]
pub struct NodeFault {
    /// The sample that was being answered.
    pub sensor_seq: u64,
    /// Its HAL instance.
    pub hal_instance_id: u64,
    /// What the law said.
    pub source: StepError,
}

/// Why a setpoint was refused; the previous goal stays.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetpointRejected {
    /// The sample breaks the wire rules (mode, joint count, finite, unit quaternion).
    #[error("setpoint seq {seq}: {source}")]
    Wire {
        /// The setpoint's `seq`.
        seq: u64,
        /// The wire check's finding.
        source: wire::SetpointError,
    },
    /// The law refused it (joint or velocity limits).
    #[error("setpoint seq {seq}: {source}")]
    Law {
        /// The setpoint's `seq`.
        seq: u64,
        /// The law's finding.
        source: SetpointError,
    },
}

/// Counters of a node since it was built (the summary of the binary).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NodeStats {
    /// Commands produced (one per answered sensor sample).
    pub commands: u64,
    /// Starts of the law from a measurement (first start and every re-initialisation).
    pub starts: u64,
    /// Times the followed HAL instance changed while running.
    pub hal_switches: u64,
    /// Times the sensor stream was lost.
    pub sensor_losses: u64,
    /// Setpoints accepted.
    pub setpoints_accepted: u64,
    /// Setpoints refused.
    pub setpoints_rejected: u64,
    /// Sensor samples ignored as stale.
    pub stale_sensors: u64,
    /// Sensor samples ignored because their HAL instance was retired.
    pub retired_sensors: u64,
    /// Sensor samples refused (wrong joint count, non-finite).
    pub invalid_sensors: u64,
    /// Sensor samples the HAL flagged as stale (device lost).
    pub device_lost_sensors: u64,
    /// Longest step, ns.
    pub compute_ns_max: u64,
    /// Sum of step times, ns (mean = sum / commands).
    pub compute_ns_sum: u64,
}

/// The controller process without its ports: state machine, goal, and the
/// preallocated [`Torques`] and [`Status`] samples it fills, around the law
/// `L` (by default the formulation's [`Controller`]). Nothing here
/// allocates per cycle (a refused setpoint builds its error message).
#[derive(Debug)]
pub struct ControlNode<L: Law = Controller> {
    ctl: L,
    /// Kinematics at q_n for the status in joint mode.
    fk: Data,
    /// The joint positions of the status pose (FK's input), rad.
    q_fk: JointVector,
    n: usize,
    timeout_ns: u64,
    state: ControllerState,
    hal_instance_id: u64,
    retired: [u64; RETIRED_CAPACITY],
    retired_next: usize,
    last_sensor_seq: u64,
    /// Arrival time (caller's monotonic clock) of the last accepted sample, ns.
    last_sensor_ns: u64,
    /// When an idle status was last asked for, ns; `None` = never.
    last_idle_status_ns: Option<u64>,
    /// The last accepted setpoint, re-applied after every start.
    goal: Option<wire::Setpoint>,
    /// A setpoint received while not running, validated at the next start.
    pending: Option<wire::Setpoint>,
    last_rejection: Option<SetpointRejected>,
    /// The answer to the last setpoint taken or refused.
    reply: SetpointReply,
    /// Whether `reply` was filled since [`ControlNode::take_reply`].
    reply_ready: bool,
    torques: Torques,
    status: Status,
    stats: NodeStats,
}

fn control_mode(mode: Mode) -> ControlMode {
    match mode {
        Mode::Joint => ControlMode::Joint,
        Mode::Task => ControlMode::Task,
    }
}

/// The law's view of a wire setpoint for a robot of `n` joints, after the
/// wire checks (mode, joint count, finite values, unit quaternion). The
/// quaternion travels as (w, x, y, z) and becomes `Quaternion::new(w, x, y, z)`.
pub fn setpoint_from_wire(
    sp: &wire::Setpoint,
    n: usize,
) -> Result<Setpoint<'_>, wire::SetpointError> {
    Ok(match sp.validate(n)? {
        ControlMode::Joint => Setpoint::Joint {
            q_d: sp.q_d(),
            qd_d: Some(sp.qd_d()),
        },
        ControlMode::Task => {
            let [w, x, y, z] = sp.x_d_orientation;
            Setpoint::Task {
                position: Vector3::from(sp.x_d_position),
                orientation: Quaternion::new(w, x, y, z),
            }
        }
    })
}

impl<L: Law> ControlNode<L> {
    /// Wraps `ctl`; sensors count as lost after `sensor_timeout_periods`
    /// control periods ([`Law::dt`]) without an accepted sample.
    pub fn new(ctl: L, sensor_timeout_periods: u32) -> Result<Self, NodeError> {
        if !(1..=1_000_000).contains(&sensor_timeout_periods) {
            return Err(NodeError::SensorTimeout {
                value: sensor_timeout_periods,
            });
        }
        let n = ctl.model().nq();
        let too_many = || NodeError::TooManyJoints { value: n };
        let torques = Torques::new(n, ControlMode::Joint).map_err(|_| too_many())?;
        let status = Status::new(n, ControllerState::WaitingForSensors, ControlMode::Joint)
            .map_err(|_| too_many())?;
        let dt_ns = (ctl.dt() * 1e9).round() as u64;
        Ok(Self {
            fk: Data::new(ctl.model()),
            q_fk: JointVector::zeros(n),
            n,
            timeout_ns: dt_ns.saturating_mul(u64::from(sensor_timeout_periods)),
            state: ControllerState::WaitingForSensors,
            hal_instance_id: 0,
            retired: [0; RETIRED_CAPACITY],
            retired_next: 0,
            last_sensor_seq: 0,
            last_sensor_ns: 0,
            last_idle_status_ns: None,
            goal: None,
            pending: None,
            last_rejection: None,
            reply: SetpointReply::default(),
            reply_ready: false,
            torques,
            status,
            stats: NodeStats::default(),
            ctl,
        })
    }

    /// The state machine's state.
    pub fn state(&self) -> ControllerState {
        self.state
    }

    /// The wrapped law.
    pub fn controller(&self) -> &L {
        &self.ctl
    }

    /// Counters since start.
    pub fn stats(&self) -> &NodeStats {
        &self.stats
    }

    /// The HAL instance followed (0 = none yet).
    pub fn hal_instance_id(&self) -> u64 {
        self.hal_instance_id
    }

    /// The sensor timeout, ns.
    pub fn sensor_timeout_ns(&self) -> u64 {
        self.timeout_ns
    }

    /// The last accepted setpoint (the goal re-applied after a restart).
    pub fn goal(&self) -> Option<&wire::Setpoint> {
        self.goal.as_ref()
    }

    /// Why the last refused setpoint was refused.
    pub fn last_rejection(&self) -> Option<&SetpointRejected> {
        self.last_rejection.as_ref()
    }

    /// The answer to the setpoint handled since the last call, if any (the
    /// binary publishes it, so the tool that sent the setpoint learns the
    /// verdict and, when refused, the bound it broke). A setpoint kept while
    /// not running is answered when it is applied at the next start.
    pub fn take_reply(&mut self) -> Option<&SetpointReply> {
        if !self.reply_ready {
            return None;
        }
        self.reply_ready = false;
        self.reply.seq += 1;
        self.reply.stamp_ns = monotonic_ns();
        Some(&self.reply)
    }

    /// The command of the last [`Cycle::Command`].
    pub fn torques(&self) -> &Torques {
        &self.torques
    }

    /// Stamps the command as handed to iceoryx2 at `now_ns` (CLOCK_MONOTONIC,
    /// ns: [`Torques::sent_ns`]); call right before sending it, so that
    /// controller → HAL transport excludes the status bookkeeping.
    pub fn stamp_sent(&mut self, now_ns: u64) {
        self.torques.sent_ns = now_ns;
    }

    /// The status of the last command, or of the last idle report.
    pub fn status(&self) -> &Status {
        &self.status
    }

    /// When, on the caller's monotonic clock (ns), the sensors count as lost
    /// if no sample arrives; `None` when not running. A loop waits for
    /// sensors no longer than this.
    pub fn sensor_deadline_ns(&self) -> Option<u64> {
        (self.state == ControllerState::Running)
            .then(|| self.last_sensor_ns.saturating_add(self.timeout_ns))
    }

    /// Takes a setpoint: applied at once while running (refused → counted,
    /// previous goal kept), otherwise kept for the next start.
    pub fn on_setpoint(&mut self, sp: &wire::Setpoint) {
        if self.state == ControllerState::Running {
            self.apply(sp);
        } else {
            self.pending = Some(*sp);
        }
    }

    /// Validates and applies `sp` to the running law, counting the outcome.
    fn apply(&mut self, sp: &wire::Setpoint) -> bool {
        self.reply_ready = true;
        match self.try_apply(sp) {
            Ok(()) => {
                self.goal = Some(*sp);
                self.stats.setpoints_accepted += 1;
                self.reply.fill(sp.seq, None);
                true
            }
            Err(e) => {
                self.stats.setpoints_rejected += 1;
                self.reply.fill(sp.seq, Some(&e));
                self.last_rejection = Some(e);
                false
            }
        }
    }

    fn try_apply(&mut self, sp: &wire::Setpoint) -> Result<(), SetpointRejected> {
        let law_sp = setpoint_from_wire(sp, self.n).map_err(|source| SetpointRejected::Wire {
            seq: sp.seq,
            source,
        })?;
        self.ctl
            .set_setpoint(&law_sp)
            .map_err(|source| SetpointRejected::Law {
                seq: sp.seq,
                source,
            })
    }

    /// Counts a setpoint sample that broke the wire contract (e.g. an
    /// unknown mode code) as refused; the previous goal stays.
    pub fn on_malformed_setpoint(&mut self, source: wire::WireError) {
        self.stats.setpoints_rejected += 1;
        self.last_rejection = Some(SetpointRejected::Wire {
            seq: 0,
            source: source.into(),
        });
    }

    fn is_retired(&self, id: u64) -> bool {
        id != 0 && self.retired.contains(&id)
    }

    fn retire(&mut self, id: u64) {
        if id != 0 && !self.is_retired(id) {
            self.retired[self.retired_next] = id;
            self.retired_next = (self.retired_next + 1) % RETIRED_CAPACITY;
        }
    }

    /// Re-initialise the law from `s` and re-apply the goal.
    fn start(&mut self, s: &Sensors) -> bool {
        let reading = Reading {
            q_s: s.q_s(),
            qd_s: s.qd_s(),
            tau_s: s.tau_s(),
        };
        if self.ctl.start(&reading).is_err() {
            self.stats.invalid_sensors += 1;
            return false;
        }
        self.stats.starts += 1;
        let mut applied = false;
        if let Some(sp) = self.pending.take() {
            applied = self.apply(&sp);
        }
        if !applied && let Some(goal) = self.goal {
            // Accepted before against the same limits, so it is accepted
            // again; should the law still refuse it, the arm holds.
            if self.try_apply(&goal).is_err() {
                self.goal = None;
            }
        }
        true
    }

    /// One sensor sample, arrived at `now_ns` (monotonic, ns; also the
    /// command's [`Torques::sensor_taken_ns`]): the state machine, then one step. On [`Cycle::Command`], [`Self::torques`]
    /// answers the sample and [`Self::status`] describes the step.
    pub fn on_sensors(&mut self, s: &Sensors, now_ns: u64) -> Result<Cycle, NodeFault> {
        if self.state == ControllerState::Fault {
            return Ok(Cycle::Ignored(Ignored::Fault));
        }
        // Refused before the state machine looks at it: a non-finite sample
        // must not advance the sequence, switch the HAL followed (retiring
        // the live one) or count as a sign of life.
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if s.n_joints() != self.n
            || s.n_joints as usize > MAX_JOINTS
            || !(finite(s.q_s()) && finite(s.qd_s()) && finite(s.tau_s()))
        {
            self.stats.invalid_sensors += 1;
            return Ok(Cycle::Ignored(Ignored::Invalid));
        }
        if s.has(Sensors::DEVICE_LOST) {
            self.stats.device_lost_sensors += 1;
            return Ok(Cycle::Ignored(Ignored::DeviceLost));
        }
        let id = s.hal_instance_id;
        let running = self.state == ControllerState::Running;
        let same = id == self.hal_instance_id;
        if running && !same && self.is_retired(id) {
            self.stats.retired_sensors += 1;
            return Ok(Cycle::Ignored(Ignored::Retired));
        }
        if same && s.seq <= self.last_sensor_seq {
            self.stats.stale_sensors += 1;
            return Ok(Cycle::Ignored(Ignored::Stale));
        }
        // A sample after a gap longer than the timeout: the stream was lost
        // even if no idle check saw it (busy loop), so restart from it.
        let gap_lost = running && now_ns.saturating_sub(self.last_sensor_ns) > self.timeout_ns;
        if gap_lost {
            self.lose_sensors();
        }
        // A new instance while the stream never broke is a hot swap of the
        // same arm: the law keeps its nominal state and filter, so the
        // command stays continuous. Only a start or a lost stream
        // re-initialises from the measurement.
        if !running || gap_lost {
            // Start first: a refused reading changes nothing.
            if !self.start(s) {
                return Ok(Cycle::Ignored(Ignored::Invalid));
            }
        }
        if !same {
            if running && !gap_lost {
                self.stats.hal_switches += 1;
            }
            self.retire(self.hal_instance_id);
            self.hal_instance_id = id;
        }
        self.state = ControllerState::Running;
        self.last_sensor_seq = s.seq;
        self.last_sensor_ns = now_ns;
        self.torques.sensor_taken_ns = now_ns;
        self.step(s)
    }

    fn lose_sensors(&mut self) {
        self.ctl.stop();
        self.state = ControllerState::SensorsLost;
        self.stats.sensor_losses += 1;
    }

    fn step(&mut self, s: &Sensors) -> Result<Cycle, NodeFault> {
        let reading = Reading {
            q_s: s.q_s(),
            qd_s: s.qd_s(),
            tau_s: s.tau_s(),
        };
        let n = self.n;
        let t0 = monotonic_ns();
        let result = self.ctl.step(&reading, &mut self.torques.tau_c[..n]);
        let t1 = monotonic_ns();
        // A law's own check, or this one for a law that has none: a
        // non-finite command is never sent.
        let result = result.and_then(|()| {
            match self.torques.tau_c[..n].iter().position(|x| !x.is_finite()) {
                Some(index) => {
                    self.ctl.stop();
                    Err(StepError::NonFiniteCommand {
                        index,
                        value: self.torques.tau_c[index],
                    })
                }
                None => Ok(()),
            }
        });
        match result {
            Ok(()) => {}
            Err(StepError::NonFinite { .. } | StepError::WrongLength { .. }) => {
                self.stats.invalid_sensors += 1;
                return Ok(Cycle::Ignored(Ignored::Invalid));
            }
            Err(source) => {
                self.state = ControllerState::Fault;
                self.fill_counters(t1);
                return Err(NodeFault {
                    sensor_seq: s.seq,
                    hal_instance_id: s.hal_instance_id,
                    source,
                });
            }
        }
        let out = self.ctl.status();
        let compute_ns = t1.saturating_sub(t0);
        let mode = control_mode(out.mode);

        let t = &mut self.torques;
        t.seq += 1;
        t.stamp_ns = t1;
        t.sensor_seq = s.seq;
        t.sensor_stamp_ns = s.stamp_ns;
        t.hal_instance_id = s.hal_instance_id;
        t.mode = mode.code();

        // LawStatus's defaults: the measurement for a law without a
        // nominal plant, τ_c for τ_task, no friction estimate.
        let q_n = out.q_n.unwrap_or(s.q_s());
        let tau_c = &self.torques.tau_c[..n];
        let st = &mut self.status;
        st.q_n[..n].copy_from_slice(q_n);
        st.qd_n[..n].copy_from_slice(out.qd_n.unwrap_or(s.qd_s()));
        match out.f {
            Some(f) => st.f[..n].copy_from_slice(f),
            None => st.f[..n].fill(0.0),
        }
        st.tau_task[..n].copy_from_slice(out.tau_task.unwrap_or(tau_c));
        st.tau_c[..n].copy_from_slice(tau_c);
        let x_n = match out.x_n {
            Some(x_n) => x_n,
            None => {
                self.q_fk.copy_from_slice(q_n);
                forward_kinematics(self.ctl.model(), &mut self.fk, &self.q_fk);
                frame_placement(self.ctl.model(), &self.fk, self.ctl.task_frame())
            }
        };
        set_pose(st, &x_n);
        st.sensor_seq = s.seq;
        st.device_time_ns = s.device_time_ns;
        st.backend_kind = s.backend_kind;
        st.compute_ns = compute_ns;
        st.mode = mode.code();

        self.stats.commands += 1;
        self.stats.compute_ns_sum += compute_ns;
        self.stats.compute_ns_max = self.stats.compute_ns_max.max(compute_ns);
        self.fill_counters(t1);
        Ok(Cycle::Command)
    }

    /// The state, counters and stamp of the status sample.
    fn fill_counters(&mut self, stamp_ns: u64) {
        let st = &mut self.status;
        st.seq += 1;
        st.stamp_ns = stamp_ns;
        st.hal_instance_id = self.hal_instance_id;
        st.commands = self.stats.commands;
        st.setpoint_seq = self.goal.map_or(0, |g| g.seq);
        st.setpoints_rejected = self.stats.setpoints_rejected;
        st.sensor_losses = self.stats.sensor_losses;
        st.state = self.state.code();
    }

    /// No sensor sample arrived by `now_ns`: detect a lost stream. Returns
    /// true when [`Self::status`] should be published now (the state
    /// changed, or a not-running node's status is older than
    /// [`IDLE_STATUS_INTERVAL_NS`]); the status is then filled and stamped.
    pub fn on_idle(&mut self, now_ns: u64) -> bool {
        let changed = match self.sensor_deadline_ns() {
            Some(deadline) if now_ns > deadline => {
                self.lose_sensors();
                true
            }
            _ => false,
        };
        if self.state == ControllerState::Running {
            return false;
        }
        let due = self
            .last_idle_status_ns
            .is_none_or(|t| now_ns.saturating_sub(t) >= IDLE_STATUS_INTERVAL_NS);
        if changed || due {
            self.last_idle_status_ns = Some(now_ns);
            self.fill_counters(monotonic_ns());
            return true;
        }
        false
    }
}

/// Writes x_n into the status: position, and orientation as (w, x, y, z).
fn set_pose(st: &mut Status, x_n: &Isometry3) {
    let p = x_n.translation.vector;
    st.x_n_position = [p.x, p.y, p.z];
    let q = x_n.rotation.quaternion();
    let wxyz: [Real; 4] = [q.w, q.i, q.j, q.k];
    st.x_n_orientation = wxyz;
}
