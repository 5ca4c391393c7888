//! The robot's TCP services as the backend calls them: at open, at the
//! start and end of a motion and on recovery, never in a period's normal
//! course. One request at a time; the answer is the next message with the
//! request's code and `command_id`. A `Move` is answered twice
//! (`MotionStarted` at once, how it ended later): the later answer may
//! come while another call waits, so every message read is looked at for
//! it.

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use crate::protocol::services::{
    self, Command, ConnectRequest, ConnectResponse, ConnectStatus, MoveRequest, MoveStatus,
    RecoveryStatus, SetterStatus, StopMoveStatus,
};
use crate::protocol::{HEADER_LEN, Header, ProtocolError, Version};

/// Why a service call failed.
#[derive(Debug, thiserror::Error)]
pub enum FrankaError {
    /// A socket call failed.
    #[error("{what} ({addr}): {source}")]
    Io {
        /// The call.
        what: &'static str,
        /// The robot's address.
        addr: SocketAddr,
        /// The system's error.
        source: std::io::Error,
    },
    /// The robot speaks a protocol version this backend does not, or not
    /// the one configured.
    #[error(
        "the robot at {addr} speaks protocol {robot}; this backend asked for {client}: accepted 5 (libfranka 0.9.x, the original Panda's system) and 10 (libfranka 0.18 and later, FR3)"
    )]
    Version {
        /// The robot's address.
        addr: SocketAddr,
        /// The robot's version.
        robot: u16,
        /// The version asked for.
        client: u16,
    },
    /// A message did not follow the protocol.
    #[error("the robot at {addr} sent a malformed message: {source}")]
    Protocol {
        /// The robot's address.
        addr: SocketAddr,
        /// What was wrong.
        source: ProtocolError,
    },
    /// The robot refused a request.
    #[error("the robot refused {command}: {status}")]
    Refused {
        /// The request.
        command: &'static str,
        /// The robot's status, by name.
        status: String,
    },
    /// No answer in time.
    #[error("no answer to {command} from {addr} within {timeout_ms} ms")]
    Timeout {
        /// The request.
        command: &'static str,
        /// The robot's address.
        addr: SocketAddr,
        /// The wait, ms.
        timeout_ms: u64,
    },
    /// The robot closed the connection.
    #[error("the robot at {addr} closed the command connection")]
    Closed {
        /// The robot's address.
        addr: SocketAddr,
    },
}

/// One bounded TCP read: whose, until when, for which call.
pub(crate) struct Wait {
    /// The peer.
    pub(crate) addr: SocketAddr,
    /// When to give up.
    pub(crate) give_up: Instant,
    /// The whole wait, for the error.
    pub(crate) timeout: Duration,
    /// The call, for the error.
    pub(crate) what: &'static str,
}

/// Fills `out` from `stream` by `w.give_up`; a closed connection, a
/// timeout or a socket error says which call it was.
pub(crate) fn read_exact(
    stream: &mut TcpStream,
    out: &mut [u8],
    w: &Wait,
) -> Result<(), FrankaError> {
    let addr = w.addr;
    let mut at = 0;
    while at < out.len() {
        let left = w.give_up.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Err(FrankaError::Timeout {
                command: w.what,
                addr,
                timeout_ms: w.timeout.as_millis() as u64,
            });
        }
        let io = |source| FrankaError::Io {
            what: w.what,
            addr,
            source,
        };
        stream.set_read_timeout(Some(left)).map_err(io)?;
        match stream.read(&mut out[at..]) {
            Ok(0) => return Err(FrankaError::Closed { addr }),
            Ok(n) => at += n,
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(io(e)),
        }
    }
    Ok(())
}

/// The command connection (TCP, port 1337).
#[derive(Debug)]
pub struct Services {
    stream: TcpStream,
    addr: SocketAddr,
    v: Version,
    next_id: u32,
    buf: Vec<u8>,
    timeout: Duration,
    /// The running `Move`'s command id (the robot's second answer names it).
    motion: Option<u32>,
    /// How the last motion ended, once the robot said so.
    motion_end: Option<MoveStatus>,
}

/// Room for every answer but the URDF (which this backend never asks for).
const BUF: usize = 1024;

