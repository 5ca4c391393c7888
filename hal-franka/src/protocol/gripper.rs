//! The Franka Hand's protocol (version 3, the same under libfranka 0.9 and
//! 0.21): TCP port 1338 behind a 10-byte header whose command is a u16,
//! statuses u16, and the hand's state over UDP (23 bytes).

use super::{ProtocolError, get_f64, get_u16, get_u32, need, put_f64, put_u16, put_u32};

/// The hand's protocol version.
pub const VERSION: u16 = 3;
/// Bytes of the hand's header.
pub const HEADER_LEN: usize = 10;
/// Bytes of the hand's UDP state.
pub const STATE_LEN: usize = 23;

/// The Franka Hand's largest opening, m (80 mm; homing measures the
/// hand's own).
pub const MAX_WIDTH: f64 = 0.08;
/// The fastest opening speed Pliant commands, m/s.
pub const MAX_SPEED: f64 = 0.1;
/// The largest grasping force, N (the hand's 70 N continuous, 140 N peak).
pub const MAX_FORCE: f64 = 140.0;

/// A hand command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GripperCommand {
    /// Version check and the client's UDP port.
    Connect,
    /// Close and open fully to learn the width.
    Homing,
    /// Close on an object with a force.
    Grasp,
    /// Go to a width.
    Move,
    /// Stop.
    Stop,
}

impl GripperCommand {
    /// The code on the wire.
    pub fn code(self) -> u16 {
        match self {
            GripperCommand::Connect => 0,
            GripperCommand::Homing => 1,
            GripperCommand::Grasp => 2,
            GripperCommand::Move => 3,
            GripperCommand::Stop => 4,
        }
    }

    /// The command a code names.
    pub fn from_code(code: u16) -> Result<Self, ProtocolError> {
        [
            Self::Connect,
            Self::Homing,
            Self::Grasp,
            Self::Move,
            Self::Stop,
        ]
        .into_iter()
        .find(|c| c.code() == code)
        .ok_or(ProtocolError::UnknownCommand {
            code: u32::from(code),
            version: super::Version::V5,
        })
    }
}

/// A hand command's answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GripperStatus {
    /// Done.
    Success = 0,
    /// Failed (libfranka raises).
    Fail = 1,
    /// Ran but did not reach its goal, e.g. nothing grasped (libfranka
    /// returns false).
    Unsuccessful = 2,
    /// Stopped by another command.
    Aborted = 3,
}

/// The hand's header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GripperHeader {
    /// [`GripperCommand::code`].
    pub command: u16,
    /// Chosen by the client; echoed.
    pub command_id: u32,
    /// The whole message's length, bytes.
    pub size: u32,
}

impl GripperHeader {
    /// Reads the header from the first [`HEADER_LEN`] bytes.
    pub fn read(b: &[u8]) -> Result<Self, ProtocolError> {
        need(b, HEADER_LEN, "gripper header")?;
        let h = Self {
            command: get_u16(b, 0),
            command_id: get_u32(b, 2),
            size: get_u32(b, 6),
        };
        if (h.size as usize) < HEADER_LEN {
            return Err(ProtocolError::BadSize(h.size));
        }
        Ok(h)
    }

    fn write(&self, b: &mut [u8]) {
        put_u16(b, 0, self.command);
        put_u32(b, 2, self.command_id);
        put_u32(b, 6, self.size);
    }
}

/// A zeroed message with its header.
fn message(command: GripperCommand, command_id: u32, len: usize) -> Vec<u8> {
    let mut b = vec![0u8; len];
    GripperHeader {
        command: command.code(),
        command_id,
        size: len as u32,
    }
    .write(&mut b);
    b
}

/// `Connect`'s request: version, UDP port.
pub fn connect_request(command_id: u32, udp_port: u16) -> Vec<u8> {
    let mut b = message(GripperCommand::Connect, command_id, 14);
    put_u16(&mut b, 10, VERSION);
    put_u16(&mut b, 12, udp_port);
    b
}

/// `Connect`'s answer: status 0 (or 1, versions differ) and the hand's version.
pub fn connect_response(command_id: u32, status: u16) -> Vec<u8> {
    let mut b = message(GripperCommand::Connect, command_id, 14);
    put_u16(&mut b, 10, status);
    put_u16(&mut b, 12, VERSION);
    b
}

