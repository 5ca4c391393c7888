//! `Torques`: the joint torque command, controller → HAL.

use super::{
    ControlMode, JointArray, JointCountError, WireError, joint_count, joint_slices, wire_sample,
};
use crate::layout::sample;
use iceoryx2::prelude::ZeroCopySend;

sample! {
    /// The commanded joint torque tau_c (equation 7 of the formulation) and the
    /// sensor sample it answers.
    #[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
    #[type_name("pliant/Torques/v2")]
    pub struct Torques {
        /// Controller command counter, 1 for the first command.
        pub seq: u64,
        /// CLOCK_MONOTONIC when the controller's law finished this command, ns
        /// (equal to the [`Status::stamp_ns`](super::Status::stamp_ns) of the same step).
        #[unit = "ns"]
        pub stamp_ns: u64,
        /// [`Sensors::seq`](super::Sensors::seq) of the sample this command was
        /// computed from.
        pub sensor_seq: u64,
        /// [`Sensors::stamp_ns`](super::Sensors::stamp_ns) of that sample, ns: lets
        /// the HAL measure end to end without keeping a history.
        #[unit = "ns"]
        pub sensor_stamp_ns: u64,
        /// [`Sensors::hal_instance_id`](super::Sensors::hal_instance_id) of that
        /// sample: a HAL applies only commands that answer its own samples.
        pub hal_instance_id: u64,
        /// CLOCK_MONOTONIC when the controller took that sensor sample from its
        /// queue, ns. New in v2: HAL → controller transport is
        /// `sensor_taken_ns - sensor_stamp_ns`.
        #[unit = "ns"]
        pub sensor_taken_ns: u64,
        /// CLOCK_MONOTONIC right before the controller handed this command to
        /// iceoryx2, ns (`stamp_ns`, the end of the law, is earlier by the status
        /// bookkeeping). New in v2: controller → HAL transport is the HAL's
        /// arrival stamp minus `sent_ns`.
        #[unit = "ns"]
        pub sent_ns: u64,
        /// Active joint count, 1..=[`MAX_JOINTS`](super::MAX_JOINTS).
        pub n_joints: u32,
        /// [`ControlMode`] code of the law that produced the command: 1 joint,
        /// 2 task.
        pub mode: u32,
        /// tau_c: commanded joint torque, Nm, about each joint axis.
        #[unit = "Nm"]
        pub tau_c: JointArray,
    }
}

wire_sample!(Torques, |s| {
    super::check_joint_count(<Torques as super::WireSample>::TYPE_NAME, s.n_joints)?;
    s.control_mode().map(|_| ())
});

impl Torques {
    /// A zeroed command with `n_joints` active joints, produced in `mode`.
    pub fn new(n_joints: usize, mode: ControlMode) -> Result<Self, JointCountError> {
        Ok(Self {
            n_joints: joint_count(n_joints)?,
            mode: mode.code(),
            ..Self::default()
        })
    }

    joint_slices!(tau_c / tau_c_mut);

    /// The control mode, decoded.
    pub fn control_mode(&self) -> Result<ControlMode, WireError> {
        ControlMode::from_code(<Self as super::WireSample>::TYPE_NAME, self.mode)
    }
}