impl Services {
    /// Connects and checks the version: `version` if given, else the
    /// newest this backend speaks, then the robot's own if it names one
    /// this backend speaks. `udp_port` is where the robot is to send its
    /// states.
    pub fn connect(
        addr: SocketAddr,
        version: Option<Version>,
        udp_port: u16,
        timeout: Duration,
    ) -> Result<Self, FrankaError> {
        let first = version.unwrap_or(Version::V10);
        match Self::connect_as(addr, first, udp_port, timeout)? {
            Ok(s) => Ok(s),
            Err(robot) => {
                let theirs = Version::from_number(robot).ok();
                match (version, theirs) {
                    (None, Some(v)) if v != first => Self::connect_as(addr, v, udp_port, timeout)?
                        .map_err(|robot| FrankaError::Version {
                            addr,
                            robot,
                            client: v.number(),
                        }),
                    _ => Err(FrankaError::Version {
                        addr,
                        robot,
                        client: first.number(),
                    }),
                }
            }
        }
    }

    /// One connection attempt as `v`: `Ok(Err(robot))` when the robot
    /// refuses naming its version.
    fn connect_as(
        addr: SocketAddr,
        v: Version,
        udp_port: u16,
        timeout: Duration,
    ) -> Result<Result<Self, u16>, FrankaError> {
        let io = |what| move |source| FrankaError::Io { what, addr, source };
        let stream = TcpStream::connect_timeout(&addr, timeout).map_err(io("TCP connect"))?;
        stream.set_nodelay(true).map_err(io("TCP_NODELAY"))?;
        let mut s = Self {
            stream,
            addr,
            v,
            next_id: 0,
            buf: vec![0; BUF],
            timeout,
            motion: None,
            motion_end: None,
        };
        let id = s.id();
        let req = ConnectRequest {
            version: v.number(),
            udp_port,
        };
        s.write(&req.encode(id), "Connect")?;
        let body = s.answer(0, id, "Connect")?;
        let r = ConnectResponse::decode(body)
            .map_err(|source| FrankaError::Protocol { addr, source })?;
        Ok(match r.status {
            ConnectStatus::Success => Ok(s),
            ConnectStatus::IncompatibleLibraryVersion => Err(r.version),
        })
    }

    /// The version spoken.
    pub fn version(&self) -> Version {
        self.v
    }

    /// The local address of the connection (the UDP socket binds the same
    /// interface).
    pub fn local_ip(&self) -> Option<std::net::IpAddr> {
        self.stream.local_addr().ok().map(|a| a.ip())
    }

