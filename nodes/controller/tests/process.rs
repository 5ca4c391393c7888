//! The real `controller` binary as a separate process. The test plays the
//! HAL through `wire::ipc` (publishes Sensors, reads Torques and Status) and
//! the tools (publishes Setpoints). Each test has its own iceoryx2 prefix and
//! robot namespace and checks that nothing of it is left behind.
//!
//! The stand-in HAL models a rigid, motionless arm that carries whatever is
//! commanded: q_s = q0, q̇_s = 0, τ_s = the last τ_c. Waits use a watchdog
//! (a bound on how long to wait), never a timing assertion.

use std::process::{Command, ExitStatus};
use std::time::{Duration, Instant};

use controller::{Controller, ControllerConfig, Reading};
use model::{Data, Model, gravity};
use test_support::{ChildGuard, TestNamespace};
use wire::ipc::{IpcNode, Receiver, Sender};
use wire::service::{self, Buffer};
use wire::{BackendKind, ControlMode, ControllerState, Sensors, Setpoint, Status, Torques};

/// The trajectory off: these tests check that a goal is the law's target
/// at once (and the step bound that then applies).
const STEPS: &str = "[trajectory]\nenabled = false\n";

/// A pose of the Gen3 inside every joint's limits.
const Q0: [f64; 7] = [0.0, 0.26, 3.0, -2.27, 0.0, 0.96, 1.57];

/// Longest wait for anything the controller should do promptly.
const WATCHDOG: Duration = Duration::from_secs(10);

/// A controller process in `env`, stopped and reaped if a test ends early.
fn spawn(env: &TestNamespace, extra: &[&str]) -> Proc {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_controller"));
    cmd.args(env.process_args())
        .args(extra)
        .env_remove("PLIANT_IOX2_PREFIX");
    Proc(ChildGuard::start("controller", cmd, None))
}

/// A controller process.
struct Proc(ChildGuard);

impl Proc {
    fn signal(&self, sig: i32) {
        assert!(self.0.signal(sig), "kill(controller, {sig})");
    }

    /// Waits (watchdog) for the exit; returns the status and all of stderr.
    fn wait(&mut self) -> (ExitStatus, String) {
        self.0.wait_exit(WATCHDOG)
    }

    fn stop(&mut self, sig: i32) -> String {
        self.signal(sig);
        let (status, err) = self.wait();
        assert_eq!(status.code(), Some(0), "stderr: {err}");
        assert!(err.contains("controller: stopped on request"), "{err}");
        err
    }
}

/// The test's stand-in HAL and tools.
struct FakeHal {
    sensors: Sender<Sensors>,
    torques: Receiver<Torques>,
    status: Receiver<Status>,
    setpoint: Sender<Setpoint>,
    sample: Sensors,
    // Ports before the node that made them.
    _node: IpcNode,
}

impl FakeHal {
    fn new(env: &TestNamespace, id: u64) -> Self {
        let node = env.node("fake-hal");
        let mut sample = Sensors::new(7, BackendKind::Sim).unwrap();
        sample.hal_instance_id = id;
        sample.period_ns = 1_000_000;
        sample.q_s_mut().copy_from_slice(&Q0);
        sample.tau_s_mut().copy_from_slice(gravity_q0().as_slice());
        Self {
            sensors: Sender::create(&node, &service::sensors(&env.namespace())).unwrap(),
            torques: Receiver::create(&node, &service::torques(&env.namespace()), Buffer::All)
                .unwrap(),
            status: Receiver::create(&node, &service::status(&env.namespace()), Buffer::All)
                .unwrap(),
            setpoint: Sender::create(&node, &service::setpoint(&env.namespace())).unwrap(),
            sample,
            _node: node,
        }
    }

    /// Become another HAL instance: new id, sequence from 1.
    fn swap_to(&mut self, id: u64) {
        self.sample.hal_instance_id = id;
        self.sample.seq = 0;
    }

    /// Publishes the next sensor sample and waits up to `wait` for the
    /// command answering it; τ_s follows τ_c.
    fn try_cycle(&mut self, wait: Duration) -> Option<Torques> {
        self.sample.seq += 1;
        self.sample.device_time_ns += 1_000_000;
        self.sample.stamp_ns = wire::monotonic_ns();
        self.sensors.send(&self.sample).unwrap();
        let deadline = Instant::now() + wait;
        loop {
            while let Some(t) = self.torques.take_next().unwrap() {
                if t.sensor_seq == self.sample.seq
                    && t.hal_instance_id == self.sample.hal_instance_id
                {
                    let tau = t.tau_c().to_vec();
                    self.sample.tau_s_mut().copy_from_slice(&tau);
                    return Some(t);
                }
            }
            // iceoryx2 0.10 turns a wait shorter than 1 us into a socket
            // timeout of 0, which blocks forever: never wait that short.
            let left = deadline.saturating_duration_since(Instant::now());
            if left < Duration::from_micros(100) {
                return None;
            }
            self.torques
                .wait_event(left.min(Duration::from_millis(5)))
                .unwrap();
        }
    }

