//! The real `hal` binary against this test process, which plays the plant
//! (publishes Readings, reads Currents) and the controller (reads Sensors,
//! publishes Torques) over the project's own services. Every test has its
//! own robot name and iceoryx2 prefix and checks that nothing is left.

use std::process::{Command, ExitStatus};
use std::time::{Duration, Instant};

use hal::Actuators;
use test_support::{ChildGuard, TestNamespace};
use wire::ipc::{IpcNode, Receiver, Sender};
use wire::monotonic_ns;
use wire::service::{self, Buffer};
use wire::{BackendKind, ControlMode, Currents, Readings, Sensors, Torques};

/// Upper bound for anything the test waits for; never reached when the
/// binary works (so no test asserts on wall-clock time).
const PATIENCE: Duration = Duration::from_secs(20);

/// The `hal` child process; stopped and reaped if the test fails.
struct HalProcess(ChildGuard);

impl HalProcess {
    fn spawn(env: &TestNamespace, args: &[&str]) -> Self {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_hal"));
        cmd.args(env.process_args())
            .args(args)
            .env_remove("PLIANT_IOX2_PREFIX");
        Self(ChildGuard::start("hal", cmd, None))
    }

    fn terminate(&self) {
        assert!(self.0.signal(libc::SIGTERM), "kill(hal, SIGTERM)");
    }

    fn is_running(&mut self) -> bool {
        self.0.is_running()
    }

    /// Waits for the exit; returns the status and everything it printed.
    fn wait(mut self) -> (ExitStatus, String) {
        self.0.wait_exit(PATIENCE)
    }
}

/// This test process as plant and controller.
struct Peer {
    readings_tx: Sender<Readings>,
    currents_rx: Receiver<Currents>,
    sensors_rx: Receiver<Sensors>,
    torques_tx: Sender<Torques>,
    _node: IpcNode,
}

impl Peer {
    fn new(env: &TestNamespace) -> Self {
        let node = env.node("peer");
        Self {
            readings_tx: Sender::create(&node, &service::readings(&env.namespace())).unwrap(),
            currents_rx: Receiver::create(&node, &service::currents(&env.namespace()), Buffer::All)
                .unwrap(),
            sensors_rx: Receiver::create(&node, &service::sensors(&env.namespace()), Buffer::All)
                .unwrap(),
            torques_tx: Sender::create(&node, &service::torques(&env.namespace())).unwrap(),
            _node: node,
        }
    }

    /// Publishes `r` every 10 ms (as sim-plant does) until the HAL forwards
    /// it; returns the first sensor sample.
    fn first_sensors(&self, r: &Readings) -> Sensors {
        let deadline = Instant::now() + PATIENCE;
        loop {
            self.readings_tx.send(r).unwrap();
            if let Some(s) = self
                .sensors_rx
                .recv_timeout(Duration::from_millis(10))
                .unwrap()
            {
                return s;
            }
            assert!(Instant::now() < deadline, "hal never published sensors");
        }
    }

    fn next_sensors(&self) -> Sensors {
        next(&self.sensors_rx)
    }

    /// The next sensor sample newer than seq `after`: while it waits for its
    /// first answer, the HAL re-publishes its sample on every idle wait
    /// slice (10 ms), so a test thread that was off the CPU for that long
    /// finds a repeat of `after` queued first.
    fn sensors_after(&self, after: u64) -> Sensors {
        loop {
            let s = next(&self.sensors_rx);
            if s.seq > after {
                return s;
            }
            assert_eq!(s.seq, after, "a sample older than {after}");
        }
    }

    fn next_currents(&self) -> Currents {
        next(&self.currents_rx)
    }

    fn answer(&self, s: &Sensors, tau: &[f64]) {
        let mut t = Torques::new(tau.len(), ControlMode::Joint).unwrap();
        t.seq = s.seq;
        t.stamp_ns = monotonic_ns();
        t.sensor_seq = s.seq;
        t.sensor_stamp_ns = s.stamp_ns;
        t.hal_instance_id = s.hal_instance_id;
        t.tau_c_mut().copy_from_slice(tau);
        self.torques_tx.send(&t).unwrap();
    }
}

/// The oldest queued sample, waiting for it.
fn next<T: wire::WireSample>(rx: &Receiver<T>) -> T {
    let deadline = Instant::now() + PATIENCE;
    loop {
        rx.drain_events().unwrap();
        if let Some(s) = rx.take_next().unwrap() {
            return s;
        }
        assert!(
            Instant::now() < deadline,
            "nothing on {}",
            rx.service_name()
        );
        rx.wait_event(Duration::from_millis(10)).unwrap();
    }
}

