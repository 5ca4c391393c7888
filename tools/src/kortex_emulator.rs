//! An emulated Kinova Gen3 serving the Kortex protocol on real sockets
//! (TCP for sessions and configuration, UDP for the `BaseCyclic` refresh),
//! backed by the `sim-plant` physics: one control period per `Refresh`.
//!
//! Behaviour emulated (from Kinova's documentation of low-level servoing):
//! - sessions on both transports; calls outside a session are refused;
//! - `SetServoingMode`; `SetControlMode` per actuator (device id 1..=n),
//!   current or torque mode refused unless in low-level servoing;
//! - the brakes stay engaged (the plant holds still, as the robot's own
//!   position loop would) until low-level servoing and current or torque
//!   mode on every actuator are set, and engage again when either is left;
//! - feedback in degrees (positions in [0, 360)), deg/s, and the measured
//!   torque with its sign reversed relative to the command;
//! - in effort mode a commanded position more than
//!   [`EmulatorConfig::following_error_limit_deg`] from the measured one
//!   trips a fault: brakes, fault bank A set, until the servoing mode is set
//!   again.
//!
//! Fault injection (by refresh count k = 1, 2, …): drop the reply of every
//! k-th refresh, send it late (after the next reply), send it truncated, or
//! stop answering refreshes after N (the TCP side keeps answering).
//!
//! Not emulated: the robot's inactivity timeouts, error sub-codes (every
//! refusal is `ERROR_PROTOCOL_SERVER` with sub-code 0 and a text), the
//! interconnect, IMU and Cartesian feedback.

use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use hal::kortex::messages::{
    ActuatorFeedback, ActuatorInformation, ApiError, ArmState, BaseFeedback, Command, ControlMode,
    ControlModeInformation, Empty, Feedback, ServoingMode, ServoingModeInformation,
};
use hal::kortex::{
    FrameType, HeaderInfo, TcpFramer, decode_frame, decode_payload, encode_frame, encode_tcp_frame,
    rpc,
};
use model::Model;
use sim_plant::{Plant, PlantParams};

/// The Gen3 start pose of the emulator, rad (as `sim-plant`'s default).
// 3.14 is the pose's joint-3 angle, not an approximation of π.
#[allow(clippy::approx_constant)]
pub const GEN3_Q0: [f64; 7] = [0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57];

/// Which replies to spoil, by refresh count (1-based); `None`: never.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Faults {
    /// Send no reply to every k-th refresh.
    pub drop_every: Option<u64>,
    /// Hold back the reply to every k-th refresh and send it just before
    /// the next reply (a late reply).
    pub late_every: Option<u64>,
    /// Send only the first half of the reply to every k-th refresh.
    pub corrupt_every: Option<u64>,
    /// Answer no refresh after this many (the device goes silent).
    pub stop_after: Option<u64>,
}

/// How to build and expose the emulated arm.
#[derive(Debug, Clone)]
pub struct EmulatorConfig {
    /// Address to bind (loopback by default).
    pub address: IpAddr,
    /// TCP port (0: any free port).
    pub tcp_port: u16,
    /// UDP port (0: any free port).
    pub udp_port: u16,
    /// The arm's model.
    pub model: Model,
    /// The plant's parameters.
    pub params: PlantParams,
    /// Start pose, rad (at rest, springs carrying gravity).
    pub q0: Vec<f64>,
    /// Injected faults.
    pub faults: Faults,
    /// Following-error safety threshold, degrees.
    pub following_error_limit_deg: f32,
}

impl EmulatorConfig {
    /// The Gen3 at [`GEN3_Q0`] on 127.0.0.1 with ephemeral ports, no faults,
    /// 10° following-error limit.
    pub fn gen3_loopback() -> Self {
        Self {
            address: IpAddr::V4(Ipv4Addr::LOCALHOST),
            tcp_port: 0,
            udp_port: 0,
            model: Model::gen3(),
            params: PlantParams::gen3(),
            q0: GEN3_Q0.to_vec(),
            faults: Faults::default(),
            following_error_limit_deg: 10.0,
        }
    }
}

