//! The emulated Franka Hand: the hand's own protocol (version 3) on TCP
//! [`hal_franka::GRIPPER_PORT`] (or any port), its state over UDP to every
//! connected client at 100 Hz. Several clients at once (a `stop` from one
//! stops another's `move`); each command is answered when the fingers have
//! done it, or at once when it is refused.
//!
//! The fingers: one opening `width` between 0 and [`MAX_WIDTH`], moved at
//! the commanded speed (≤ [`MAX_SPEED`]) in 10 ms steps. `Homing` closes
//! and opens fully. `Grasp` closes until the fingers touch: the object, if
//! one is there (`--object-width`), else each other; it succeeds when they
//! stop within the width's tolerances, and the hand then reports the
//! object held. A new command or `Stop` aborts the running one.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use hal_franka::protocol::gripper::{
    self, Grasp, GripperCommand, GripperHeader, GripperState, GripperStatus, HEADER_LEN, STATE_LEN,
};

pub use hal_franka::protocol::gripper::{MAX_FORCE, MAX_SPEED, MAX_WIDTH};
/// The speed of homing, m/s.
const HOMING_SPEED: f64 = 0.1;
/// The hand's step and state period.
const STEP: Duration = Duration::from_millis(10);

/// What the running command does.
#[derive(Debug, Clone, Copy)]
enum Goal {
    /// Homing: closing first, then opening.
    Homing { opening: bool },
    /// A move to a width.
    Move { width: f64 },
    /// A grasp.
    Grasp(Grasp),
}

struct Job {
    goal: Goal,
    speed: f64,
    command: GripperCommand,
    command_id: u32,
    /// Where its answer goes.
    reply: TcpStream,
}

/// What the hand's threads share.
struct Hand {
    width: f64,
    max_width: f64,
    is_grasped: bool,
    object_width: Option<f64>,
    job: Option<Job>,
    /// Where states go: each connected client's UDP address.
    clients: Vec<SocketAddr>,
    message_id: u32,
}

fn lock(h: &Mutex<Hand>) -> MutexGuard<'_, Hand> {
    h.lock().unwrap_or_else(|e| e.into_inner())
}

