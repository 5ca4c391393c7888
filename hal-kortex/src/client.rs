//! The two Kortex transports over real sockets: [`TcpClient`] for sessions
//! and configuration (request/response on TCP port 10000, framed with the
//! TCP prefix) and [`UdpLink`] for the cyclic `BaseCyclic` traffic (one bare
//! frame per datagram on UDP port 10001). Each transport opens its own
//! session, as Kinova's clients do.
//!
//! Buffers are allocated once per client; a call or a datagram reuses them.
//! Errors name the call (`Rpc`), the socket operation and the peer.

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::time::{Duration, Instant};

use prost::Message;

use super::codec::{DEFAULT_MAX_FRAME_LEN, DecodeError, EncodeError, TcpFramer};
use super::header::{FrameType, HeaderInfo, Rpc, rpc};
use super::messages::{ApiError, CreateSessionInfo, Empty};
use super::{decode_frame, decode_payload, encode_frame, encode_tcp_frame};

/// Why a call on a Kortex transport failed.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The socket could not be opened or connected.
    #[error("{what} {addr}: {source}")]
    Connect {
        /// What was being opened ("TCP connect to", "UDP bind for").
        what: &'static str,
        /// The peer address.
        addr: SocketAddr,
        /// The OS error.
        source: std::io::Error,
    },
    /// Reading or writing the socket failed.
    #[error("{what} failed: {source}")]
    Io {
        /// The socket operation.
        what: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// The peer closed the TCP connection.
    #[error("the robot closed the TCP connection during {rpc:?}")]
    Closed {
        /// The call in progress.
        rpc: Rpc,
    },
    /// No response to a call within the call timeout.
    #[error("no response to {rpc:?} within {timeout_ms} ms")]
    Timeout {
        /// The call.
        rpc: Rpc,
        /// The timeout, ms.
        timeout_ms: u64,
    },
    /// The robot answered the call with an error frame.
    #[error(
        "{rpc:?} (device {device_id}) refused: error code {error_code}, sub-code {error_sub_code}: {detail}"
    )]
    Refused {
        /// The call.
        rpc: Rpc,
        /// `deviceId` the call was routed to.
        device_id: u8,
        /// `errorCode` (Errors.proto `ErrorCodes`).
        error_code: u8,
        /// `errorSubCode` (Errors.proto `SubErrorCodes`).
        error_sub_code: u16,
        /// `Error.error_sub_string`, if the payload decoded.
        detail: String,
    },
    /// A frame or payload did not decode.
    #[error(transparent)]
    Decode(#[from] DecodeError),
    /// A request could not be encoded.
    #[error(transparent)]
    Encode(#[from] EncodeError),
}

fn io(what: &'static str) -> impl FnOnce(std::io::Error) -> ClientError {
    move |source| ClientError::Io { what, source }
}

/// True for the errors a socket read with a timeout reports on expiry.
pub fn is_timeout(e: &std::io::Error) -> bool {
    matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut)
}

/// `Some(d)` with `d` at least 1 µs: `set_read_timeout(Some(0))` is refused
/// by std.
fn at_least_1us(d: Duration) -> Option<Duration> {
    Some(d.max(Duration::from_micros(1)))
}

/// Session credentials and timeouts sent in `CreateSession`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SessionSettings {
    /// Robot account (Gen3 factory default `admin`).
    pub username: String,
    /// Its password (Gen3 factory default `admin`).
    pub password: String,
    /// Session inactivity timeout, ms: the robot closes the session after
    /// this long without traffic on it.
    pub session_inactivity_timeout_ms: u32,
    /// Connection inactivity timeout, ms: the robot-side watchdog; after it
    /// the robot stops motions started by this session.
    pub connection_inactivity_timeout_ms: u32,
}

impl Default for SessionSettings {
    /// `admin`/`admin`, 60 000 ms and 2 000 ms (Kinova's examples).
    fn default() -> Self {
        Self {
            username: "admin".into(),
            password: "admin".into(),
            session_inactivity_timeout_ms: 60_000,
            connection_inactivity_timeout_ms: 2_000,
        }
    }
}

impl SessionSettings {
    fn message(&self) -> CreateSessionInfo {
        CreateSessionInfo {
            username: self.username.clone(),
            session_inactivity_timeout: self.session_inactivity_timeout_ms,
            password: self.password.clone(),
            connection_inactivity_timeout: self.connection_inactivity_timeout_ms,
        }
    }
}

