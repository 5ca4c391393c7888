//! The Franka Hand's client: the hand's own protocol (TCP 1338, its state
//! over UDP), as `pliant gripper` speaks it. One command at a time per
//! client; a command's answer comes when the hand has done it (a move of
//! 8 cm takes most of a second), so nothing that must keep a period calls
//! this: the arm's loop never does, and each `pliant gripper` is a process
//! of its own.

use std::io::{ErrorKind, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::time::{Duration, Instant};

use crate::client::{FrankaError, Wait, read_exact};
use crate::protocol::ProtocolError;
use crate::protocol::gripper::{
    self, Grasp, GripperCommand, GripperHeader, GripperState, GripperStatus, HEADER_LEN, STATE_LEN,
};

/// The hand's command port.
pub const PORT: u16 = crate::GRIPPER_PORT;

/// A connected hand.
#[derive(Debug)]
pub struct GripperClient {
    stream: TcpStream,
    udp: UdpSocket,
    addr: SocketAddr,
    next_id: u32,
    timeout: Duration,
}

impl GripperClient {
    /// Connects to the hand at `addr` and checks its protocol version;
    /// every wait is bounded by `timeout`.
    pub fn connect(addr: SocketAddr, timeout: Duration) -> Result<Self, FrankaError> {
        let io = |what| move |source| FrankaError::Io { what, addr, source };
        let udp = UdpSocket::bind(match addr {
            SocketAddr::V4(_) => "0.0.0.0:0",
            SocketAddr::V6(_) => "[::]:0",
        })
        .map_err(io("gripper UDP bind"))?;
        let udp_port = udp.local_addr().map_err(io("gripper UDP address"))?.port();
        let stream =
            TcpStream::connect_timeout(&addr, timeout).map_err(io("gripper TCP connect"))?;
        stream.set_nodelay(true).map_err(io("TCP_NODELAY"))?;
        let mut c = Self {
            stream,
            udp,
            addr,
            next_id: 0,
            timeout,
        };
        let id = c.id();
        c.write(&gripper::connect_request(id, udp_port), "gripper Connect")?;
        let body = c.answer(GripperCommand::Connect, id, "gripper Connect")?;
        let (status, version) = gripper::decode_connect(&body)
            .map_err(|source| FrankaError::Protocol { addr, source })?;
        if status != 0 || version != gripper::VERSION {
            return Err(FrankaError::Version {
                addr,
                robot: version,
                client: gripper::VERSION,
            });
        }
        Ok(c)
    }

    fn id(&mut self) -> u32 {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1);
        id
    }

    fn write(&mut self, msg: &[u8], what: &'static str) -> Result<(), FrankaError> {
        let addr = self.addr;
        self.stream
            .write_all(msg)
            .map_err(|source| FrankaError::Io { what, addr, source })
    }

    /// Reads messages until the answer to `command` `id`; returns it whole.
    fn answer(
        &mut self,
        command: GripperCommand,
        id: u32,
        what: &'static str,
    ) -> Result<Vec<u8>, FrankaError> {
        let give_up = Instant::now() + self.timeout;
        loop {
            let mut head = [0u8; HEADER_LEN];
            self.read_exact(&mut head, give_up, what)?;
            let h = GripperHeader::read(&head).map_err(|source| FrankaError::Protocol {
                addr: self.addr,
                source,
            })?;
            let mut body = vec![0u8; h.size as usize];
            body[..HEADER_LEN].copy_from_slice(&head);
            self.read_exact(&mut body[HEADER_LEN..], give_up, what)?;
            if h.command == command.code() && h.command_id == id {
                return Ok(body);
            }
        }
    }

    fn read_exact(
        &mut self,
        out: &mut [u8],
        give_up: Instant,
        what: &'static str,
    ) -> Result<(), FrankaError> {
        let wait = Wait {
            addr: self.addr,
            give_up,
            timeout: self.timeout,
            what,
        };
        read_exact(&mut self.stream, out, &wait)
    }

    /// Sends `msg` (a `command` with id `id`) and waits for its status.
    fn call(
        &mut self,
        command: GripperCommand,
        id: u32,
        msg: &[u8],
        what: &'static str,
    ) -> Result<GripperStatus, FrankaError> {
        self.write(msg, what)?;
        let body = self.answer(command, id, what)?;
        let addr = self.addr;
        let code = gripper::response_status(&body)
            .map_err(|source| FrankaError::Protocol { addr, source })?;
        status_of(code).ok_or(FrankaError::Protocol {
            addr,
            source: ProtocolError::UnknownStatus {
                what: "gripper",
                code: code.min(255) as u8,
                version: crate::Version::V5,
            },
        })
    }

    /// Homing: the hand closes and opens to learn its width.
    pub fn homing(&mut self) -> Result<GripperStatus, FrankaError> {
        let id = self.id();
        let msg = gripper::plain_request(GripperCommand::Homing, id);
        self.call(GripperCommand::Homing, id, &msg, "gripper Homing")
    }

    /// Moves to `width` m at `speed` m/s.
    pub fn move_to(&mut self, width: f64, speed: f64) -> Result<GripperStatus, FrankaError> {
        let id = self.id();
        let msg = gripper::move_request(id, width, speed);
        self.call(GripperCommand::Move, id, &msg, "gripper Move")
    }

    /// Grasps.
    pub fn grasp(&mut self, g: &Grasp) -> Result<GripperStatus, FrankaError> {
        let id = self.id();
        let msg = gripper::grasp_request(id, g);
        self.call(GripperCommand::Grasp, id, &msg, "gripper Grasp")
    }

    /// Stops what the hand does (the stopped command is answered
    /// "aborted" to whoever sent it).
    pub fn stop(&mut self) -> Result<GripperStatus, FrankaError> {
        let id = self.id();
        let msg = gripper::plain_request(GripperCommand::Stop, id);
        self.call(GripperCommand::Stop, id, &msg, "gripper Stop")
    }

    /// The hand's next state datagram after those already queued (the
    /// hand sends one every 10 ms from the connection on: a queued one
    /// would be old).
    pub fn read_state(&mut self) -> Result<GripperState, FrankaError> {
        let addr = self.addr;
        let io = |source| FrankaError::Io {
            what: "gripper state",
            addr,
            source,
        };
        let mut buf = [0u8; STATE_LEN + 16];
        self.udp.set_nonblocking(true).map_err(io)?;
        while self.udp.recv(&mut buf).is_ok() {}
        self.udp.set_nonblocking(false).map_err(io)?;
        self.next_state()
    }

    /// The oldest state datagram not yet read, waiting up to the timeout
    /// for one: a stream of every state the hand sends (`pliant gripper
    /// serve`), where [`Self::read_state`] skips to a fresh one.
    pub fn next_state(&mut self) -> Result<GripperState, FrankaError> {
        let addr = self.addr;
        let io = |source| FrankaError::Io {
            what: "gripper state",
            addr,
            source,
        };
        let mut buf = [0u8; STATE_LEN + 16];
        self.udp.set_read_timeout(Some(self.timeout)).map_err(io)?;
        loop {
            match self.udp.recv(&mut buf) {
                Ok(n) => match GripperState::decode(&buf[..n]) {
                    Ok(s) => return Ok(s),
                    // Not a state of this protocol: the next one.
                    Err(_) => continue,
                },
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    return Err(FrankaError::Timeout {
                        command: "gripper state",
                        addr,
                        timeout_ms: self.timeout.as_millis() as u64,
                    });
                }
                Err(e) => return Err(io(e)),
            }
        }
    }
}

/// The status a code names.
pub fn status_of(code: u16) -> Option<GripperStatus> {
    [
        GripperStatus::Success,
        GripperStatus::Fail,
        GripperStatus::Unsuccessful,
        GripperStatus::Aborted,
    ]
    .into_iter()
    .find(|s| *s as u16 == code)
}

/// The status's name in Pliant's output.
pub fn status_name(s: GripperStatus) -> &'static str {
    match s {
        GripperStatus::Success => "success",
        GripperStatus::Fail => "fail",
        GripperStatus::Unsuccessful => "unsuccessful",
        GripperStatus::Aborted => "aborted",
    }
}
