//! Franka's research interface ("FCI") on the wire, both directions, for
//! the two protocol versions labs run: 5 (libfranka 0.9.x, the original
//! Panda's system) and 10 (libfranka 0.18 to 0.21, the FR3). Written from
//! the layouts of Franka's public `libfranka-common` headers (protocol 5:
//! `frankaemika/libfranka-common@e6aa0fc`, the submodule of libfranka
//! 0.9.2; protocol 10: `frankarobotics/libfranka-common@d96c221`) and
//! checked against Franka's own libfranka binaries (0.9.2 from
//! `panda-python` 1.1.1, 0.21.3 from `pylibfranka` 0.21.3) in the tests.
//!
//! Every message is a packed little-endian struct: no padding, `bool` one
//! byte, enums their fixed integer type. The robot side (the emulator) and
//! the client side (the backend) use the same encoders, so each layout is
//! written once; what keeps them honest is libfranka talking to both.
//!
//! - TCP port [`COMMAND_PORT`]: requests and responses behind a 12-byte
//!   [`Header`] whose `command_id` the client picks and the response
//!   echoes ([`services`]).
//! - UDP: the robot streams [`state::RobotState`] at 1 kHz to the port the
//!   client named in `Connect`, from the socket it reads the client's
//!   [`command::RobotCommand`]s on; each command carries the `message_id`
//!   of the state it answers.
//! - TCP port [`GRIPPER_PORT`]: the Franka Hand ([`gripper`]).

pub mod command;
pub mod gripper;
pub mod services;
pub mod state;

/// The robot's TCP service port (libfranka always connects to it).
pub const COMMAND_PORT: u16 = 1337;

/// The Franka Hand's TCP service port.
pub const GRIPPER_PORT: u16 = 1338;

/// Joints of every Franka arm (the protocol's arrays are fixed at 7).
pub const JOINTS: usize = 7;

/// A protocol version this crate speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Version {
    /// Protocol 5: libfranka 0.9.x, the Franka Emika Robot (Panda) on
    /// system 4.2.1 and later. States in f64.
    V5,
    /// Protocol 10: libfranka 0.18 to 0.21, the FR3 on system 5.9 and
    /// later. States in f32, a robot model (URDF) served on request.
    V10,
}

impl Version {
    /// Every version spoken, oldest first.
    pub const ALL: [Version; 2] = [Version::V5, Version::V10];

    /// The number on the wire (`Connect`'s `version`).
    pub fn number(self) -> u16 {
        match self {
            Version::V5 => 5,
            Version::V10 => 10,
        }
    }

    /// The version a wire number names.
    pub fn from_number(n: u16) -> Result<Self, ProtocolError> {
        match n {
            5 => Ok(Version::V5),
            10 => Ok(Version::V10),
            other => Err(ProtocolError::UnsupportedVersion(other)),
        }
    }

    /// The libfranka releases that speak it (for messages).
    pub fn libfranka(self) -> &'static str {
        match self {
            Version::V5 => "libfranka 0.9.x (Panda, system >= 4.2.1)",
            Version::V10 => "libfranka 0.18 to 0.21 (FR3, system >= 5.9.0)",
        }
    }
}

impl std::fmt::Display for Version {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.number())
    }
}

impl std::str::FromStr for Version {
    type Err = ProtocolError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let n: u16 = s
            .trim()
            .parse()
            .map_err(|_| ProtocolError::UnsupportedVersionText(s.to_string()))?;
        Version::from_number(n)
    }
}