/// Why the emulator did not start.
#[derive(Debug, thiserror::Error)]
pub enum EmulatorError {
    /// A socket could not be bound.
    #[error("kortex-emulator: cannot bind {what} {addr}: {source}")]
    Bind {
        /// "TCP" or "UDP".
        what: &'static str,
        /// The address.
        addr: SocketAddr,
        /// The OS error.
        source: std::io::Error,
    },
    /// The plant refused its model, parameters or start pose.
    #[error("kortex-emulator: plant: {0}")]
    Plant(String),
}

/// Counters and protocol state, for tests and the summary.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EmulatorStats {
    /// Refresh requests received (valid ones).
    pub refreshes: u64,
    /// Refresh replies sent whole and on time.
    pub replies: u64,
    /// Replies dropped by `drop_every` or `stop_after`.
    pub dropped: u64,
    /// Replies held back by `late_every`.
    pub delayed: u64,
    /// Replies truncated by `corrupt_every`.
    pub corrupted: u64,
    /// Requests that did not decode (no answer).
    pub malformed_requests: u64,
    /// Requests refused with an error frame.
    pub refused: u64,
    /// Periods stepped with the brakes released.
    pub active_periods: u64,
    /// The following-error safety tripped.
    pub faulted: bool,
    /// Open sessions.
    pub sessions_open: usize,
    /// Current servoing mode.
    pub servoing_mode: Option<ServoingMode>,
    /// Control mode per actuator.
    pub control_modes: Vec<ControlMode>,
}

/// One refresh as received, for tests: its frame id, per-actuator
/// `torque_joint` (Nm) and `position` (deg), and whether it was answered.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedRefresh {
    /// `Command.frame_id`.
    pub frame_id: u32,
    /// `torque_joint` per actuator, Nm.
    pub torque_joint: Vec<f32>,
    /// `current_motor` per actuator, A.
    pub current_motor: Vec<f32>,
    /// Dropped, delayed or corrupted reply?
    pub spoiled: bool,
}

/// Most refreshes kept in the log (the oldest are dropped beyond).
const LOG_CAPACITY: usize = 200_000;

struct Inner {
    plant: Plant,
    current: Vec<f64>,
    k_t: Vec<f64>,
    sessions: Vec<u16>,
    next_session: u16,
    faults: Faults,
    follow_limit_deg: f32,
    late: Option<Vec<u8>>,
    feedback: Feedback,
    log: Vec<LoggedRefresh>,
    stats: EmulatorStats,
}

/// A running emulator; stops (threads joined) on drop.
pub struct Emulator {
    tcp_addr: SocketAddr,
    udp_addr: SocketAddr,
    inner: Arc<Mutex<Inner>>,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

/// Poll interval of the server threads' stop check.
const POLL: Duration = Duration::from_millis(20);

fn lock(inner: &Mutex<Inner>) -> MutexGuard<'_, Inner> {
    // A panicking handler thread must not take the emulator down with it.
    inner.lock().unwrap_or_else(|e| e.into_inner())
}

