//! The example law as the controller process of a real system: `pliant up
//! --controller-cmd <custom-law>` in a namespace and iceoryx2 prefix of its
//! own, a joint goal sent with `pliant set`, the plant's truth sample read
//! until the arm is there, a task goal refused through the whole system,
//! then a clean stop that leaves nothing in shared memory.
//!
//! Needs the workspace's binaries (`pliant`, `sim-plant`, `hal`):
//! `cargo test --workspace` builds them, or `cargo build` first.

use std::path::Path;
use std::time::{Duration, Instant};

use system::Connect;
use tests::{ChildGuard, TestNamespace, args, assert_clean, bin, run_with_timeout};
use wire::service::{self, Buffer};

/// The arm must settle within this of the goal on every joint, rad: with
/// no friction compensation a PD stops where the breakaway friction (2.6 Nm
/// proximal, 1.3 Nm wrist, sim-plant's Gen3 defaults) balances K_p (20 /
/// 10 Nm/rad): 0.13 rad, plus 0.01 rad for joint elasticity and sensing.
const BOUND: f64 = 0.14;

/// The commanded step per joint, rad (within setpoint_step.max_joint = 0.5).
const STEP: f64 = 0.3;

/// Simulated time given to the move, s.
const SETTLE_S: f64 = 4.0;

fn pliant(ns: &TestNamespace, a: &[&str]) -> std::process::Output {
    let mut all = args(a);
    all.splice(
        1..1,
        args(&["--ns", &ns.ns, "--iceoryx2-prefix", &ns.prefix]),
    );
    run_with_timeout(&bin("pliant"), &all, Duration::from_secs(60))
}

fn start_up(ns: &TestNamespace, dir: &Path) -> ChildGuard {
    let law = env!("CARGO_BIN_EXE_custom-law");
    let a = args(&[
        "up",
        "--lockstep",
        "--ns",
        &ns.ns,
        "--iceoryx2-prefix",
        &ns.prefix,
        "--controller-cmd",
        law,
    ]);
    ChildGuard::spawn("pliant-up", &bin("pliant"), &a, dir)
}

/// Waits until `pliant status` reports the controller running.
fn wait_running(ns: &TestNamespace, up: &mut ChildGuard) {
    let end = Instant::now() + Duration::from_secs(60);
    loop {
        if let Some(s) = up.try_wait() {
            panic!("pliant up exited ({s}):\n{}", up.stderr_text());
        }
        let out = pliant(ns, &["status"]);
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        if out.status.success() && text.contains("controller: Running") {
            return;
        }
        assert!(
            Instant::now() < end,
            "controller not running:\n{text}\n{}",
            up.stderr_text()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn a_custom_law_runs_a_pliant_up_system_and_reaches_a_joint_goal() {
    let ns = TestNamespace::new("customlaw");
    let dir = tempfile::tempdir().unwrap();
    let mut up = start_up(&ns, dir.path());
    wait_running(&ns, &mut up);
    // The controller process is the example's binary, running its own law.
    let err = up.stderr_text();
    assert!(
        err.contains("controller: law joint PD with gravity compensation"),
        "{err}"
    );

    let client = tests::target(&ns).connect("test").expect("test node");
    let truth = wire::ipc::Receiver::<wire::Truth>::create(
        &client.node,
        &service::truth(&client.ns),
        Buffer::Latest,
    )
    .unwrap();
    let latest = |up: &mut ChildGuard| -> wire::Truth {
        let end = Instant::now() + Duration::from_secs(60);
        loop {
            if let Some(s) = up.try_wait() {
                panic!("pliant up exited ({s}):\n{}", up.stderr_text());
            }
            if let Ok(Some(t)) = truth.recv_timeout(Duration::from_millis(100)) {
                return t;
            }
            assert!(Instant::now() < end, "no truth sample");
        }
    };

    let t0 = latest(&mut up);
    // Towards zero on every joint (up at 0): inside symmetric joint limits.
    // From the Gen3 start pose this is the README's goal.
    let goal: Vec<f64> = t0
        .q()
        .iter()
        .map(|&q| if q > 0.0 { q - STEP } else { q + STEP })
        .collect();
    let csv = goal
        .iter()
        .map(|q| q.to_string())
        .collect::<Vec<_>>()
        .join(",");
    let out = pliant(&ns, &["set", "joint", &csv]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && stdout.contains("setpoint accepted"),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let t_set = latest(&mut up).device_time_ns as f64 * 1e-9;

    // The law takes joint goals only: a pose is refused, with the reason.
    let out = pliant(
        &ns,
        &["set", "pose", "0.4", "0.0", "0.4", "1", "0", "0", "0"],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("accepts joint setpoints only"), "{stderr}");

    let end = Instant::now() + Duration::from_secs(120);
    let t = loop {
        let t = latest(&mut up);
        if t.device_time_ns as f64 * 1e-9 >= t_set + SETTLE_S {
            break t;
        }
        assert!(Instant::now() < end, "the simulation stopped advancing");
    };
    for (i, (&q, &q_d)) in t.q().iter().zip(&goal).enumerate() {
        assert!(
            (q - q_d).abs() <= BOUND,
            "joint {i}: q = {q}, goal {q_d} (start {}): error {} > {BOUND} rad",
            t0.q()[i],
            (q - q_d).abs()
        );
    }

    up.signal(libc::SIGINT);
    let s = up
        .wait_timeout(Duration::from_secs(30))
        .expect("pliant up stops on SIGINT");
    assert!(s.success(), "{s}: {}", up.stderr_text());
    assert!(up.stderr_text().contains("all processes stopped"));
    drop(truth);
    drop(client);
    assert_eq!(pliant(&ns, &["status"]).status.code(), Some(1));
    assert_clean(&ns);
}

#[test]
fn pliant_up_refuses_a_controller_cmd_that_is_not_a_program() {
    let ns = TestNamespace::new("customlawbad");
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no-such-law");
    let out = run_with_timeout(
        &bin("pliant"),
        &args(&[
            "up",
            "--lockstep",
            "--ns",
            &ns.ns,
            "--iceoryx2-prefix",
            &ns.prefix,
            "--controller-cmd",
            &missing.display().to_string(),
        ]),
        Duration::from_secs(60),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--controller-cmd") && stderr.contains("no-such-law"),
        "{stderr}"
    );
    // Nothing started: no process of the namespace is alive.
    assert_eq!(pliant(&ns, &["status"]).status.code(), Some(1));
    assert_clean(&ns);
}
