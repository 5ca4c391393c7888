//! The Kortex emulator as a bridge to a running `sim-plant` process (the
//! real binary, realtime timing, its own robot namespace and iceoryx2
//! prefix): the `kortex` backend holds the plant's arm under gravity
//! compensation and zero current makes it sag (the physics are the
//! plant's); after the backend's shutdown a sim HAL takes the currents
//! port; while a sim HAL holds it, the emulator answers from the latest
//! readings and counts it, and takes the port once the sim HAL is gone;
//! a client gone silent past its connection inactivity timeout loses the
//! arm and the port.
//! Start-up refusals: no plant, a joint-count mismatch, `--q0` with
//! `--plant iceoryx2`.

use std::net::{IpAddr, Ipv4Addr};
use std::process::Command;
use std::time::{Duration, Instant};

use hal::sim::SimHal;
use hal::{Actuators, Checked, Hal};
use hal_kortex::{KortexConfig, KortexHal};
use kortex_emulator::{Emulator, EmulatorConfig, EmulatorError, EmulatorStats, PhysicsSource};
use model::math::JointVector;
use model::{Data, Model, gravity};
use test_support::{ChildGuard, TestNamespace, bin};
use wire::ipc::{IpcNode, Receiver};
use wire::service::{self, Buffer};
use wire::{ControlMode as LawMode, Readings, Sensors, Torques, Truth};

const LOOPBACK: IpAddr = IpAddr::V4(Ipv4Addr::LOCALHOST);
/// Generous: these tests must not depend on the machine's load.
const READ_TIMEOUT: Duration = Duration::from_secs(2);
const PLIANT: &str = env!("CARGO_BIN_EXE_pliant");

/// One realtime plant at a time, and nothing else beside it: the machine
/// may have two cores only.
fn serial() -> std::sync::RwLockWriteGuard<'static, ()> {
    test_support::exclusive()
}

/// The test's node in `ns`.
fn node(ns: &TestNamespace) -> IpcNode {
    ns.node("kortex-bridge-test")
}

/// The real `sim-plant` in realtime in `ns`, guarded (stopped on drop,
/// killed by the kernel if the test process dies).
struct PlantGuard(ChildGuard);

impl PlantGuard {
    fn spawn(ns: &TestNamespace) -> Self {
        let mut cmd = Command::new(bin("sim-plant"));
        cmd.args(ns.process_args())
            .args(["--timing", "realtime"])
            .env_remove("PLIANT_IOX2_PREFIX");
        Self(ChildGuard::start("sim-plant", cmd, None))
    }

    /// SIGTERM, up to 3 s grace, SIGKILL; reaped. Returns its stderr.
    fn stop(&mut self) -> String {
        self.0.stop();
        self.0.stderr_text()
    }
}

fn bridge(ns: &TestNamespace) -> EmulatorConfig {
    EmulatorConfig {
        physics: PhysicsSource::bridge(ns.namespace(), ns.config.clone()),
        ..EmulatorConfig::gen3_loopback()
    }
}

fn kortex_config(emu: &Emulator) -> KortexConfig {
    KortexConfig {
        tcp_port: emu.tcp_addr().port(),
        udp_port: emu.udp_addr().port(),
        reply_timeout: Duration::from_millis(20),
        device_timeout: Duration::from_secs(2),
        ..KortexConfig::new(LOOPBACK)
    }
}

/// The backend on `emu`, behind the loop's checks as the `hal` binary runs it.
fn kortex(emu: &Emulator) -> Checked<KortexHal> {
    Checked::new(
        KortexHal::connect(kortex_config(emu), Actuators::gen3())
            .expect("the backend connects to the bridge"),
    )
}

/// The newest sample of `rx`, waiting up to 2 s.
fn newest<T: wire::WireSample>(rx: &Receiver<T>) -> T {
    rx.recv_timeout(READ_TIMEOUT)
        .unwrap()
        .expect("a sample within 2 s")
}

/// `cycles` periods of read → command, then the last reply; `tau(q_s)`
/// gives the joint torque.
fn run(hal: &mut Checked<KortexHal>, cycles: u64, mut tau: impl FnMut(&[f64], &mut [f64])) {
    let mut s = Sensors::new(7, hal.identity().backend).unwrap();
    let mut cmd = Torques::new(7, LawMode::Joint).unwrap();
    cmd.hal_instance_id = hal.identity().instance_id;
    for k in 0..cycles {
        assert!(
            hal.read_sensors(READ_TIMEOUT, &mut s).unwrap(),
            "no measurement at cycle {k}"
        );
        tau(s.q_s(), cmd.tau_c_mut());
        cmd.sensor_seq = k + 1;
        hal.write_command(&cmd, 0).unwrap();
    }
    // The reply to the last command (the emulator has counted it then).
    assert!(hal.read_sensors(READ_TIMEOUT, &mut s).unwrap());
}

