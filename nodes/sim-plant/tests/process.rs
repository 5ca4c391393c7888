//! The real `sim-plant` binary over iceoryx2: the test process plays the HAL
//! (publishes Currents, reads Readings and Truth) and a tool (Wrench).
//!
//! Each test gives the child its own robot name and iceoryx2 prefix, so
//! tests run in parallel and never see another run's services. Waits have a
//! watchdog (a panic after a generous time), never a timing assertion.

use core::time::Duration;
use std::process::{Command, ExitStatus};
use std::time::Instant;

use test_support::{ChildGuard, TestNamespace};
use wire::iceoryx2::config::Config;
use wire::ipc::{self, IpcNode, Receiver, Sender};
use wire::service::{self, Buffer, Namespace};
use wire::{Contact, Currents, Readings, Truth, WireSample, Wrench};

/// Longest any single wait may take before the test is declared hung.
const WATCHDOG: Duration = Duration::from_secs(20);

/// The Gen3 start pose the binary uses by default, rad.
// 3.14 as written in the loop protocol, not π: the pose is a set of numbers.
#[allow(clippy::approx_constant)]
const Q0: [f64; 7] = [0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57];

/// The child process; stopped and reaped if the test fails first.
struct Plant(ChildGuard);

impl Plant {
    fn start(ns: &TestNamespace, robot: &str, extra: &[&str]) -> Self {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_sim-plant"));
        cmd.args(["--ns", robot, "--iceoryx2-prefix", &ns.prefix])
            .args(extra)
            .env_remove("PLIANT_IOX2_PREFIX");
        Self(ChildGuard::start("sim-plant", cmd, None))
    }

    /// Waits (watchdog) for the exit; returns status and stderr.
    fn wait(&mut self) -> (ExitStatus, String) {
        self.0.wait_exit(WATCHDOG)
    }

    /// SIGTERM, then wait (watchdog) for the exit; returns status and stderr.
    fn terminate(mut self) -> (ExitStatus, String) {
        assert!(self.0.signal(libc::SIGTERM), "kill(SIGTERM)");
        self.wait()
    }
}

/// The next sample satisfying `pred`, in arrival order (watchdog).
fn next<T: WireSample>(rx: &Receiver<T>, mut pred: impl FnMut(&T) -> bool) -> T {
    let start = Instant::now();
    loop {
        rx.drain_events().unwrap();
        while let Some(s) = rx.take_next().unwrap() {
            if pred(&s) {
                return s;
            }
        }
        assert!(
            start.elapsed() < WATCHDOG,
            "no matching sample on {}",
            rx.service_name()
        );
        rx.wait_event(Duration::from_millis(50)).unwrap();
    }
}

/// The test's side of the services.
struct Peer {
    readings: Receiver<Readings>,
    truth: Receiver<Truth>,
    contacts: Receiver<Contact>,
    currents: Sender<Currents>,
    wrench: Sender<Wrench>,
    // Dropped last: ports before their node.
    _node: IpcNode,
}

impl Peer {
    fn open(cfg: &Config, robot: &str) -> Self {
        let robot = Namespace::new(robot).unwrap();
        let node = ipc::open_node("test", cfg).unwrap();
        Self {
            readings: Receiver::create(&node, &service::readings(&robot), Buffer::All).unwrap(),
            truth: Receiver::create(&node, &service::truth(&robot), Buffer::All).unwrap(),
            contacts: Receiver::create(&node, &service::contacts(&robot), Buffer::All).unwrap(),
            currents: Sender::create(&node, &service::currents(&robot)).unwrap(),
            wrench: Sender::create(&node, &service::wrench(&robot)).unwrap(),
            _node: node,
        }
    }
}

/// Currents answering readings `readings_seq`: zero current, brakes released.
fn command(seq: u64, readings_seq: u64) -> Currents {
    let mut c = Currents::new(7).unwrap();
    c.seq = seq;
    c.readings_seq = readings_seq;
    c.hal_instance_id = 42;
    c
}