fn readings(seq: u64) -> Readings {
    let mut r = Readings::new(7).unwrap();
    r.seq = seq;
    r.stamp_ns = monotonic_ns();
    r.device_time_ns = seq * 1_000_000;
    r.position_mut()
        .copy_from_slice(&[0.0, 0.26, 3.0, -2.27, 0.0, 0.96, 1.5]);
    r.position_mut()[0] = seq as f64 * 1e-3;
    r.torque_mut()[1] = -12.5;
    r
}

/// Expected currents of a torque command on the Gen3: tau / k_t.
fn currents_of(tau: &[f64]) -> Vec<f64> {
    let act = Actuators::gen3();
    let mut out = vec![0.0; tau.len()];
    hal::torque_to_current(&act, tau, &mut out).unwrap();
    out
}

const TAU_A: [f64; 7] = [11.0, -22.0, 0.0, 5.5, 7.6, 0.0, -3.8];
const TAU_B: [f64; 7] = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];

#[test]
fn lockstep_one_current_per_command_none_before_the_first_nan_rejected_cycles_stop() {
    let env = TestNamespace::new("hal_lockstep");
    let hal = HalProcess::spawn(&env, &["--cycles", "4", "--lockstep-timeout", "60000"]);
    {
        let peer = Peer::new(&env);
        let r1 = readings(1);
        let s1 = peer.first_sensors(&r1);
        assert_eq!(s1.seq, 1);
        assert_ne!(s1.hal_instance_id, 0);
        assert_eq!(s1.backend().unwrap(), BackendKind::Sim);
        assert_eq!(s1.q_s(), r1.position());
        assert_eq!(s1.tau_s()[1], -12.5);
        assert_eq!(s1.source_stamp_ns, r1.stamp_ns);
        assert_eq!(s1.period_ns, 1_000_000);
        assert_eq!(s1.last_command_arrival_ns, 0);

        // Unanswered, the HAL must not move the plant: the plant keeps
        // repeating its reading and the HAL keeps repeating sample 1.
        for _ in 0..10 {
            peer.readings_tx.send(&r1).unwrap();
            std::thread::sleep(Duration::from_millis(10));
        }
        assert_eq!(peer.currents_rx.take_next().unwrap(), None);
        while let Some(s) = peer.sensors_rx.take_next().unwrap() {
            assert_eq!((s.seq, s.hal_instance_id), (1, s1.hal_instance_id));
        }

        // A stale answer (another sample) is ignored; the right one is applied.
        let mut stale = s1;
        stale.seq = 7;
        peer.answer(&stale, &TAU_B);
        peer.answer(&s1, &TAU_A);
        let c1 = peer.next_currents();
        assert_eq!((c1.readings_seq, c1.flags), (1, 0));
        assert_eq!(c1.current(), currents_of(&TAU_A).as_slice());

        // Period 2: a NaN torque is rejected, the previous current held.
        peer.readings_tx.send(&readings(2)).unwrap();
        let s2 = peer.sensors_after(1);
        assert_eq!(s2.seq, 2);
        let mut nan = TAU_A;
        nan[3] = f64::NAN;
        peer.answer(&s2, &nan);
        let c2 = peer.next_currents();
        assert_eq!((c2.readings_seq, c2.flags), (2, Currents::HELD));
        assert_eq!(c2.current(), c1.current());

        // Period 3: the rejection is reported; a valid command drives again.
        peer.readings_tx.send(&readings(3)).unwrap();
        let s3 = peer.sensors_after(2);
        assert_eq!(s3.seq, 3);
        assert_eq!(s3.commands_rejected, 1);
        assert_eq!(s3.last_command_sensor_seq, 1);
        assert!(s3.last_command_arrival_ns >= s1.stamp_ns);
        peer.answer(&s3, &TAU_B);
        let c3 = peer.next_currents();
        assert_eq!((c3.readings_seq, c3.flags), (3, 0));
        assert_eq!(c3.current(), currents_of(&TAU_B).as_slice());

        // Period 4, the last of --cycles 4.
        peer.readings_tx.send(&readings(4)).unwrap();
        let s4 = peer.sensors_after(3);
        peer.answer(&s4, &TAU_A);
        assert_eq!(peer.next_currents().readings_seq, 4);

        let (status, stderr) = hal.wait();
        assert_eq!(status.code(), Some(0), "stderr: {stderr}");
        assert!(stderr.contains("cycles done"), "{stderr}");
        assert!(
            stderr.contains("4 cycles, 0 misses, 1 rejections, 0 safe-state entries"),
            "{stderr}"
        );
        // Exactly one current command per period, nothing after the stop.
        assert_eq!(peer.currents_rx.take_next().unwrap(), None);
    }
    env.assert_used_and_clean();
}

