//! The law's parameters: a [`crate::ControllerConfig`] checked against a
//! [`model::Model`] ([`crate::ControllerConfig::validate`], in
//! `validate.rs`) and turned into the matrices and vectors the law uses
//! (inverses computed once there), and [`ConfigError`], why a
//! configuration cannot become them.

use crate::config::HoldMode;
use crate::trajectory::{AxisLimits, TaskLimits};
use model::math::{JointMatrix, JointVector, Matrix6, Real, Vector3};
use model::{FrameId, JointKind, Model, ModelError};
use thiserror::Error;

/// A configuration that does not fit the robot or breaks a rule of the law.
/// Every variant names the field (dotted TOML path, with the index where one
/// entry is wrong), the value and what is accepted.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ConfigError {
    /// A NaN or infinite value.
    #[error("{field} = {value}: accepted: a finite number")]
    NonFinite {
        /// Field, e.g. `gains.kp[3]`.
        field: String,
        /// The value.
        value: Real,
    },
    /// A scalar out of its range.
    #[error("{field} = {value}: accepted: {accepted}")]
    OutOfRange {
        /// Field, e.g. `alpha` or `gains.ks[2]`.
        field: String,
        /// The value.
        value: Real,
        /// The accepted range, e.g. `0 <= alpha < 1`.
        accepted: &'static str,
    },
    /// A matrix or vector whose size does not match the robot.
    #[error("{field} has {got}; accepted: {expected}")]
    WrongSize {
        /// Field.
        field: String,
        /// What was given, e.g. `6 values`.
        got: String,
        /// What fits, e.g. `a scalar, 7 values or 7x7 rows`.
        expected: String,
    },
    /// A full matrix that is not symmetric.
    #[error(
        "{field}[{row}][{col}] = {upper} but {field}[{col}][{row}] = {lower}; accepted: a symmetric matrix"
    )]
    NotSymmetric {
        /// Field.
        field: String,
        /// Row of the upper-triangle entry.
        row: usize,
        /// Column of the upper-triangle entry.
        col: usize,
        /// Entry (row, col).
        upper: Real,
        /// Entry (col, row).
        lower: Real,
    },
    /// A matrix that must be definite or semi-definite and is not.
    #[error("{field} has smallest eigenvalue {min_eigenvalue}; accepted: {accepted}")]
    NotDefinite {
        /// Field.
        field: String,
        /// Its smallest eigenvalue.
        min_eigenvalue: Real,
        /// `positive definite` or `positive semi-definite`.
        accepted: &'static str,
    },
    /// `end_frame` names no frame of the model.
    #[error("end_frame: {0}")]
    UnknownFrame(ModelError),
    /// Two extensions that must not be on together.
    #[error("{field} = true and {other} = true; accepted: at most one of them on ({why})")]
    Exclusive {
        /// One switch, e.g. `trajectory.enabled`.
        field: &'static str,
        /// The other, e.g. `setpoint_filter.enabled`.
        other: &'static str,
        /// Why, and what to choose.
        why: &'static str,
    },
}