/// Turns an error response into [`ClientError::Refused`].
fn refused(rpc: Rpc, device_id: u8, info: &HeaderInfo, payload: &[u8]) -> ClientError {
    let (error_code, error_sub_code) = info.error().unwrap_or((0, 0));
    let mut e = ApiError::default();
    let detail = match decode_payload(payload, "Kinova.Api.Error", &mut e) {
        Ok(()) => e.error_sub_string,
        Err(_) => String::from("(undecodable error payload)"),
    };
    ClientError::Refused {
        rpc,
        device_id,
        error_code,
        error_sub_code,
        detail,
    }
}

/// Request/response calls on the TCP transport (port 10000).
#[derive(Debug)]
pub struct TcpClient {
    stream: TcpStream,
    framer: TcpFramer,
    out: Vec<u8>,
    read_buf: Vec<u8>,
    session_id: u16,
    message_id: u16,
    call_timeout: Duration,
}

impl TcpClient {
    /// Connects to `addr` (no session yet). `call_timeout` bounds the
    /// connection and each call.
    pub fn connect(addr: SocketAddr, call_timeout: Duration) -> Result<Self, ClientError> {
        let stream = TcpStream::connect_timeout(&addr, call_timeout).map_err(|source| {
            ClientError::Connect {
                what: "TCP connect to",
                addr,
                source,
            }
        })?;
        // Small request/response frames: do not wait to coalesce them.
        stream.set_nodelay(true).map_err(io("TCP set_nodelay"))?;
        Ok(Self {
            stream,
            framer: TcpFramer::new(DEFAULT_MAX_FRAME_LEN),
            out: Vec::with_capacity(1024),
            read_buf: vec![0; 4096],
            session_id: 0,
            message_id: 0,
            call_timeout,
        })
    }

    /// The session id the robot assigned (0 before `create_session`).
    pub fn session_id(&self) -> u16 {
        self.session_id
    }

    /// `Session.CreateSession`; keeps the session id of the response.
    pub fn create_session(&mut self, settings: &SessionSettings) -> Result<u16, ClientError> {
        let info = self.call_info(rpc::CREATE_SESSION, 0, &settings.message())?;
        self.session_id = info.session_id;
        Ok(info.session_id)
    }

    /// `Session.CloseSession`.
    pub fn close_session(&mut self) -> Result<(), ClientError> {
        self.call(rpc::CLOSE_SESSION, 0, &Empty {}, &mut Empty {})?;
        self.session_id = 0;
        Ok(())
    }

    /// Sends `Session.KeepAlive` without waiting for its response, and takes
    /// whatever responses have arrived without blocking; returns how many
    /// keep-alive responses were taken. For the loop thread while servoing:
    /// the TCP session is otherwise silent for as long as the arm is servoed
    /// over UDP, and the robot stops what a session started once its
    /// connection inactivity timeout passes. No allocation (the buffers are
    /// the client's), two non-blocking syscalls. A send that would block or
    /// go out in part (the robot stopped reading) is an error: a partial
    /// frame would put the stream out of step.
    pub fn keep_alive_nonblocking(&mut self) -> Result<u32, ClientError> {
        use std::os::fd::AsRawFd;
        self.message_id = self.message_id.wrapping_add(1);
        let header = HeaderInfo::request(rpc::KEEP_ALIVE, self.session_id, self.message_id, 0);
        self.out.clear();
        encode_tcp_frame(&header, &Empty {}, &mut self.out)?;
        let fd = self.stream.as_raw_fd();
        // SAFETY: valid socket fd owned by `self.stream`; the buffer is
        // `self.out`, valid for its length.
        let sent = unsafe {
            libc::send(
                fd,
                self.out.as_ptr().cast(),
                self.out.len(),
                libc::MSG_DONTWAIT | libc::MSG_NOSIGNAL,
            )
        };
        if sent != self.out.len() as isize {
            let source = if sent < 0 {
                std::io::Error::last_os_error()
            } else {
                std::io::Error::other(format!("{sent} of {} bytes sent", self.out.len()))
            };
            return Err(ClientError::Io {
                what: "TCP KeepAlive send (non-blocking)",
                source,
            });
        }
        let mut answered = 0;
        loop {
            // SAFETY: as above, into `self.read_buf`.
            let n = unsafe {
                libc::recv(
                    fd,
                    self.read_buf.as_mut_ptr().cast(),
                    self.read_buf.len(),
                    libc::MSG_DONTWAIT,
                )
            };
            match n {
                0 => {
                    return Err(ClientError::Closed {
                        rpc: rpc::KEEP_ALIVE,
                    });
                }
                n if n > 0 => self.framer.push(&self.read_buf[..n as usize]),
                _ => {
                    let e = std::io::Error::last_os_error();
                    if is_timeout(&e) || e.kind() == ErrorKind::Interrupted {
                        break;
                    }
                    return Err(io("TCP KeepAlive receive (non-blocking)")(e));
                }
            }
        }
        while let Some(frame) = self.framer.next_frame()? {
            let (info, _) = decode_frame(frame)?;
            answered += u32::from(
                info.frame_type == FrameType::Response
                    && info.rpc == rpc::KEEP_ALIVE
                    && info.error().is_none(),
            );
        }
        Ok(answered)
    }

