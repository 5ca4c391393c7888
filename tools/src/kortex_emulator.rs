//! An emulated Kinova Gen3 serving the Kortex protocol on real sockets
//! (TCP for sessions and configuration, UDP for the `BaseCyclic` refresh).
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
//!   again.
//!
//! Plant bridge protocol (`sim-plant`'s loop protocol): while active, each
//! refresh sends one [`Currents`] sample answering the latest readings seq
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
//! Not emulated: the robot's inactivity timeouts, error sub-codes (every
//! refusal is `ERROR_PROTOCOL_SERVER` with sub-code 0 and a text), the
//! interconnect, IMU and Cartesian feedback.

use std::collections::VecDeque;
use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use hal::iceoryx2::config::Config as Iceoryx2Config;
use hal::iceoryx2::prelude::SignalHandlingMode;
use hal::ipc::{self, IpcNode, PortError, Receiver, Sender};
use hal::kortex::messages::{
    ActuatorFeedback, ActuatorInformation, ApiError, ArmState, BaseFeedback, Command, ControlMode,
    ControlModeInformation, Empty, Feedback, ServoingMode, ServoingModeInformation,
};
use hal::kortex::{
    FrameType, HeaderInfo, TcpFramer, decode_frame, decode_payload, encode_frame, encode_tcp_frame,
    rpc,
};
use hal::service::{self, Buffer, RobotName, ServiceSpec};
use hal::wire::{Currents, Readings as PlantReadings, monotonic_ns};
use model::Model;
use sim_plant::{Plant, PlantParams};

/// The Gen3 start pose of the emulator, rad (as `sim-plant`'s default).
// 3.14 is the pose's joint-3 angle, not an approximation of π.
#[allow(clippy::approx_constant)]
pub const GEN3_Q0: [f64; 7] = [0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57];

/// Longest wait of a bridged refresh for the plant's answer (readings with
/// a higher seq than the ones the currents answer), s: three 1 kHz periods.
pub const PLANT_REPLY_WAIT: Duration = Duration::from_millis(3);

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

/// The running `sim-plant` a bridged emulator fronts.
#[derive(Debug, Clone)]
pub struct PlantBridge {
    /// Robot namespace of the plant (`pliant/<robot>/plant/readings`).
    pub robot: RobotName,
    /// iceoryx2 config of that system (its prefix must match the plant's);
    /// build it with [`crate::client::RobotArgs::iceoryx2`].
    pub iceoryx2: Iceoryx2Config,
    /// How long [`Emulator::start`] waits for the plant's first readings, s.
    pub startup_timeout: Duration,
}

impl PlantBridge {
    /// The plant of `robot` in the system of `iceoryx2`, waiting up to 5 s
    /// for its first readings.
    pub fn new(robot: RobotName, iceoryx2: Iceoryx2Config) -> Self {
        Self {
            robot,
            iceoryx2,
            startup_timeout: Duration::from_secs(5),
        }
    }
}

/// Where the emulated arm's physics come from.
#[derive(Debug, Clone, Default)]
pub enum PhysicsSource {
    /// A [`Plant`] inside the emulator, built from
    /// [`EmulatorConfig::model`], [`EmulatorConfig::params`] and
    /// [`EmulatorConfig::q0`]; one period per refresh.
    #[default]
    Embedded,
    /// The running `sim-plant` process of a robot namespace. The joint
    /// count comes from its readings; [`EmulatorConfig::params`] gives the
    /// torque constants only (torque mode: current = `torque_joint` / k_t);
    /// `model` and `q0` are not used (the plant has its own). Boxed: the
    /// iceoryx2 config is large.
    PlantBridge(Box<PlantBridge>),
}

impl PhysicsSource {
    /// [`PhysicsSource::PlantBridge`] to the plant of `robot` in the system
    /// of `iceoryx2` ([`PlantBridge::new`]).
    pub fn bridge(robot: RobotName, iceoryx2: Iceoryx2Config) -> Self {
        Self::PlantBridge(Box::new(PlantBridge::new(robot, iceoryx2)))
    }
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
    /// Where the physics come from (default: embedded).
    pub physics: PhysicsSource,
    /// The arm's model (embedded physics).
    pub model: Model,
    /// The plant's parameters (embedded physics; for the bridge only the
    /// per-joint torque constants, which must match the plant's joint count).
    pub params: PlantParams,
    /// Start pose, rad (at rest, springs carrying gravity; embedded physics).
    pub q0: Vec<f64>,
    /// Injected faults.
    pub faults: Faults,
    /// Following-error safety threshold, degrees.
    pub following_error_limit_deg: f32,
    /// Most refreshes kept for [`Emulator::log`] (oldest dropped beyond;
    /// 0: no log). The log's entries are reused once it is full.
    pub log_capacity: usize,
}

