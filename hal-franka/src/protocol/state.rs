//! `RobotState`, the robot's 1 kHz UDP datagram: one layout per version
//! (protocol 5 in f64, 2373 bytes; protocol 10 in f32 with two
//! accelerometer arrays, 1377 bytes), in the same field order. The Rust
//! side is f64 throughout; [`RobotState::encode`] and
//! [`RobotState::decode`] work on caller buffers and allocate nothing.

use super::{JOINTS, ProtocolError, Version, get_u64, need, put_u64};

/// Entries of the `errors` and `reflex_reason` arrays (both versions).
pub const ERRORS: usize = 41;

/// The printed names of the error flags, by index (libfranka's own
/// spelling, which its exceptions quote).
pub const ERROR_NAMES: [&str; ERRORS] = [
    "joint_position_limits_violation",
    "cartesian_position_limits_violation",
    "self_collision_avoidance_violation",
    "joint_velocity_violation",
    "cartesian_velocity_violation",
    "force_control_safety_violation",
    "joint_reflex",
    "cartesian_reflex",
    "max_goal_pose_deviation_violation",
    "max_path_pose_deviation_violation",
    "cartesian_velocity_profile_safety_violation",
    "joint_position_motion_generator_start_pose_invalid",
    "joint_motion_generator_position_limits_violation",
    "joint_motion_generator_velocity_limits_violation",
    "joint_motion_generator_velocity_discontinuity",
    "joint_motion_generator_acceleration_discontinuity",
    "cartesian_position_motion_generator_start_pose_invalid",
    "cartesian_motion_generator_elbow_limit_violation",
    "cartesian_motion_generator_velocity_limits_violation",
    "cartesian_motion_generator_velocity_discontinuity",
    "cartesian_motion_generator_acceleration_discontinuity",
    "cartesian_motion_generator_elbow_sign_inconsistent",
    "cartesian_motion_generator_start_elbow_invalid",
    "force_controller_desired_force_tolerance_violation",
    "start_elbow_sign_inconsistent",
    "communication_constraints_violation",
    "power_limit_violation",
    "cartesian_motion_generator_joint_position_limits_violation",
    "cartesian_motion_generator_joint_velocity_limits_violation",
    "cartesian_motion_generator_joint_velocity_discontinuity",
    "cartesian_motion_generator_joint_acceleration_discontinuity",
    "cartesian_position_motion_generator_invalid_frame_flag",
    "controller_torque_discontinuity",
    "joint_p2p_insufficient_torque_for_planning",
    "tau_J_range_violation",
    "instability_detected",
    "joint_move_in_wrong_direction",
    "cartesian_spline_motion_generator_violation",
    "joint_via_motion_generator_planning_joint_limit_violation",
    "base_acceleration_initialization_timeout",
    "base_acceleration_invalid_reading",
];

/// Error flag indices Pliant reacts to by name.
pub mod error {
    /// A joint beyond its position limit.
    pub const JOINT_POSITION_LIMITS: usize = 0;
    /// A joint beyond its velocity limit.
    pub const JOINT_VELOCITY: usize = 3;
    /// A joint torque beyond the collision threshold.
    pub const JOINT_REFLEX: usize = 6;
    /// A wrench beyond the collision threshold.
    pub const CARTESIAN_REFLEX: usize = 7;
    /// Commands came late or not at all.
    pub const COMMUNICATION_CONSTRAINTS: usize = 25;
    /// Power beyond the limit.
    pub const POWER_LIMIT: usize = 26;
    /// A torque command that jumps.
    pub const CONTROLLER_TORQUE_DISCONTINUITY: usize = 32;
    /// A measured torque out of its range.
    pub const TAU_J_RANGE: usize = 34;
}

/// The state's robot mode.
pub mod robot_mode {
    /// Otherwise (e.g. brakes closed).
    pub const OTHER: u8 = 0;
    /// Ready, no motion.
    pub const IDLE: u8 = 1;
    /// A motion runs.
    pub const MOVE: u8 = 2;
    /// Hand guiding.
    pub const GUIDING: u8 = 3;
    /// Stopped by a reflex; `AutomaticErrorRecovery` clears it.
    pub const REFLEX: u8 = 4;
    /// The user stop is pressed.
    pub const USER_STOPPED: u8 = 5;
    /// Recovering.
    pub const AUTOMATIC_ERROR_RECOVERY: u8 = 6;
}

