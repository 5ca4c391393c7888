//! The node's state machine ([`ControllerState`]: waiting, running,
//! sensors lost, fault; see the crate docs): which sensor sample is
//! answered, starts and restarts of the law, following a hot-swapped HAL,
//! losing the stream, and one step per answered sample.

use controller::{Law, Reading, StepError};
use model::Data;
use model::math::JointVector;
use wire::{
    BackendKind, ControlMode, ControllerState, MAX_JOINTS, Sensors, SetpointReply, Status, Torques,
    monotonic_ns,
};

use crate::ControlNode;
use crate::handover::{LawOutcome, STEP_WINDOW};

/// While not running, a status is published at most this often, ns (tools
/// see a waiting controller without the controller publishing per loop).
pub const IDLE_STATUS_INTERVAL_NS: u64 = 100_000_000;

/// How many HAL instances the node remembers as retired.
pub(crate) const RETIRED_CAPACITY: usize = 4;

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

    /// When, on the caller's monotonic clock (ns), the sensors count as lost
    /// if no sample arrives; `None` when not running. A loop waits for
    /// sensors no longer than this.
    pub fn sensor_deadline_ns(&self) -> Option<u64> {
        (self.state == ControllerState::Running)
            .then(|| self.last_sensor_ns.saturating_add(self.timeout_ns))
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

    /// The law's step answering `s`: its command into the torque sample
    /// (blended during a handover) and checked finite, then the samples
    /// filled ([`Self::fill_samples`]). A bad reading is ignored; any other
    /// failure is a fault.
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
        self.fill_samples(s, t0, t1);
        Ok(Cycle::Command)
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
