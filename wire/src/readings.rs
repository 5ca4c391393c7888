//! `Readings`: the raw device view, plant (or robot) → HAL.

use super::{JointArray, JointCountError, joint_count, joint_slices, wire_sample};
use crate::layout::sample;
use iceoryx2::prelude::ZeroCopySend;

sample! {
    /// One measurement of the whole arm as the device reports it, before the HAL
    /// turns it into [`Sensors`](super::Sensors).
    ///
    /// Joint values are in each joint's frame (positive about the joint axis of
    /// the URDF). Position and velocity are measured on the motor side of the
    /// joint spring, expressed on the link side of the gear (rad, rad/s), as the
    /// Gen3 encoders do.
    #[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
    #[type_name("pliant/Readings/v2")]
    pub struct Readings {
        /// Device sample counter, 1 for the first sample.
        pub seq: u64,
        /// CLOCK_MONOTONIC when the device (plant) published this sample, ns.
        #[unit = "ns"]
        pub stamp_ns: u64,
        /// Device time of the measurement, ns since the device started: the
        /// simulated time in `sim-plant` (deterministic in lockstep), the robot's
        /// own clock on hardware.
        #[unit = "ns"]
        pub device_time_ns: u64,
        /// `seq` of the [`Currents`](super::Currents) sample applied before this
        /// measurement was taken (0 = none yet): in lockstep, the command this
        /// reading answers.
        pub currents_seq: u64,
        /// CLOCK_MONOTONIC when the device took that currents sample from its
        /// queue, ns (0 = none yet, or a device that does not say). New in v2:
        /// HAL → plant transport is `currents_taken_ns` minus the currents'
        /// `stamp_ns`, the plant's step `stamp_ns - currents_taken_ns`.
        #[unit = "ns"]
        pub currents_taken_ns: u64,
        /// Active joint count, 1..=[`MAX_JOINTS`](super::MAX_JOINTS).
        pub n_joints: u32,
        /// Device-level flags: bit 0 [`Readings::FAULT`], bit 1
        /// [`Readings::BRAKES_ENGAGED`], bit 2 [`Readings::COMMAND_TIMEOUT`],
        /// bit 3 [`Readings::UNCOMMANDED`].
        pub flags: u32,
        /// Bit j set: the brake of joint j is engaged.
        pub brake_mask: u32,
        /// Bit j set: joint j's actuator reports a fault.
        pub fault_mask: u32,
        /// Joint position, motor side of the spring, rad.
        #[unit = "rad"]
        pub position: JointArray,
        /// Joint velocity, motor side of the spring, rad/s.
        #[unit = "rad/s"]
        pub velocity: JointArray,
        /// Joint torque sensor (torque through the spring), Nm.
        #[unit = "Nm"]
        pub torque: JointArray,
        /// Measured motor current, A.
        #[unit = "A"]
        pub current: JointArray,
    }
}

wire_sample!(Readings, |s| {
    super::check_joint_count(<Readings as super::WireSample>::TYPE_NAME, s.n_joints)
});

impl Readings {
    /// Some actuator reports a fault (see `fault_mask`).
    pub const FAULT: u32 = 1 << 0;
    /// At least one brake is engaged (see `brake_mask`).
    pub const BRAKES_ENGAGED: u32 = 1 << 1;
    /// The device's own watchdog tripped: no current command arrived within
    /// its timeout, so it braked.
    pub const COMMAND_TIMEOUT: u32 = 1 << 2;
    /// This period was stepped without a current command (real time: none
    /// arrived within one period of the last step, so the previous current
    /// was held). Counts the periods a hot swap loses, as the plant saw them.
    pub const UNCOMMANDED: u32 = 1 << 3;

    /// A zeroed sample with `n_joints` active joints.
    pub fn new(n_joints: usize) -> Result<Self, JointCountError> {
        Ok(Self {
            n_joints: joint_count(n_joints)?,
            ..Self::default()
        })
    }

    joint_slices!(
        position / position_mut,
        velocity / velocity_mut,
        torque / torque_mut,
        current / current_mut,
    );

    /// True when `flag` (one of the associated constants) is set.
    #[inline]
    pub fn has(&self, flag: u32) -> bool {
        self.flags & flag != 0
    }
}