impl Emulator {
    /// Binds both sockets and starts the server threads.
    pub fn start(config: EmulatorConfig) -> Result<Self, EmulatorError> {
        let n = config.model.nq();
        let k_t = config
            .params
            .joint
            .iter()
            .map(|j| j.torque_constant)
            .collect();
        let mut plant = Plant::new(config.model, config.params)
            .map_err(|e| EmulatorError::Plant(e.to_string()))?;
        plant
            .reset_at_rest(&config.q0)
            .map_err(|e| EmulatorError::Plant(format!("q0: {e}")))?;
        plant.engage_brakes();
        let tcp_addr = SocketAddr::new(config.address, config.tcp_port);
        let udp_addr = SocketAddr::new(config.address, config.udp_port);
        let bind_err = |what, addr| move |source| EmulatorError::Bind { what, addr, source };
        let listener = TcpListener::bind(tcp_addr).map_err(bind_err("TCP", tcp_addr))?;
        let udp = UdpSocket::bind(udp_addr).map_err(bind_err("UDP", udp_addr))?;
        let tcp_addr = listener.local_addr().map_err(bind_err("TCP", tcp_addr))?;
        let udp_addr = udp.local_addr().map_err(bind_err("UDP", udp_addr))?;
        listener
            .set_nonblocking(true)
            .map_err(bind_err("TCP", tcp_addr))?;
        udp.set_read_timeout(Some(POLL))
            .map_err(bind_err("UDP", udp_addr))?;
        let mut inner = Inner {
            plant,
            current: vec![0.0; n],
            k_t,
            sessions: Vec::new(),
            next_session: 1,
            faults: config.faults,
            follow_limit_deg: config.following_error_limit_deg,
            late: None,
            feedback: Feedback {
                frame_id: 0,
                base: Some(BaseFeedback::default()),
                actuators: vec![ActuatorFeedback::default(); n],
            },
            log: Vec::new(),
            stats: EmulatorStats {
                servoing_mode: Some(ServoingMode::SingleLevel),
                control_modes: vec![ControlMode::Position; n],
                ..Default::default()
            },
        };
        inner.update_feedback(0);
        let inner = Arc::new(Mutex::new(inner));
        let stop = Arc::new(AtomicBool::new(false));
        let threads = vec![
            {
                let (inner, stop) = (Arc::clone(&inner), Arc::clone(&stop));
                std::thread::spawn(move || serve_udp(udp, &inner, &stop))
            },
            {
                let (inner, stop) = (Arc::clone(&inner), Arc::clone(&stop));
                std::thread::spawn(move || serve_tcp(listener, &inner, &stop))
            },
        ];
        Ok(Self {
            tcp_addr,
            udp_addr,
            inner,
            stop,
            threads,
        })
    }

    /// The bound TCP address.
    pub fn tcp_addr(&self) -> SocketAddr {
        self.tcp_addr
    }

    /// The bound UDP address.
    pub fn udp_addr(&self) -> SocketAddr {
        self.udp_addr
    }

    /// Counters and protocol state now.
    pub fn stats(&self) -> EmulatorStats {
        let g = lock(&self.inner);
        EmulatorStats {
            sessions_open: g.sessions.len(),
            ..g.stats.clone()
        }
    }

    /// The refreshes received so far (up to the last 200 000).
    pub fn log(&self) -> Vec<LoggedRefresh> {
        lock(&self.inner).log.clone()
    }

    /// The plant's true link position q, rad.
    pub fn true_q(&self) -> Vec<f64> {
        lock(&self.inner)
            .plant
            .true_state()
            .q
            .iter()
            .copied()
            .collect()
    }

    /// Changes the injected faults from now on.
    pub fn set_faults(&self, faults: Faults) {
        lock(&self.inner).faults = faults;
    }

    /// Stops the threads and waits for them.
    pub fn stop(mut self) {
        self.shut();
    }

    fn shut(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.shut();
    }
}

fn hits(every: Option<u64>, k: u64) -> bool {
    every.is_some_and(|e| e > 0 && k.is_multiple_of(e))
}

/// Degrees wrapped to [0, 360), as the robot reports positions.
fn deg_0_360(rad: f64) -> f32 {
    (rad.to_degrees().rem_euclid(360.0)) as f32
}