#[test]
fn lockstep_watchdog_brakes_after_n_periods_and_releases_on_commands_sigterm_stops() {
    let env = TestNamespace::new("hal_watchdog");
    let hal = HalProcess::spawn(&env, &["--watchdog", "3", "--lockstep-timeout", "150"]);
    {
        let peer = Peer::new(&env);
        let s1 = peer.first_sensors(&readings(1));
        peer.answer(&s1, &TAU_A);
        assert_eq!(peer.next_currents().flags, 0);

        // The controller falls silent: two periods hold, the third brakes.
        let mut flags = Vec::new();
        for k in 2..=4 {
            peer.readings_tx.send(&readings(k)).unwrap();
            let s = peer.sensors_after(k - 1);
            assert_eq!(s.seq, k);
            assert!(!s.has(Sensors::SAFE_STATE));
            let c = peer.next_currents();
            assert_eq!(c.readings_seq, k);
            flags.push(c.flags);
        }
        assert_eq!(flags, [Currents::HELD, Currents::HELD, Currents::BRAKE]);
        let braked = {
            let c = peer.currents_rx.take_next().unwrap();
            assert_eq!(c, None, "one current command per period");
            peer.readings_tx.send(&readings(5)).unwrap();
            peer.next_sensors()
        };
        assert!(braked.has(Sensors::SAFE_STATE));
        // The sample counts held periods; the braked one is not a hold.
        assert_eq!(braked.deadline_misses, 2);

        // Commands return: the brake is released at once.
        peer.answer(&braked, &TAU_B);
        let c = peer.next_currents();
        assert_eq!((c.readings_seq, c.flags), (5, 0));
        assert_eq!(c.current(), currents_of(&TAU_B).as_slice());
        peer.readings_tx.send(&readings(6)).unwrap();
        assert!(!peer.next_sensors().has(Sensors::SAFE_STATE));

        hal.terminate();
        let (status, stderr) = hal.wait();
        assert_eq!(status.code(), Some(0), "stderr: {stderr}");
        assert!(stderr.contains("stop requested"), "{stderr}");
        assert!(
            stderr.contains("5 cycles, 3 misses, 0 rejections, 1 safe-state entries"),
            "{stderr}"
        );
    }
    env.assert_used_and_clean();
}

#[test]
fn realtime_safe_state_until_commands_then_watchdog_brakes_after_n_periods() {
    const WATCHDOG: usize = 4;
    let env = TestNamespace::new("hal_realtime");
    let hal = HalProcess::spawn(
        &env,
        &[
            "--timing",
            "realtime",
            "--period-us",
            "5000",
            "--watchdog",
            "4",
        ],
    );
    {
        let peer = Peer::new(&env);
        let mut seq = 1;
        let mut latest = readings(seq);
        let mut last_publish = Instant::now() - Duration::from_secs(1);
        let mut currents: Vec<Currents> = Vec::new();
        let mut answered = 0;
        let deadline = Instant::now() + PATIENCE;
        // Plant: a new reading after each current command (or a repeat every
        // 10 ms). Controller: answers the first 10 samples, then falls silent.
        let brake_after_silence = loop {
            assert!(Instant::now() < deadline, "no watchdog brake: {currents:?}");
            while let Some(c) = peer.currents_rx.take_next().unwrap() {
                currents.push(c);
                seq += 1;
                latest = readings(seq);
                peer.readings_tx.send(&latest).unwrap();
                last_publish = Instant::now();
            }
            if last_publish.elapsed() > Duration::from_millis(10) {
                peer.readings_tx.send(&latest).unwrap();
                last_publish = Instant::now();
            }
            while let Some(s) = peer.sensors_rx.take_next().unwrap() {
                if answered < 10 {
                    peer.answer(&s, &TAU_A);
                    answered += 1;
                }
            }
            let last_valid = currents.iter().rposition(|c| c.flags == 0);
            if answered == 10
                && let Some(v) = last_valid
                && let Some(b) = currents[v..].iter().position(|c| c.has(Currents::BRAKE))
            {
                break currents[v + 1..v + b].to_vec();
            }
            peer.currents_rx
                .wait_event(Duration::from_millis(1))
                .unwrap();
        };
        // Before the first valid command every tick commanded the safe state.
        let first_valid = currents.iter().position(|c| c.flags == 0).unwrap();
        assert!(
            currents[..first_valid]
                .iter()
                .all(|c| c.has(Currents::BRAKE))
        );
        // After the last valid command: N-1 held periods, then the brake.
        assert_eq!(
            brake_after_silence.len(),
            WATCHDOG - 1,
            "{brake_after_silence:?}"
        );
        assert!(
            brake_after_silence
                .iter()
                .all(|c| c.flags == Currents::HELD)
        );

        hal.terminate();
        let (status, stderr) = hal.wait();
        assert_eq!(status.code(), Some(0), "stderr: {stderr}");
        assert!(stderr.contains("stop requested"), "{stderr}");
        assert!(stderr.contains("safe-state entries"), "{stderr}");
    }
    env.assert_used_and_clean();
}