/// The law's parameters, validated. Built by [`crate::ControllerConfig::validate`].
#[derive(Debug, Clone)]
pub struct Params {
    /// Δt, s.
    pub dt: Real,
    /// α of eq. (1).
    pub alpha: Real,
    /// Hold after (re)start.
    pub hold: HoldMode,
    /// Task-space frame.
    pub frame: FrameId,
    /// K_p, Nm/rad.
    pub kp: JointMatrix,
    /// K_d, Nm·s/rad.
    pub kd: JointMatrix,
    /// K_s, Nm/rad.
    pub ks: JointMatrix,
    /// K_s⁻¹, rad/Nm.
    pub ks_inv: JointMatrix,
    /// K_r, kg·m².
    pub kr: JointMatrix,
    /// K_r⁻¹, 1/(kg·m²).
    pub kr_inv: JointMatrix,
    /// K_l, 1/s.
    pub kl: JointMatrix,
    /// K_lp, 1/s.
    pub klp: JointMatrix,
    /// K_tp, N/m and Nm/rad.
    pub ktp: Matrix6,
    /// K_td, N·s/m and Nm·s/rad.
    pub ktd: Matrix6,
    /// Extension: |τ_c| bound per joint, Nm; `None` = off.
    pub torque_limit: Option<JointVector>,
    /// Extension: largest change of τ_c per cycle per joint, Nm; `None` = off.
    pub torque_step_limit: Option<JointVector>,
    /// Extension: null-space term; `None` = off.
    pub null_space: Option<NullSpaceParams>,
    /// Extension: setpoint filter factor β = 1 - exp(-Δt/T) per cycle; `None` = off.
    pub setpoint_filter_beta: Option<Real>,
    /// Extension: per joint, whether targets take the shortest path (continuous
    /// joints with the extension on); all `false` when off.
    pub shortest_path: Vec<bool>,
    /// Extension: joint-limit push; `None` = off.
    pub joint_limit_push: Option<LimitPushParams>,
    /// Joint position limits from the model (±inf for continuous joints), rad or m.
    pub lower: JointVector,
    /// Upper joint position limits, rad or m.
    pub upper: JointVector,
    /// Joint velocity limits from the model (0 = not given), rad/s or m/s.
    pub velocity: JointVector,
    /// Where the task frame can be at all, from the kinematic chain.
    pub reach: Reach,
    /// Largest setpoint step; `None` when `[setpoint_step]` is off or the
    /// setpoint filter is on (then a step is spread over time). A law with
    /// the trajectory on does not apply it.
    pub setpoint_step: Option<SetpointStepParams>,
    /// Extension: the online trajectory generator; `None` = off.
    pub trajectory: Option<TrajectoryParams>,
}

/// Trajectory limits, validated (`[trajectory]`).
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryParams {
    /// Peak joint velocity, acceleration and jerk per joint, rad/s, rad/s²,
    /// rad/s³ (m for prismatic joints).
    pub joint: AxisLimits,
    /// Peak task-frame speeds, accelerations and jerks per world axis.
    pub task: TaskLimits,
    /// A moving target without a goal for this long comes to rest, s.
    pub stream_timeout: Real,
}

/// A ball that holds every position the task frame's origin can take:
/// centred on the first moving joint's origin (fixed in the base frame, and
/// on its axis for a revolute joint), radius the sum of the lengths of the
/// link offsets from there to the frame plus the travel of prismatic joints
/// (rotations keep lengths, so no pose reaches farther). A bound, not the
/// exact workspace: a position outside it is unreachable for sure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reach {
    /// Centre, m, base frame.
    pub center: Vector3,
    /// Radius, m.
    pub radius: Real,
}

impl Reach {
    /// The reach of `frame` of `model`.
    pub fn of(model: &Model, frame: FrameId) -> Self {
        let f = &model.frames()[frame.0];
        let chain = model.support(f.body);
        let joints = model.joints();
        let Some(&first) = chain.first() else {
            // Fixed to the base: one point.
            return Self {
                center: f.placement.translation.vector,
                radius: 0.0,
            };
        };
        let travel = |j: usize| match joints[j].kind {
            JointKind::Prismatic => joints[j].lower.abs().max(joints[j].upper.abs()),
            JointKind::Revolute | JointKind::Continuous => 0.0,
        };
        let mut radius = f.placement.translation.vector.norm() + travel(first);
        for &j in &chain[1..] {
            radius += joints[j].origin.translation.vector.norm() + travel(j);
        }
        Self {
            center: joints[first].origin.translation.vector,
            radius,
        }
    }
}

/// Setpoint step bounds, validated (`[setpoint_step]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetpointStepParams {
    /// Largest |q_d,i - q_n,i|, rad (m for prismatic joints).
    pub max_joint: Real,
    /// Largest |p_d - p_n|, m.
    pub max_position: Real,
    /// Largest rotation angle between x_n and x_d, rad.
    pub max_rotation: Real,
}

/// Null-space extension parameters.
#[derive(Debug, Clone)]
pub struct NullSpaceParams {
    /// Posture stiffness per joint, Nm/rad.
    pub stiffness: JointVector,
    /// Damping per joint, Nm·s/rad.
    pub damping: JointVector,
    /// Pseudo-inverse damping λ.
    pub lambda: Real,
    /// Fixed posture, rad; `None` = q_s at (re)start.
    pub posture: Option<JointVector>,
}

/// Joint-limit push parameters.
#[derive(Debug, Clone, Copy)]
pub struct LimitPushParams {
    /// Margin, rad or m.
    pub margin: Real,
    /// Spring rate, Nm/rad or N/m.
    pub stiffness: Real,
}
