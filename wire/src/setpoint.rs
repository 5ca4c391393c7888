//! `Setpoint`: the goal, tools → controller.

use super::{
    ControlMode, JointArray, JointCountError, WireError, joint_count, joint_slices, wire_sample,
};
use crate::layout::sample;
use iceoryx2::prelude::ZeroCopySend;

/// Largest accepted deviation of |quaternion| from 1 in a task setpoint.
/// Tight enough that the controller can use the value as given (it is not
/// renormalised silently), loose enough for values typed with 9 digits.
pub const UNIT_QUATERNION_TOLERANCE: f64 = 1e-6;

sample! {
    /// A joint-space or task-space goal for the controller.
    ///
    /// Joint mode uses `q_d`, `qd_d` (the first `n_joints` entries); task mode uses
    /// `x_d_position`, `x_d_orientation` and the velocities `x_d_linear_velocity`,
    /// `x_d_angular_velocity`, and `n_joints` is 0. Both use `reach_in`. New in
    /// v2: the task velocities and `reach_in`, what a stream of goals says
    /// (the controller's trajectory arrives at each goal with its velocity, in
    /// `reach_in`).
    #[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
    #[type_name("pliant/Setpoint/v2")]
    pub struct Setpoint {
        /// Counter of the publishing tool, 1 for its first setpoint.
        pub seq: u64,
        /// CLOCK_MONOTONIC when the setpoint was published, ns; a restarted
        /// controller compares it with its own start to tell a new goal from one
        /// replayed by the service history.
        #[unit = "ns"]
        pub stamp_ns: u64,
        /// [`ControlMode`] code: 1 = joint, 2 = task.
        pub mode: u32,
        /// Active joint count in joint mode (must equal the robot's), 0 in task mode.
        pub n_joints: u32,
        /// q_d: desired joint position, rad, about each joint axis.
        #[unit = "rad"]
        pub q_d: JointArray,
        /// qd_d: desired joint velocity, rad/s: the velocity to arrive at q_d with
        /// (a stream's feed-forward; 0: at rest).
        #[unit = "rad/s"]
        pub qd_d: JointArray,
        /// x_d position: desired end-frame origin in the robot base (world) frame, m.
        #[unit = "m"]
        pub x_d_position: [f64; 3],
        /// x_d orientation: desired end-frame orientation, unit quaternion from
        /// the end frame to the base frame, stored **w, x, y, z** (scalar first,
        /// the order of nalgebra's `Quaternion::new(w, x, y, z)`, not of its
        /// `coords` storage which is x, y, z, w).
        #[unit = "1"]
        pub x_d_orientation: [f64; 4],
        /// Velocity of the end-frame origin to arrive at x_d with, base (world)
        /// axes, m/s (a stream's feed-forward; 0: at rest).
        #[unit = "m/s"]
        pub x_d_linear_velocity: [f64; 3],
        /// Angular velocity of the end frame to arrive at x_d with, base (world)
        /// axes, rad/s (0: at rest).
        #[unit = "rad/s"]
        pub x_d_angular_velocity: [f64; 3],
        /// Reach the goal this long after the controller takes it, s, 0 ..= 600
        /// (0: as soon as the trajectory's limits allow; they may make it later,
        /// never earlier). A stream at f Hz sends 1/f.
        #[unit = "s"]
        pub reach_in: f64,
    }
}

wire_sample!(Setpoint, |s| {
    super::check_joint_count(<Setpoint as super::WireSample>::TYPE_NAME, s.n_joints)?;
    s.control_mode().map(|_| ())
});

