//! What goes in and out of a step: reading, setpoint, nominal state, step
//! output, and the errors of each operation.

use model::math::{Isometry3, JointVector, Real, Vector3, Vector6};
use nalgebra::Quaternion;
use thiserror::Error;

/// One sensor reading at step t, joint-vector order, length n.
#[derive(Debug, Clone, Copy)]
pub struct Reading<'a> {
    /// q_s(t), joint positions, rad (m for prismatic joints).
    pub q_s: &'a [Real],
    /// q̇_s(t), joint velocities, rad/s.
    pub qd_s: &'a [Real],
    /// τ_s(t), joint torque sensors, Nm.
    pub tau_s: &'a [Real],
}

/// A setpoint; it also selects the law (joint or task space).
#[derive(Debug, Clone, Copy)]
pub enum Setpoint<'a> {
    /// Joint space, eq. (2).
    Joint {
        /// q_d, rad; within the joint limits.
        q_d: &'a [Real],
        /// q̇_d, rad/s; `None` = zero. Within the URDF velocity limits.
        qd_d: Option<&'a [Real]>,
    },
    /// Task space, eq. (2.1'): the pose x_d of the task frame in the world.
    Task {
        /// p_d, frame origin in world, m.
        position: Vector3,
        /// R_d as a quaternion (nalgebra order: `Quaternion::new(w, i, j, k)`),
        /// world from frame; its norm must be within 1e-6 of 1 (it is then
        /// normalised).
        orientation: Quaternion<Real>,
    },
}

/// A setpoint and how to reach it: what the controller node hands a law
/// ([`crate::Law::set_goal`]). A law with a trajectory generator (the
/// formulation's, `[trajectory]` on) follows the timing; one without
/// reaches every goal as a step and uses only the setpoint (its q̇_d in
/// joint space).
#[derive(Debug, Clone, Copy)]
pub struct Goal<'a> {
    /// The target: q_d (and q̇_d, the velocity to arrive with, rad/s) or
    /// the pose x_d.
    pub setpoint: Setpoint<'a>,
    /// Task space: the frame's velocity to arrive with, (linear m/s,
    /// angular rad/s), world axes (the stream's feed-forward); `None`: at
    /// rest. Ignored in joint space (q̇_d says it there).
    pub task_velocity: Option<(Vector3, Vector3)>,
    /// Reach the goal this long after it is taken, s, 0 ..= [`MAX_REACH_IN`]
    /// (0: as soon as the limits allow; the limits may make it later,
    /// never earlier).
    pub reach_in: Real,
}

/// Largest accepted [`Goal::reach_in`], s: a goal further away in time is
/// a plan, not a stream's point.
pub const MAX_REACH_IN: Real = 600.0;

impl<'a> Goal<'a> {
    /// `setpoint`, as soon as the limits allow, at rest (task space) or at
    /// its q̇_d (joint space).
    pub fn now(setpoint: Setpoint<'a>) -> Self {
        Self {
            setpoint,
            task_velocity: None,
            reach_in: 0.0,
        }
    }
}

/// Which law the current setpoint selects.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Joint space, eq. (2).
    Joint,
    /// Task space, eqs. (2') and (2.1').
    Task,
}

/// The state the law carries from step to step.
#[derive(Debug, Clone, PartialEq)]
pub struct NominalState {
    /// q_n, nominal joint (motor) positions, rad.
    pub q_n: JointVector,
    /// q̇_n, nominal joint velocities, rad/s.
    pub qd_n: JointVector,
    /// τ_s^f, the filtered joint torque of the last step, Nm.
    pub tau_s_f: JointVector,
}