/// A running emulated hand; stops when dropped.
pub struct HandServer {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl HandServer {
    /// Binds `addr` (port 0: any) and starts the hand, open, with an
    /// object of `object_width` m between the fingers if given.
    pub fn start(addr: SocketAddr, object_width: Option<f64>) -> std::io::Result<Self> {
        let listener = TcpListener::bind(addr)?;
        let addr = listener.local_addr()?;
        let udp = UdpSocket::bind(SocketAddr::new(addr.ip(), 0))?;
        let hand = Arc::new(Mutex::new(Hand {
            width: MAX_WIDTH,
            max_width: MAX_WIDTH,
            is_grasped: false,
            object_width,
            job: None,
            clients: Vec::new(),
            message_id: 0,
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let fingers = {
            let (hand, stop) = (Arc::clone(&hand), Arc::clone(&stop));
            std::thread::Builder::new()
                .name("franka-emulator-hand".into())
                .spawn(move || run_fingers(&hand, &udp, &stop))?
        };
        let tcp = {
            let (hand, stop) = (Arc::clone(&hand), Arc::clone(&stop));
            std::thread::Builder::new()
                .name("franka-emulator-hand-tcp".into())
                .spawn(move || accept(listener, &hand, &stop))?
        };
        Ok(Self {
            addr,
            stop,
            threads: vec![fingers, tcp],
        })
    }

    /// The bound TCP address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }
}

impl Drop for HandServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

fn accept(listener: TcpListener, hand: &Arc<Mutex<Hand>>, stop: &Arc<AtomicBool>) {
    let _ = listener.set_nonblocking(true);
    while !stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, peer)) => {
                let (hand, stop) = (Arc::clone(hand), Arc::clone(stop));
                let _ = std::thread::Builder::new()
                    .name("franka-emulator-hand-client".into())
                    .spawn(move || serve(stream, peer, &hand, &stop));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
}

/// Reads one whole message; `None` when the client left or on `stop`.
fn read_message(s: &mut TcpStream, stop: &AtomicBool) -> Option<(GripperHeader, Vec<u8>)> {
    let mut head = [0u8; HEADER_LEN];
    read_exact(s, &mut head, stop)?;
    let h = GripperHeader::read(&head).ok()?;
    let mut msg = vec![0u8; (h.size as usize).min(1 << 16)];
    msg[..HEADER_LEN].copy_from_slice(&head);
    read_exact(s, &mut msg[HEADER_LEN..], stop)?;
    Some((h, msg))
}

fn read_exact(s: &mut TcpStream, out: &mut [u8], stop: &AtomicBool) -> Option<()> {
    let _ = s.set_read_timeout(Some(Duration::from_millis(50)));
    let mut at = 0;
    while at < out.len() {
        if stop.load(Ordering::Relaxed) {
            return None;
        }
        match s.read(&mut out[at..]) {
            Ok(0) => return None,
            Ok(n) => at += n,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => return None,
        }
    }
    Some(())
}

fn serve(mut stream: TcpStream, peer: SocketAddr, hand: &Mutex<Hand>, stop: &AtomicBool) {
    let Some((h, msg)) = read_message(&mut stream, stop) else {
        return;
    };
    let Ok((version, udp_port)) = gripper::decode_connect(&msg) else {
        return;
    };
    if h.command != GripperCommand::Connect.code() {
        return;
    }
    let ok = version == gripper::VERSION;
    let _ = stream.write_all(&gripper::connect_response(h.command_id, u16::from(!ok)));
    if !ok {
        wire::log_line!(
            "franka-emulator: hand: refused a client of protocol {version} from {peer}: this hand speaks {}",
            gripper::VERSION
        );
        return;
    }
    let udp = SocketAddr::new(peer.ip(), udp_port);
    lock(hand).clients.push(udp);
    while let Some((h, msg)) = read_message(&mut stream, stop) {
        if let Some(answer) = command(hand, &stream, h, &msg)
            && stream.write_all(&answer).is_err()
        {
            break;
        }
    }
    let mut hd = lock(hand);
    if let Some(i) = hd.clients.iter().position(|c| *c == udp) {
        hd.clients.remove(i);
    }
}

/// Starts or refuses one command; the answer to send now, if any (a
/// started motion is answered when it ends).
fn command(
    hand: &Mutex<Hand>,
    stream: &TcpStream,
    h: GripperHeader,
    msg: &[u8],
) -> Option<Vec<u8>> {
    let Ok(c) = GripperCommand::from_code(h.command) else {
        return None;
    };
    let refuse = |why: String| {
        wire::log_line!("franka-emulator: hand: {why}");
        Some(gripper::response(c, h.command_id, GripperStatus::Fail))
    };
    let (goal, speed) = match c {
        GripperCommand::Connect => return None,
        GripperCommand::Stop => {
            abort(&mut lock(hand));
            return Some(gripper::response(c, h.command_id, GripperStatus::Success));
        }
        GripperCommand::Homing => (Goal::Homing { opening: false }, HOMING_SPEED),
        GripperCommand::Move => {
            let Ok((width, speed)) = gripper::decode_move(msg) else {
                return refuse("a malformed Move".into());
            };
            if let Some(why) = check_width_speed(width, speed) {
                return refuse(format!("Move refused: {why}"));
            }
            (Goal::Move { width }, speed)
        }
        GripperCommand::Grasp => {
            let Ok(g) = Grasp::decode(msg) else {
                return refuse("a malformed Grasp".into());
            };
            if let Some(why) = check_width_speed(g.width, g.speed) {
                return refuse(format!("Grasp refused: {why}"));
            }
            if !(g.force > 0.0 && g.force <= MAX_FORCE) {
                return refuse(format!(
                    "Grasp refused: force {} N: accepted 0 < force <= {MAX_FORCE} N",
                    g.force
                ));
            }
            if !(g.epsilon_inner >= 0.0 && g.epsilon_outer >= 0.0) {
                return refuse(format!(
                    "Grasp refused: epsilon inner {} m, outer {} m: accepted >= 0",
                    g.epsilon_inner, g.epsilon_outer
                ));
            }
            (Goal::Grasp(g), g.speed)
        }
    };
    let Ok(reply) = stream.try_clone() else {
        return None;
    };
    let mut hd = lock(hand);
    abort(&mut hd);
    hd.is_grasped = false;
    hd.job = Some(Job {
        goal,
        speed,
        command: c,
        command_id: h.command_id,
        reply,
    });
    None
}

fn check_width_speed(width: f64, speed: f64) -> Option<String> {
    if !(0.0..=MAX_WIDTH).contains(&width) {
        return Some(format!("width {width} m: accepted 0 ..= {MAX_WIDTH} m"));
    }
    if !(speed > 0.0 && speed <= MAX_SPEED) {
        return Some(format!(
            "speed {speed} m/s: accepted 0 < speed <= {MAX_SPEED} m/s"
        ));
    }
    None
}

/// Ends the running command as aborted.
fn abort(hd: &mut Hand) {
    if let Some(mut j) = hd.job.take() {
        let _ = j.reply.write_all(&gripper::response(
            j.command,
            j.command_id,
            GripperStatus::Aborted,
        ));
    }
}

/// The fingers' 100 Hz clock: step the running command, send the state.
fn run_fingers(hand: &Mutex<Hand>, udp: &UdpSocket, stop: &AtomicBool) {
    let start = Instant::now();
    let mut k: u32 = 0;
    let mut out = [0u8; STATE_LEN];
    while !stop.load(Ordering::Relaxed) {
        k += 1;
        let deadline = start + STEP * k;
        if let Some(wait) = deadline.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let mut hd = lock(hand);
        step(&mut hd);
        hd.message_id = hd.message_id.wrapping_add(STEP.as_millis() as u32);
        GripperState {
            message_id: hd.message_id,
            width: hd.width,
            max_width: hd.max_width,
            is_grasped: hd.is_grasped,
            temperature: 30,
        }
        .encode(&mut out);
        for c in &hd.clients {
            let _ = udp.send_to(&out, c);
        }
    }
}

/// One step of the running command; its answer when it ends.
fn step(hd: &mut Hand) {
    let Some(job) = &mut hd.job else {
        return;
    };
    let dw = job.speed * STEP.as_secs_f64();
    let target = match job.goal {
        Goal::Homing { opening: false } => 0.0,
        Goal::Homing { opening: true } => hd.max_width,
        Goal::Move { width } => width,
        Goal::Grasp(g) => g.width,
    };
    // A grasp closes until the fingers touch: the object between them,
    // or each other.
    let stop_at = match (job.goal, hd.object_width) {
        (Goal::Grasp(_), Some(o)) if target < hd.width && o <= hd.width => o,
        (Goal::Grasp(_), _) if target < hd.width => 0.0,
        _ => target,
    };
    let w = hd.width;
    let next = if stop_at > w {
        (w + dw).min(stop_at)
    } else {
        (w - dw).max(stop_at)
    };
    hd.width = next;
    if next != stop_at {
        return;
    }
    let status = match &mut job.goal {
        Goal::Homing { opening } if !*opening => {
            *opening = true;
            return;
        }
        Goal::Homing { .. } | Goal::Move { .. } => GripperStatus::Success,
        Goal::Grasp(g) => {
            let on_object = hd.object_width.is_some_and(|o| (next - o).abs() <= 1e-12);
            let within = next >= g.width - g.epsilon_inner && next <= g.width + g.epsilon_outer;
            hd.is_grasped = on_object && within;
            if within {
                GripperStatus::Success
            } else {
                GripperStatus::Unsuccessful
            }
        }
    };
    if let Some(mut j) = hd.job.take() {
        let _ = j
            .reply
            .write_all(&gripper::response(j.command, j.command_id, status));
    }
}