    /// Calls `rpc` on device `device_id` (0: the base) with `request` and
    /// decodes the response into `response`.
    pub fn call<Q: Message, R: Message>(
        &mut self,
        rpc: Rpc,
        device_id: u8,
        request: &Q,
        response: &mut R,
    ) -> Result<(), ClientError> {
        self.call_with(rpc, device_id, request, |payload| {
            decode_payload(payload, "response", response).map_err(ClientError::from)
        })
        .map(|_| ())
    }

    fn call_info<Q: Message>(
        &mut self,
        rpc: Rpc,
        device_id: u8,
        request: &Q,
    ) -> Result<HeaderInfo, ClientError> {
        self.call_with(rpc, device_id, request, |_| Ok(()))
    }

    /// Sends one request and waits for the response with its message id
    /// (frames of other types or ids, e.g. notifications, are skipped).
    fn call_with<Q: Message>(
        &mut self,
        rpc: Rpc,
        device_id: u8,
        request: &Q,
        mut on_payload: impl FnMut(&[u8]) -> Result<(), ClientError>,
    ) -> Result<HeaderInfo, ClientError> {
        self.message_id = self.message_id.wrapping_add(1);
        let header = HeaderInfo::request(rpc, self.session_id, self.message_id, device_id);
        self.out.clear();
        encode_tcp_frame(&header, request, &mut self.out)?;
        self.stream.write_all(&self.out).map_err(io("TCP write"))?;
        let give_up = Instant::now() + self.call_timeout;
        loop {
            if let Some(frame) = self.framer.next_frame()? {
                let (info, payload) = decode_frame(frame)?;
                if info.frame_type != FrameType::Response || info.message_id != self.message_id {
                    continue;
                }
                if info.error().is_some() {
                    return Err(refused(rpc, device_id, &info, payload));
                }
                on_payload(payload)?;
                return Ok(info);
            }
            let left = give_up.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(ClientError::Timeout {
                    rpc,
                    timeout_ms: self.call_timeout.as_millis() as u64,
                });
            }
            self.stream
                .set_read_timeout(at_least_1us(left))
                .map_err(io("TCP set_read_timeout"))?;
            match self.stream.read(&mut self.read_buf) {
                Ok(0) => return Err(ClientError::Closed { rpc }),
                Ok(n) => self.framer.push(&self.read_buf[..n]),
                Err(e) if is_timeout(&e) || e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(io("TCP read")(e)),
            }
        }
    }
}

/// The UDP transport (port 10001): a connected socket with preallocated
/// send and receive buffers. Datagrams from other peers are filtered by the
/// kernel (connected socket).
#[derive(Debug)]
pub struct UdpLink {
    socket: UdpSocket,
    out: Vec<u8>,
    in_buf: Vec<u8>,
    session_id: u16,
    message_id: u16,
}

impl UdpLink {
    /// Binds an ephemeral port on the interface that reaches `addr` and
    /// connects to `addr`.
    pub fn connect(addr: SocketAddr) -> Result<Self, ClientError> {
        let local: SocketAddr = if addr.is_ipv4() {
            "0.0.0.0:0".parse().expect("valid address")
        } else {
            "[::]:0".parse().expect("valid address")
        };
        let connect_err = |source| ClientError::Connect {
            what: "UDP socket for",
            addr,
            source,
        };
        let socket = UdpSocket::bind(local).map_err(connect_err)?;
        socket.connect(addr).map_err(connect_err)?;
        Ok(Self {
            socket,
            out: Vec::with_capacity(2048),
            in_buf: vec![0; DEFAULT_MAX_FRAME_LEN],
            session_id: 0,
            message_id: 0,
        })
    }

    /// The session id of the UDP session (0 before `create_session`).
    pub fn session_id(&self) -> u16 {
        self.session_id
    }