/// Default of [`EmulatorConfig::log_capacity`].
pub const LOG_CAPACITY: usize = 200_000;

impl EmulatorConfig {
    /// The Gen3 at [`GEN3_Q0`] on 127.0.0.1 with ephemeral ports, embedded
    /// physics, no faults, 10° following-error limit.
    pub fn gen3_loopback() -> Self {
        Self {
            address: IpAddr::V4(Ipv4Addr::LOCALHOST),
            tcp_port: 0,
            udp_port: 0,
            physics: PhysicsSource::Embedded,
            model: Model::gen3(),
            params: PlantParams::gen3(),
            q0: GEN3_Q0.to_vec(),
            faults: Faults::default(),
            following_error_limit_deg: 10.0,
            log_capacity: LOG_CAPACITY,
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
    /// Bridge: no readings arrived from the plant in time.
    #[error(
        "kortex-emulator: no sim-plant publishes readings for robot '{robot}' (service {service:?}, none within {waited:?}); start `sim-plant --robot {robot}` with the same iceoryx2 prefix first"
    )]
    NoPlant {
        /// The robot namespace.
        robot: String,
        /// The readings service name.
        service: String,
        /// How long it waited.
        waited: Duration,
    },
    /// Bridge: the iceoryx2 node or a port could not be opened.
    #[error("kortex-emulator: iceoryx2: {0}")]
    Ipc(String),
    /// Bridge: the torque constants do not cover the plant's joints.
    #[error(
        "kortex-emulator: plant parameters have {params} joints (torque constants), the plant of robot '{robot}' has {readings}: accepted only equal counts"
    )]
    JointCount {
        /// The robot namespace.
        robot: String,
        /// Joints in the parameters.
        params: usize,
        /// Joints in the plant's readings.
        readings: usize,
    },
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
    sessions: Vec<u16>,
    next_session: u16,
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
        let (ready_tx, ready_rx) = mpsc::channel::<Ready>();
        let (go_tx, go_rx) = mpsc::channel::<(UdpSocket, Arc<Mutex<Inner>>)>();
        let robot = match &config.physics {
            PhysicsSource::PlantBridge(b) => Some(b.robot.to_string()),
            PhysicsSource::Embedded => None,
        };
        let udp_thread = {
            let stop = Arc::clone(&stop);
            let EmulatorConfig {
                physics,
                model,
                params,
                q0,
                ..
            } = config.clone();
            std::thread::spawn(move || {
                // The arm (and its iceoryx2 ports) is made on this thread
                // and never leaves it.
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
            })
        };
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

/// The emulated arm's physics, as the refresh sees them: step with
/// currents or brake; read θ, θ̇, τ_s and the motor current.
enum Arm {
    Embedded(Box<Plant>),
    Bridge(Box<Bridge>),
}

impl Arm {
    fn build(
        physics: PhysicsSource,
        model: Model,
        params: PlantParams,
        q0: &[f64],
    ) -> Result<Self, EmulatorError> {
        match physics {
            PhysicsSource::Embedded => {
                let mut plant =
                    Plant::new(model, params).map_err(|e| EmulatorError::Plant(e.to_string()))?;
                plant
                    .reset_at_rest(q0)
                    .map_err(|e| EmulatorError::Plant(format!("q0: {e}")))?;
                plant.engage_brakes();
                Ok(Self::Embedded(Box::new(plant)))
            }
            PhysicsSource::PlantBridge(b) => Ok(Self::Bridge(Box::new(Bridge::connect(&b)?))),
        }
    }

    fn n(&self) -> usize {
        self.theta().len()
    }