#[test]
fn lockstep_steps_once_per_matching_command_and_stops_cleanly() {
    let ns = TestNamespace::new("ls");
    let robot = ns.ns.clone();
    let log = tempfile::NamedTempFile::new().unwrap();
    let log_path = log.path().to_str().unwrap().to_owned();
    let plant = Plant::start(&ns, &robot, &["--log", &log_path, "--log-cycles", "100"]);
    let peer = Peer::open(&ns.config, &robot);

    // The start state arrives (re-published while idle, so joining late is
    // fine): seq 1, braked, at rest at q0 with the springs carrying gravity.
    let r = next(&peer.readings, |_| true);
    assert_eq!(r.seq, 1);
    assert!(r.has(Readings::BRAKES_ENGAGED));
    assert_eq!(r.brake_mask, 0x7f);
    assert_eq!((r.currents_seq, r.device_time_ns), (0, 0));
    let t = next(&peer.truth, |_| true);
    assert_eq!(t.seq, 1);
    assert_eq!(t.q(), &Q0);
    assert!(
        t.tau_j()[1].abs() > 1.0,
        "spring carries gravity: {:?}",
        t.tau_j()
    );
    assert!(t.tau_ext().iter().all(|&v| v == 0.0));

    // One new readings seq per matching command, answering it.
    let mut latest = 1;
    let mut cmd_seq = 0;
    for _ in 0..5 {
        cmd_seq += 1;
        peer.currents.send(&command(cmd_seq, latest)).unwrap();
        let r = next(&peer.readings, |r| r.seq != latest);
        assert_eq!(r.seq, latest + 1, "exactly one step per command");
        assert_eq!(r.currents_seq, cmd_seq);
        assert!(!r.has(Readings::BRAKES_ENGAGED), "brake=false releases");
        assert_eq!(r.device_time_ns, (r.seq - 1) * 1_000_000);
        latest = r.seq;
    }

    // A stale command (answering older readings) is ignored: the next new
    // readings answer the matching command sent after it.
    cmd_seq += 1;
    peer.currents.send(&command(cmd_seq, latest - 1)).unwrap();
    cmd_seq += 1;
    peer.currents.send(&command(cmd_seq, latest)).unwrap();
    let r = next(&peer.readings, |r| r.seq != latest);
    assert_eq!((r.seq, r.currents_seq), (latest + 1, cmd_seq));
    latest = r.seq;
    let before = next(&peer.truth, |t| t.seq == latest);
    assert!(before.tau_ext().iter().all(|&v| v == 0.0));

    // A wrench sent before a command acts in that command's step.
    let mut w = Wrench::new("end_effector_link", [0.0, 0.0, -50.0], [0.0; 3], 50_000_000).unwrap();
    w.seq = 1;
    peer.wrench.send(&w).unwrap();
    cmd_seq += 1;
    peer.currents.send(&command(cmd_seq, latest)).unwrap();
    let after = next(&peer.truth, |t| t.seq == latest + 1);
    let norm = after.tau_ext().iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!(norm > 1.0, "J^T F of a 50 N push: {:?}", after.tau_ext());
    latest += 1;
    let steps = latest - 1;

    let (status, stderr) = plant.terminate();
    assert_eq!(status.code(), Some(0), "stderr:\n{stderr}");
    assert!(stderr.contains("timing lockstep"), "{stderr}");
    assert!(
        stderr.contains(&format!("after {steps} steps ({steps} commanded"))
            && stderr.contains("1 stale")
            && stderr.contains("1 wrenches (0 refused)"),
        "summary:\n{stderr}"
    );

    // The log: a header and the start state plus one row per step.
    let csv = std::fs::read_to_string(&log_path).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("t,q_1,") && header.ends_with(",tau_j_7"));
    assert_eq!(header.split(',').count(), 1 + 5 * 7);
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len() as u64, 1 + steps);
    assert!(rows[0].starts_with("0,0,0.26,3.14,-2.27,"), "{}", rows[0]);

    drop(peer);
    ns.assert_clean();
}

#[test]
fn realtime_runs_braked_without_commands_and_refuses_a_second_plant() {
    let ns = TestNamespace::new("rt");
    let robot = ns.ns.clone();
    let plant = Plant::start(&ns, &robot, &["--timing", "realtime"]);
    let peer = Peer::open(&ns.config, &robot);

    // Physics runs on its own, one period per missing command, braked and
    // holding still.
    let first = next(&peer.readings, |_| true);
    let mut last = first.seq;
    while last < first.seq + 30 {
        let r = next(&peer.readings, |r| r.seq != last);
        assert!(r.seq > last);
        assert!(r.has(Readings::BRAKES_ENGAGED));
        last = r.seq;
    }
    let t = next(&peer.truth, |t| t.seq >= last);
    for (q, q0) in t.q().iter().zip(Q0) {
        assert!((q - q0).abs() < 1e-4, "braked arm moved: {:?}", t.q());
    }

    // A second plant for the same robot cannot publish readings.
    let mut second = Plant::start(&ns, &robot, &["--timing", "realtime"]);
    let (status, err) = second.wait();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("another sim-plant"), "{err}");

    let (status, stderr) = plant.terminate();
    assert_eq!(status.code(), Some(0), "stderr:\n{stderr}");
    assert!(stderr.contains("0 commanded"), "{stderr}");
    drop(peer);
    ns.assert_clean();
}