    /// Sends one request frame for `rpc`; returns its message id.
    pub fn send<Q: Message>(&mut self, rpc: Rpc, request: &Q) -> Result<u16, ClientError> {
        self.message_id = self.message_id.wrapping_add(1);
        let header = HeaderInfo::request(rpc, self.session_id, self.message_id, 0);
        self.out.clear();
        encode_frame(&header, request, &mut self.out)?;
        match self.socket.send(&self.out) {
            Ok(_) => Ok(self.message_id),
            // A previous datagram's ICMP "port unreachable" is reported on
            // a later call of a connected socket: the datagram is lost, as
            // UDP datagrams may be; the caller's reply timeout handles it.
            Err(e) if e.kind() == ErrorKind::ConnectionRefused => Ok(self.message_id),
            Err(e) => Err(io("UDP send")(e)),
        }
    }

    /// Waits up to `timeout` for one datagram; `Ok(None)` on timeout. The
    /// bytes are valid until the next call.
    pub fn recv(&mut self, timeout: Duration) -> Result<Option<&[u8]>, ClientError> {
        use std::os::fd::AsRawFd;
        // Not SO_RCVTIMEO: the kernel rounds a socket timeout up to whole
        // scheduler ticks (milliseconds), so a wait inside a 1 ms period
        // would overrun it. ppoll's timeout is a high-resolution timer.
        let mut pfd = libc::pollfd {
            fd: self.socket.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        let ts = libc::timespec {
            tv_sec: timeout.as_secs().min(i32::MAX as u64) as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: one valid pollfd and a valid timespec; no signal mask. A
        // signal (EINTR) ends the wait like a timeout.
        let ready = unsafe { libc::ppoll(&mut pfd, 1, &ts, core::ptr::null()) };
        if ready <= 0 {
            return Ok(None);
        }
        self.try_recv()
    }

    /// The next queued datagram without waiting (`MSG_DONTWAIT`; a socket
    /// timeout cannot be zero, and a short one is rounded up to a
    /// scheduler tick by the kernel).
    pub fn try_recv(&mut self) -> Result<Option<&[u8]>, ClientError> {
        use std::os::fd::AsRawFd;
        // SAFETY: valid socket fd owned by `self.socket`; the buffer is
        // `self.in_buf`, valid for its length.
        let n = unsafe {
            libc::recv(
                self.socket.as_raw_fd(),
                self.in_buf.as_mut_ptr().cast(),
                self.in_buf.len(),
                libc::MSG_DONTWAIT,
            )
        };
        if n >= 0 {
            return Ok(Some(&self.in_buf[..n as usize]));
        }
        let e = std::io::Error::last_os_error();
        if is_timeout(&e)
            || e.kind() == ErrorKind::Interrupted
            || e.kind() == ErrorKind::ConnectionRefused
        {
            Ok(None)
        } else {
            Err(io("UDP recv (non-blocking)")(e))
        }
    }

    /// One request/response exchange (setup only): sends `request`, waits up
    /// to `timeout` for the response to it and decodes it into `response`.
    /// Returns the response header.
    pub fn call<Q: Message, R: Message>(
        &mut self,
        rpc: Rpc,
        request: &Q,
        response: &mut R,
        timeout: Duration,
    ) -> Result<HeaderInfo, ClientError> {
        let id = self.send(rpc, request)?;
        let give_up = Instant::now() + timeout;
        loop {
            let left = give_up.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(ClientError::Timeout {
                    rpc,
                    timeout_ms: timeout.as_millis() as u64,
                });
            }
            let Some(datagram) = self.recv(left)? else {
                continue;
            };
            // Undecodable datagrams and answers to earlier requests are
            // not this call's answer.
            let Ok((info, payload)) = decode_frame(datagram) else {
                continue;
            };
            if info.frame_type != FrameType::Response || info.message_id != id {
                continue;
            }
            if info.error().is_some() {
                return Err(refused(rpc, 0, &info, payload));
            }
            decode_payload(payload, "response", response)?;
            return Ok(info);
        }
    }

    /// `Session.CreateSession` on the UDP transport; keeps the session id.
    pub fn create_session(
        &mut self,
        settings: &SessionSettings,
        timeout: Duration,
    ) -> Result<u16, ClientError> {
        let info = self.call(
            rpc::CREATE_SESSION,
            &settings.message(),
            &mut Empty {},
            timeout,
        )?;
        self.session_id = info.session_id;
        Ok(info.session_id)
    }

    /// `Session.CloseSession` on the UDP transport.
    pub fn close_session(&mut self, timeout: Duration) -> Result<(), ClientError> {
        self.call(rpc::CLOSE_SESSION, &Empty {}, &mut Empty {}, timeout)?;
        self.session_id = 0;
        Ok(())
    }
}
