//! The robot's TCP services: one client at a time (a robot serves one
//! FCI client), each request answered with its `command_id`.

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hal_franka::protocol::services::{
    self, CollisionBehavior, Command, ConnectRequest, ConnectResponse, ConnectStatus, Load,
    MoveRequest, MoveStatus, RecoveryStatus, SetterStatus, StopMoveStatus, controller_mode,
    motion_generator,
};
use hal_franka::protocol::state::ERRORS;
use hal_franka::protocol::{HEADER_LEN, Header, JOINTS, Version};

use model::math::Vector3;
use model::{Data, Model};

use crate::{Client, Motion, Shared, lock};

/// How often a blocked read wakes to look at the stop flag.
const POLL: Duration = Duration::from_millis(20);

/// Longest request accepted, bytes (the largest, SetCollisionBehavior, is
/// 428).
const MAX_REQUEST: usize = 4096;

/// Collision thresholds before any `SetCollisionBehavior`: 20 Nm and 20 N
/// contact, 100 Nm and 100 N reflex (the emulator's figures).
pub(crate) fn default_collision() -> CollisionBehavior {
    CollisionBehavior::uniform([20.0; JOINTS], [100.0; JOINTS], [20.0; 6], [100.0; 6])
}

/// The robot's own model, as it compensates gravity: the arm as its
/// controller knows it, plus the load of the last `SetLoad`.
pub(crate) struct RobotModel {
    /// `GetRobotModel`'s answer.
    pub(crate) urdf: String,
    /// The arm without a load.
    pub(crate) base: Model,
    /// The frame a load is given in (Franka's F); `None`: only "no load"
    /// is taken.
    pub(crate) flange: Option<String>,
}

impl RobotModel {
    /// The model with load `l` at the flange, and its workspace; `None`
    /// for a load this robot cannot take (not finite, negative mass, or a
    /// mass with no flange to put it on). The inertia about the centre of
    /// mass is not modelled: g(q) does not depend on it.
    fn loaded(&self, l: &Load) -> Option<(Load, Model, Data)> {
        let finite = l.com.iter().chain(&l.inertia).all(|x| x.is_finite());
        if !(l.mass.is_finite() && l.mass >= 0.0 && finite) {
            return None;
        }
        let mut m = self.base.clone();
        if l.mass > 0.0 {
            let flange = self.flange.as_deref()?;
            m.add_point_mass(flange, l.mass, Vector3::new(l.com[0], l.com[1], l.com[2]))
                .ok()?;
        }
        let data = Data::new(&m);
        Some((*l, m, data))
    }
}

/// Accepts clients until `stop`.
pub(crate) fn serve(
    listener: TcpListener,
    v: Version,
    robot: &RobotModel,
    shared: &Mutex<Shared>,
    stop: &AtomicBool,
) {
    if listener.set_nonblocking(true).is_err() {
        return;
    }
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, peer)) => {
                let _ = stream.set_nonblocking(false);
                let _ = stream.set_nodelay(true);
                let _ = stream.set_read_timeout(Some(POLL));
                serve_client(stream, peer, v, robot, shared, stop);
                // The client is gone: a running motion stops (the robot
                // would miss its commands and stop anyway).
                let mut s = lock(shared);
                s.client = None;
                if matches!(s.motion, Motion::Running { .. }) {
                    s.motion = Motion::Idle;
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => std::thread::sleep(POLL),
            Err(_) => std::thread::sleep(POLL),
        }
    }
}

/// Reads a whole message into `buf`; `None` when the client left or `stop`.
fn read_message<'b>(
    stream: &mut TcpStream,
    buf: &'b mut [u8],
    stop: &AtomicBool,
) -> Option<(Header, &'b [u8])> {
    read_exact(stream, &mut buf[..HEADER_LEN], stop)?;
    let h = Header::read(&buf[..HEADER_LEN]).ok()?;
    let size = h.size as usize;
    if size > buf.len() {
        return None;
    }
    read_exact(stream, &mut buf[HEADER_LEN..size], stop)?;
    Some((h, &buf[..size]))
}

fn read_exact(stream: &mut TcpStream, out: &mut [u8], stop: &AtomicBool) -> Option<()> {
    let mut got = 0;
    while got < out.len() {
        if stop.load(Ordering::Relaxed) {
            return None;
        }
        match stream.read(&mut out[got..]) {
            Ok(0) => return None,
            Ok(n) => got += n,
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(_) => return None,
        }
    }
    Some(())
}

fn send(shared: &Mutex<Shared>, stream: &mut TcpStream, msg: &[u8]) {
    // Under the lock: the tick thread writes a motion's end on a clone of
    // this stream, and two messages must not interleave.
    let _g = lock(shared);
    let _ = stream.write_all(msg);
}