#[test]
fn bad_start_options_exit_1_naming_the_field() {
    let ns = TestNamespace::new("bad");
    for (args, needle) in [
        (vec!["--q0", "0,0"], "--q0 has 2 entries"),
        (vec!["--q0", "0,2.9,0,0,0,0,0"], "--q0[1]"),
        (
            vec!["--log", "/tmp/x.csv", "--log-cycles", "0"],
            "--log-cycles",
        ),
        (vec!["--config", "/nonexistent/plant.toml"], "--config"),
    ] {
        let mut p = Plant::start(&ns, "sp-bad", &args);
        let (status, err) = p.wait();
        assert_eq!(status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

/// Figure, not a check: lockstep round trip (command → step → readings)
/// with the test process as the HAL. `cargo test -p sim-plant-node process
/// -- --ignored --nocapture lockstep_round_trip`
#[test]
#[ignore]
fn lockstep_round_trip_figure() {
    let ns = TestNamespace::new("rate");
    let robot = ns.ns.clone();
    let plant = Plant::start(&ns, &robot, &[]);
    let peer = Peer::open(&ns.config, &robot);
    let mut latest = next(&peer.readings, |_| true).seq;
    let steps = 5000;
    let start = Instant::now();
    for k in 1..=steps {
        peer.currents.send(&command(k, latest)).unwrap();
        latest = next(&peer.readings, |r| r.seq != latest).seq;
    }
    let per_step = start.elapsed() / steps as u32;
    println!("lockstep round trip incl. one plant step: {per_step:?} per period ({steps} periods)");
    let (status, _) = plant.terminate();
    assert_eq!(status.code(), Some(0));
    drop(peer);
    ns.assert_clean();
}

/// A table in the plant's own file (`[scene]`, merged over the package's
/// plant) under the wrist, 2 mm into the bracelet's lowest sphere at the
/// start pose: every
/// step publishes its contacts, each naming the link and the obstacle,
/// with the step's seq and device time.
#[test]
fn a_scene_in_the_plants_file_publishes_each_steps_contacts() {
    let ns = TestNamespace::new("ct");
    let robot = ns.ns.clone();
    let model = model::Model::gen3();
    let params = sim_plant::PlantParams::gen3();
    let mut data = model::Data::new(&model);
    model::forward_kinematics(
        &model,
        &mut data,
        &nalgebra::DVector::from_column_slice(&Q0),
    );
    let bracelet = model::frame_placement(&model, &data, model.frame_id("bracelet_link").unwrap());
    let low = params
        .contact_sphere
        .iter()
        .filter(|s| s.link == "bracelet_link")
        .map(|s| (bracelet * nalgebra::Point3::from(s.center)).z - s.radius)
        .fold(f64::INFINITY, f64::min);
    let (x, y) = (bracelet.translation.x, bracelet.translation.y);
    let file = tempfile::NamedTempFile::new().unwrap();
    std::fs::write(
        file.path(),
        format!(
            "[[scene.obstacle]]\nname = \"table\"\nshape = \"box\"\nposition = [{x}, {y}, {}]\nhalf_extents = [0.1, 0.1, 0.05]\n",
            low + 0.002 - 0.05
        ),
    )
    .unwrap();
    let plant = Plant::start(&ns, &robot, &["--config", file.path().to_str().unwrap()]);
    let peer = Peer::open(&ns.config, &robot);
    let mut latest = next(&peer.readings, |_| true).seq;
    for k in 1..=20 {
        peer.currents.send(&command(k, latest)).unwrap();
        latest = next(&peer.readings, |r| r.seq != latest).seq;
    }
    let c = next(&peer.contacts, |c| c.seq == latest);
    assert!(c.count >= 1 && c.index < c.count, "{c:?}");
    assert_eq!(c.link(), "bracelet_link");
    assert_eq!(c.obstacle(), "table");
    assert_eq!(c.obstacle, 0);
    assert_eq!(c.device_time_ns, (latest - 1) * 1_000_000);
    assert!(c.depth > 0.0 && c.depth < 0.01, "{c:?}");
    assert!((c.normal[2] - 1.0).abs() < 1e-12, "{c:?}");
    assert!(c.force[2] > 0.0, "the table pushes up: {c:?}");
    assert!((c.point[2] - (low + 0.002)).abs() < 0.01, "{c:?}");
    let (status, stderr) = plant.terminate();
    assert_eq!(status.code(), Some(0), "stderr:\n{stderr}");
    drop(peer);
    ns.assert_clean();
}