    fn id(&mut self) -> u32 {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1);
        id
    }

    fn write(&mut self, msg: &[u8], command: &'static str) -> Result<(), FrankaError> {
        let addr = self.addr;
        self.stream
            .write_all(msg)
            .map_err(|source| FrankaError::Io {
                what: command,
                addr,
                source,
            })
    }

    /// Reads messages until the one with `code` and `id`; returns it whole.
    fn answer(&mut self, code: u32, id: u32, command: &'static str) -> Result<&[u8], FrankaError> {
        let give_up = Instant::now() + self.timeout;
        loop {
            let (h, len) = self.read_message(give_up, command)?;
            if h.command == code && h.command_id == id {
                return Ok(&self.buf[..len]);
            }
            self.note_motion_end(h, len);
        }
    }

    /// A `Move`'s later answer: how the motion ended.
    fn note_motion_end(&mut self, h: Header, len: usize) {
        let is_move = Command::Move.code(self.v) == Some(h.command);
        if is_move && self.motion == Some(h.command_id) && len > HEADER_LEN {
            self.motion_end = MoveStatus::from_code(self.buf[HEADER_LEN], self.v).ok();
            self.motion = None;
        }
    }

    /// Reads one whole message into `buf` by `give_up`.
    fn read_message(
        &mut self,
        give_up: Instant,
        command: &'static str,
    ) -> Result<(Header, usize), FrankaError> {
        self.read_exact(0, HEADER_LEN, give_up, command)?;
        let h = Header::read(&self.buf[..HEADER_LEN]).map_err(|source| FrankaError::Protocol {
            addr: self.addr,
            source,
        })?;
        let len = h.size as usize;
        if len > self.buf.len() {
            // Only a URDF is this long, and it is never asked for here.
            self.buf.resize(len, 0);
        }
        self.read_exact(HEADER_LEN, len, give_up, command)?;
        Ok((h, len))
    }

    fn read_exact(
        &mut self,
        from: usize,
        to: usize,
        give_up: Instant,
        command: &'static str,
    ) -> Result<(), FrankaError> {
        let wait = Wait {
            addr: self.addr,
            give_up,
            timeout: self.timeout,
            what: command,
        };
        read_exact(&mut self.stream, &mut self.buf[from..to], &wait)
    }

    /// A request whose answer is one status byte; returns it.
    fn status_call(
        &mut self,
        msg: &[u8],
        c: Command,
        command: &'static str,
    ) -> Result<u8, FrankaError> {
        let code = c.code(self.v).ok_or(FrankaError::Refused {
            command,
            status: format!("not a protocol {} command", self.v),
        })?;
        let id = u32::from_le_bytes([msg[4], msg[5], msg[6], msg[7]]);
        self.write(msg, command)?;
        let addr = self.addr;
        let body = self.answer(code, id, command)?;
        body.get(HEADER_LEN).copied().ok_or(FrankaError::Protocol {
            addr,
            source: ProtocolError::Short {
                what: "status answer",
                got: body.len(),
                need: HEADER_LEN + 1,
            },
        })
    }

    /// `SetCollisionBehavior`.
    pub fn set_collision_behavior(
        &mut self,
        c: &services::CollisionBehavior,
    ) -> Result<(), FrankaError> {
        let id = self.id();
        let msg = c.encode(self.v, id);
        self.setter(&msg, Command::SetCollisionBehavior, "SetCollisionBehavior")
    }

    /// `SetLoad`.
    pub fn set_load(&mut self, l: &services::Load) -> Result<(), FrankaError> {
        let id = self.id();
        let msg = l.encode(self.v, id);
        self.setter(&msg, Command::SetLoad, "SetLoad")
    }

    fn setter(&mut self, msg: &[u8], c: Command, command: &'static str) -> Result<(), FrankaError> {
        let code = self.status_call(msg, c, command)?;
        match SetterStatus::from_code(code, self.v) {
            Ok(SetterStatus::Success) => Ok(()),
            s => Err(FrankaError::Refused {
                command,
                status: format!("{s:?}"),
            }),
        }
    }

    /// Starts a torque motion (the external controller): the robot answers
    /// `MotionStarted`; its later answer is kept ([`Services::motion_end`]).
    pub fn start_torque_motion(&mut self) -> Result<(), FrankaError> {
        let id = self.id();
        let msg = MoveRequest::torque(self.v).encode(self.v, id);
        self.motion_end = None;
        let code = self.status_call(&msg, Command::Move, "Move")?;
        match MoveStatus::from_code(code, self.v) {
            Ok(MoveStatus::MotionStarted) => {
                self.motion = Some(id);
                Ok(())
            }
            s => Err(FrankaError::Refused {
                command: "Move",
                status: format!("{s:?}"),
            }),
        }
    }

    /// `StopMove`: the running motion ends (the robot holds the arm).
    pub fn stop_motion(&mut self) -> Result<(), FrankaError> {
        let id = self.id();
        let msg = services::header_only(Command::StopMove, self.v, id);
        let code = self.status_call(&msg, Command::StopMove, "StopMove")?;
        match StopMoveStatus::from_code(code, self.v) {
            Ok(StopMoveStatus::Success) => Ok(()),
            s => Err(FrankaError::Refused {
                command: "StopMove",
                status: format!("{s:?}"),
            }),
        }
    }

    /// `AutomaticErrorRecovery`: clears a reflex, back to idle.
    pub fn recover(&mut self) -> Result<(), FrankaError> {
        let id = self.id();
        let msg = services::header_only(Command::AutomaticErrorRecovery, self.v, id);
        let code = self.status_call(
            &msg,
            Command::AutomaticErrorRecovery,
            "AutomaticErrorRecovery",
        )?;
        match RecoveryStatus::from_code(code, self.v) {
            Ok(RecoveryStatus::Success) => Ok(()),
            s => Err(FrankaError::Refused {
                command: "AutomaticErrorRecovery",
                status: format!("{s:?}"),
            }),
        }
    }

    /// Closes the connection (the robot ends what this client started).
    pub fn close(&mut self) {
        let _ = self.stream.shutdown(std::net::Shutdown::Both);
    }

    /// How the last motion ended, if the robot has said so (read while
    /// other calls waited).
    pub fn motion_end(&self) -> Option<MoveStatus> {
        self.motion_end
    }
}