/// Appends an error response to `req` (code 1, `ERROR_PROTOCOL_SERVER`).
fn refuse(req: &HeaderInfo, why: &str, tcp: bool, out: &mut Vec<u8>) {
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

fn respond<M: hal::kortex::prost::Message>(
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

impl Inner {
    fn n(&self) -> usize {
        self.k_t.len()
    }

    /// Brakes off only in low-level servoing with every actuator in an
    /// effort mode, and no fault.
    fn active(&self) -> bool {
        self.stats.servoing_mode == Some(ServoingMode::LowLevel)
            && !self.stats.faulted
            && self
                .stats
                .control_modes
                .iter()
                .all(|m| matches!(m, ControlMode::Current | ControlMode::Torque))
    }

    /// Rebuilds the feedback from the plant's readings.
    fn update_feedback(&mut self, frame_id: u32) {
        let r = self.plant.readings();
        let low = self.stats.servoing_mode == Some(ServoingMode::LowLevel);
        let fault = u32::from(self.stats.faulted);
        self.feedback.frame_id = frame_id;
        self.feedback.base = Some(BaseFeedback {
            active_state: if self.stats.faulted {
                ArmState::InFault
            } else if low {
                ArmState::ServoingLowLevel
            } else {
                ArmState::ServoingReady
            } as i32,
            arm_voltage: 24.0,
            fault_bank_a: fault,
            ..Default::default()
        });
        for (j, a) in self.feedback.actuators.iter_mut().enumerate() {
            *a = ActuatorFeedback {
                command_id: frame_id,
                position: deg_0_360(r.theta[j]),
                velocity: r.theta_dot[j].to_degrees() as f32,
                // The robot reports the joint torque with the opposite sign.
                torque: -(r.tau_s[j] as f32),
                current_motor: r.current[j] as f32,
                voltage: 24.0,
                temperature_motor: 30.0,
                temperature_core: 35.0,
                fault_bank_a: fault,
                ..Default::default()
            };
        }
    }

    /// One refresh: checks, steps the plant one period, builds the reply.
    fn refresh(&mut self, cmd: &Command) -> Result<(), String> {
        let n = self.n();
        if cmd.actuators.len() != n {
            return Err(format!(
                "Command.actuators has {} entries, the arm has {n}",
                cmd.actuators.len()
            ));
        }
        let mut active = self.active();
        if active {
            for (j, (c, fb)) in cmd
                .actuators
                .iter()
                .zip(&self.feedback.actuators)
                .enumerate()
            {
                let current = match self.stats.control_modes[j] {
                    ControlMode::Torque => f64::from(c.torque_joint) / self.k_t[j],
                    _ => f64::from(c.current_motor),
                };
                let err = (c.position - fb.position + 540.0).rem_euclid(360.0) - 180.0;
                let following = err.abs() <= self.follow_limit_deg; // false for NaN
                if !current.is_finite() || !following {
                    // Following error or garbage: the actuator faults.
                    self.stats.faulted = true;
                    active = false;
                }
                self.current[j] = current;
            }
        }
        if !active {
            self.current.fill(0.0);
        }
        let command = sim_plant::Command {
            current: &self.current,
            brake: !active,
        };
        self.plant.step(Some(&command)).map_err(|e| e.to_string())?;
        if active {
            self.stats.active_periods += 1;
        }
        self.update_feedback(cmd.frame_id);
        Ok(())
    }
}

fn serve_udp(socket: UdpSocket, inner: &Mutex<Inner>, stop: &AtomicBool) {
    let mut buf = vec![0u8; 65_536];
    let mut out = Vec::with_capacity(2048);
    let mut cmd = Command::default();
    while !stop.load(Ordering::Relaxed) {
        let (len, peer) = match socket.recv_from(&mut buf) {
            Ok(x) => x,
            Err(_) => continue, // timeout: check the stop flag
        };
        out.clear();
        let mut g = lock(inner);
        let Ok((req, payload)) = decode_frame(&buf[..len]) else {
            g.stats.malformed_requests += 1;
            continue;
        };
        if req.frame_type != FrameType::Request {
            g.stats.malformed_requests += 1;
            continue;
        }
        if req.rpc == rpc::CREATE_SESSION || req.rpc == rpc::CLOSE_SESSION {
            g.session_call(&req, &mut out, false);
        } else if !g.sessions.contains(&req.session_id) {
            g.stats.refused += 1;
            refuse(&req, "no such session", false, &mut out);
        } else if req.rpc == rpc::REFRESH_FEEDBACK {
            let _ = respond(&req, &g.feedback, false, &mut out);
        } else if req.rpc == rpc::REFRESH {
            if decode_payload(payload, "BaseCyclic.Command", &mut cmd).is_err() {
                g.stats.malformed_requests += 1;
                continue;
            }
            if let Err(why) = g.refresh(&cmd) {
                g.stats.refused += 1;
                refuse(&req, &why, false, &mut out);
            } else {
                g.stats.refreshes += 1;
                let k = g.stats.refreshes;
                let _ = respond(&req, &g.feedback, false, &mut out);
                let f = g.faults;
                let spoiled = if f.stop_after.is_some_and(|s| k > s) || hits(f.drop_every, k) {
                    g.stats.dropped += 1;
                    out.clear();
                    true
                } else if hits(f.late_every, k) {
                    g.stats.delayed += 1;
                    g.late = Some(std::mem::take(&mut out));
                    true
                } else if hits(f.corrupt_every, k) {
                    g.stats.corrupted += 1;
                    out.truncate(out.len() / 2);
                    true
                } else {
                    g.stats.replies += 1;
                    if let Some(late) = g.late.take() {
                        let _ = socket.send_to(&late, peer);
                    }
                    false
                };
                if g.log.len() >= LOG_CAPACITY {
                    g.log.remove(0);
                }
                g.log.push(LoggedRefresh {
                    frame_id: cmd.frame_id,
                    torque_joint: cmd.actuators.iter().map(|a| a.torque_joint).collect(),
                    current_motor: cmd.actuators.iter().map(|a| a.current_motor).collect(),
                    spoiled,
                });
            }
        } else {
            g.stats.refused += 1;
            refuse(&req, "method not served on UDP", false, &mut out);
        }
        drop(g);
        if !out.is_empty() {
            let _ = socket.send_to(&out, peer);
        }
    }
}

fn serve_tcp(listener: TcpListener, inner: &Arc<Mutex<Inner>>, stop: &Arc<AtomicBool>) {
    let mut conns = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                let (inner, stop) = (Arc::clone(inner), Arc::clone(stop));
                conns.push(std::thread::spawn(move || {
                    serve_conn(stream, &inner, &stop)
                }));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
    for c in conns {
        let _ = c.join();
    }
}

fn serve_conn(mut stream: TcpStream, inner: &Mutex<Inner>, stop: &AtomicBool) {
    use std::io::{Read, Write};
    let _ = stream.set_nonblocking(false);
    let _ = stream.set_read_timeout(Some(POLL));
    let _ = stream.set_nodelay(true);
    let mut framer = TcpFramer::new(hal::kortex::DEFAULT_MAX_FRAME_LEN);
    let mut buf = vec![0u8; 4096];
    let mut out = Vec::new();
    while !stop.load(Ordering::Relaxed) {
        match stream.read(&mut buf) {
            Ok(0) => return,
            Ok(n) => framer.push(&buf[..n]),
            Err(_) => continue,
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
                    g.tcp_call(&req, payload, &mut out);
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
    fn session_call(&mut self, req: &HeaderInfo, out: &mut Vec<u8>, tcp: bool) {
        if req.rpc == rpc::CREATE_SESSION {
            let id = self.next_session;
            self.next_session = self.next_session.wrapping_add(1).max(1);
            self.sessions.push(id);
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
            self.sessions.retain(|&s| s != req.session_id);
            let _ = respond(req, &Empty {}, tcp, out);
        }
    }

    fn tcp_call(&mut self, req: &HeaderInfo, payload: &[u8], out: &mut Vec<u8>) {
        let r = req.rpc;
        if r == rpc::CREATE_SESSION || r == rpc::CLOSE_SESSION {
            return self.session_call(req, out, true);
        }
        if !self.sessions.contains(&req.session_id) {
            self.stats.refused += 1;
            return refuse(req, "no such session", true, out);
        }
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
