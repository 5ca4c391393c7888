//! Issue 6, hot swap and fault tolerance, with the real binaries: HAL swaps
//! under a holding controller, kill -9 of each process, watchdog detection
//! times, restarts over stale shared memory, a refused second controller,
//! owner-only shared memory. Each test has its own namespace; every child is
//! guarded. Run with `--nocapture` to see the measured figures.

use std::time::{Duration, Instant};

use system::Connect;
use tests::{
    ChildGuard, Extra, TestNamespace, args, assert_clean, bin, field, run_with_timeout, swap_hal,
    wait_handovers,
};
use wire::{ControllerState, Readings, Status, Truth};

const N: usize = 7;
/// Wall-time watchdog of every wait in these tests (never asserted on).
const WATCHDOG: Duration = Duration::from_secs(30);

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn brakes(t: &Truth) -> bool {
    t.flags & Readings::BRAKES_ENGAGED != 0
}

fn state(s: &Status) -> ControllerState {
    ControllerState::from_code("status", s.state).expect("state code")
}

/// Takes every queued sample until `done` says so; panics after the watchdog.
/// Children listed in `sys.processes.children` must stay alive.
fn watch(
    sys: &mut tests::TestSession,
    what: &str,
    mut on_truth: impl FnMut(&Truth) -> bool,
    mut on_status: impl FnMut(&Status) -> bool,
) {
    let end = Instant::now() + WATCHDOG;
    loop {
        for c in &mut sys.processes.children {
            if let Some(s) = c.try_wait() {
                panic!("{} exited early ({s}):\n{}", c.name, c.stderr_text());
            }
        }
        let mut done = false;
        while let Ok(Some(s)) = sys.status_rx.take_next() {
            sys.last_status = Some(s);
            done |= on_status(&s);
        }
        while let Ok(Some(t)) = sys.truth_rx.take_next() {
            sys.last_truth = Some(t);
            done |= on_truth(&t);
        }
        if done {
            return;
        }
        assert!(Instant::now() < end, "timed out waiting for: {what}");
        std::thread::sleep(Duration::from_micros(300));
    }
}

/// SIGKILL the child `name`, reap it and take it out of the system.
fn kill9(sys: &mut tests::TestSession, name: &str) -> ChildGuard {
    let mut c = sys.processes.take(name);
    c.signal(libc::SIGKILL);
    c.wait_timeout(WATCHDOG).expect("killed child is reaped");
    c
}

/// Starts `name` again in the system's namespace with `timing` and `extra`.
fn respawn(sys: &mut tests::TestSession, name: &str, timing: &str, extra: &[&str]) {
    let mut a = tests::common(&sys.processes.ns, timing);
    a.extend(args(extra));
    let tag = format!("{name}-{}", sys.processes.children.len() + 10);
    let mut c = ChildGuard::spawn(&tag, &bin(name), &a, sys.processes.dir.path());
    c.name = name.to_string();
    sys.processes.children.push(c);
}

