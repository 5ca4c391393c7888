//! Sessions and configuration calls on TCP (and the session calls on UDP).

use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use hal_kortex::messages::{
    ActuatorInformation, ApiError, ControlMode, ControlModeInformation, CreateSessionInfo, Empty,
    ServoingMode, ServoingModeInformation,
};
use hal_kortex::{
    FrameType, HeaderInfo, TcpFramer, decode_frame, decode_payload, encode_frame, encode_tcp_frame,
    rpc,
};

use hal_kortex::client::is_timeout;

use super::session::Transport;
use super::{Inner, POLL, lock};

/// Accepts TCP connections until the emulator stops, one thread each.
pub(super) fn serve_tcp(listener: TcpListener, inner: &Arc<Mutex<Inner>>, stop: &Arc<AtomicBool>) {
    let mut conns = Vec::new();
    let mut next_conn = 0u64;
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                let (inner, stop) = (Arc::clone(inner), Arc::clone(stop));
                next_conn += 1;
                let conn = next_conn;
                conns.push(std::thread::spawn(move || {
                    serve_conn(stream, conn, &inner, &stop);
                    // Whatever ended it (peer closed or reset, out of step,
                    // a failed write), its sessions end with it; not when
                    // the emulator itself stops.
                    if !stop.load(Ordering::Relaxed) {
                        lock(&inner).connection_lost(conn);
                    }
                }));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
    for c in conns {
        let _ = c.join();
    }
}

/// Serves TCP connection number `conn` until the peer closes it, it fails
/// or goes out of step, or the emulator stops.
fn serve_conn(mut stream: TcpStream, conn: u64, inner: &Mutex<Inner>, stop: &AtomicBool) {
    use std::io::{Read, Write};
    let _ = stream.set_nonblocking(false);
    let _ = stream.set_read_timeout(Some(POLL));
    let _ = stream.set_nodelay(true);
    let mut framer = TcpFramer::new(hal_kortex::DEFAULT_MAX_FRAME_LEN);
    let mut buf = vec![0u8; 4096];
    let mut out = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        match stream.read(&mut buf) {
            Ok(0) => return,
            Ok(n) => framer.push(&buf[..n]),
            // Timeout: check the stop flag.
            Err(e) if is_timeout(&e) || e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(_) => return, // reset: the connection is gone
        }
        loop {
            out.clear();
            let frame = match framer.next_frame() {
                Ok(Some(f)) => f,
                Ok(None) => break,
                Err(_) => {
                    lock(inner).stats.malformed_requests += 1;
                    return; // out of step: drop the connection
                }
            };
            let mut g = lock(inner);
            match decode_frame(frame) {
                Ok((req, payload)) if req.frame_type == FrameType::Request => {
                    g.tcp_call(&req, payload, conn, &mut out);
                }
                _ => g.stats.malformed_requests += 1,
            }
            drop(g);
            if !out.is_empty() && stream.write_all(&out).is_err() {
                return;
            }
        }
    }
}

impl Inner {
    /// `CreateSession` or `CloseSession` on `transport`. A `CreateSession`
    /// whose `CreateSessionInfo` does not decode is refused.
    pub(super) fn session_call(
        &mut self,
        req: &HeaderInfo,
        payload: &[u8],
        transport: Transport,
        out: &mut Vec<u8>,
    ) {
        let tcp = transport != Transport::Udp;
        if req.rpc == rpc::CREATE_SESSION {
            let mut info = CreateSessionInfo::default();
            if let Err(e) = decode_payload(payload, "CreateSessionInfo", &mut info) {
                self.stats.refused += 1;
                return refuse(req, &e.to_string(), tcp, out);
            }
            let id = self.sessions.open(
                transport,
                info.connection_inactivity_timeout,
                Instant::now(),
            );
            let header = HeaderInfo {
                session_id: id,
                ..req.response()
            };
            let _ = if tcp {
                encode_tcp_frame(&header, &Empty {}, out)
            } else {
                encode_frame(&header, &Empty {}, out)
            };
        } else {
            self.sessions.close(req.session_id);
            let _ = respond(req, &Empty {}, tcp, out);
        }
    }