    /// UDP read timeout: how often the thread wakes without a request.
    fn poll_interval(&self) -> Duration {
        match self {
            Self::Embedded(_) => POLL,
            Self::Bridge(_) => BRIDGE_POLL,
        }
    }

    /// One refresh's period: `current` (A) with the brakes released, or
    /// braked. Returns whether the physics were commanded (bridge: false
    /// while another process holds the currents port).
    fn step(&mut self, current: &[f64], brake: bool) -> Result<bool, String> {
        match self {
            Self::Embedded(p) => {
                let command = sim_plant::Command { current, brake };
                p.step(Some(&command)).map_err(|e| e.to_string())?;
                Ok(!brake)
            }
            Self::Bridge(b) if brake => {
                b.release();
                b.take_latest()?;
                Ok(false)
            }
            Self::Bridge(b) => b.exchange(current),
        }
    }

    /// On every wake of the UDP thread: the bridge releases the currents
    /// port when the arm is no longer `active`, and takes queued readings.
    fn poll(&mut self, active: bool) -> Result<(), String> {
        match self {
            Self::Embedded(_) => Ok(()),
            Self::Bridge(b) => {
                if !active {
                    b.release();
                }
                b.take_latest()
            }
        }
    }

    /// Motor position θ, rad.
    fn theta(&self) -> &[f64] {
        match self {
            Self::Embedded(p) => p.readings().theta.as_slice(),
            Self::Bridge(b) => b.last.position(),
        }
    }

    /// Motor velocity θ̇, rad/s.
    fn theta_dot(&self) -> &[f64] {
        match self {
            Self::Embedded(p) => p.readings().theta_dot.as_slice(),
            Self::Bridge(b) => b.last.velocity(),
        }
    }

    /// Joint torque sensor τ_s, Nm (command sign).
    fn tau_s(&self) -> &[f64] {
        match self {
            Self::Embedded(p) => p.readings().tau_s.as_slice(),
            Self::Bridge(b) => b.last.torque(),
        }
    }

    /// Measured motor current, A.
    fn current(&self) -> &[f64] {
        match self {
            Self::Embedded(p) => p.readings().current.as_slice(),
            Self::Bridge(b) => b.last.current(),
        }
    }

    /// See [`Emulator::true_q`], rad.
    fn true_q(&self) -> &[f64] {
        match self {
            Self::Embedded(p) => p.true_state().q.as_slice(),
            Self::Bridge(b) => b.last.position(),
        }
    }

    /// Copies the bridge counters and the position into `stats`/`true_q`.
    fn sync(&self, inner: &mut Inner) {
        inner.true_q.copy_from_slice(self.true_q());
        if let Self::Bridge(b) = self {
            let s = &mut inner.stats;
            s.plant_port_busy = b.port_busy;
            s.plant_late = b.late;
            s.plant_currents_sent = b.sent;
            s.plant_readings_seq = b.last.seq;
            s.plant_port_held = b.tx.is_some();
        }
    }

    /// Bridge: brake and let go of the currents port.
    fn shutdown(&mut self) {
        if let Self::Bridge(b) = self {
            b.release();
        }
    }
}

/// The emulator as a HAL-like client of a running `sim-plant`.
struct Bridge {
    // Field order = drop order: ports before their node.
    readings: Receiver<PlantReadings>,
    tx: Option<Sender<Currents>>,
    node: IpcNode,
    currents_spec: ServiceSpec<Currents>,
    /// Preallocated sample (seq, id, joint count fixed at start).
    currents: Currents,
    /// The newest readings seen.
    last: PlantReadings,
    port_busy: u64,
    late: u64,
    sent: u64,
}