fn serve_client(
    mut stream: TcpStream,
    peer: SocketAddr,
    v: Version,
    robot: &RobotModel,
    shared: &Mutex<Shared>,
    stop: &AtomicBool,
) {
    let mut buf = vec![0u8; MAX_REQUEST];
    // The first message must be Connect.
    let Some((h, msg)) = read_message(&mut stream, &mut buf, stop) else {
        return;
    };
    if h.command != 0 {
        return;
    }
    let Ok(req) = ConnectRequest::decode(msg) else {
        return;
    };
    if req.version != v.number() {
        let r = ConnectResponse {
            status: ConnectStatus::IncompatibleLibraryVersion,
            version: v.number(),
        };
        // Counted before the answer: a client that has read it sees it
        // counted.
        lock(shared).stats.refused_versions += 1;
        let _ = stream.write_all(&r.encode(h.command_id));
        wire::log_line!(
            "franka-emulator: refused a client of protocol {} from {peer}: this robot speaks {v} ({})",
            req.version,
            v.libfranka()
        );
        // Let the client read the answer before the connection closes.
        std::thread::sleep(Duration::from_millis(100));
        return;
    }
    let Ok(writer) = stream.try_clone() else {
        return;
    };
    {
        let mut s = lock(shared);
        s.client = Some(Client {
            udp: SocketAddr::new(peer.ip(), req.udp_port),
            writer,
        });
        s.stats.connects += 1;
        let r = ConnectResponse {
            status: ConnectStatus::Success,
            version: v.number(),
        };
        let _ = stream.write_all(&r.encode(h.command_id));
    }
    while let Some((h, msg)) = read_message(&mut stream, &mut buf, stop) {
        let answer = answer(v, h, msg, robot, shared);
        send(shared, &mut stream, &answer);
    }
}

/// The answer to one request (a `Move` also starts the motion; its second
/// answer comes from the tick thread).
fn answer(
    v: Version,
    h: Header,
    msg: &[u8],
    robot: &RobotModel,
    shared: &Mutex<Shared>,
) -> Vec<u8> {
    let status =
        |code: Option<u8>| services::status_response(h.command, h.command_id, code.unwrap_or(1));
    let Ok(command) = Command::from_code(h.command, v) else {
        return status(Some(1));
    };
    let setter_ok = status(SetterStatus::Success.code(v));
    let setter_invalid = status(SetterStatus::InvalidArgumentRejected.code(v));
    match command {
        Command::Move => {
            let Ok(req) = MoveRequest::decode(msg, v) else {
                return status(MoveStatus::InvalidArgumentRejected.code(v));
            };
            let torque_mgm = match v {
                Version::V5 => motion_generator::JOINT_VELOCITY,
                Version::V10 => motion_generator::NONE,
            };
            let mut s = lock(shared);
            if s.motion != Motion::Idle
                || req.controller_mode != controller_mode::EXTERNAL_CONTROLLER
                || req.motion_generator_mode != torque_mgm
            {
                // Torque control only; and nothing starts in a reflex.
                return status(MoveStatus::CommandNotPossibleRejected.code(v));
            }
            s.motion = Motion::Running {
                command_id: h.command_id,
                state_mgm: req.state_motion_generator_mode(),
                answered: false,
            };
            s.stats.motions += 1;
            status(MoveStatus::MotionStarted.code(v))
        }
        Command::StopMove => {
            let mut s = lock(shared);
            if let Motion::Running { command_id, .. } = s.motion {
                s.motion = Motion::Idle;
                let end = services::status_response(
                    Command::Move.code(v).unwrap_or(1),
                    command_id,
                    MoveStatus::Preempted.code(v).unwrap_or(2),
                );
                if let Some(c) = &mut s.client {
                    let _ = c.writer.write_all(&end);
                }
            }
            status(StopMoveStatus::Success.code(v))
        }
        Command::AutomaticErrorRecovery => {
            let mut s = lock(shared);
            match s.motion {
                Motion::Running { .. } => {
                    status(RecoveryStatus::CommandNotPossibleRejected.code(v))
                }
                Motion::Reflex | Motion::Idle => {
                    if s.motion == Motion::Reflex {
                        s.stats.recoveries += 1;
                    }
                    s.motion = Motion::Idle;
                    s.errors = [false; ERRORS];
                    status(RecoveryStatus::Success.code(v))
                }
            }
        }
        Command::SetCollisionBehavior => match CollisionBehavior::decode(msg) {
            Ok(c) if collision_valid(&c) => {
                lock(shared).collision = c;
                setter_ok
            }
            _ => setter_invalid,
        },
        Command::SetLoad => match Load::decode(msg).ok().and_then(|l| robot.loaded(&l)) {
            Some(m) => {
                // Once per SetLoad, on the TCP thread: what the robot took,
                // for the operator and for libfranka's tests.
                wire::log_line!(
                    "franka-emulator: load {} kg, centre of mass {:?} m in the flange frame, inertia {:?} kg m^2",
                    m.0.mass,
                    m.0.com,
                    m.0.inertia
                );
                let mut s = lock(shared);
                s.load = m.0;
                // The clock thread takes it at its next tick (built here:
                // the tick allocates nothing).
                s.loaded_model = Some(Box::new((m.1, m.2)));
                setter_ok
            }
            None => setter_invalid,
        },
        Command::SetJointImpedance
        | Command::SetCartesianImpedance
        | Command::SetGuidingMode
        | Command::SetEeToK
        | Command::SetNeToEe
        | Command::SetFilters => setter_ok,
        Command::GetRobotModel => services::robot_model_response(h.command_id, &robot.urdf),
        // The native model library (protocol 5) is Franka's binary: none here.
        Command::LoadModelLibrary => status(Some(1)),
        Command::GetCartesianLimit | Command::Connect => status(Some(1)),
    }
}

fn collision_valid(c: &CollisionBehavior) -> bool {
    let pairs = [
        (
            &c.lower_torque_acceleration[..],
            &c.upper_torque_acceleration[..],
        ),
        (&c.lower_torque_nominal[..], &c.upper_torque_nominal[..]),
        (
            &c.lower_force_acceleration[..],
            &c.upper_force_acceleration[..],
        ),
        (&c.lower_force_nominal[..], &c.upper_force_nominal[..]),
    ];
    pairs.iter().all(|(lo, hi)| {
        lo.iter()
            .zip(hi.iter())
            .all(|(l, h)| l.is_finite() && h.is_finite() && *l >= 0.0 && l <= h)
    })
}