#[test]
fn twenty_swaps_under_pliant_up_hold_the_pose() {
    let _machine = tests::shared();
    let ns = TestNamespace::new("swap20");
    let dir = tempfile::tempdir().unwrap();
    let up_args = args(&[
        "up",
        "--lockstep",
        "-q",
        "--ns",
        &ns.ns,
        "--iceoryx2-prefix",
        &ns.prefix,
    ]);
    let mut up = ChildGuard::spawn("pliant-up", &bin("pliant"), &up_args, dir.path());
    let client = tests::target(&ns).connect("test").unwrap();
    let truth = wire::ipc::Receiver::create(
        &client.node,
        &wire::service::truth(&client.ns),
        wire::service::Buffer::All,
    )
    .unwrap();
    let end = Instant::now() + WATCHDOG;
    let q0 = loop {
        if let Ok(Some(t)) = truth.take_next()
            && t.device_time_ns > 50_000_000
        {
            break t.q;
        }
        assert!(
            up.try_wait().is_none(),
            "pliant up exited:\n{}",
            up.stderr_text()
        );
        assert!(
            Instant::now() < end,
            "system did not start:\n{}",
            up.stderr_text()
        );
        std::thread::sleep(Duration::from_millis(1));
    };
    let mut drift: f64 = 0.0;
    let mut worst_step: f64 = 0.0;
    let mut worst_lost = 0u64;
    for i in 1..=20 {
        let sw = swap_hal(&ns, &["--to", "sim"], || up.stderr_text());
        let line = sw.report.as_str();
        let lost: u64 = field(line, "lost_periods").parse().unwrap();
        let step: f64 = field(line, "torque_step_nm").parse().unwrap();
        let dev: f64 = field(line, "max_link_deviation_rad").parse().unwrap();
        println!(
            "swap {i:2}: lost periods {lost}, largest torque step {step:.4} Nm, link deviation {dev:.2e} rad"
        );
        assert_ne!(field(line, "old_hal"), field(line, "new_hal"));
        assert!(dev <= 1e-3, "swap {i}: link deviation {dev} rad");
        worst_step = worst_step.max(step);
        worst_lost = worst_lost.max(lost);
        while let Ok(Some(t)) = truth.take_next() {
            drift = drift.max(max_abs_diff(&t.q[..N], &q0[..N]));
        }
    }
    println!(
        "20 lockstep swaps: worst lost periods {worst_lost}, worst torque step {worst_step:.4} Nm, link drift {drift:.3e} rad"
    );
    // Lockstep: the plant waits while no HAL commands it.
    assert_eq!(worst_lost, 0);
    assert!(drift <= 1e-3, "link drift {drift} rad over 20 swaps");
    // pliant up reaps the last old HAL on its next supervision tick.
    wait_handovers(&up, 20, WATCHDOG);
    drop(truth);
    drop(client);
    up.signal(libc::SIGINT);
    let s = up.wait_timeout(WATCHDOG).expect("pliant up stops");
    assert!(s.success(), "{s}: {}", up.stderr_text());
    assert_clean(&ns);
}

/// A process this test started indirectly (a detached HAL), stopped by PID.
struct PidGuard(i32);