#[test]
fn device_lost_after_readings_exits_3_and_commands_nothing() {
    let env = TestNamespace::new("hal_devlost");
    let mut hal = HalProcess::spawn(&env, &["--device-timeout", "100"]);
    {
        let peer = Peer::new(&env);
        // No device yet: the HAL waits (a device that never came is not lost).
        std::thread::sleep(Duration::from_millis(300));
        assert!(hal.is_running());

        let s1 = peer.first_sensors(&readings(1));
        peer.answer(&s1, &TAU_A);
        assert_eq!(peer.next_currents().readings_seq, 1);
        // The plant dies: no further readings.
        let (status, stderr) = hal.wait();
        assert_eq!(status.code(), Some(3), "stderr: {stderr}");
        assert!(stderr.contains("device lost"), "{stderr}");
        assert_eq!(peer.currents_rx.take_next().unwrap(), None);
    }
    env.assert_used_and_clean();
}

/// A device that re-publishes its last measurement unchanged (as sim-plant
/// does while it waits for a command) is alive while no command has gone to
/// it, and lost once a command went and no new measurement followed (a
/// restarted plant that never got the command: the loop must not wait on
/// its repeats for ever).
#[test]
fn lockstep_repeats_keep_an_idle_device_but_not_one_that_was_commanded() {
    let env = TestNamespace::new("hal_repeats");
    let mut hal = HalProcess::spawn(&env, &["--device-timeout", "100"]);
    {
        let peer = Peer::new(&env);
        let s1 = peer.first_sensors(&readings(1));
        // No answer yet: three device timeouts of repeats keep the HAL up.
        let idle_until = Instant::now() + Duration::from_millis(300);
        while Instant::now() < idle_until {
            peer.readings_tx.send(&readings(1)).unwrap();
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(hal.is_running(), "an idle device counted as lost");
        peer.answer(&s1, &TAU_A);
        assert_eq!(peer.next_currents().readings_seq, 1);
        // The command is not answered: only repeats of seq 1 come.
        let deadline = Instant::now() + PATIENCE;
        while hal.is_running() {
            assert!(Instant::now() < deadline, "repeats kept the HAL waiting");
            peer.readings_tx.send(&readings(1)).unwrap();
            std::thread::sleep(Duration::from_millis(10));
        }
        let (status, stderr) = hal.wait();
        assert_eq!(status.code(), Some(3), "stderr: {stderr}");
        assert!(stderr.contains("device lost"), "{stderr}");
    }
    env.assert_used_and_clean();
}

/// Real time: the HAL commands every period whatever the device does, so
/// its device clock must not restart on each command: a device that stops
/// after its first measurement is lost.
#[test]
fn realtime_device_lost_after_readings_exits_3() {
    let env = TestNamespace::new("hal_rtlost");
    let hal = HalProcess::spawn(
        &env,
        &[
            "--timing",
            "realtime",
            "--period-us",
            "5000",
            "--device-timeout",
            "100",
        ],
    );
    {
        let peer = Peer::new(&env);
        peer.first_sensors(&readings(1));
        // The device stops; the HAL goes on commanding the safe state.
        assert!(peer.next_currents().has(Currents::BRAKE));
        let (status, stderr) = hal.wait();
        assert_eq!(status.code(), Some(3), "stderr: {stderr}");
        assert!(stderr.contains("device lost"), "{stderr}");
    }
    env.assert_used_and_clean();
}

#[test]
fn a_second_hal_for_the_same_robot_is_refused() {
    let env = TestNamespace::new("hal_second");
    // The peer sends one reading only: without a long device timeout the
    // first HAL could count its device lost (exit 3) while a loaded machine
    // starts the second one.
    let first = HalProcess::spawn(&env, &["--device-timeout", "600000"]);
    {
        let peer = Peer::new(&env);
        peer.first_sensors(&readings(1)); // the first HAL is up
        let (status, stderr) = HalProcess::spawn(&env, &[]).wait();
        assert_eq!(status.code(), Some(1), "stderr: {stderr}");
        assert!(stderr.contains("another hal is running"), "{stderr}");
        first.terminate();
        let (status, stderr) = first.wait();
        assert_eq!(status.code(), Some(0), "first hal: {stderr}");
    }
    env.assert_used_and_clean();
}

/// Issue 24: the control period is the configuration's; a `--period-us`
/// that contradicts it is refused at start naming both values, and a
/// period out of range is refused naming the key.
#[test]
fn a_period_us_that_contradicts_the_configuration_is_refused() {
    let env = TestNamespace::new("hal_period");
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("hal.toml");
    std::fs::write(&file, "control_period = 0.002\n").unwrap();
    let config = file.to_str().unwrap();
    let (status, stderr) =
        HalProcess::spawn(&env, &["--config", config, "--period-us", "1000"]).wait();
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(
        stderr
            .contains("--period-us 1000 contradicts the configuration's control_period = 0.002 s")
            && stderr.contains(config),
        "{stderr}"
    );
    std::fs::write(&file, "control_period = 0.0\n").unwrap();
    let (status, stderr) = HalProcess::spawn(&env, &["--config", config]).wait();
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("control_period = 0.0: accepted a number of seconds from 5e-5 to 1"),
        "{stderr}"
    );
    assert!(env.leftovers().is_empty(), "{:?}", env.leftovers());
}

