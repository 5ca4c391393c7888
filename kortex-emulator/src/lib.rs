//! An emulated Kinova Gen3 serving the Kortex protocol on real sockets
//! (TCP for sessions and configuration, UDP for the `BaseCyclic` refresh):
//! what `pliant kortex-emulator` and `pliant up --hal kortex-emulated` run,
//! and what the `kortex` backend's tests drive. A crate of its own (layer
//! "bridges") so that the production backend, `hal-kortex`, links no
//! physics: the emulator links the backend's protocol code (messages,
//! codec, header, units) and the plant.
//!
//! ```
//! use kortex_emulator::{Emulator, EmulatorConfig};
//!
//! // The Gen3 at its home pose on 127.0.0.1, ephemeral ports, embedded physics.
//! let emu = Emulator::start(EmulatorConfig::gen3_loopback())?;
//! assert_eq!(emu.n_joints(), 7);
//! assert!(emu.tcp_addr().ip().is_loopback() && emu.udp_addr().port() != 0);
//! assert_eq!(emu.stats().refreshes, 0);
//! emu.stop();
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Two physics sources ([`PhysicsSource`]):
//! - **embedded** (default): a [`sim_plant::Plant`] inside the emulator,
//!   one control period per `Refresh`;
//! - **plant bridge**: the running `sim-plant` process of a robot
//!   namespace, reached over iceoryx2 exactly as the `sim` HAL reaches it
//!   (readings in, currents out), so that the emulated Gen3 and a sim HAL
//!   drive *the same* arm and `pliant swap-hal` can switch between them.
//!
//! Behaviour emulated (from Kinova's documentation of low-level servoing):
//! - sessions on both transports; calls outside a session are refused;
//! - `SetServoingMode`; `SetControlMode` per actuator (device id 1..=n),
//!   current or torque mode refused unless in low-level servoing;
//! - the arm is *active* (brakes released, currents applied) only in
//!   low-level servoing with current or torque mode on every actuator, no
//!   fault and a session open; otherwise the brakes hold it still, as the
//!   robot's own position loop would;
//! - feedback in degrees (positions in [0, 360)), deg/s, and the measured
//!   torque with its sign reversed relative to the command;
//! - in effort mode a commanded position more than
//!   [`EmulatorConfig::following_error_limit_deg`] from the measured one
//!   trips a fault: brakes, fault bank A set, until the servoing mode is set
//!   again;
//! - the connection inactivity watchdog: `CreateSession`'s
//!   `CreateSessionInfo.connection_inactivity_timeout` (ms, 0: none) is
//!   kept per session with the time of its last TCP request (any call,
//!   `KeepAlive` included). When the session that set low-level servoing
//!   is silent on TCP for longer, the arm goes back to single-level
//!   servoing and position mode on every actuator (inactive: brakes on, the
//!   bridge releases the currents port), the session is closed and
//!   [`EmulatorStats::connection_timeouts`] counts it. A TCP connection
//!   that ends without `CloseSession` closes its sessions the same way
//!   ([`EmulatorStats::connections_dropped`]). The UDP thread checks it on
//!   every wake, at least every 5 ms (1 ms with the bridge). Refreshes on
//!   the client's UDP session are still answered, with the arm inactive.
//!
//! Plant bridge protocol (`sim-plant`'s loop protocol): while active, each
//! refresh sends one [`Currents`](wire::Currents) sample answering the latest readings seq
//! and waits up to [`PLANT_REPLY_WAIT`] for readings with a higher seq; the
//! reply carries the newest readings (late ones are counted in
//! [`EmulatorStats::plant_late`]). The one-publisher currents service is
//! held only while active: on leaving the active state (a TCP call, a
//! fault, the session closed) the emulator sends one braking sample (zero
//! current, `BRAKE`) and drops the publisher within about a millisecond,
//! even without a refresh, so that a sim HAL can take it. While another
//! process holds it, refreshes are answered from the latest readings and
//! counted ([`EmulatorStats::plant_port_busy`]); the port is tried again on
//! each refresh.
//!
//! Fault injection (by refresh count k = 1, 2, …): drop the reply of every
//! k-th refresh, send it late (after the next reply), send it truncated, or
//! stop answering refreshes after N (the TCP side keeps answering).
//!
//! Not emulated: the session inactivity timeout (sessions never expire
//! on their own), the connection inactivity timeout of UDP sessions and of
//! sessions that are not servoing (only the servoing session's TCP silence
//! is watched), credentials (any username and password are accepted),
//! error sub-codes (every refusal is `ERROR_PROTOCOL_SERVER` with sub-code
//! 0 and a text), the interconnect, IMU and Cartesian feedback.