/// Everything one step computed, for the command and for diagnostics.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    /// τ_c(t+1), the joint torque command after the limit extensions, Nm.
    pub tau_c: JointVector,
    /// τ_task(t+1) as used in eqs. (3) and (7): eq. (2) or (2.1') plus `tau_ext`, Nm.
    pub tau_task: JointVector,
    /// Extension torques included in `tau_task` (null space, limit push), Nm; zero when off.
    pub tau_ext: JointVector,
    /// f(t+1), eq. (6), Nm.
    pub f: JointVector,
    /// q_n(t+1), rad.
    pub q_n: JointVector,
    /// q̇_n(t+1), rad/s.
    pub qd_n: JointVector,
    /// q̈_n(t+1), rad/s².
    pub qdd_n: JointVector,
    /// τ_s^f(t), Nm.
    pub tau_s_f: JointVector,
    /// g(q_s(t)), Nm.
    pub g: JointVector,
    /// The joint target eq. (2) used (after filter and shortest path), rad; in
    /// task mode the last joint target.
    pub q_d: JointVector,
    /// Task mode: x_n = FK(q_n(t)), world from task frame; identity in joint mode.
    pub x_n: Isometry3,
    /// Task mode: the target x_d eq. (2.1') used (after the filter).
    pub x_d: Isometry3,
    /// Task mode: x_e (m, rad), world axes; zero in joint mode.
    pub x_e: Vector6,
    /// The law of this step.
    pub mode: Mode,
    /// Joints the torque limit clamped this step.
    pub torque_limited: usize,
    /// Joints the torque-rate limit clamped this step.
    pub rate_limited: usize,
}

impl StepOutput {
    /// The output before any step, for `n` joints: every vector zero, every
    /// pose the identity, joint mode.
    pub(crate) fn zeros(n: usize) -> Self {
        let z = || JointVector::zeros(n);
        Self {
            tau_c: z(),
            tau_task: z(),
            tau_ext: z(),
            f: z(),
            q_n: z(),
            qd_n: z(),
            qdd_n: z(),
            tau_s_f: z(),
            g: z(),
            q_d: z(),
            x_n: Isometry3::identity(),
            x_d: Isometry3::identity(),
            x_e: Vector6::zeros(),
            mode: Mode::Joint,
            torque_limited: 0,
            rate_limited: 0,
        }
    }
}

/// Errors of [`crate::Controller::step`] and [`crate::Controller::start`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum StepError {
    /// `step` before `start` (or after `stop` or a non-finite command).
    #[error("controller not running: call start with a reading first")]
    NotRunning,
    /// A reading vector of the wrong length.
    #[error("reading {field} has {got} values; accepted: {expected} (one per joint)")]
    WrongLength {
        /// `q_s`, `qd_s` or `tau_s`.
        field: &'static str,
        /// Its length.
        got: usize,
        /// The robot's joint count.
        expected: usize,
    },
    /// A NaN or infinite reading.
    #[error("reading {field}[{index}] = {value}; accepted: a finite number")]
    NonFinite {
        /// `q_s`, `qd_s` or `tau_s`.
        field: &'static str,
        /// Joint index.
        index: usize,
        /// The value.
        value: Real,
    },
    /// The law produced a non-finite command; the controller stops (call
    /// `start` again) and no command must be sent.
    #[error("tau_c[{index}] = {value} is not finite; controller stopped")]
    NonFiniteCommand {
        /// Joint index.
        index: usize,
        /// The value.
        value: Real,
    },
}