#[test]
fn bad_options_exit_1_naming_the_value() {
    let env = TestNamespace::new("hal_cli");
    for (args, needle) in [
        (&["--period-us", "0"][..], "--period-us"),
        (&["--command-window", "1.5"][..], "--command-window 1.5"),
        (&["--watchdog", "0"][..], "--watchdog"),
        (
            &["--black-box-seconds", "61"][..],
            "--black-box-seconds 61 is out of range: accepted 0 <= S <= 60",
        ),
        (
            &["--torque-constant", "1,2", "--current-limit", "1"][..],
            "current_limit has 1",
        ),
        // The default timing is lockstep, which the kortex backend refuses.
        (&["--backend", "kortex"][..], "runs only in real time"),
        (
            &[
                "--backend",
                "kortex",
                "--timing",
                "realtime",
                "--address",
                "127.0.0.1",
                "--kortex-tcp-port",
                "1",
            ][..],
            "127.0.0.1:1",
        ),
    ] {
        let (status, stderr) = HalProcess::spawn(&env, args).wait();
        assert_eq!(status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    }
    let (status, _) = HalProcess::spawn(&env, &["--help"]).wait();
    assert_eq!(status.code(), Some(0));
    assert!(env.leftovers().is_empty(), "{:?}", env.leftovers());
}

/// A package with `[robot.payload]` but no `robot.flange` is refused by
/// the franka backend before anything reaches a robot (it could not tell
/// the robot of the load, and the robot would not carry what the law's
/// g(q) includes): the error names the keys and the value, and no
/// connection is tried (the port given has nothing behind it, which would
/// be the error otherwise).
#[test]
fn the_franka_backend_refuses_a_payload_it_cannot_send_the_robot() {
    let env = TestNamespace::new("hfpay");
    let dir = tempfile::tempdir().unwrap();
    let panda = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots/panda");
    let toml = std::fs::read_to_string(panda.join("robot.toml")).unwrap();
    let with_payload = toml
        .replacen(
            "[robot]\n",
            "[robot]\npayload = { mass = 0.5, com = [0.0, 0.0, 0.05] }\n",
            1,
        )
        .replacen("flange = \"panda_link8\"\n", "", 1);
    assert!(!with_payload.contains("flange ="), "{with_payload}");
    std::fs::write(dir.path().join("robot.toml"), with_payload).unwrap();
    std::fs::copy(panda.join("panda.urdf"), dir.path().join("panda.urdf")).unwrap();
    let robot = dir.path().to_str().unwrap();
    let hal = HalProcess::spawn(
        &env,
        &[
            "--robot",
            robot,
            "--backend",
            "franka",
            "--timing",
            "realtime",
            "--address",
            "127.0.0.1",
            "--franka-port",
            "9",
        ],
    );
    let (status, out) = hal.wait();
    assert!(!status.success(), "{status}: {out}");
    assert!(out.contains("robot.payload.mass = 0.5 kg"), "{out}");
    assert!(out.contains("accepted robot.flange"), "{out}");
    assert!(
        !out.to_lowercase().contains("refused"),
        "connected first: {out}"
    );
    env.assert_clean();
}