/// Why a setpoint was refused. Each variant names the field, the value and
/// what is accepted.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SetpointError {
    /// The mode code is unknown.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// The joint count does not fit a sample (1..=MAX_JOINTS).
    #[error(transparent)]
    JointCount(#[from] JointCountError),
    /// Joint mode with a joint count other than the robot's.
    #[error("setpoint n_joints = {value}: the robot has {expected} joints")]
    WrongJointCount {
        /// Joint count of the setpoint.
        value: usize,
        /// Joint count of the robot.
        expected: usize,
    },
    /// A value is NaN or infinite.
    #[error("setpoint {field}[{index}] = {value} is not finite")]
    NonFinite {
        /// The field (`q_d`, `qd_d`, `x_d_position`, `x_d_orientation`,
        /// `x_d_linear_velocity`, `x_d_angular_velocity`, `reach_in`).
        field: &'static str,
        /// Index in the field.
        index: usize,
        /// The value.
        value: f64,
    },
    /// The orientation quaternion is not of unit norm.
    #[error(
        "setpoint x_d_orientation has norm {norm}: a unit quaternion (w, x, y, z) is required, |norm - 1| <= {UNIT_QUATERNION_TOLERANCE}"
    )]
    NotUnitQuaternion {
        /// The norm found.
        norm: f64,
    },
}

fn finite(field: &'static str, values: &[f64]) -> Result<(), SetpointError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(SetpointError::NonFinite {
            field,
            index,
            value: values[index],
        }),
        None => Ok(()),
    }
}

impl Setpoint {
    /// A joint-space setpoint; `qd_d` defaults to zero. Checked with
    /// [`Setpoint::validate`] against `q_d.len()` joints.
    pub fn joint(q_d: &[f64], qd_d: Option<&[f64]>) -> Result<Self, SetpointError> {
        let n = q_d.len();
        let mut s = Self {
            mode: ControlMode::Joint.code(),
            n_joints: joint_count(n)?,
            ..Self::default()
        };
        s.q_d[..n].copy_from_slice(q_d);
        if let Some(qd) = qd_d {
            if qd.len() != n {
                return Err(SetpointError::WrongJointCount {
                    value: qd.len(),
                    expected: n,
                });
            }
            s.qd_d[..n].copy_from_slice(qd);
        }
        s.validate(n)?;
        Ok(s)
    }

    /// A task-space setpoint: position in the base frame (m) and orientation
    /// as a unit quaternion **(w, x, y, z)**.
    pub fn pose(position: [f64; 3], orientation_wxyz: [f64; 4]) -> Result<Self, SetpointError> {
        let s = Self {
            mode: ControlMode::Task.code(),
            x_d_position: position,
            x_d_orientation: orientation_wxyz,
            ..Self::default()
        };
        s.validate(0)?;
        Ok(s)
    }

    joint_slices!(q_d / q_d_mut, qd_d / qd_d_mut);

    /// The mode, decoded.
    pub fn control_mode(&self) -> Result<ControlMode, WireError> {
        ControlMode::from_code(<Self as super::WireSample>::TYPE_NAME, self.mode)
    }

    /// Checks the setpoint for a robot of `robot_joints` joints (ignored in
    /// task mode): mode known, joint count equal, every used value finite,
    /// quaternion of unit norm. Joint limits are checked by the controller,
    /// which has the model. Returns the mode.
    pub fn validate(&self, robot_joints: usize) -> Result<ControlMode, SetpointError> {
        let mode = self.control_mode()?;
        finite("reach_in", &[self.reach_in])?;
        match mode {
            ControlMode::Joint => {
                if self.n_joints as usize != robot_joints {
                    return Err(SetpointError::WrongJointCount {
                        value: self.n_joints as usize,
                        expected: robot_joints,
                    });
                }
                super::check_joint_count(<Self as super::WireSample>::TYPE_NAME, self.n_joints)?;
                finite("q_d", self.q_d())?;
                finite("qd_d", self.qd_d())?;
            }
            ControlMode::Task => {
                finite("x_d_position", &self.x_d_position)?;
                finite("x_d_orientation", &self.x_d_orientation)?;
                finite("x_d_linear_velocity", &self.x_d_linear_velocity)?;
                finite("x_d_angular_velocity", &self.x_d_angular_velocity)?;
                let norm = self
                    .x_d_orientation
                    .iter()
                    .map(|v| v * v)
                    .sum::<f64>()
                    .sqrt();
                if (norm - 1.0).abs() > UNIT_QUATERNION_TOLERANCE {
                    return Err(SetpointError::NotUnitQuaternion { norm });
                }
            }
        }
        Ok(mode)
    }
}
