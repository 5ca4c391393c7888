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
//!
//! Live changes ([`ControlNode::offer_law`]): a law built elsewhere (the
//! running one with new gains, or another law) is taken at a period
//! boundary, started from the measurement and the running law
//! ([`Law::take_over`]), given the goal, and blended in so that the
//! command's period-to-period step stays within the normal one; the old
//! law comes back in a [`LawOutcome`] with the [`HandoverReport`]. The
//! process's live-configuration thread builds the laws (`live`).

#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod changes;
mod live;
pub mod process;
mod run;
mod wait;

pub use process::{run_process, run_process_with_laws};

use controller::{Controller, Law, Mode, Reading, Setpoint, SetpointError, StepError};
use model::math::{Isometry3, JointVector, Real, Vector3};
use model::{Data, forward_kinematics, frame_placement};
use nalgebra::Quaternion;
use wire::{
    self, BackendKind, ControlMode, ControllerState, MAX_JOINTS, Sensors, SetpointReply, Status,
    Torques, monotonic_ns,
};

/// While not running, a status is published at most this often, ns (tools
/// see a waiting controller without the controller publishing per loop).
pub const IDLE_STATUS_INTERVAL_NS: u64 = 100_000_000;

/// How many HAL instances the node remembers as retired.
const RETIRED_CAPACITY: usize = 4;

/// Periods before a live change whose largest τ_c step is the "normal"
/// period-to-period step the handover is held to (0.5 s at 1 kHz).
pub const STEP_WINDOW: usize = 500;

/// Most periods a handover is blended within the normal step (2 s at
/// 1 kHz); a gap that needs longer is finished in [`MIN_BLEND_PERIODS`]
/// more, and the report shows the larger step.
pub const MAX_BLEND_PERIODS: u32 = 2000;

/// Periods of the fixed-pace finish past [`MAX_BLEND_PERIODS`] (or when
/// there is no command history to measure a step against).
pub const MIN_BLEND_PERIODS: u32 = 10;

/// The largest blend weight w in [w_prev, 1] for which every joint's
/// command τ_i(w) = o_i + w (t_i − o_i) stays within `max_step` of the last
/// command `last_i`; `w_prev` when none is (the laws' own variation this
/// period already uses the budget: the weight waits).
fn largest_weight(w_prev: Real, max_step: Real, old: &[Real], new: &[Real], last: &[Real]) -> Real {
    // A hair inside the bound, so that rounding in o + w d never puts the
    // step above it.
    let max_step = max_step * (1.0 - 1e-6);
    let (mut lo, mut hi): (Real, Real) = (w_prev, 1.0);
    for ((o, t), l) in old.iter().zip(new).zip(last) {
        let d = t - o;
        if d.abs() < Real::EPSILON {
            continue;
        }
        // |o + w d - l| <= s  <=>  w between (l - s - o)/d and (l + s - o)/d.
        let (a, b) = ((l - max_step - o) / d, (l + max_step - o) / d);
        let (a, b) = if d > 0.0 { (a, b) } else { (b, a) };
        lo = lo.max(a);
        hi = hi.min(b);
    }
    if lo <= hi { hi } else { w_prev }
}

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

/// Why a law offered with [`ControlNode::offer_law`] was not taken; the
/// running law and the goal stay.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HandoverRefusal {
    /// The new law could not start from the measurement.
    #[error("the new law cannot start from the measurement: {0}")]
    Start(StepError),
    /// The new law refuses the goal the arm holds now.
    #[error(
        "the new law refuses the current goal (setpoint seq {seq}): {source}; send a setpoint it takes first"
    )]
    Goal {
        /// The goal's `seq`.
        seq: u64,
        /// What the new law said.
        source: SetpointRejected,
    },
    /// A handover is under way.
    #[error("a change is being handed over; try again when it is done")]
    Busy,
}

