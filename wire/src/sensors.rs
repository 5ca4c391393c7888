//! `Sensors`: what the controller reads, HAL → controller.

use super::{
    BackendKind, JointArray, JointCountError, WireError, joint_count, joint_slices, wire_sample,
};
use crate::layout::sample;
use iceoryx2::prelude::ZeroCopySend;

sample! {
    /// The measurement the control law reads each period (q_s, qd_s, tau_s of
    /// the formulation), stamped with the identity of the HAL instance that
    /// produced it, and the HAL's loop counters.
    ///
    /// Joint values are in each joint's frame (positive about the URDF joint
    /// axis); position and velocity are measured on the motor side of the joint
    /// spring, expressed on the link side of the gear.
    #[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
    #[type_name("pliant/Sensors/v2")]
    pub struct Sensors {
        /// HAL sensor counter, 1 for the first sample of this HAL instance; a
        /// command answers it in [`Torques::sensor_seq`](super::Torques::sensor_seq).
        pub seq: u64,
        /// CLOCK_MONOTONIC when the HAL published this sample, ns.
        #[unit = "ns"]
        pub stamp_ns: u64,
        /// `stamp_ns` of the device [`Readings`](super::Readings) this sample was
        /// made from, ns (the plant → HAL hop is `stamp_ns - source_stamp_ns`).
        #[unit = "ns"]
        pub source_stamp_ns: u64,
        /// Device time of the measurement, ns (simulated time in lockstep).
        #[unit = "ns"]
        pub device_time_ns: u64,
        /// Id of the HAL instance that published this sample; unique per HAL
        /// process start (see `hal::new_instance_id`). A change tells the
        /// controller that the HAL was swapped or restarted.
        pub hal_instance_id: u64,
        /// The HAL's nominal control period, ns (1 000 000 at 1 kHz).
        #[unit = "ns"]
        pub period_ns: u64,
        /// Commands this HAL instance rejected so far (non-finite, out of limit,
        /// wrong length).
        pub commands_rejected: u64,
        /// Periods this HAL instance ended without a new valid command so far
        /// (real time: deadline misses; the previous current was held).
        pub deadline_misses: u64,
        /// [`Torques::sensor_seq`](super::Torques::sensor_seq) of the last command
        /// the HAL applied (0 = none yet).
        pub last_command_sensor_seq: u64,
        /// CLOCK_MONOTONIC when that command arrived at the HAL, ns (0 = none):
        /// end to end is `last_command_arrival_ns` minus the `stamp_ns` of sensor
        /// sample `last_command_sensor_seq`.
        #[unit = "ns"]
        pub last_command_arrival_ns: u64,
        /// CLOCK_MONOTONIC when the HAL started the device read that returned
        /// the readings of this sample, ns (real time: its wake-up at the tick).
        /// New in v2: the readings waited `source_ready_ns - source_stamp_ns`
        /// for the HAL when that is positive (the tick wait of `pliant latency`).
        #[unit = "ns"]
        pub source_ready_ns: u64,
        /// CLOCK_MONOTONIC when that read returned the readings, ns. New in v2:
        /// plant → HAL transport is `source_taken_ns - max(source_stamp_ns,
        /// source_ready_ns)`, the HAL's own forwarding `stamp_ns - source_taken_ns`.
        #[unit = "ns"]
        pub source_taken_ns: u64,
        /// Bit 0 [`Sensors::DEVICE_FAULT`], bit 1 [`Sensors::BRAKES_ENGAGED`],
        /// bit 2 [`Sensors::SAFE_STATE`], bit 3 [`Sensors::DEVICE_LOST`].
        pub flags: u64,
        /// Active joint count, 1..=[`MAX_JOINTS`](super::MAX_JOINTS).
        pub n_joints: u32,
        /// [`BackendKind`] code of the HAL that published this sample: 1 sim,
        /// 2 real.
        pub backend_kind: u32,
        /// q_s: joint position, motor side of the spring, rad.
        #[unit = "rad"]
        pub q_s: JointArray,
        /// qd_s: joint velocity, motor side of the spring, rad/s.
        #[unit = "rad/s"]
        pub qd_s: JointArray,
        /// tau_s: joint torque sensor, Nm.
        #[unit = "Nm"]
        pub tau_s: JointArray,
    }
}

wire_sample!(Sensors, |s| {
    super::check_joint_count(<Sensors as super::WireSample>::TYPE_NAME, s.n_joints)?;
    s.backend().map(|_| ())
});

impl Sensors {
    /// The device reports a fault.
    pub const DEVICE_FAULT: u64 = 1 << 0;
    /// Brakes are engaged.
    pub const BRAKES_ENGAGED: u64 = 1 << 1;
    /// The HAL put the arm in its safe state (brakes, zero current) because
    /// no valid command arrived for its configured number of periods.
    pub const SAFE_STATE: u64 = 1 << 2;
    /// The HAL has no fresh device readings (the measurement is stale).
    pub const DEVICE_LOST: u64 = 1 << 3;

    /// A zeroed sample with `n_joints` active joints from a HAL of `backend`.
    pub fn new(n_joints: usize, backend: BackendKind) -> Result<Self, JointCountError> {
        Ok(Self {
            n_joints: joint_count(n_joints)?,
            backend_kind: backend.code(),
            ..Self::default()
        })
    }

    joint_slices!(q_s / q_s_mut, qd_s / qd_s_mut, tau_s / tau_s_mut);

    /// The backend kind, decoded.
    pub fn backend(&self) -> Result<BackendKind, WireError> {
        BackendKind::from_code(<Self as super::WireSample>::TYPE_NAME, self.backend_kind)
    }

    /// True when `flag` (one of the associated constants) is set.
    #[inline]
    pub fn has(&self, flag: u64) -> bool {
        self.flags & flag != 0
    }
}