fn max_dev(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Polls the emulator's stats until `ok` holds, for up to 2 s.
fn stats_until(emu: &Emulator, ok: impl Fn(&EmulatorStats) -> bool) -> EmulatorStats {
    let end = Instant::now() + READ_TIMEOUT;
    loop {
        let s = emu.stats();
        if ok(&s) || Instant::now() > end {
            return s;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn backend_holds_and_sags_the_running_plants_arm() {
    let _serial = serial();
    let ns = TestNamespace::new("hold");
    let mut plant = PlantGuard::spawn(&ns);
    let emu = Emulator::start(bridge(&ns)).expect("the bridge finds the plant");
    assert_eq!(emu.n_joints(), 7, "joint count from the plant's readings");
    let node = node(&ns);
    let truth =
        Receiver::<Truth>::create(&node, &service::truth(&ns.namespace()), Buffer::Latest).unwrap();
    let readings =
        Receiver::<Readings>::create(&node, &service::readings(&ns.namespace()), Buffer::Latest)
            .unwrap();

    let mut hal = kortex(&emu);
    let t0 = newest(&truth);
    let q0 = t0.q().to_vec();
    let before = emu.stats();
    assert!(before.plant_readings_seq > 0, "{before:?}");

    // Gravity compensation at the measured (motor-side) position.
    let model = Model::gen3();
    let mut data = Data::new(&model);
    let mut q = JointVector::zeros(7);
    let mut worst = 0.0_f64;
    let mut held = |q_s: &[f64], tau: &mut [f64]| {
        q.as_mut_slice().copy_from_slice(q_s);
        tau.copy_from_slice(gravity(&model, &mut data, &q).as_slice());
        if let Ok(Some(t)) = truth.take_latest() {
            worst = worst.max(max_dev(t.q(), &q0));
        }
    };
    run(&mut hal, 1000, &mut held);
    let after = emu.stats();
    let t1 = newest(&truth);
    let r1 = newest(&readings);
    worst = worst.max(max_dev(t1.q(), &q0));
    assert!(worst < 1e-3, "held within 1e-3 rad of the start: {worst}");
    assert!(
        !r1.has(Readings::BRAKES_ENGAGED),
        "the plant's brakes are released: held by the currents"
    );
    let refreshes = after.refreshes - before.refreshes;
    let late = after.plant_late - before.plant_late;
    assert!(refreshes >= 1000, "{after:?}");
    assert!(after.plant_currents_sent >= 1000, "{after:?}");
    assert_eq!(after.plant_port_busy, 0, "{after:?}");
    // Every refresh answered on time saw a newer plant readings seq.
    let seen = after.plant_readings_seq - before.plant_readings_seq;
    assert!(
        seen + late >= refreshes,
        "seq +{seen}, {refreshes} refreshes, {late} late"
    );
    // Truth and readings of a period share the seq (slack: the samples
    // were taken a few periods apart).
    assert!(
        t1.seq + 5 >= t0.seq + seen,
        "truth seq {} → {}",
        t0.seq,
        t1.seq
    );

    // Zero current: the plant's arm sags under gravity.
    run(&mut hal, 300, |_, tau| tau.fill(0.0));
    let t2 = newest(&truth);
    let sag = max_dev(t2.q(), &q0);
    assert!(
        sag > 0.01,
        "the arm sags without gravity compensation: {sag}"
    );
    assert!(!emu.stats().faulted);

    hal.backend_mut().shutdown().unwrap();
    let released = stats_until(&emu, |s| !s.plant_port_held);
    assert!(!released.plant_port_held, "{released:?}");
    drop(hal);
    emu.stop();
    drop((truth, readings, node));
    let err = plant.stop();
    let commanded: u64 = err
        .split(" commanded")
        .next()
        .and_then(|s| s.rsplit('(').next())
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or_else(|| panic!("sim-plant summary: {err}"));
    assert!(commanded >= 100, "the plant stepped on our currents: {err}");
}

#[test]
fn sim_hal_takes_the_port_after_the_backend_shuts_down() {
    let _serial = serial();
    let ns = TestNamespace::new("swap");
    let _plant = PlantGuard::spawn(&ns);
    let emu = Emulator::start(bridge(&ns)).expect("the bridge finds the plant");
    let node = node(&ns);
    let robot = ns.namespace();
    let mut hal = kortex(&emu);
    run(&mut hal, 50, |_, tau| tau.fill(0.0));
    let st = emu.stats();
    assert!(
        st.plant_port_held,
        "active: the bridge holds the port: {st:?}"
    );
    // Another HAL cannot take it meanwhile.
    let taken = SimHal::new(&node, &robot, Actuators::gen3());
    assert!(
        matches!(
            taken,
            Err(hal::sim::SimHalError::Port(
                wire::ipc::PortError::PublisherTaken { .. }
            ))
        ),
        "{taken:?}"
    );

    hal.backend_mut().shutdown().unwrap();
    let mut sim = SimHal::waiting_for_port(
        &node,
        &robot,
        Actuators::gen3(),
        hal::new_instance_id(),
        Duration::from_millis(100),
    )
    .expect("the bridge released the currents port within 100 ms");
    let st = emu.stats();
    assert!(!st.plant_port_held, "{st:?}");
    // The sim HAL drives the same arm now.
    let mut s = Sensors::new(7, sim.identity().backend).unwrap();
    assert!(sim.read_sensors(READ_TIMEOUT, &mut s).unwrap());
    sim.safe_state().unwrap();
    assert_eq!(
        sim.last_currents().hal_instance_id,
        sim.identity().instance_id
    );
}

#[test]
fn connection_timeout_releases_the_port_without_a_refresh() {
    let _serial = serial();
    let ns = TestNamespace::new("watchdog");
    let _plant = PlantGuard::spawn(&ns);
    let emu = Emulator::start(bridge(&ns)).expect("the bridge finds the plant");
    let node = node(&ns);
    let robot = ns.namespace();
    let mut cfg = kortex_config(&emu);
    cfg.session.connection_inactivity_timeout_ms = 100;
    let mut hal = Checked::new(KortexHal::connect(cfg, Actuators::gen3()).unwrap());
    run(&mut hal, 50, |_, tau| tau.fill(0.0));
    assert!(emu.stats().plant_port_held);
    // The client hangs: its sockets stay open, nothing more is sent (no
    // refresh, no keep-alive, no shutdown). Leaked on purpose.
    std::mem::forget(hal);
    let mut sim = SimHal::waiting_for_port(
        &node,
        &robot,
        Actuators::gen3(),
        hal::new_instance_id(),
        Duration::from_secs(10), // hang guard
    )
    .expect("the watchdog released the currents port");
    let st = emu.stats();
    assert_eq!(st.connection_timeouts, 1, "{st:?}");
    assert!(!st.plant_port_held, "{st:?}");
    assert_eq!(
        st.servoing_mode,
        Some(hal_kortex::messages::ServoingMode::SingleLevel)
    );
    let mut s = Sensors::new(7, sim.identity().backend).unwrap();
    assert!(sim.read_sensors(READ_TIMEOUT, &mut s).unwrap());
    sim.safe_state().unwrap();
}

#[test]
fn busy_port_is_counted_and_taken_once_free() {
    let _serial = serial();
    let ns = TestNamespace::new("busy");
    let _plant = PlantGuard::spawn(&ns);
    let node = node(&ns);
    let robot = ns.namespace();
    // Bridge start-up refuses torque constants for another joint count.
    let mut six = bridge(&ns);
    six.params.joint.pop();
    match Emulator::start(six) {
        Err(EmulatorError::JointCount {
            params: 6,
            readings: 7,
            ..
        }) => {}
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("6 torque constants for a 7-joint plant accepted"),
    }

    let sim = SimHal::new(&node, &robot, Actuators::gen3()).expect("the sim HAL takes the port");
    let emu = Emulator::start(bridge(&ns)).expect("the bridge finds the plant");
    let mut hal = kortex(&emu);
    run(&mut hal, 50, |_, tau| tau.fill(0.0));
    let st = emu.stats();
    assert!(st.plant_port_busy >= 50, "{st:?}");
    assert!(!st.plant_port_held, "{st:?}");
    assert_eq!(st.plant_currents_sent, 0, "{st:?}");
    assert_eq!(st.active_periods, 0, "{st:?}");
    assert!(
        st.plant_readings_seq > 0,
        "answers from the latest readings"
    );

    drop(sim);
    // The next refresh takes the port.
    run(&mut hal, 5, |_, tau| tau.fill(0.0));
    let st = emu.stats();
    assert!(st.plant_port_held, "{st:?}");
    assert!(st.plant_currents_sent >= 4, "{st:?}");
    assert!(st.active_periods >= 4, "{st:?}");
    hal.backend_mut().shutdown().unwrap();
}

#[test]
fn no_plant_is_an_error_naming_robot_and_service() {
    let ns = TestNamespace::new("none");
    let mut cfg = bridge(&ns);
    if let PhysicsSource::PlantBridge(b) = &mut cfg.physics {
        b.startup_timeout = Duration::from_millis(100);
    }
    let err = match Emulator::start(cfg) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("started without a plant"),
    };
    assert!(
        err.contains(&format!(
            "no sim-plant publishes readings for robot '{}'",
            ns.ns
        )) && err.contains(&format!("pliant/{}/plant/readings", ns.ns)),
        "{err}"
    );
}

#[test]
fn cli_refuses_q0_with_the_plant_bridge() {
    let out = Command::new(PLIANT)
        .args([
            "kortex-emulator",
            "--plant",
            "iceoryx2",
            "--q0",
            "0,0,0,0,0,0,0",
        ])
        .args(["--tcp-port", "0", "--udp-port", "0"])
        .env_remove("PLIANT_IOX2_PREFIX")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("--q0") && err.contains("--plant iceoryx2"),
        "{err}"
    );
}