impl Bridge {
    /// Opens the node and the readings port and waits for the first
    /// readings; the currents port is opened only when the arm is active.
    fn connect(cfg: &PlantBridge) -> Result<Self, EmulatorError> {
        let ipc_err = |e: &dyn std::fmt::Display| EmulatorError::Ipc(e.to_string());
        // The CLI installs its own SIGINT/SIGTERM handlers.
        let node = ipc::open_node_with(
            "kortex-emulator",
            &cfg.iceoryx2,
            SignalHandlingMode::Disabled,
        )
        .map_err(|e| ipc_err(&e))?;
        let spec = service::readings(&cfg.robot);
        let readings = Receiver::create(&node, &spec, Buffer::Latest).map_err(|e| ipc_err(&e))?;
        let first = readings
            .recv_timeout(cfg.startup_timeout)
            .map_err(|e| ipc_err(&e))?
            .ok_or_else(|| EmulatorError::NoPlant {
                robot: cfg.robot.to_string(),
                service: spec.name.clone(),
                waited: cfg.startup_timeout,
            })?;
        let mut currents =
            Currents::new(first.n_joints()).expect("readings passed the wire joint-count check");
        currents.hal_instance_id = hal::new_instance_id();
        Ok(Self {
            readings,
            tx: None,
            node,
            currents_spec: service::currents(&cfg.robot),
            currents,
            last: first,
            port_busy: 0,
            late: 0,
            sent: 0,
        })
    }

    fn accept(&mut self, r: PlantReadings) -> Result<(), String> {
        if r.n_joints() != self.last.n_joints() {
            return Err(format!(
                "plant readings have {} joints, the emulated arm {}",
                r.n_joints(),
                self.last.n_joints()
            ));
        }
        self.last = r;
        Ok(())
    }

    /// Takes the newest queued readings, without blocking.
    fn take_latest(&mut self) -> Result<(), String> {
        match self.readings.take_latest() {
            Ok(Some(r)) => self.accept(r),
            Ok(None) => Ok(()),
            Err(e) => Err(e.to_string()),
        }
    }

    /// Sends one currents sample answering the latest readings.
    fn send(&mut self, current: &[f64], flags: u32) -> Result<(), String> {
        let Some(tx) = &self.tx else {
            return Ok(());
        };
        let c = &mut self.currents;
        c.seq += 1;
        c.flags = flags;
        c.readings_seq = self.last.seq;
        c.stamp_ns = monotonic_ns();
        match current {
            [] => c.current_mut().fill(0.0),
            _ => c.current_mut().copy_from_slice(current),
        }
        tx.send(c).map_err(|e| e.to_string())?;
        self.sent += 1;
        Ok(())
    }