/// The torque figures of a handover (see [`ControlNode::offer_law`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HandoverReport {
    /// The first sensor sample the new law answered.
    pub sensor_seq: u64,
    /// Periods the two commands were blended over.
    pub blend_periods: u32,
    /// Largest |τ_new,i − τ_old,i| at the change, Nm.
    pub tau_gap: Real,
    /// Largest |τ_c,i(t) − τ_c,i(t−1)| over joints during the blend, Nm.
    pub tau_step_max: Real,
    /// Largest |τ_c,i(t) − τ_c,i(t−1)| over joints in the window before, Nm.
    pub tau_step_normal: Real,
    /// Periods in that window (up to [`STEP_WINDOW`]).
    pub window_periods: u32,
    /// The blend ended early (sensors lost, or the old law failed).
    pub interrupted: bool,
}

/// What became of a law offered with [`ControlNode::offer_law`]. Every
/// variant hands a law back to be dropped off the loop's thread.
#[derive(Debug)]
pub enum LawOutcome<L> {
    /// Running: handed over at a period boundary and blended in; `old` is
    /// the law that ran before.
    Applied {
        /// The previous law.
        old: Box<L>,
        /// The handover's torque figures.
        report: HandoverReport,
    },
    /// Not running: the new law runs from the next start; `old` is the
    /// previous one.
    Deferred {
        /// The previous law.
        old: Box<L>,
    },
    /// Refused; nothing changed.
    Refused {
        /// The law offered.
        new: Box<L>,
        /// Why.
        reason: HandoverRefusal,
    },
}