impl Drop for PidGuard {
    fn drop(&mut self) {
        // SAFETY: kill(2) on the PID of the detached HAL this test started.
        unsafe { libc::kill(self.0, libc::SIGTERM) };
        let end = Instant::now() + Duration::from_secs(5);
        while Instant::now() < end {
            let stat =
                std::fs::read_to_string(format!("/proc/{}/stat", self.0)).unwrap_or_default();
            // Gone, or a zombie waiting for init.
            if stat.is_empty() || stat.split_whitespace().nth(2) == Some("Z") {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        // SAFETY: as above.
        unsafe { libc::kill(self.0, libc::SIGKILL) };
    }
}

#[test]
fn detached_swap_in_real_time_and_shared_memory_is_owner_only() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    let mut sys = tests::start_timed("swaprt", "realtime", &Default::default());
    sys.wait_running(tests::STARTUP).unwrap();
    // Access: every file of the namespace is owner-only.
    use std::os::unix::fs::PermissionsExt;
    let files = sys.processes.ns.leftovers();
    assert!(
        files.len() > 10,
        "expected the namespace's files, found {files:?}"
    );
    for f in &files {
        let mode = std::fs::metadata(f).unwrap().permissions().mode();
        assert_eq!(mode & 0o077, 0, "{} has mode {mode:o}", f.display());
    }
    let log = sys.processes.dir.path().join("new-hal.log");
    let log = log.display().to_string();
    let sw = swap_hal(
        &sys.processes.ns,
        &[
            "--to",
            "sim",
            "--detached",
            "--timing",
            "realtime",
            "--log",
            &log,
        ],
        String::new,
    );
    let pid: i32 = field(sw.stdout.lines().next().unwrap(), "pid")
        .parse()
        .unwrap();
    let _new_hal = PidGuard(pid);
    let line = sw.report.as_str();
    println!(
        "real-time swap: lost periods {}, largest torque step {} Nm, brakes engaged {}",
        field(line, "lost_periods"),
        field(line, "torque_step_nm"),
        field(line, "brakes_engaged")
    );
    let dev: f64 = field(line, "max_link_deviation_rad").parse().unwrap();
    assert!(dev <= 1e-3, "link deviation {dev} rad");
    // The old HAL left on the release, cleanly.
    let pos = sys
        .processes
        .children
        .iter()
        .position(|c| c.name == "hal")
        .unwrap();
    let mut old = sys.processes.children.remove(pos);
    let s = old.wait_timeout(WATCHDOG).expect("old HAL exits");
    assert!(s.success(), "{s}: {}", old.stderr_text());
    assert!(old.stderr_text().contains("released to a successor"));
    // The controller follows the new HAL.
    let new_id = u64::from_str_radix(field(line, "new_hal").trim_start_matches("0x"), 16).unwrap();
    watch(
        &mut sys,
        "controller runs on the new HAL",
        |_| false,
        |s| s.hal_instance_id == new_id && state(s) == ControllerState::Running,
    );
    // A stranger's eye view again, with the new HAL's files too.
    for f in &sys.processes.ns.leftovers() {
        let mode = std::fs::metadata(f).unwrap().permissions().mode();
        assert_eq!(mode & 0o077, 0, "{} has mode {mode:o}", f.display());
    }
    // The detached HAL stops on SIGTERM (exit 0, its files removed).
    drop(_new_hal);
    sys.into_processes().stop_and_check_clean();
}

#[test]
fn killed_controller_brakes_the_arm_and_a_restarted_one_resumes() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    let mut sys = tests::start_timed("killctl", "realtime", &Default::default());
    sys.wait_running(tests::STARTUP).unwrap();
    sys.advance(0.3).unwrap();
    let q_kill = sys.truth().q;
    kill9(&mut sys, "controller");
    // Last command: the last status before the kill (its sensor sample's device time).
    while let Ok(Some(s)) = sys.status_rx.take_next() {
        sys.last_status = Some(s);
    }
    let last_cmd_ns = sys.status().device_time_ns;
    let mut braked_ns = 0;
    watch(
        &mut sys,
        "the plant brakes after the controller died",
        |t| {
            if t.device_time_ns > last_cmd_ns && brakes(t) {
                braked_ns = t.device_time_ns;
                return true;
            }
            false
        },
        |_| false,
    );
    let detect_ms = (braked_ns - last_cmd_ns) as f64 * 1e-6;
    println!(
        "HAL watchdog (20 periods): last valid command -> brakes engaged: {detect_ms:.1} ms of device time"
    );
    // The HAL holds for 19 periods, then commands the safe state.
    assert!(
        detect_ms >= 19.0,
        "braked after {detect_ms} ms, before the watchdog"
    );
    let hal_err_ok = sys
        .processes
        .children
        .iter()
        .all(|c| c.name != "controller");
    assert!(hal_err_ok);
    // A restarted controller over the dead one's stale resources resumes holding.
    respawn(&mut sys, "controller", "realtime", &[]);
    watch(
        &mut sys,
        "the restarted controller runs and the brakes release",
        |t| !brakes(t) && t.device_time_ns > braked_ns,
        |_| false,
    );
    sys.advance(0.3).unwrap();
    let err = max_abs_diff(&sys.truth().q[..N], &q_kill[..N]);
    println!(
        "pose after kill -9 of the controller and a restart: {err:.2e} rad from the pose at the kill"
    );
    assert!(err <= 1e-3, "pose moved {err} rad");
    assert_eq!(state(&sys.status()), ControllerState::Running);
    sys.into_processes().stop_and_check_clean();
}