/// The state's motion generator mode (0 is idle; a requested mode is one
/// higher here, see [`super::services::MoveRequest::state_motion_generator_mode`]).
pub mod motion_mode {
    /// No motion.
    pub const IDLE: u8 = 0;
    /// Protocol 10: torques without a generator.
    pub const NONE: u8 = 5;
}

/// What Pliant reads and writes of a `RobotState`; the fields it does not
/// use (frames, loads, Cartesian signals, accelerometers) go on the wire as
/// zeros, except where a value is given here.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotState {
    /// The robot's clock, ms (one per cycle; strictly increasing).
    pub message_id: u64,
    /// End effector pose in the base frame, column-major 4×4.
    pub o_t_ee: [f64; 16],
    /// Measured link-side joint torque τ_J, Nm.
    pub tau_j: [f64; JOINTS],
    /// The last commanded torque τ_J,d, Nm (libfranka's filters start from
    /// it).
    pub tau_j_d: [f64; JOINTS],
    /// Time derivative of τ_J, Nm/s.
    pub dtau_j: [f64; JOINTS],
    /// Link-side joint position q, rad.
    pub q: [f64; JOINTS],
    /// Desired q of the motion generator, rad.
    pub q_d: [f64; JOINTS],
    /// Link-side joint velocity q̇, rad/s.
    pub dq: [f64; JOINTS],
    /// Desired q̇, rad/s.
    pub dq_d: [f64; JOINTS],
    /// Desired q̈, rad/s².
    pub ddq_d: [f64; JOINTS],
    /// Estimated external torque, filtered, Nm.
    pub tau_ext_hat_filtered: [f64; JOINTS],
    /// Estimated external wrench on the stiffness frame, base axes: N, Nm.
    pub o_f_ext_hat_k: [f64; 6],
    /// The base's linear acceleration (gravity included), base axes, m/s²:
    /// libfranka's model takes gravity from it.
    pub o_ddp_o: [f64; 3],
    /// Motor-side position θ, rad.
    pub theta: [f64; JOINTS],
    /// Motor-side velocity θ̇, rad/s.
    pub dtheta: [f64; JOINTS],
    /// The running motion generator ([`motion_mode`]).
    pub motion_generator_mode: u8,
    /// The running controller (0 joint impedance, 2 external, 3 other).
    pub controller_mode: u8,
    /// Errors now (libfranka's `current_errors`), by [`ERROR_NAMES`].
    pub errors: [bool; ERRORS],
    /// What stopped the last motion (`last_motion_errors`).
    pub reflex_reason: [bool; ERRORS],
    /// [`robot_mode`].
    pub robot_mode: u8,
    /// Share of the last 100 commands that came in time, 0..=1 (0 with no
    /// motion running).
    pub control_command_success_rate: f64,
}

impl Default for RobotState {
    fn default() -> Self {
        let mut o_t_ee = [0.0; 16];
        for i in 0..4 {
            o_t_ee[5 * i] = 1.0;
        }
        Self {
            message_id: 0,
            o_t_ee,
            tau_j: [0.0; JOINTS],
            tau_j_d: [0.0; JOINTS],
            dtau_j: [0.0; JOINTS],
            q: [0.0; JOINTS],
            q_d: [0.0; JOINTS],
            dq: [0.0; JOINTS],
            dq_d: [0.0; JOINTS],
            ddq_d: [0.0; JOINTS],
            tau_ext_hat_filtered: [0.0; JOINTS],
            o_f_ext_hat_k: [0.0; 6],
            o_ddp_o: [0.0, 0.0, -9.81],
            theta: [0.0; JOINTS],
            dtheta: [0.0; JOINTS],
            motion_generator_mode: motion_mode::IDLE,
            controller_mode: 3,
            errors: [false; ERRORS],
            reflex_reason: [false; ERRORS],
            robot_mode: robot_mode::IDLE,
            control_command_success_rate: 0.0,
        }
    }
}

/// Byte offsets of one version's fields.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateLayout {
    /// Bytes per real number (8 in protocol 5, 4 in protocol 10).
    pub real: usize,
    /// `O_T_EE`.
    pub o_t_ee: usize,
    /// `tau_J`.
    pub tau_j: usize,
    /// `tau_J_d`.
    pub tau_j_d: usize,
    /// `dtau_J`.
    pub dtau_j: usize,
    /// `q`.
    pub q: usize,
    /// `q_d`.
    pub q_d: usize,
    /// `dq`.
    pub dq: usize,
    /// `dq_d`.
    pub dq_d: usize,
    /// `ddq_d`.
    pub ddq_d: usize,
    /// `tau_ext_hat_filtered`.
    pub tau_ext_hat_filtered: usize,
    /// `O_F_ext_hat_K`.
    pub o_f_ext_hat_k: usize,
    /// `O_ddP_O`.
    pub o_ddp_o: usize,
    /// `theta`.
    pub theta: usize,
    /// `dtheta`.
    pub dtheta: usize,
    /// `motion_generator_mode` (then `controller_mode`, `errors`,
    /// `reflex_reason`, `robot_mode`, the success rate).
    pub motion_generator_mode: usize,
    /// The datagram's length.
    pub len: usize,
}