    /// One request on TCP connection `conn`; any request on an open
    /// session restarts its connection inactivity timeout.
    fn tcp_call(&mut self, req: &HeaderInfo, payload: &[u8], conn: u64, out: &mut Vec<u8>) {
        let r = req.rpc;
        if r == rpc::CREATE_SESSION || r == rpc::CLOSE_SESSION {
            return self.session_call(req, payload, Transport::Tcp(conn), out);
        }
        if !self.sessions.contains(req.session_id) {
            self.stats.refused += 1;
            return refuse(req, "no such session", true, out);
        }
        self.sessions.touch(req.session_id, Instant::now());
        let result: Result<(), String> = if r == rpc::KEEP_ALIVE {
            respond(req, &Empty {}, true, out)
        } else if r == rpc::GET_ACTUATOR_COUNT {
            let count = self.n() as u32;
            respond(req, &ActuatorInformation { count }, true, out)
        } else if r == rpc::GET_SERVOING_MODE {
            let servoing_mode = self.stats.servoing_mode.map_or(0, |m| m as i32);
            respond(req, &ServoingModeInformation { servoing_mode }, true, out)
        } else if r == rpc::SET_SERVOING_MODE {
            let mut m = ServoingModeInformation::default();
            match decode_payload(payload, "ServoingModeInformation", &mut m)
                .map_err(|e| e.to_string())
                .and_then(|()| {
                    ServoingMode::try_from(m.servoing_mode)
                        .map_err(|_| format!("servoing_mode {} unknown", m.servoing_mode))
                }) {
                Ok(mode) => {
                    self.stats.servoing_mode = Some(mode);
                    // The watchdog watches the session that set low level.
                    self.servoing_session =
                        (mode == ServoingMode::LowLevel).then_some(req.session_id);
                    self.stats.faulted = false; // a new mode clears the fault
                    respond(req, &Empty {}, true, out)
                }
                Err(e) => Err(e),
            }
        } else if r == rpc::SET_CONTROL_MODE || r == rpc::GET_CONTROL_MODE {
            self.control_mode_call(req, payload, out)
        } else {
            Err(format!("method {r:?} not served by the emulator"))
        };
        if let Err(why) = result {
            self.stats.refused += 1;
            out.clear();
            refuse(req, &why, true, out);
        }
    }

    fn control_mode_call(
        &mut self,
        req: &HeaderInfo,
        payload: &[u8],
        out: &mut Vec<u8>,
    ) -> Result<(), String> {
        let d = usize::from(req.device_id);
        if d == 0 || d > self.n() {
            return Err(format!("device id {d}: actuators are 1..={}", self.n()));
        }
        if req.rpc == rpc::GET_CONTROL_MODE {
            let control_mode = self.stats.control_modes[d - 1] as i32;
            return respond(req, &ControlModeInformation { control_mode }, true, out);
        }
        let mut m = ControlModeInformation::default();
        decode_payload(payload, "ControlModeInformation", &mut m).map_err(|e| e.to_string())?;
        let mode = ControlMode::try_from(m.control_mode)
            .map_err(|_| format!("control_mode {} unknown", m.control_mode))?;
        let effort = matches!(mode, ControlMode::Current | ControlMode::Torque);
        if effort && self.stats.servoing_mode != Some(ServoingMode::LowLevel) {
            return Err(format!("{mode:?} mode needs low-level servoing"));
        }
        self.stats.control_modes[d - 1] = mode;
        respond(req, &Empty {}, true, out)
    }
}

/// Appends an error response to `req` (code 1, `ERROR_PROTOCOL_SERVER`).
pub(super) fn refuse(req: &HeaderInfo, why: &str, tcp: bool, out: &mut Vec<u8>) {
    let header = HeaderInfo {
        error_code: 1,
        ..req.response()
    };
    let err = ApiError {
        error_code: 1,
        error_sub_code: 0,
        error_sub_string: why.to_string(),
    };
    let _ = if tcp {
        encode_tcp_frame(&header, &err, out)
    } else {
        encode_frame(&header, &err, out)
    };
}

pub(super) fn respond<M: hal_kortex::prost::Message>(
    req: &HeaderInfo,
    msg: &M,
    tcp: bool,
    out: &mut Vec<u8>,
) -> Result<(), String> {
    let header = req.response();
    if tcp {
        encode_tcp_frame(&header, msg, out)
    } else {
        encode_frame(&header, msg, out)
    }
    .map(|_| ())
    .map_err(|e| e.to_string())
}