#[test]
fn killed_hal_makes_the_controller_wait_and_a_new_hal_resumes() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    let mut sys = tests::start_timed("killhal", "realtime", &Default::default());
    sys.wait_running(tests::STARTUP).unwrap();
    sys.advance(0.3).unwrap();
    let q_kill = sys.truth().q;
    let old_id = sys.status().hal_instance_id;
    kill9(&mut sys, "hal");
    while let Ok(Some(s)) = sys.status_rx.take_next() {
        sys.last_status = Some(s);
    }
    let mut last_running: Option<Status> = sys.last_status;
    let mut lost: Option<Status> = None;
    let mut braked_ns = 0;
    // Shared by both callbacks: the device time of the last command.
    let last_cmd = std::cell::Cell::new(sys.status().device_time_ns);
    watch(
        &mut sys,
        "the plant brakes and the controller reports SensorsLost",
        |t| {
            let last = last_cmd.get();
            if braked_ns == 0 && brakes(t) && last > 0 && t.device_time_ns > last {
                braked_ns = t.device_time_ns;
            }
            false
        },
        |s| {
            match state(s) {
                ControllerState::Running => {
                    last_cmd.set(s.device_time_ns);
                    last_running = Some(*s);
                }
                ControllerState::SensorsLost if lost.is_none() => lost = Some(*s),
                _ => {}
            }
            lost.is_some()
        },
    );
    let last_cmd_ns = last_cmd.get();
    // The plant's brake timeout may come after SensorsLost's status: keep watching.
    if braked_ns == 0 {
        watch(
            &mut sys,
            "the plant brakes",
            |t| {
                if brakes(t) && t.device_time_ns > last_cmd_ns {
                    braked_ns = t.device_time_ns;
                }
                braked_ns > 0
            },
            |_| false,
        );
    }
    let plant_ms = (braked_ns - last_cmd_ns) as f64 * 1e-6;
    let (run, lost) = (last_running.unwrap(), lost.unwrap());
    let ctl_ms = (lost.stamp_ns - run.stamp_ns) as f64 * 1e-6;
    println!(
        "plant brake timeout (10 ms): last command -> brakes engaged: {plant_ms:.1} ms of device time"
    );
    println!(
        "controller sensor timeout (50 periods): last sensors -> SensorsLost: {ctl_ms:.1} ms of wall time"
    );
    assert!(plant_ms >= 9.0, "plant braked after {plant_ms} ms");
    assert!(lost.stamp_ns > run.stamp_ns);
    // A new HAL, over the killed one's stale currents port, without clean-up by hand.
    respawn(&mut sys, "hal", "realtime", &[]);
    watch(
        &mut sys,
        "the controller runs on the new HAL",
        |_| false,
        |s| s.hal_instance_id != old_id && state(s) == ControllerState::Running,
    );
    sys.advance(0.3).unwrap();
    let err = max_abs_diff(&sys.truth().q[..N], &q_kill[..N]);
    println!(
        "pose after kill -9 of the HAL and a new HAL: {err:.2e} rad from the pose at the kill"
    );
    assert!(err <= 1e-3, "pose moved {err} rad");
    sys.into_processes().stop_and_check_clean();
}

#[test]
fn killed_plant_makes_the_hal_report_device_lost_and_a_restart_works() {
    let _machine = tests::shared();
    // The default device timeout: the System raises it for load only.
    let mut sys = tests::start(
        "killplant",
        &Extra {
            hal: args(&["--device-timeout", "100"]),
            ..Default::default()
        },
    );
    sys.wait_running(tests::STARTUP).unwrap();
    sys.advance(0.1).unwrap();
    kill9(&mut sys, "sim-plant");
    let pos = sys
        .processes
        .children
        .iter()
        .position(|c| c.name == "hal")
        .unwrap();
    let mut hal = sys.processes.children.remove(pos);
    let s = hal
        .wait_timeout(WATCHDOG)
        .expect("the HAL stops without its device");
    let err = hal.stderr_text();
    assert_eq!(s.code(), Some(3), "{err}");
    assert!(
        err.contains("device lost") && err.contains("commanding nothing"),
        "{err}"
    );
    watch(
        &mut sys,
        "the controller reports SensorsLost",
        |_| false,
        |s| state(s) == ControllerState::SensorsLost,
    );
    // Plant and HAL again, over the stale files of the killed plant.
    respawn(&mut sys, "sim-plant", "lockstep", &[]);
    respawn(&mut sys, "hal", "lockstep", &[]);
    watch(
        &mut sys,
        "the loop runs again",
        |_| false,
        |s| state(s) == ControllerState::Running,
    );
    sys.advance(0.2).unwrap();
    let old = hal;
    drop(old);
    sys.into_processes().stop_and_check_clean();
}

