//! `Currents`: the motor current command, HAL → plant (or robot).

use super::{JointArray, JointCountError, joint_count, joint_slices, wire_sample};
use crate::layout::sample;
use iceoryx2::prelude::ZeroCopySend;

sample! {
    /// Motor current per joint, what the HAL's current loop asks the device to
    /// drive, plus the brake request.
    #[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
    #[type_name("pliant/Currents/v1")]
    pub struct Currents {
        /// HAL command counter, 1 for the first sample.
        pub seq: u64,
        /// CLOCK_MONOTONIC when the HAL published this sample, ns.
        #[unit = "ns"]
        pub stamp_ns: u64,
        /// `seq` of the [`Readings`](super::Readings) this command answers
        /// (0 = none): in lockstep the plant checks it to advance exactly once.
        pub readings_seq: u64,
        /// `stamp_ns` of the [`Torques`](super::Torques) command converted into
        /// this sample (0 = none, e.g. a held or safe-state command), ns.
        #[unit = "ns"]
        pub source_stamp_ns: u64,
        /// Id of the HAL instance that sent it (see
        /// [`Sensors::hal_instance_id`](super::Sensors::hal_instance_id)).
        pub hal_instance_id: u64,
        /// Active joint count, 1..=[`MAX_JOINTS`](super::MAX_JOINTS).
        pub n_joints: u32,
        /// Bit 0 [`Currents::BRAKE`] (brake requested), bit 1
        /// [`Currents::HELD`] (the previous current held).
        pub flags: u32,
        /// Motor current command, A (positive drives the joint positively about
        /// its axis).
        #[unit = "A"]
        pub current: JointArray,
    }
}

wire_sample!(Currents, |s| {
    super::check_joint_count(<Currents as super::WireSample>::TYPE_NAME, s.n_joints)
});

impl Currents {
    /// Engage the brakes and drive no current (the safe state).
    pub const BRAKE: u32 = 1 << 0;
    /// No new valid command arrived in time: this repeats the previous
    /// current (a deadline miss in real time).
    pub const HELD: u32 = 1 << 1;

    /// A zeroed sample with `n_joints` active joints.
    pub fn new(n_joints: usize) -> Result<Self, JointCountError> {
        Ok(Self {
            n_joints: joint_count(n_joints)?,
            ..Self::default()
        })
    }

    joint_slices!(current / current_mut);

    /// True when `flag` (one of the associated constants) is set.
    #[inline]
    pub fn has(&self, flag: u32) -> bool {
        self.flags & flag != 0
    }
}
