//! `pliant up --hal kortex-emulated`: the whole system through the real
//! Kortex backend (`hal --backend kortex`) against `pliant kortex-emulator`
//! on loopback sockets, as a user runs it.

use std::time::{Duration, Instant};

use system::Connect;
use tests::{ChildGuard, TestNamespace, args, assert_clean, bin, run_with_timeout, swap_hal};

/// Simulated periods (1 ms each) the arm must hold for: ~2 s.
const HOLD_PERIODS: u64 = 2000;
/// Largest drift of the measured link position q_s allowed while holding, rad.
const HOLD_TOLERANCE_RAD: f64 = 1e-3;

#[test]
// Long because it is one system run checked step by step: each check
// reads the state the previous step left, and a system per check would
// multiply the test's time.
fn up_with_the_emulated_gen3_runs_holds_and_stops_cleanly() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    let ns = TestNamespace::new("kup");
    let dir = tempfile::tempdir().unwrap();
    let a = args(&[
        "up",
        "--hal",
        "kortex-emulated",
        "--quiet",
        "--ns",
        &ns.ns,
        "--iceoryx2-prefix",
        &ns.prefix,
    ]);
    let mut up = ChildGuard::spawn("pliant-up", &bin("pliant"), &a, dir.path());
    let client = tests::target(&ns).connect("test").expect("test node");
    let status = client.status().expect("status reader");
    let sensors = wire::ipc::Receiver::<wire::Sensors>::create(
        &client.node,
        &wire::service::sensors(&client.ns),
        wire::service::Buffer::All,
    )
    .expect("sensors reader");

    // `pliant status` (a separate process) sees the controller running.
    let hang_guard = Instant::now() + Duration::from_secs(120);
    loop {
        if let Some(s) = up.try_wait() {
            panic!("pliant up exited ({s}):\n{}", up.stderr_text());
        }
        let out = run_with_timeout(
            &bin("pliant"),
            &args(&["status", "--ns", &ns.ns, "--iceoryx2-prefix", &ns.prefix]),
            Duration::from_secs(60),
        );
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        if out.status.success() && text.contains("controller: Running") {
            assert!(
                text.contains("(real)"),
                "HAL is not the kortex one:\n{text}"
            );
            break;
        }
        assert!(
            Instant::now() < hang_guard,
            "controller not running:\n{text}\n{}",
            up.stderr_text()
        );
        std::thread::sleep(Duration::from_millis(100));
    }

    // Hold: q_s (the emulator's feedback, through the backend) stays at its
    // first value while the controller's commands advance by HOLD_PERIODS.
    let mut q_first: Option<Vec<f64>> = None;
    let mut first: Option<u64> = None;
    let mut max_drift = 0.0f64;
    let mut last_commands = 0u64;
    let mut samples = 0u64;
    loop {
        while let Ok(Some(s)) = status.take_next() {
            if first.is_none() {
                first = Some(s.commands);
            }
            assert!(
                s.commands >= last_commands,
                "commands went back: {} -> {}",
                last_commands,
                s.commands
            );
            last_commands = s.commands;
        }
        while let Ok(Some(s)) = sensors.take_next() {
            let q = &s.q_s[..s.n_joints as usize];
            samples += 1;
            match &q_first {
                None => q_first = Some(q.to_vec()),
                Some(q0) => {
                    let d = q
                        .iter()
                        .zip(q0)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max);
                    max_drift = max_drift.max(d);
                }
            }
        }
        if let Some(c0) = first
            && last_commands >= c0 + HOLD_PERIODS
        {
            break;
        }
        if let Some(s) = up.try_wait() {
            panic!("pliant up exited ({s}):\n{}", up.stderr_text());
        }
        assert!(
            Instant::now() < hang_guard,
            "commands stalled at {last_commands}:\n{}",
            up.stderr_text()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(samples > 0, "no sensors sample seen");
    assert!(
        max_drift < HOLD_TOLERANCE_RAD,
        "arm drifted {max_drift:.2e} rad over {HOLD_PERIODS} periods ({samples} samples)"
    );
    // The same arm through the sim backend: swap while the controller runs.
    let sw = swap_hal(&ns, &["--to", "sim"], || up.stderr_text());
    println!("kortex -> sim: {}", sw.report);
    let new_id = sw.hal_id("new_hal");
    let end = Instant::now() + Duration::from_secs(60);
    loop {
        if let Ok(Some(s)) = sensors.take_next()
            && s.hal_instance_id == new_id
        {
            assert_eq!(s.backend_kind, wire::BackendKind::Sim.code());
            break;
        }
        assert!(
            Instant::now() < end,
            "no sensors from the sim HAL:\n{}",
            up.stderr_text()
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    drop(sensors);
    drop(status);
    drop(client);

    up.signal(libc::SIGINT);
    let s = up
        .wait_timeout(Duration::from_secs(30))
        .expect("pliant up stops on SIGINT");
    let err = up.stderr_text();
    assert!(s.success(), "{s}: {err}");
    assert!(err.contains("all processes stopped"), "{err}");
    // The emulator's own summary: it was driven in low-level servoing (its
    // active periods count effort commands it applied), never faulted, and
    // ended where it started.
    let summary = err
        .lines()
        .find(|l| l.starts_with("kortex-emulator: stopped:"))
        .unwrap_or_else(|| panic!("no emulator summary in:\n{err}"));
    assert!(!summary.contains("FAULTED"), "{summary}");
    let active: u64 = summary
        .split(", ")
        .find_map(|p| p.strip_suffix(" active periods"))
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no active periods in: {summary}"));
    assert!(active >= HOLD_PERIODS, "{summary}");
    let drift: f64 = summary
        .split("max |q - q0| = ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no drift in: {summary}"));
    assert!(drift < HOLD_TOLERANCE_RAD, "{summary}");
    // The kortex HAL was released to the sim HAL; the sim HAL stopped on the signal.
    assert!(
        err.contains("hal: stopped (released to a successor)"),
        "{err}"
    );
    assert!(err.contains("hal: stopped (stop requested)"), "{err}");
    assert_clean(&ns);
}