#[test]
fn a_second_controller_is_refused_and_the_first_keeps_control() {
    let _machine = tests::shared();
    let mut sys = tests::start("twoctl", &Default::default());
    sys.wait_running(tests::STARTUP).unwrap();
    let first_commands = sys.status().commands;
    let a = tests::common(&sys.processes.ns, "lockstep");
    let out = run_with_timeout(&bin("controller"), &a, Duration::from_secs(60));
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("torques") || err.contains("status"), "{err}");
    sys.advance(0.2).unwrap();
    let s = sys.status();
    assert!(s.commands > first_commands);
    assert_eq!(state(&s), ControllerState::Running);
    sys.into_processes().stop_and_check_clean();
}

#[test]
fn pliant_up_restart_restarts_a_killed_controller() {
    let _machine = tests::shared();
    let ns = TestNamespace::new("uprestart");
    let dir = tempfile::tempdir().unwrap();
    let a = args(&[
        "up",
        "--lockstep",
        "--restart",
        "-q",
        "--ns",
        &ns.ns,
        "--iceoryx2-prefix",
        &ns.prefix,
    ]);
    let mut up = ChildGuard::spawn("pliant-up", &bin("pliant"), &a, dir.path());
    let client = tests::target(&ns).connect("test").unwrap();
    let status = client.status().unwrap();
    let wait_status = |up: &mut ChildGuard, pred: &dyn Fn(&Status) -> bool| {
        let end = Instant::now() + WATCHDOG;
        loop {
            if let Ok(Some(s)) = status.take_next()
                && pred(&s)
            {
                return s;
            }
            assert!(
                up.try_wait().is_none(),
                "pliant up exited:\n{}",
                up.stderr_text()
            );
            assert!(
                Instant::now() < end,
                "no such status:\n{}",
                up.stderr_text()
            );
            std::thread::sleep(Duration::from_micros(200));
        }
    };
    wait_status(&mut up, &|s| {
        state(s) == ControllerState::Running && s.commands > 100
    });
    // pliant up prints the PIDs once all three have started.
    let end = Instant::now() + WATCHDOG;
    while !up.stderr_text().contains("pliant up: robot") {
        assert!(Instant::now() < end, "no PID lines:\n{}", up.stderr_text());
        std::thread::sleep(Duration::from_millis(10));
    }
    let pid: i32 = up
        .stderr_text()
        .lines()
        .find_map(|l| {
            let mut w = l.split_whitespace();
            (w.next() == Some("controller") && w.next() == Some("pid"))
                .then(|| w.next().unwrap().parse().unwrap())
        })
        .unwrap_or_else(|| panic!("no controller pid line in:\n{}", up.stderr_text()));
    // SAFETY: kill(2) on a process our child started.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    // A fresh controller: its command counter starts again.
    wait_status(&mut up, &|s| {
        state(s) == ControllerState::Running && s.commands < 50
    });
    wait_status(&mut up, &|s| s.commands > 200);
    assert!(
        up.stderr_text().contains("controller exited"),
        "{}",
        up.stderr_text()
    );
    drop(status);
    drop(client);
    up.signal(libc::SIGINT);
    let s = up.wait_timeout(WATCHDOG).expect("pliant up stops");
    assert!(s.success(), "{s}: {}", up.stderr_text());
    // The restarted controller's node start removed the killed one's files.
    assert_clean(&ns);
}