    /// One cycle that must be answered.
    fn cycle(&mut self) -> Torques {
        self.try_cycle(WATCHDOG)
            .expect("no command answered the sensor sample")
    }

    /// Cycles until the controller (just started) answers; its subscriber
    /// may not be connected for the first samples.
    fn connect(&mut self) -> Torques {
        let start = Instant::now();
        loop {
            if let Some(t) = self.try_cycle(Duration::from_millis(50)) {
                return t;
            }
            assert!(start.elapsed() < WATCHDOG, "controller never answered");
        }
    }

    /// Every status published so far, oldest first.
    fn statuses(&self) -> Vec<Status> {
        let mut v = Vec::new();
        while let Some(s) = self.status.take_next().unwrap() {
            v.push(s);
        }
        v
    }

    /// Every status published so far, oldest first, waiting (watchdog) until
    /// the one answering the last sensor sample is among them: a status is
    /// sent just after its command.
    fn statuses_through_last(&self) -> Vec<Status> {
        let start = Instant::now();
        let mut v = Vec::new();
        loop {
            v.extend(self.statuses());
            if v.last().is_some_and(|s| s.sensor_seq == self.sample.seq) {
                return v;
            }
            assert!(start.elapsed() < WATCHDOG, "no status for the last sample");
            self.status.wait_event(Duration::from_millis(5)).unwrap();
        }
    }

    /// Runs cycles until a status satisfies `pred` (at most `cycles`).
    fn cycle_until(&mut self, cycles: usize, pred: impl Fn(&Status) -> bool) -> Status {
        for _ in 0..cycles {
            self.cycle();
            if let Some(s) = self.statuses().into_iter().rev().find(|s| pred(s)) {
                return s;
            }
        }
        panic!("no status met the condition within {cycles} cycles");
    }

    fn send_setpoint(&self, sp: &Setpoint) {
        self.setpoint.send(sp).unwrap();
    }
}

