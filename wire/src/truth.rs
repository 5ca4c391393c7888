//! `Truth`: the simulated plant's true state, plant → tools (evaluation only).

use super::{JointArray, JointCountError, joint_count, joint_slices, wire_sample};
use crate::layout::sample;
use iceoryx2::prelude::ZeroCopySend;

sample! {
    /// The true state of the simulated elastic-joint arm, published by
    /// `sim-plant` next to its [`Readings`](super::Readings) so that tests and the
    /// demo can judge the controller on quantities no real sensor gives (link
    /// position, friction torque). A real HAL never publishes it.
    ///
    /// Joint values are in each joint's frame; motor quantities are expressed on
    /// the link side of the gear.
    #[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
    #[type_name("pliant/Truth/v1")]
    pub struct Truth {
        /// Plant sample counter, equal to the `seq` of the readings of the same step.
        pub seq: u64,
        /// CLOCK_MONOTONIC when published, ns.
        #[unit = "ns"]
        pub stamp_ns: u64,
        /// Simulated time, ns since the plant started.
        #[unit = "ns"]
        pub device_time_ns: u64,
        /// Active joint count, 1..=[`MAX_JOINTS`](super::MAX_JOINTS).
        pub n_joints: u32,
        /// The same device flags as [`Readings::flags`](super::Readings::flags),
        /// and bit 8 [`Truth::WRENCH_TAKEN`].
        pub flags: u32,
        /// q: link position, rad.
        #[unit = "rad"]
        pub q: JointArray,
        /// qd: link velocity, rad/s.
        #[unit = "rad/s"]
        pub qd: JointArray,
        /// theta: motor position, rad.
        #[unit = "rad"]
        pub theta: JointArray,
        /// thetad: motor velocity, rad/s.
        #[unit = "rad/s"]
        pub thetad: JointArray,
        /// tau_j: true torque through the joint spring, Nm (before sensor noise).
        #[unit = "Nm"]
        pub tau_j: JointArray,
        /// tau_f: motor-side friction torque, Nm.
        #[unit = "Nm"]
        pub tau_f: JointArray,
        /// tau_ext: joint torque of the external wrench, J^T F_ext, Nm.
        #[unit = "Nm"]
        pub tau_ext: JointArray,
    }
}

wire_sample!(Truth, |s| {
    super::check_joint_count(<Truth as super::WireSample>::TYPE_NAME, s.n_joints)
});

impl Truth {
    /// Flag: a wrench (or a release) was taken just before the step that
    /// produced this sample, so it acted from the step's start. A recording
    /// knows from it the step each push began in (`pliant replay`). Not a
    /// device flag: readings never carry it.
    pub const WRENCH_TAKEN: u32 = 1 << 8;

    /// A zeroed sample with `n_joints` active joints.
    pub fn new(n_joints: usize) -> Result<Self, JointCountError> {
        Ok(Self {
            n_joints: joint_count(n_joints)?,
            ..Self::default()
        })
    }

    joint_slices!(
        q / q_mut,
        qd / qd_mut,
        theta / theta_mut,
        thetad / thetad_mut,
        tau_j / tau_j_mut,
        tau_f / tau_f_mut,
        tau_ext / tau_ext_mut,
    );
}