/// A message that does not follow the protocol.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ProtocolError {
    /// A protocol version this crate does not speak.
    #[error(
        "protocol version {0} is not supported (accepted: 5, libfranka 0.9.x; 10, libfranka 0.18 to 0.21)"
    )]
    UnsupportedVersion(u16),
    /// A version given as text that is no number.
    #[error("protocol version {0:?} is not a number (accepted: 5 or 10)")]
    UnsupportedVersionText(String),
    /// Fewer bytes than the message needs.
    #[error("{what}: {got} bytes, the message has {need}")]
    Short {
        /// The message.
        what: &'static str,
        /// Bytes there.
        got: usize,
        /// Bytes needed.
        need: usize,
    },
    /// A header whose size field is below the header's own length.
    #[error("message size {0} in a header is below the header's {HEADER_LEN} bytes")]
    BadSize(u32),
    /// A command code this version does not have.
    #[error("command code {code} is not a protocol {version} command")]
    UnknownCommand {
        /// The code.
        code: u32,
        /// The version.
        version: Version,
    },
    /// A status code the message's enumeration does not have.
    #[error("{what} status {code} is not defined in protocol {version}")]
    UnknownStatus {
        /// The message.
        what: &'static str,
        /// The code.
        code: u8,
        /// The version.
        version: Version,
    },
}

/// Bytes of the robot's TCP [`Header`].
pub const HEADER_LEN: usize = 12;

/// The header of every robot TCP message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// The command's code ([`services::Command::code`]).
    pub command: u32,
    /// Chosen by the client per request (libfranka counts from 0); the
    /// response echoes it.
    pub command_id: u32,
    /// The whole message's length, header included, bytes.
    pub size: u32,
}

impl Header {
    /// Writes the header into `out[..HEADER_LEN]`.
    pub fn write(&self, out: &mut [u8]) {
        put_u32(out, 0, self.command);
        put_u32(out, 4, self.command_id);
        put_u32(out, 8, self.size);
    }

    /// Reads a header from the first [`HEADER_LEN`] bytes.
    pub fn read(b: &[u8]) -> Result<Self, ProtocolError> {
        need(b, HEADER_LEN, "header")?;
        let h = Header {
            command: get_u32(b, 0),
            command_id: get_u32(b, 4),
            size: get_u32(b, 8),
        };
        if (h.size as usize) < HEADER_LEN {
            return Err(ProtocolError::BadSize(h.size));
        }
        Ok(h)
    }
}

pub(crate) fn need(b: &[u8], n: usize, what: &'static str) -> Result<(), ProtocolError> {
    if b.len() < n {
        return Err(ProtocolError::Short {
            what,
            got: b.len(),
            need: n,
        });
    }
    Ok(())
}

pub(crate) fn put_u16(b: &mut [u8], at: usize, x: u16) {
    b[at..at + 2].copy_from_slice(&x.to_le_bytes());
}
pub(crate) fn put_u32(b: &mut [u8], at: usize, x: u32) {
    b[at..at + 4].copy_from_slice(&x.to_le_bytes());
}
pub(crate) fn put_u64(b: &mut [u8], at: usize, x: u64) {
    b[at..at + 8].copy_from_slice(&x.to_le_bytes());
}
pub(crate) fn put_f64(b: &mut [u8], at: usize, x: f64) {
    b[at..at + 8].copy_from_slice(&x.to_le_bytes());
}
pub(crate) fn get_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}
pub(crate) fn get_u32(b: &[u8], at: usize) -> u32 {
    let mut a = [0; 4];
    a.copy_from_slice(&b[at..at + 4]);
    u32::from_le_bytes(a)
}
pub(crate) fn get_u64(b: &[u8], at: usize) -> u64 {
    let mut a = [0; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}
pub(crate) fn get_f64(b: &[u8], at: usize) -> f64 {
    f64::from_bits(get_u64(b, at))
}

/// `n` f64 values from `at`.
pub(crate) fn put_f64s(b: &mut [u8], at: usize, xs: &[f64]) {
    for (i, x) in xs.iter().enumerate() {
        put_f64(b, at + 8 * i, *x);
    }
}
pub(crate) fn get_f64s(b: &[u8], at: usize, out: &mut [f64]) {
    for (i, x) in out.iter_mut().enumerate() {
        *x = get_f64(b, at + 8 * i);
    }
}