impl StateLayout {
    /// The layout of `v`: the field list, walked once (field order and
    /// counts from the headers; only the element size and protocol 10's
    /// accelerometers differ).
    pub const fn of(v: Version) -> Self {
        let (real, accelerometers) = match v {
            Version::V5 => (8, 0),
            Version::V10 => (4, 2 * 6 * 3),
        };
        // Reals before each field, from message_id's 8 bytes on.
        let o_t_ee = 8;
        // O_T_EE, O_T_EE_d, F_T_EE, EE_T_K, F_T_NE, NE_T_EE; m_ee, I_ee,
        // F_x_Cee; m_load, I_load, F_x_Cload; elbow, elbow_d.
        let tau_j = o_t_ee + real * (6 * 16 + 1 + 9 + 3 + 1 + 9 + 3 + 2 + 2);
        let tau_j_d = tau_j + real * 7;
        let dtau_j = tau_j_d + real * 7;
        let q = dtau_j + real * 7;
        let q_d = q + real * 7;
        let dq = q_d + real * 7;
        let dq_d = dq + real * 7;
        let ddq_d = dq_d + real * 7;
        // joint_contact, cartesian_contact, joint_collision,
        // cartesian_collision.
        let tau_ext_hat_filtered = ddq_d + real * (7 + 7 + 6 + 7 + 6);
        let o_f_ext_hat_k = tau_ext_hat_filtered + real * 7;
        // K_F_ext_hat_K, O_dP_EE_d.
        let o_ddp_o = o_f_ext_hat_k + real * (6 + 6 + 6);
        // elbow_c, delbow_c, ddelbow_c, O_T_EE_c, O_dP_EE_c, O_ddP_EE_c.
        let theta = o_ddp_o + real * (3 + 2 + 2 + 2 + 16 + 6 + 6);
        let dtheta = theta + real * 7;
        let motion_generator_mode = dtheta + real * (7 + accelerometers);
        // Two mode bytes, the two flag arrays, robot_mode, the rate.
        let len = motion_generator_mode + 2 + 2 * ERRORS + 1 + real;
        Self {
            real,
            o_t_ee,
            tau_j,
            tau_j_d,
            dtau_j,
            q,
            q_d,
            dq,
            dq_d,
            ddq_d,
            tau_ext_hat_filtered,
            o_f_ext_hat_k,
            o_ddp_o,
            theta,
            dtheta,
            motion_generator_mode,
            len,
        }
    }
}

/// The datagram's length in `v` (2373 or 1377 bytes).
pub const fn state_len(v: Version) -> usize {
    StateLayout::of(v).len
}

/// The longest state datagram of any version, bytes.
pub const MAX_STATE_LEN: usize = state_len(Version::V5);

fn put_reals(b: &mut [u8], at: usize, real: usize, xs: &[f64]) {
    for (i, x) in xs.iter().enumerate() {
        let o = at + real * i;
        if real == 8 {
            b[o..o + 8].copy_from_slice(&x.to_le_bytes());
        } else {
            b[o..o + 4].copy_from_slice(&(*x as f32).to_le_bytes());
        }
    }
}

fn get_reals(b: &[u8], at: usize, real: usize, out: &mut [f64]) {
    for (i, x) in out.iter_mut().enumerate() {
        let o = at + real * i;
        *x = if real == 8 {
            let mut a = [0; 8];
            a.copy_from_slice(&b[o..o + 8]);
            f64::from_le_bytes(a)
        } else {
            let mut a = [0; 4];
            a.copy_from_slice(&b[o..o + 4]);
            f64::from(f32::from_le_bytes(a))
        };
    }
}