/// A command's answer (12 bytes).
pub fn response(command: GripperCommand, command_id: u32, status: GripperStatus) -> Vec<u8> {
    let mut b = message(command, command_id, 12);
    put_u16(&mut b, 10, status as u16);
    b
}

/// The status of an answer.
pub fn response_status(b: &[u8]) -> Result<u16, ProtocolError> {
    need(b, 12, "gripper response")?;
    Ok(get_u16(b, 10))
}

/// `Move`: width m, speed m/s.
pub fn move_request(command_id: u32, width: f64, speed: f64) -> Vec<u8> {
    let mut b = message(GripperCommand::Move, command_id, 26);
    put_f64(&mut b, 10, width);
    put_f64(&mut b, 18, speed);
    b
}

/// `Grasp`: width m, tolerances inward and outward m, speed m/s, force N.
pub fn grasp_request(command_id: u32, g: &Grasp) -> Vec<u8> {
    let mut b = message(GripperCommand::Grasp, command_id, 50);
    put_f64(&mut b, 10, g.width);
    put_f64(&mut b, 18, g.epsilon_inner);
    put_f64(&mut b, 26, g.epsilon_outer);
    put_f64(&mut b, 34, g.speed);
    put_f64(&mut b, 42, g.force);
    b
}

/// A header-only request (`Homing`, `Stop`).
pub fn plain_request(command: GripperCommand, command_id: u32) -> Vec<u8> {
    message(command, command_id, HEADER_LEN)
}

/// `Grasp`'s arguments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grasp {
    /// Target width, m.
    pub width: f64,
    /// Accepted width below the target, m.
    pub epsilon_inner: f64,
    /// Accepted width above the target, m.
    pub epsilon_outer: f64,
    /// Closing speed, m/s.
    pub speed: f64,
    /// Grasping force, N.
    pub force: f64,
}

impl Grasp {
    /// From a whole `Grasp` request.
    pub fn decode(b: &[u8]) -> Result<Self, ProtocolError> {
        need(b, 50, "gripper Grasp request")?;
        Ok(Self {
            width: get_f64(b, 10),
            epsilon_inner: get_f64(b, 18),
            epsilon_outer: get_f64(b, 26),
            speed: get_f64(b, 34),
            force: get_f64(b, 42),
        })
    }
}

/// `Move`'s arguments from a whole request: width m, speed m/s.
pub fn decode_move(b: &[u8]) -> Result<(f64, f64), ProtocolError> {
    need(b, 26, "gripper Move request")?;
    Ok((get_f64(b, 10), get_f64(b, 18)))
}

/// `Connect`'s arguments from a whole request: version, UDP port.
pub fn decode_connect(b: &[u8]) -> Result<(u16, u16), ProtocolError> {
    need(b, 14, "gripper Connect request")?;
    Ok((get_u16(b, 10), get_u16(b, 12)))
}

/// The hand's state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GripperState {
    /// The hand's clock, ms.
    pub message_id: u32,
    /// Finger opening, m.
    pub width: f64,
    /// The opening homing measured, m.
    pub max_width: f64,
    /// An object is held.
    pub is_grasped: bool,
    /// Temperature, °C.
    pub temperature: u16,
}

impl GripperState {
    /// The datagram.
    pub fn encode(&self, out: &mut [u8; STATE_LEN]) {
        put_u32(out, 0, self.message_id);
        put_f64(out, 4, self.width);
        put_f64(out, 12, self.max_width);
        out[20] = u8::from(self.is_grasped);
        put_u16(out, 21, self.temperature);
    }

    /// From a datagram of exactly [`STATE_LEN`] bytes.
    pub fn decode(b: &[u8]) -> Result<Self, ProtocolError> {
        if b.len() != STATE_LEN {
            return Err(ProtocolError::Short {
                what: "gripper state datagram (exact length)",
                got: b.len(),
                need: STATE_LEN,
            });
        }
        Ok(Self {
            message_id: get_u32(b, 0),
            width: get_f64(b, 4),
            max_width: get_f64(b, 12),
            is_grasped: b[20] != 0,
            temperature: get_u16(b, 21),
        })
    }
}