#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod arm;
mod config;
mod session;
mod tcp;
mod udp;

pub use config::{
    EmulatorConfig, EmulatorError, Faults, LOG_CAPACITY, PLANT_REPLY_WAIT, PhysicsSource,
    PlantBridge,
};

use std::collections::VecDeque;
use std::net::{SocketAddr, TcpListener, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::Duration;

use hal_kortex::messages::{ActuatorFeedback, BaseFeedback, ControlMode, Feedback, ServoingMode};

use arm::Arm;
use session::Sessions;
use tcp::serve_tcp;
use udp::serve_udp;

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
    /// Periods the physics were commanded with the brakes released.
    pub active_periods: u64,
    /// The following-error safety tripped.
    pub faulted: bool,
    /// Open sessions.
    pub sessions_open: usize,
    /// Current servoing mode.
    pub servoing_mode: Option<ServoingMode>,
    /// Control mode per actuator.
    pub control_modes: Vec<ControlMode>,
    /// Bridge: active refreshes answered from the latest readings because
    /// another process held the currents publisher.
    pub plant_port_busy: u64,
    /// Bridge: active refreshes whose plant answer did not come within
    /// [`PLANT_REPLY_WAIT`] (answered from the latest readings).
    pub plant_late: u64,
    /// Bridge: currents samples sent to the plant (braking ones included).
    pub plant_currents_sent: u64,
    /// Bridge: seq of the latest plant readings seen (0: embedded).
    pub plant_readings_seq: u64,
    /// Bridge: the emulator holds the currents publisher now.
    pub plant_port_held: bool,
    /// Bridge: iceoryx2 failures while running (refused refreshes, failed
    /// polls).
    pub plant_errors: u64,
    /// Times the connection inactivity watchdog fired: the session that put
    /// the arm in low-level servoing was silent on TCP for longer than its
    /// `connection_inactivity_timeout`; the arm went back to single-level
    /// servoing and position mode and that session was closed.
    pub connection_timeouts: u64,
    /// TCP connections that ended (peer closed or reset, or out of step)
    /// with sessions still open; those closed, and the arm went back to
    /// single-level servoing and position mode if one of them was servoing.
    pub connections_dropped: u64,
}

/// The counters in one line (`pliant kortex-emulator`'s stop summary; the
/// protocol state and `faulted` are left out).
impl std::fmt::Display for EmulatorStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} refreshes, {} replies, {} dropped, {} late, {} corrupted, {} malformed requests, {} refused, {} active periods, {} plant port busy, {} plant late, {} currents sent, {} plant errors, plant readings seq {}, {} connection timeouts, {} connections dropped",
            self.refreshes,
            self.replies,
            self.dropped,
            self.delayed,
            self.corrupted,
            self.malformed_requests,
            self.refused,
            self.active_periods,
            self.plant_port_busy,
            self.plant_late,
            self.plant_currents_sent,
            self.plant_errors,
            self.plant_readings_seq,
            self.connection_timeouts,
            self.connections_dropped,
        )
    }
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