/// A handover in progress: the old law still steps and its command is
/// blended into the new one's.
#[derive(Debug)]
struct Blend<L> {
    old: Box<L>,
    /// Blended periods so far.
    k: u32,
    /// The new law's weight in the last blended command, 0..=1.
    w: Real,
    report: HandoverReport,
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
    /// Whether the HAL followed drives real hardware (told to the law).
    real_hardware: bool,
    /// A law offered while running, taken over at the next period.
    incoming: Option<Box<L>>,
    blend: Option<Blend<L>>,
    outcome: Option<LawOutcome<L>>,
    /// The old law's command during a blend, Nm.
    tau_old: [Real; MAX_JOINTS],
    /// The last command sent, Nm, for the period-to-period step.
    tau_last: [Real; MAX_JOINTS],
    have_last: bool,
    /// Ring of the last [`STEP_WINDOW`] periods' largest τ_c step, Nm.
    steps: [Real; STEP_WINDOW],
    steps_len: usize,
    steps_next: usize,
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
            real_hardware: false,
            incoming: None,
            blend: None,
            outcome: None,
            tau_old: [0.0; MAX_JOINTS],
            tau_last: [0.0; MAX_JOINTS],
            have_last: false,
            steps: [0.0; STEP_WINDOW],
            steps_len: 0,
            steps_next: 0,
            ctl,
        })
    }

    /// Offers a new law (the running law rebuilt with new gains, or
    /// another law), to be taken at a period boundary. While running, the
    /// next sensor sample starts it with [`Law::take_over`] from the
    /// running law and the measurement, re-applies the goal to it (a law
    /// that refuses the goal is refused), and from then on both laws step
    /// and their commands are blended, τ_c = τ_old + w (τ_new − τ_old). The
    /// weight w only grows, each period as far as keeps every joint's
    /// |τ_c(t) − τ_c(t−1)| within the normal step (the largest one in the
    /// last [`STEP_WINDOW`] periods); in a period where the laws' own
    /// change already uses that, w waits. The handover is bumpless by
    /// construction: the blend moves the command no faster than it moved
    /// anyway. Past [`MAX_BLEND_PERIODS`] w finishes in
    /// [`MIN_BLEND_PERIODS`] steps and the report shows the step. Not
    /// running: the new law replaces the old one at once and starts at the
    /// next start. Either way the result comes out of
    /// [`Self::take_law_outcome`]. `Err` hands the law back when a handover
    /// is under way. Allocates nothing.
    pub fn offer_law(&mut self, mut new: Box<L>) -> Result<(), Box<L>> {
        if self.incoming.is_some() || self.blend.is_some() || self.outcome.is_some() {
            return Err(new);
        }
        if self.state == ControllerState::Running {
            self.incoming = Some(new);
        } else {
            core::mem::swap(&mut self.ctl, &mut *new);
            self.outcome = Some(LawOutcome::Deferred { old: new });
        }
        Ok(())
    }

    /// The result of the last [`Self::offer_law`], once it is known (at
    /// once when not running, after the blend when running).
    pub fn take_law_outcome(&mut self) -> Option<LawOutcome<L>> {
        self.outcome.take()
    }

    /// Whether a law offered is waiting or being blended in.
    pub fn handover_pending(&self) -> bool {
        self.incoming.is_some() || self.blend.is_some()
    }

    /// The largest τ_c step in the window, Nm, and the window's length.
    fn normal_step(&self) -> (Real, usize) {
        let m = self.steps[..self.steps_len]
            .iter()
            .fold(0.0, |m: Real, &x| m.max(x));
        (m, self.steps_len)
    }

    /// Takes the incoming law over at this period: start it, give it the
    /// goal, and begin the blend; or refuse it.
    fn begin_handover(&mut self, mut new: Box<L>, s: &Sensors) {
        let reading = Reading {
            q_s: s.q_s(),
            qd_s: s.qd_s(),
            tau_s: s.tau_s(),
        };
        if let Err(e) = new.take_over(&self.ctl, &reading) {
            self.outcome = Some(LawOutcome::Refused {
                new,
                reason: HandoverRefusal::Start(e),
            });
            return;
        }
        new.set_real_hardware(self.real_hardware);
        if let Some(goal) = self.goal {
            let taken = setpoint_from_wire(&goal, self.n)
                .map_err(|source| SetpointRejected::Wire {
                    seq: goal.seq,
                    source,
                })
                .and_then(|sp| {
                    new.set_setpoint(&sp)
                        .map_err(|source| SetpointRejected::Law {
                            seq: goal.seq,
                            source,
                        })
                });
            if let Err(source) = taken {
                self.outcome = Some(LawOutcome::Refused {
                    new,
                    reason: HandoverRefusal::Goal {
                        seq: goal.seq,
                        source,
                    },
                });
                return;
            }
        }
        core::mem::swap(&mut self.ctl, &mut *new);
        let (normal, window) = self.normal_step();
        self.blend = Some(Blend {
            old: new,
            k: 0,
            w: 0.0,
            report: HandoverReport {
                sensor_seq: s.seq,
                tau_step_normal: normal,
                window_periods: window as u32,
                ..HandoverReport::default()
            },
        });
    }

    /// Ends the blend: the old law goes out with the report.
    fn end_blend(&mut self, interrupted: bool) {
        if let Some(mut b) = self.blend.take() {
            b.report.blend_periods = b.k;
            b.report.interrupted = interrupted;
            self.outcome = Some(LawOutcome::Applied {
                old: b.old,
                report: b.report,
            });
        }
    }

    /// During a blend: step the old law and mix its command into τ_c (the
    /// new law's, already in the torque sample): τ = τ_old + w (τ_new −
    /// τ_old) with the largest w ≥ the previous one that keeps every
    /// joint's step from the last command within the normal step.
    fn blend_step(&mut self, reading: &Reading<'_>) {
        let n = self.n;
        let Some(b) = &mut self.blend else { return };
        let old_ok = b.old.step(reading, &mut self.tau_old[..n]).is_ok()
            && self.tau_old[..n].iter().all(|x| x.is_finite());
        if !old_ok {
            // The new law's command alone: it is finite and running.
            self.end_blend(true);
            return;
        }
        let tau = &mut self.torques.tau_c[..n];
        let old = &self.tau_old[..n];
        if b.k == 0 {
            b.report.tau_gap = tau
                .iter()
                .zip(old)
                .fold(0.0, |m: Real, (a, o)| m.max((a - o).abs()));
        }
        b.k += 1;
        let w = if b.k > MAX_BLEND_PERIODS || !self.have_last {
            // Past the longest blend (or nothing to measure a step from):
            // finish at a fixed pace; the report shows the step.
            (b.w + 1.0 / Real::from(MIN_BLEND_PERIODS)).min(1.0)
        } else {
            largest_weight(b.w, b.report.tau_step_normal, old, tau, &self.tau_last[..n])
        };
        b.w = w;
        for (t, o) in tau.iter_mut().zip(old) {
            *t = o + w * (*t - o);
        }
    }

    /// Records the step from the last command to this one: into the window
    /// while no blend runs, into the blend's report during one.
    fn record_step(&mut self) {
        let n = self.n;
        let tau = &self.torques.tau_c[..n];
        if self.have_last {
            let step = tau
                .iter()
                .zip(&self.tau_last[..n])
                .fold(0.0, |m: Real, (a, b)| m.max((a - b).abs()));
            match &mut self.blend {
                Some(b) => b.report.tau_step_max = b.report.tau_step_max.max(step),
                None => {
                    self.steps[self.steps_next] = step;
                    self.steps_next = (self.steps_next + 1) % STEP_WINDOW;
                    self.steps_len = (self.steps_len + 1).min(STEP_WINDOW);
                }
            }
        }
        self.tau_last[..n].copy_from_slice(tau);
        self.have_last = true;
        if let Some(b) = &self.blend
            && b.w >= 1.0
        {
            self.end_blend(false);
        }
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
                if let Some(b) = &mut self.blend
                    && let Ok(law_sp) = setpoint_from_wire(sp, self.n)
                {
                    // The old law follows too while its command is mixed
                    // in; should it refuse, it keeps its target.
                    let _ = b.old.set_setpoint(&law_sp);
                }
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
        self.real_hardware = s.backend_kind == BackendKind::Real.code();
        self.ctl.set_real_hardware(self.real_hardware);
        if self.ctl.start(&reading).is_err() {
            self.stats.invalid_sensors += 1;
            return false;
        }
        self.stats.starts += 1;
        // A restart begins a new command history.
        self.have_last = false;
        self.steps_len = 0;
        self.steps_next = 0;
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
            let real = s.backend_kind == BackendKind::Real.code();
            if real != self.real_hardware {
                self.real_hardware = real;
                self.ctl.set_real_hardware(real);
                if let Some(b) = &mut self.blend {
                    b.old.set_real_hardware(real);
                }
            }
        }
        if let Some(new) = self.incoming.take() {
            self.begin_handover(new, s);
        }
        self.state = ControllerState::Running;
        self.last_sensor_seq = s.seq;
        self.last_sensor_ns = now_ns;
        self.torques.sensor_taken_ns = now_ns;
        self.step(s)
    }

    fn lose_sensors(&mut self) {
        self.end_blend(true);
        if let Some(new) = self.incoming.take() {
            // Not running any more: the law offered runs from the next start.
            let mut new = new;
            core::mem::swap(&mut self.ctl, &mut *new);
            self.outcome = Some(LawOutcome::Deferred { old: new });
        }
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
        let mut result = self.ctl.step(&reading, &mut self.torques.tau_c[..n]);
        if result.is_ok() && self.blend.is_some() {
            if let Some(index) = self.torques.tau_c[..n].iter().position(|x| !x.is_finite()) {
                result = Err(StepError::NonFiniteCommand {
                    index,
                    value: self.torques.tau_c[index],
                });
            } else {
                self.blend_step(&reading);
            }
        }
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

        self.record_step();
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
