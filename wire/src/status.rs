//! `Status`: the controller's internal state, controller → tools.

use super::{
    ControlMode, ControllerState, JointArray, JointCountError, WireError, joint_count,
    joint_slices, wire_sample,
};
use crate::layout::sample;
use iceoryx2::prelude::ZeroCopySend;

sample! {
    /// One control period of the controller as seen from outside: its nominal
    /// state, the two torque terms, timing and state machine, for tools, logs
    /// and plots. Published once per command.
    #[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
    #[type_name("pliant/Status/v1")]
    pub struct Status {
        /// Controller status counter, 1 for the first sample.
        pub seq: u64,
        /// CLOCK_MONOTONIC when the status was published, ns.
        #[unit = "ns"]
        pub stamp_ns: u64,
        /// [`Sensors::seq`](super::Sensors::seq) of the sample the last command answered.
        pub sensor_seq: u64,
        /// Device time of that sensor sample, ns (deterministic in lockstep: use
        /// it, not `stamp_ns`, as the time axis of logs).
        #[unit = "ns"]
        pub device_time_ns: u64,
        /// HAL instance the controller follows (0 = none yet).
        pub hal_instance_id: u64,
        /// Time the control law took this period (sensor read to command
        /// published), ns.
        #[unit = "ns"]
        pub compute_ns: u64,
        /// Commands published since start.
        pub commands: u64,
        /// `seq` of the last setpoint accepted (0 = none; holding).
        pub setpoint_seq: u64,
        /// Setpoints refused since start (invalid, wrong joint count, out of limits).
        pub setpoints_rejected: u64,
        /// Times the sensor stream was lost (entered [`ControllerState::SensorsLost`]).
        pub sensor_losses: u64,
        /// Active joint count, 1..=[`MAX_JOINTS`](super::MAX_JOINTS).
        pub n_joints: u32,
        /// [`ControllerState`] code: 1 waiting for sensors, 2 running, 3 sensors
        /// lost, 4 fault.
        pub state: u32,
        /// [`ControlMode`] code of the active law: 1 joint, 2 task.
        pub mode: u32,
        /// [`BackendKind`](super::BackendKind) code of the HAL followed: 1 sim,
        /// 2 real, 0 none.
        pub backend_kind: u32,
        /// q_n: nominal motor position, rad.
        #[unit = "rad"]
        pub q_n: JointArray,
        /// qd_n: nominal motor velocity, rad/s.
        #[unit = "rad/s"]
        pub qd_n: JointArray,
        /// f: friction-observer torque (equation 6), Nm.
        #[unit = "Nm"]
        pub f: JointArray,
        /// tau_task: task torque (equation 2 or its task-space form), Nm.
        #[unit = "Nm"]
        pub tau_task: JointArray,
        /// tau_c: commanded torque sent (tau_task + f, after any optional limits), Nm.
        #[unit = "Nm"]
        pub tau_c: JointArray,
        /// x_n position: end-frame origin at q_n in the base frame, m.
        #[unit = "m"]
        pub x_n_position: [f64; 3],
        /// x_n orientation: end-frame orientation at q_n, unit quaternion
        /// **(w, x, y, z)**, end frame to base frame.
        #[unit = "1"]
        pub x_n_orientation: [f64; 4],
    }
}

wire_sample!(Status, |s| {
    super::check_joint_count(<Status as super::WireSample>::TYPE_NAME, s.n_joints)?;
    s.controller_state()?;
    s.control_mode().map(|_| ())
});

impl Status {
    /// A zeroed status with `n_joints` active joints.
    pub fn new(
        n_joints: usize,
        state: ControllerState,
        mode: ControlMode,
    ) -> Result<Self, JointCountError> {
        Ok(Self {
            n_joints: joint_count(n_joints)?,
            state: state.code(),
            mode: mode.code(),
            x_n_orientation: [1.0, 0.0, 0.0, 0.0],
            ..Self::default()
        })
    }

    joint_slices!(
        q_n / q_n_mut,
        qd_n / qd_n_mut,
        f / f_mut,
        tau_task / tau_task_mut,
        tau_c / tau_c_mut,
    );

    /// The state machine state, decoded.
    pub fn controller_state(&self) -> Result<ControllerState, WireError> {
        ControllerState::from_code(<Self as super::WireSample>::TYPE_NAME, self.state)
    }

    /// The control mode, decoded.
    pub fn control_mode(&self) -> Result<ControlMode, WireError> {
        ControlMode::from_code(<Self as super::WireSample>::TYPE_NAME, self.mode)
    }
}