/// Protocol state shared by the UDP and TCP threads. The arm itself lives
/// on the UDP thread (iceoryx2 ports may not leave their thread).
struct Inner {
    k_t: Vec<f64>,
    sessions: Sessions,
    /// The TCP session that last set low-level servoing (the one the
    /// connection inactivity watchdog watches); `None` outside low level.
    servoing_session: Option<u16>,
    faults: Faults,
    follow_limit_deg: f32,
    late: Option<Vec<u8>>,
    feedback: Feedback,
    /// The arm's position for [`Emulator::true_q`], rad.
    true_q: Vec<f64>,
    log: VecDeque<LoggedRefresh>,
    log_capacity: usize,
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

/// UDP read timeout with embedded physics: the thread that runs the
/// connection inactivity watchdog ([`Inner::check_watchdog`]) wakes at
/// least this often, refresh or not.
const WATCHDOG_POLL: Duration = Duration::from_millis(5);

/// UDP read timeout with the plant bridge: the publisher must be released
/// within ~2 ms of leaving the active state, refresh or not.
const BRIDGE_POLL: Duration = Duration::from_millis(1);

fn lock(inner: &Mutex<Inner>) -> MutexGuard<'_, Inner> {
    // A panicking handler thread must not take the emulator down with it.
    inner.lock().unwrap_or_else(|e| e.into_inner())
}

/// What the UDP thread reports once its arm is built: joint count and
/// position (rad), or why not.
type Ready = Result<(usize, Vec<f64>), EmulatorError>;