impl RobotState {
    /// Writes the datagram into `out[..state_len(v)]` (zeros where this
    /// struct has no field); returns its length.
    pub fn encode(&self, v: Version, out: &mut [u8]) -> Result<usize, ProtocolError> {
        let l = StateLayout::of(v);
        need(out, l.len, "RobotState buffer")?;
        let out = &mut out[..l.len];
        out.fill(0);
        put_u64(out, 0, self.message_id);
        let r = l.real;
        put_reals(out, l.o_t_ee, r, &self.o_t_ee);
        put_reals(out, l.tau_j, r, &self.tau_j);
        put_reals(out, l.tau_j_d, r, &self.tau_j_d);
        put_reals(out, l.dtau_j, r, &self.dtau_j);
        put_reals(out, l.q, r, &self.q);
        put_reals(out, l.q_d, r, &self.q_d);
        put_reals(out, l.dq, r, &self.dq);
        put_reals(out, l.dq_d, r, &self.dq_d);
        put_reals(out, l.ddq_d, r, &self.ddq_d);
        put_reals(out, l.tau_ext_hat_filtered, r, &self.tau_ext_hat_filtered);
        put_reals(out, l.o_f_ext_hat_k, r, &self.o_f_ext_hat_k);
        put_reals(out, l.o_ddp_o, r, &self.o_ddp_o);
        put_reals(out, l.theta, r, &self.theta);
        put_reals(out, l.dtheta, r, &self.dtheta);
        let m = l.motion_generator_mode;
        out[m] = self.motion_generator_mode;
        out[m + 1] = self.controller_mode;
        for i in 0..ERRORS {
            out[m + 2 + i] = u8::from(self.errors[i]);
            out[m + 2 + ERRORS + i] = u8::from(self.reflex_reason[i]);
        }
        out[m + 2 + 2 * ERRORS] = self.robot_mode;
        put_reals(
            out,
            m + 3 + 2 * ERRORS,
            r,
            &[self.control_command_success_rate],
        );
        Ok(l.len)
    }

    /// Reads a datagram of `v` (exactly its length: a datagram of another
    /// version's length is refused, not misread).
    pub fn decode(v: Version, b: &[u8], out: &mut RobotState) -> Result<(), ProtocolError> {
        let l = StateLayout::of(v);
        if b.len() != l.len {
            return Err(ProtocolError::Short {
                what: "RobotState datagram (exact length)",
                got: b.len(),
                need: l.len,
            });
        }
        let r = l.real;
        out.message_id = get_u64(b, 0);
        get_reals(b, l.o_t_ee, r, &mut out.o_t_ee);
        get_reals(b, l.tau_j, r, &mut out.tau_j);
        get_reals(b, l.tau_j_d, r, &mut out.tau_j_d);
        get_reals(b, l.dtau_j, r, &mut out.dtau_j);
        get_reals(b, l.q, r, &mut out.q);
        get_reals(b, l.q_d, r, &mut out.q_d);
        get_reals(b, l.dq, r, &mut out.dq);
        get_reals(b, l.dq_d, r, &mut out.dq_d);
        get_reals(b, l.ddq_d, r, &mut out.ddq_d);
        get_reals(b, l.tau_ext_hat_filtered, r, &mut out.tau_ext_hat_filtered);
        get_reals(b, l.o_f_ext_hat_k, r, &mut out.o_f_ext_hat_k);
        get_reals(b, l.o_ddp_o, r, &mut out.o_ddp_o);
        get_reals(b, l.theta, r, &mut out.theta);
        get_reals(b, l.dtheta, r, &mut out.dtheta);
        let m = l.motion_generator_mode;
        out.motion_generator_mode = b[m];
        out.controller_mode = b[m + 1];
        for i in 0..ERRORS {
            out.errors[i] = b[m + 2 + i] != 0;
            out.reflex_reason[i] = b[m + 2 + ERRORS + i] != 0;
        }
        out.robot_mode = b[m + 2 + 2 * ERRORS];
        let mut rate = [0.0];
        get_reals(b, m + 3 + 2 * ERRORS, r, &mut rate);
        out.control_command_success_rate = rate[0];
        Ok(())
    }

    /// Whether any error flag is set.
    pub fn has_errors(&self) -> bool {
        self.errors.iter().any(|e| *e)
    }
}

/// The names of the set flags, as libfranka prints them, into `out`
/// (`["a", "b"]`); allocation-free when `out` has room.
pub fn write_error_names(flags: &[bool; ERRORS], out: &mut String) {
    out.push('[');
    let mut first = true;
    for (i, set) in flags.iter().enumerate() {
        if *set {
            if !first {
                out.push_str(", ");
            }
            first = false;
            out.push('"');
            out.push_str(ERROR_NAMES[i]);
            out.push('"');
        }
    }
    out.push(']');
}
