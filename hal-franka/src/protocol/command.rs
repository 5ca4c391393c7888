//! `RobotCommand`, the client's answer to each state (UDP): the motion
//! generator's part (all f64, the same in both versions) and the torques;
//! protocol 10 adds the torque loop's own "finished" flag. Encoded into
//! and decoded from caller buffers, allocation-free.

use super::{JOINTS, ProtocolError, Version, get_f64s, get_u64, need, put_f64s, put_u64};

/// Offset of `motion_generation_finished`.
const MOTION_FINISHED: usize = 313;
/// Offset of the torques `tau_J_d`.
const TAU_J_D: usize = 314;
/// Offset of protocol 10's `torque_command_finished`.
const TORQUE_FINISHED: usize = 370;

/// The datagram's length in `v` (370 or 371 bytes).
pub const fn command_len(v: Version) -> usize {
    match v {
        Version::V5 => 370,
        Version::V10 => 371,
    }
}

/// The longest command datagram of any version, bytes.
pub const MAX_COMMAND_LEN: usize = command_len(Version::V10);

/// What a torque-controlling client sends each cycle (the generator's
/// positions, poses and elbow go as zeros).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotCommand {
    /// The `message_id` of the state this command answers.
    pub message_id: u64,
    /// The joint-velocity generator's q̇_c, rad/s (protocol 5's torque
    /// control runs one at zero).
    pub dq_c: [f64; JOINTS],
    /// The generator has finished (protocol 5 ends a torque motion so).
    pub motion_generation_finished: bool,
    /// τ_J,d: joint torques without gravity and friction (the robot adds
    /// its own compensation of both), Nm.
    pub tau_j_d: [f64; JOINTS],
    /// Protocol 10: the torque motion has finished.
    pub torque_command_finished: bool,
}

impl Default for RobotCommand {
    fn default() -> Self {
        Self {
            message_id: 0,
            dq_c: [0.0; JOINTS],
            motion_generation_finished: false,
            tau_j_d: [0.0; JOINTS],
            torque_command_finished: false,
        }
    }
}

impl RobotCommand {
    /// Writes the datagram into `out[..command_len(v)]`; returns its length.
    pub fn encode(&self, v: Version, out: &mut [u8]) -> Result<usize, ProtocolError> {
        let n = command_len(v);
        need(out, n, "RobotCommand buffer")?;
        let out = &mut out[..n];
        out.fill(0);
        put_u64(out, 0, self.message_id);
        put_f64s(out, 64, &self.dq_c);
        out[MOTION_FINISHED] = u8::from(self.motion_generation_finished);
        put_f64s(out, TAU_J_D, &self.tau_j_d);
        if v == Version::V10 {
            out[TORQUE_FINISHED] = u8::from(self.torque_command_finished);
        }
        Ok(n)
    }

    /// Reads a datagram of `v` (exactly its length).
    pub fn decode(v: Version, b: &[u8], out: &mut RobotCommand) -> Result<(), ProtocolError> {
        let n = command_len(v);
        if b.len() != n {
            return Err(ProtocolError::Short {
                what: "RobotCommand datagram (exact length)",
                got: b.len(),
                need: n,
            });
        }
        out.message_id = get_u64(b, 0);
        get_f64s(b, 64, &mut out.dq_c);
        out.motion_generation_finished = b[MOTION_FINISHED] != 0;
        get_f64s(b, TAU_J_D, &mut out.tau_j_d);
        out.torque_command_finished = v == Version::V10 && b[TORQUE_FINISHED] != 0;
        Ok(())
    }

    /// Whether this command ends the motion in `v` (libfranka sets the
    /// generator's flag in protocol 5, the torque flag in protocol 10).
    pub fn finishes(&self, v: Version) -> bool {
        match v {
            Version::V5 => self.motion_generation_finished,
            Version::V10 => self.torque_command_finished || self.motion_generation_finished,
        }
    }
}