    /// An active period: take the port if free, send `current` (A), wait
    /// for the plant's next readings.
    fn exchange(&mut self, current: &[f64]) -> Result<bool, String> {
        if self.tx.is_none() {
            match Sender::create(&self.node, &self.currents_spec) {
                Ok(tx) => self.tx = Some(tx),
                Err(PortError::PublisherTaken { .. }) => {
                    // A killed holder's port is freed by the clean-up.
                    ipc::cleanup_dead_nodes(&self.node);
                    self.port_busy += 1;
                    self.take_latest()?;
                    return Ok(false);
                }
                Err(e) => return Err(e.to_string()),
            }
        }
        let answered = self.last.seq;
        self.send(current, 0)?;
        let deadline = Instant::now() + PLANT_REPLY_WAIT;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.readings.recv_timeout(left) {
                Ok(Some(r)) => {
                    self.accept(r)?;
                    if r.seq > answered {
                        return Ok(true);
                    }
                }
                Ok(None) => {
                    self.late += 1;
                    return Ok(true);
                }
                Err(e) => return Err(e.to_string()),
            }
        }
    }

    /// Brakes the plant (zero current, `BRAKE`) and drops the publisher, so
    /// another HAL can take the currents service. No-op when not held.
    fn release(&mut self) {
        if self.tx.is_some() {
            // Best effort: the plant brakes on its own timeout anyway.
            let _ = self.send(&[], Currents::BRAKE);
            self.tx = None;
        }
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
    /// effort mode, no fault, and a session open.
    fn active(&self) -> bool {
        self.stats.servoing_mode == Some(ServoingMode::LowLevel)
            && !self.stats.faulted
            && !self.sessions.is_empty()
            && self
                .stats
                .control_modes
                .iter()
                .all(|m| matches!(m, ControlMode::Current | ControlMode::Torque))
    }

    /// Rebuilds the feedback from the arm's readings.
    fn update_feedback(&mut self, frame_id: u32, arm: &Arm) {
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
        let (theta, theta_dot, tau_s, current) =
            (arm.theta(), arm.theta_dot(), arm.tau_s(), arm.current());
        for (j, a) in self.feedback.actuators.iter_mut().enumerate() {
            *a = ActuatorFeedback {
                command_id: frame_id,
                position: deg_0_360(theta[j]),
                velocity: theta_dot[j].to_degrees() as f32,
                // The robot reports the joint torque with the opposite sign.
                torque: -(tau_s[j] as f32),
                current_motor: current[j] as f32,
                voltage: 24.0,
                temperature_motor: 30.0,
                temperature_core: 35.0,
                fault_bank_a: fault,
                ..Default::default()
            };
        }
    }

    /// The checks of one refresh: fills `current` (A; zero when braked) and
    /// returns whether the brakes are released for this period.
    fn prepare(&mut self, cmd: &Command, current: &mut [f64]) -> Result<bool, String> {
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
                let i = match self.stats.control_modes[j] {
                    ControlMode::Torque => f64::from(c.torque_joint) / self.k_t[j],
                    _ => f64::from(c.current_motor),
                };
                let err = (c.position - fb.position + 540.0).rem_euclid(360.0) - 180.0;
                let following = err.abs() <= self.follow_limit_deg; // false for NaN
                if !i.is_finite() || !following {
                    // Following error or garbage: the actuator faults.
                    self.stats.faulted = true;
                    active = false;
                }
                current[j] = i;
            }
        }
        if !active {
            current.fill(0.0);
        }
        Ok(active)
    }

    /// After the period: counters, position, feedback.
    fn finish(&mut self, frame_id: u32, arm: &Arm, commanded: bool) {
        if commanded {
            self.stats.active_periods += 1;
        }
        arm.sync(self);
        self.update_feedback(frame_id, arm);
    }

    /// Appends `cmd` to the log, reusing the oldest entry once it is full.
    fn log_refresh(&mut self, cmd: &Command, spoiled: bool) {
        if self.log_capacity == 0 {
            return;
        }
        let mut e = if self.log.len() >= self.log_capacity {
            self.log.pop_front().expect("a full log has entries")
        } else {
            LoggedRefresh {
                frame_id: 0,
                torque_joint: Vec::with_capacity(cmd.actuators.len()),
                current_motor: Vec::with_capacity(cmd.actuators.len()),
                spoiled,
            }
        };
        e.frame_id = cmd.frame_id;
        e.spoiled = spoiled;
        e.torque_joint.clear();
        e.torque_joint
            .extend(cmd.actuators.iter().map(|a| a.torque_joint));
        e.current_motor.clear();
        e.current_motor
            .extend(cmd.actuators.iter().map(|a| a.current_motor));
        self.log.push_back(e);
    }
}

fn serve_udp(socket: UdpSocket, inner: &Mutex<Inner>, stop: &AtomicBool, mut arm: Arm) {
    let mut buf = vec![0u8; 65_536];
    let mut out = Vec::with_capacity(2048);
    let mut cmd = Command::default();
    let mut current = vec![0.0; arm.n()];
    let _ = socket.set_read_timeout(Some(arm.poll_interval()));
    {
        let mut g = lock(inner);
        arm.sync(&mut g);
        g.update_feedback(0, &arm);
    }
    while !stop.load(Ordering::Relaxed) {
        let received = socket.recv_from(&mut buf);
        if let Arm::Bridge(_) = arm {
            // On every wake: a publisher no longer entitled goes now.
            let mut g = lock(inner);
            let active = g.active();
            if arm.poll(active).is_err() {
                g.stats.plant_errors += 1;
            }
            arm.sync(&mut g);
        }
        let (len, peer) = match received {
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
            let stepped = match g.prepare(&cmd, &mut current) {
                Ok(active) => {
                    // Unlocked while the physics run (the bridge waits for
                    // the plant): the TCP side keeps answering.
                    drop(g);
                    let r = arm.step(&current, !active);
                    g = lock(inner);
                    match r {
                        Ok(commanded) => {
                            g.finish(cmd.frame_id, &arm, commanded);
                            Ok(())
                        }
                        Err(why) => {
                            g.stats.plant_errors += u64::from(matches!(arm, Arm::Bridge(_)));
                            Err(why)
                        }
                    }
                }
                Err(why) => Err(why),
            };
            if let Err(why) = stepped {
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
                g.log_refresh(&cmd, spoiled);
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
    arm.shutdown();
    arm.sync(&mut lock(inner));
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