impl Emulator {
    /// Builds the arm (bridge: connects to the plant and waits for its
    /// first readings), then binds both sockets and starts the server
    /// threads. Nothing is bound when the arm cannot be built.
    pub fn start(config: EmulatorConfig) -> Result<Self, EmulatorError> {
        let k_t: Vec<f64> = config
            .params
            .joint
            .iter()
            .map(|j| j.torque_constant)
            .collect();
        let stop = Arc::new(AtomicBool::new(false));
        let robot = match &config.physics {
            PhysicsSource::PlantBridge(b) => Some(b.robot.to_string()),
            PhysicsSource::Embedded => None,
        };
        let (udp_thread, ready_rx, go_tx) = spawn_arm(&config, &stop);
        let fail = |e: EmulatorError, t: JoinHandle<()>| {
            let _ = t.join();
            Err(e)
        };
        let (n, true_q) = match ready_rx.recv() {
            Ok(Ok(x)) => x,
            Ok(Err(e)) => return fail(e, udp_thread),
            Err(_) => {
                let e = EmulatorError::Plant("the arm thread panicked".into());
                return fail(e, udp_thread);
            }
        };
        if let Some(robot) = robot
            && k_t.len() != n
        {
            drop(go_tx);
            let e = EmulatorError::JointCount {
                robot,
                params: k_t.len(),
                readings: n,
            };
            return fail(e, udp_thread);
        }
        let tcp_addr = SocketAddr::new(config.address, config.tcp_port);
        let udp_addr = SocketAddr::new(config.address, config.udp_port);
        let bound = bind(tcp_addr, udp_addr);
        let (listener, udp, tcp_addr, udp_addr) = match bound {
            Ok(x) => x,
            Err(e) => {
                drop(go_tx);
                return fail(e, udp_thread);
            }
        };
        let inner = Arc::new(Mutex::new(Inner {
            k_t,
            sessions: Sessions::new(),
            servoing_session: None,
            faults: config.faults,
            follow_limit_deg: config.following_error_limit_deg,
            late: None,
            feedback: Feedback {
                frame_id: 0,
                base: Some(BaseFeedback::default()),
                actuators: vec![ActuatorFeedback::default(); n],
            },
            true_q,
            log: VecDeque::new(),
            log_capacity: config.log_capacity,
            stats: EmulatorStats {
                servoing_mode: Some(ServoingMode::SingleLevel),
                control_modes: vec![ControlMode::Position; n],
                ..Default::default()
            },
        }));
        // The UDP thread fills the first feedback before it serves.
        let _ = go_tx.send((udp, Arc::clone(&inner)));
        let tcp_thread = {
            let (inner, stop) = (Arc::clone(&inner), Arc::clone(&stop));
            std::thread::spawn(move || serve_tcp(listener, &inner, &stop))
        };
        Ok(Self {
            tcp_addr,
            udp_addr,
            inner,
            stop,
            threads: vec![udp_thread, tcp_thread],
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

    /// Writes the bound ports as `tcp=P udp=Q` to `path`, through a
    /// temporary name and a rename, so a reader never sees half a file
    /// (`pliant kortex-emulator --ports-file`, for whoever starts it with
    /// port 0).
    pub fn write_ports(&self, path: &std::path::Path) -> std::io::Result<()> {
        let tmp = path.with_extension("tmp");
        let text = format!(
            "tcp={} udp={}\n",
            self.tcp_addr.port(),
            self.udp_addr.port()
        );
        std::fs::write(&tmp, text).and_then(|()| std::fs::rename(&tmp, path))
    }

    /// Actuators of the emulated arm.
    pub fn n_joints(&self) -> usize {
        lock(&self.inner).k_t.len()
    }

    /// Counters and protocol state now.
    pub fn stats(&self) -> EmulatorStats {
        let g = lock(&self.inner);
        EmulatorStats {
            sessions_open: g.sessions.len(),
            ..g.stats.clone()
        }
    }

    /// The refreshes received so far (up to the last
    /// [`EmulatorConfig::log_capacity`]).
    pub fn log(&self) -> Vec<LoggedRefresh> {
        lock(&self.inner).log.iter().cloned().collect()
    }

    /// The arm's position, rad. Embedded: the plant's true link position q
    /// after the last period. Plant bridge: the position of the latest
    /// readings (motor side θ, as measured: the link state is on the
    /// plant's truth service).
    pub fn true_q(&self) -> Vec<f64> {
        lock(&self.inner).true_q.clone()
    }

    /// Changes the injected faults from now on.
    pub fn set_faults(&self, faults: Faults) {
        lock(&self.inner).faults = faults;
    }

    /// Stops the threads and waits for them (bridge: brakes the plant and
    /// releases the currents publisher if held).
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

/// What the UDP thread is handed once the sockets are bound.
type Go = (UdpSocket, Arc<Mutex<Inner>>);

/// Starts the UDP thread: it builds the arm (which, with its iceoryx2
/// ports, never leaves that thread), reports it on the returned receiver,
/// then serves once it is handed the socket (dropping the sender instead
/// ends it).
fn spawn_arm(
    config: &EmulatorConfig,
    stop: &Arc<AtomicBool>,
) -> (JoinHandle<()>, mpsc::Receiver<Ready>, mpsc::Sender<Go>) {
    let (ready_tx, ready_rx) = mpsc::channel::<Ready>();
    let (go_tx, go_rx) = mpsc::channel::<Go>();
    let stop = Arc::clone(stop);
    let EmulatorConfig {
        physics,
        model,
        params,
        q0,
        ..
    } = config.clone();
    let thread = std::thread::spawn(move || {
        let arm = match Arm::build(physics, model, params, &q0) {
            Ok(a) => a,
            Err(e) => {
                let _ = ready_tx.send(Err(e));
                return;
            }
        };
        let _ = ready_tx.send(Ok((arm.n(), arm.true_q().to_vec())));
        if let Ok((udp, inner)) = go_rx.recv() {
            serve_udp(udp, &inner, &stop, arm);
        }
    });
    (thread, ready_rx, go_tx)
}

/// Binds the listener and the UDP socket, with the servers' timeouts set.
fn bind(
    tcp_addr: SocketAddr,
    udp_addr: SocketAddr,
) -> Result<(TcpListener, UdpSocket, SocketAddr, SocketAddr), EmulatorError> {
    let bind_err = |what, addr| move |source| EmulatorError::Bind { what, addr, source };
    let listener = TcpListener::bind(tcp_addr).map_err(bind_err("TCP", tcp_addr))?;
    let udp = UdpSocket::bind(udp_addr).map_err(bind_err("UDP", udp_addr))?;
    let tcp_addr = listener.local_addr().map_err(bind_err("TCP", tcp_addr))?;
    let udp_addr = udp.local_addr().map_err(bind_err("UDP", udp_addr))?;
    listener
        .set_nonblocking(true)
        .map_err(bind_err("TCP", tcp_addr))?;
    Ok((listener, udp, tcp_addr, udp_addr))
}