/// Errors of [`crate::Controller::set_setpoint`]; the previous setpoint stays.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SetpointError {
    /// Setpoints are accepted only while running: `start` resets to hold.
    #[error("controller not running: a setpoint is accepted after start")]
    NotRunning,
    /// A vector of the wrong length.
    #[error("setpoint {field} has {got} values; accepted: {expected} (one per joint)")]
    WrongLength {
        /// `q_d` or `qd_d`.
        field: &'static str,
        /// Its length.
        got: usize,
        /// The robot's joint count.
        expected: usize,
    },
    /// A NaN or infinite value.
    #[error("setpoint {field}[{index}] = {value}; accepted: a finite number")]
    NonFinite {
        /// `q_d`, `qd_d`, `position` or `orientation` (index w, i, j, k = 0..4).
        field: &'static str,
        /// Index.
        index: usize,
        /// The value.
        value: Real,
    },
    /// A joint target outside the joint's limits.
    #[error(
        "setpoint {field}[{index}] = {value} for joint '{joint}'; accepted: {lower} ..= {upper}"
    )]
    OutsideLimits {
        /// `q_d` (rad) or `qd_d` (rad/s).
        field: &'static str,
        /// Joint index.
        index: usize,
        /// Joint name.
        joint: String,
        /// The value.
        value: Real,
        /// Lower bound.
        lower: Real,
        /// Upper bound.
        upper: Real,
    },
    /// A task position no pose of the arm reaches: farther from the first
    /// joint's origin than the sum of the link offsets ([`crate::Reach`]).
    #[error(
        "setpoint position ({x}, {y}, {z}) m is {distance} m from the first joint's origin ({cx}, {cy}, {cz}) m; accepted: <= {reach} m (the arm's reach: the sum of the link offsets from the model)"
    )]
    OutOfReach {
        /// Position x, m, base frame.
        x: Real,
        /// Position y, m.
        y: Real,
        /// Position z, m.
        z: Real,
        /// Its distance from the centre, m.
        distance: Real,
        /// Centre x (the first moving joint's origin), m.
        cx: Real,
        /// Centre y, m.
        cy: Real,
        /// Centre z, m.
        cz: Real,
        /// The reach, m.
        reach: Real,
    },
    /// A joint target too far from q_n while no setpoint filter is on.
    #[error(
        "setpoint q_d[{index}] = {value} is a step of {step} from q_n[{index}] = {from}; accepted: |step| <= setpoint_step.max_joint = {max} rad (or m) while setpoint_filter is off"
    )]
    JointStep {
        /// Joint index.
        index: usize,
        /// The target, rad (or m).
        value: Real,
        /// The nominal position it is measured from, rad (or m).
        from: Real,
        /// The step (shortest way for continuous joints with shortest_path on).
        step: Real,
        /// The bound.
        max: Real,
    },
    /// A task position too far from x_n while no setpoint filter is on.
    #[error(
        "setpoint position is {step} m from the nominal task-frame position; accepted: <= setpoint_step.max_position = {max} m while setpoint_filter is off"
    )]
    PositionStep {
        /// |p_d - p_n|, m.
        step: Real,
        /// The bound, m.
        max: Real,
    },
    /// A task orientation too far from x_n's while no setpoint filter is on.
    #[error(
        "setpoint orientation is {step} rad from the nominal task-frame orientation; accepted: <= setpoint_step.max_rotation = {max} rad while setpoint_filter is off"
    )]
    RotationStep {
        /// Rotation angle between the two orientations, rad, in [0, π].
        step: Real,
        /// The bound, rad.
        max: Real,
    },
    /// A setpoint kind the law does not take (a joint-space-only law given a
    /// task pose, say).
    #[error("{kind} setpoint refused: the {law} law accepts {accepted} setpoints only")]
    NotSupported {
        /// The kind given: `joint` or `task`.
        kind: &'static str,
        /// The law's name.
        law: &'static str,
        /// The kinds it accepts.
        accepted: &'static str,
    },
    /// A goal's velocity beyond the trajectory's limit (the generator
    /// cannot arrive faster than it may move).
    #[error(
        "setpoint {field}[{index}] = {value}; accepted: |value| <= {key} = {limit} while the trajectory is on"
    )]
    OverTrajectoryLimit {
        /// `qd_d` (rad/s), `linear_velocity` (m/s) or `angular_velocity`
        /// (rad/s, about the world axes).
        field: &'static str,
        /// Index (joint, or world axis).
        index: usize,
        /// The value.
        value: Real,
        /// The configuration key of the limit.
        key: &'static str,
        /// The limit.
        limit: Real,
    },
    /// A goal's time to be reached in out of range.
    #[error("setpoint reach_in = {value} s; accepted: 0 ..= {max} s, finite")]
    ReachIn {
        /// The value, s.
        value: Real,
        /// The largest accepted, s.
        max: Real,
    },
    /// The trajectory generator found no motion to the goal.
    #[error(transparent)]
    Plan(#[from] crate::trajectory::PlanError),
    /// A quaternion whose norm is not 1.
    #[error(
        "setpoint orientation has norm {norm}; accepted: a unit quaternion (|norm - 1| <= {tolerance})"
    )]
    NonUnitQuaternion {
        /// Its norm.
        norm: Real,
        /// Accepted deviation from 1.
        tolerance: Real,
    },
}

/// Accepted deviation of a setpoint quaternion's norm from 1.
pub const QUATERNION_NORM_TOLERANCE: Real = 1e-6;