fn gravity_q0() -> model::math::JointVector {
    let model = Model::gen3();
    let mut data = Data::new(&model);
    gravity(
        &model,
        &mut data,
        &model::math::JointVector::from_column_slice(&Q0),
    )
    .clone()
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn answers_each_sensor_sample_with_the_law_and_stops_on_sigterm() {
    let env = TestNamespace::new("answer");
    {
        let mut ctl = spawn(&env, &[]);
        let mut hal = FakeHal::new(&env, 0x1111);
        let first = hal.connect();
        // The first command is the law's first step from this reading, bit for bit.
        let mut law = Controller::new(
            &ControllerConfig::gen3_default()
                .merged_with_toml(STEPS)
                .unwrap(),
            Model::gen3(),
        )
        .unwrap();
        let g = gravity_q0();
        let reading = Reading {
            q_s: &Q0,
            qd_s: &[0.0; 7],
            tau_s: g.as_slice(),
        };
        law.start(&reading).unwrap();
        let expected = law.step(&reading).unwrap().tau_c.clone();
        assert_eq!(first.tau_c(), expected.as_slice());
        assert_eq!(first.control_mode().unwrap(), ControlMode::Joint);

        for _ in 0..300 {
            let t = hal.cycle();
            assert_eq!(t.sensor_seq, hal.sample.seq);
            assert_eq!(t.hal_instance_id, 0x1111);
            assert_eq!(t.n_joints(), 7);
            assert!(t.tau_c().iter().all(|x| x.is_finite()));
        }
        let statuses = hal.statuses_through_last();
        let last = statuses.last().expect("a status per command");
        assert_eq!(last.controller_state().unwrap(), ControllerState::Running);
        assert_eq!(last.sensor_seq, hal.sample.seq);
        assert_eq!(last.hal_instance_id, 0x1111);
        assert_eq!(last.backend_kind, BackendKind::Sim.code());
        assert_eq!(last.setpoint_seq, 0, "holding, no setpoint yet");
        assert_eq!(
            last.tau_c(),
            hal.sample.tau_s(),
            "status carries the command sent"
        );
        // Status every command: consecutive sequence numbers, one per sensor sample.
        for w in statuses.windows(2) {
            assert_eq!(w[1].seq, w[0].seq + 1);
            assert_eq!(w[1].sensor_seq, w[0].sensor_seq + 1);
        }
        assert!(statuses.len() >= 250, "{} statuses", statuses.len());

        let err = ctl.stop(libc::SIGTERM);
        assert!(
            err.contains(" commands, 1 starts, 0 HAL switches, 0 sensor losses"),
            "{err}"
        );
    }
    env.assert_used_and_clean();
}

/// tau_task of eq. (2) from the previous step's nominal state.
fn joint_tau_task(law: &Controller, prev: &Status, q_d: &[f64]) -> Vec<f64> {
    let p = law.params();
    let g = gravity_q0();
    let q_n = nalgebra::DVector::from_column_slice(prev.q_n());
    let qd_n = nalgebra::DVector::from_column_slice(prev.qd_n());
    let q_d = nalgebra::DVector::from_column_slice(q_d);
    let e = &q_n - q_d - &p.ks_inv * &g;
    let tau = -(&p.kp * e) - &p.kd * qd_n + &g;
    tau.as_slice().to_vec()
}

#[test]
fn valid_setpoint_changes_the_goal_and_invalid_ones_are_refused() {
    let env = TestNamespace::new("setpoint");
    // The trajectory off: the goal is the law's target at once, so eq. (2)
    // at the goal gives τ_task.
    let dir = std::env::temp_dir().join(format!("pliant-ctl-steps-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("steps.toml");
    std::fs::write(&file, STEPS).unwrap();
    {
        let mut ctl = spawn(&env, &["--config", file.to_str().unwrap()]);
        let mut hal = FakeHal::new(&env, 0x2222);
        hal.connect();
        let mut goal = Q0;
        goal[1] += 0.1;
        let mut sp = Setpoint::joint(&goal, None).unwrap();
        sp.seq = 1;
        hal.send_setpoint(&sp);
        let s = hal.cycle_until(200, |s| s.setpoint_seq == 1);
        assert_eq!(s.setpoints_rejected, 0);
        assert_eq!(s.control_mode().unwrap(), ControlMode::Joint);

        // Joint 2 of the Gen3 is limited to about ±2.41 rad: 10 rad is refused.
        let mut bad = goal;
        bad[1] = 10.0;
        let mut sp2 = Setpoint::joint(&bad, None).unwrap();
        sp2.seq = 2;
        hal.send_setpoint(&sp2);
        let s = hal.cycle_until(200, |s| s.setpoints_rejected == 1);
        assert_eq!(s.setpoint_seq, 1, "the previous goal stays");
        // A pose whose quaternion is not of unit norm is refused by the wire check.
        let mut sp3 = Setpoint::pose([0.5, 0.0, 0.4], [1.0, 0.0, 0.0, 0.0]).unwrap();
        sp3.seq = 3;
        sp3.x_d_orientation = [2.0, 0.0, 0.0, 0.0];
        hal.send_setpoint(&sp3);
        let s = hal.cycle_until(200, |s| s.setpoints_rejected == 2);
        assert_eq!(s.setpoint_seq, 1);
        assert_eq!(s.control_mode().unwrap(), ControlMode::Joint);

        // The law still tracks goal 1: eq. (2) with q_d = goal reproduces
        // tau_task from the previous step's nominal state.
        hal.statuses();
        for _ in 0..3 {
            hal.cycle();
        }
        let st = hal.statuses_through_last();
        assert!(st.len() >= 2);
        let law = Controller::new(
            &ControllerConfig::gen3_default()
                .merged_with_toml(STEPS)
                .unwrap(),
            Model::gen3(),
        )
        .unwrap();
        let (prev, cur) = (&st[st.len() - 2], &st[st.len() - 1]);
        assert_eq!(cur.seq, prev.seq + 1);
        let expected = joint_tau_task(&law, prev, &goal);
        let diff = max_abs_diff(cur.tau_task(), &expected);
        assert!(
            diff < 1e-9,
            "tau_task differs from eq. (2) at the kept goal by {diff}"
        );
        let refused = joint_tau_task(&law, prev, &bad);
        assert!(max_abs_diff(cur.tau_task(), &refused) > 1.0);

        ctl.stop(libc::SIGINT);
    }
    let _ = std::fs::remove_dir_all(&dir);
    env.assert_used_and_clean();
}

#[test]
fn a_second_controller_is_refused_and_the_first_keeps_control() {
    let env = TestNamespace::new("second");
    {
        let mut first = spawn(&env, &[]);
        let mut hal = FakeHal::new(&env, 0x3333);
        hal.connect();
        let mut second = spawn(&env, &[]);
        let (status, err) = second.wait();
        assert_eq!(status.code(), Some(1), "stderr: {err}");
        assert!(
            err.contains("controller/torques") && err.contains("another controller is running"),
            "{err}"
        );
        for _ in 0..100 {
            let t = hal.cycle();
            assert_eq!(t.sensor_seq, hal.sample.seq);
        }
        first.stop(libc::SIGTERM);
    }
    env.assert_used_and_clean();
}

#[test]
fn lost_sensors_stop_commands_and_a_new_hal_reinitialises_without_a_jump() {
    let env = TestNamespace::new("lost");
    {
        let mut ctl = spawn(&env, &["--sensor-timeout", "20"]);
        let mut hal = FakeHal::new(&env, 0x4444);
        hal.connect();
        // Let the nominal state settle on the motionless arm.
        let mut before = hal.cycle();
        for _ in 0..2000 {
            before = hal.cycle();
        }
        let settle = {
            let next = hal.cycle();
            let d = max_abs_diff(next.tau_c(), before.tau_c());
            before = next;
            d
        };

        // Sensors stop: SensorsLost is reported and nothing is commanded.
        hal.statuses();
        let start = Instant::now();
        let lost = loop {
            hal.status.wait_event(Duration::from_millis(5)).unwrap();
            if let Some(s) = hal
                .statuses()
                .into_iter()
                .find(|s| s.controller_state().unwrap() == ControllerState::SensorsLost)
            {
                break s;
            }
            assert!(start.elapsed() < WATCHDOG, "SensorsLost never reported");
        };
        assert_eq!(lost.sensor_losses, 1);
        assert_eq!(lost.hal_instance_id, 0x4444);
        let commands_at_loss = lost.commands;
        std::thread::sleep(Duration::from_millis(50));
        assert!(
            hal.torques.take_next().unwrap().is_none(),
            "commanded while sensors were lost"
        );
        for s in hal.statuses() {
            assert_eq!(s.controller_state().unwrap(), ControllerState::SensorsLost);
            assert_eq!(s.commands, commands_at_loss);
        }

        // A new HAL instance: start again from its measurement, no jump.
        hal.swap_to(0x5555);
        let after = hal.cycle();
        let jump = max_abs_diff(after.tau_c(), before.tau_c());
        println!(
            "torque step across the outage: {jump:.2e} Nm (settled step-to-step {settle:.2e} Nm)"
        );
        assert!(jump < 1e-2, "torque jump {jump} Nm on re-initialisation");
        let s = hal.cycle_until(10, |s| s.hal_instance_id == 0x5555);
        assert_eq!(s.controller_state().unwrap(), ControllerState::Running);
        assert_eq!(s.sensor_losses, 1);

        // A goal accepted now survives a hot swap while running.
        let mut goal = Q0;
        goal[3] += 0.05;
        let mut sp = Setpoint::joint(&goal, None).unwrap();
        sp.seq = 7;
        hal.send_setpoint(&sp);
        hal.cycle_until(200, |s| s.setpoint_seq == 7);
        for _ in 0..1500 {
            before = hal.cycle();
        }
        hal.swap_to(0x6666);
        let after = hal.cycle();
        let jump = max_abs_diff(after.tau_c(), before.tau_c());
        println!("torque step across a swap while running: {jump:.2e} Nm");
        assert!(jump < 5e-2, "torque jump {jump} Nm on a HAL switch");
        let s = hal.cycle_until(10, |s| s.hal_instance_id == 0x6666);
        assert_eq!(s.setpoint_seq, 7, "the goal is kept across the swap");
        assert_eq!(s.sensor_losses, 1, "a swap while running is not a loss");
        // The instance left behind is ignored while the new one runs.
        hal.swap_to(0x5555);
        hal.sample.seq = 10_000;
        assert!(hal.try_cycle(Duration::from_millis(50)).is_none());

        ctl.stop(libc::SIGTERM);
    }
    env.assert_used_and_clean();
}

#[test]
fn bad_configuration_exits_1_naming_the_field() {
    let env = TestNamespace::new("badcfg");
    let dir = std::env::temp_dir().join(format!("pliant-ctl-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("bad.toml");
    std::fs::write(&file, "alpha = 1.5\n").unwrap();
    let mut p = spawn(&env, &["--config", file.to_str().unwrap()]);
    let (status, err) = p.wait();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("alpha = 1.5") && err.contains("0 <= alpha < 1"),
        "{err}"
    );
    let mut p = spawn(&env, &["--sensor-timeout", "0"]);
    let (status, err) = p.wait();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("sensor timeout = 0"), "{err}");
    let mut p = spawn(&env, &["--black-box-seconds=-0.5"]);
    let (status, err) = p.wait();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("--black-box-seconds -0.5 is out of range: accepted 0 <= S <= 60"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
