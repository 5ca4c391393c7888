//! The example in a running system: `pliant up --hal-cmd custom-hal` with
//! the real binaries; the controller reaches a joint setpoint through the
//! custom backend, the system stops cleanly and leaves no shared memory.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use system::Connect;
use tests::{ChildGuard, TestNamespace, args, assert_clean, bin, run_with_timeout};
use wire::{Setpoint, Truth};

/// Joint step of the setpoint, rad.
const STEP: f64 = 0.2;
/// Largest error left after the move, rad: a quarter of the step (the
/// plant has joint friction, which leaves a few centiradians; an arm that
/// did not follow the commands would stay a whole step away).
const TOLERANCE: f64 = 0.25 * STEP;

fn custom_hal() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_custom-hal"))
}

#[test]
// Long because it is one system run checked step by step: each check
// reads the state the previous step left, and a system per check would
// multiply the test's time.
fn pliant_up_runs_the_custom_backend_and_reaches_a_joint_setpoint() {
    let ns = TestNamespace::new("customhal");
    let dir = tempfile::tempdir().unwrap();
    let exe = custom_hal().display().to_string();
    let a = args(&[
        "up",
        "--hal-cmd",
        &exe,
        "--quiet",
        "--ns",
        &ns.ns,
        "--iceoryx2-prefix",
        &ns.prefix,
    ]);
    let mut up = ChildGuard::spawn("pliant-up", &bin("pliant"), &a, dir.path());
    let client = tests::target(&ns).connect("test").expect("test node");
    let status = client.status().expect("status reader");
    let truth = wire::ipc::Receiver::<Truth>::create(
        &client.node,
        &wire::service::truth(&client.ns),
        wire::service::Buffer::Latest,
    )
    .unwrap();
    let hang_guard = Instant::now() + Duration::from_secs(120);
    let latest = |what: &str, up: &mut ChildGuard| -> Truth {
        loop {
            if let Ok(Some(t)) = truth.recv_timeout(Duration::from_millis(50)) {
                return t;
            }
            if let Some(s) = up.try_wait() {
                panic!("pliant up exited ({s}):\n{}", up.stderr_text());
            }
            assert!(
                Instant::now() < hang_guard,
                "no truth ({what}):\n{}",
                up.stderr_text()
            );
        }
    };
    // Running: the controller has a HAL.
    loop {
        if let Ok(Some(s)) = status.recv_timeout(Duration::from_millis(50))
            && s.hal_instance_id != 0
            && s.commands > 10
        {
            break;
        }
        if let Some(s) = up.try_wait() {
            panic!("pliant up exited ({s}):\n{}", up.stderr_text());
        }
        assert!(
            Instant::now() < hang_guard,
            "controller never ran:\n{}",
            up.stderr_text()
        );
    }
    let t0 = latest("start", &mut up);
    let n = t0.n_joints as usize;
    let q_d: Vec<f64> = (0..n)
        .map(|i| t0.q[i] + if i % 2 == 0 { STEP } else { -STEP })
        .collect();
    let answer = client
        .send_setpoint(
            Setpoint::joint(&q_d, None).unwrap(),
            Duration::from_secs(20),
        )
        .expect("controller answers");
    assert_eq!(answer, system::SetpointAnswer::Accepted);
    // Until 5 s of simulated time passed (lockstep: simulated, not wall, time).
    let mut t = latest("moving", &mut up);
    while t.device_time_ns < t0.device_time_ns + 5_000_000_000 {
        t = latest("moving", &mut up);
    }
    let err = t.q[..n]
        .iter()
        .zip(&q_d)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!("custom backend: max |q - q_d| = {err:.3e} rad after 5 s");
    assert!(
        err < TOLERANCE,
        "joint error {err} rad through the custom backend:\n{}",
        up.stderr_text()
    );
    // `pliant status` names the HAL's category; up's log names the backend.
    let out = run_with_timeout(
        &bin("pliant"),
        &args(&["status", "--ns", &ns.ns, "--iceoryx2-prefix", &ns.prefix]),
        Duration::from_secs(60),
    );
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success() && text.contains("(sim)"), "{text}");
    drop(truth);
    drop(status);
    drop(client);

    up.signal(libc::SIGINT);
    let s = up
        .wait_timeout(Duration::from_secs(30))
        .expect("pliant up stops on SIGINT");
    let err = up.stderr_text();
    assert!(s.success(), "{s}: {err}");
    assert!(err.contains("hal: backend calibrated-sim (sim)"), "{err}");
    assert!(err.contains("all processes stopped"), "{err}");
    assert_clean(&ns);
}

#[test]
fn a_missing_hal_cmd_is_refused_before_anything_starts() {
    let ns = TestNamespace::new("customhalmissing");
    let out = run_with_timeout(
        &bin("pliant"),
        &args(&[
            "up",
            "--hal-cmd",
            "/nonexistent/custom-hal",
            "--ns",
            &ns.ns,
            "--iceoryx2-prefix",
            &ns.prefix,
        ]),
        Duration::from_secs(60),
    );
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--hal-cmd /nonexistent/custom-hal: no such program"),
        "{err}"
    );
    assert!(!err.contains("pid"), "something started: {err}");
    assert_clean(&ns);
}
