//! `pliant up`, `status` and `set` as a user runs them: the supervisor starts
//! the three processes, shows their state, and stops all of them cleanly.
//! `pliant demo` run twice prints the same figures to the last digit and
//! draws the same plot (its inputs are scheduled at fixed device times).

use std::time::{Duration, Instant};
use tests::{ChildGuard, TestNamespace, args, assert_clean, bin, run_with_timeout};

fn start_up(ns: &TestNamespace, dir: &std::path::Path) -> ChildGuard {
    // The prefix reaches pliant up and, through the environment, its children.
    let a = args(&[
        "up",
        "--lockstep",
        "--ns",
        &ns.ns,
        "--iceoryx2-prefix",
        &ns.prefix,
    ]);
    ChildGuard::spawn("pliant-up", &bin("pliant"), &a, dir)
}

fn status(ns: &TestNamespace) -> std::process::Output {
    run_with_timeout(
        &bin("pliant"),
        &args(&["status", "--ns", &ns.ns, "--iceoryx2-prefix", &ns.prefix]),
        Duration::from_secs(60),
    )
}

/// Wait until `pliant status` lists the three processes alive and a status sample.
fn wait_all_alive(ns: &TestNamespace, up: &mut ChildGuard) -> String {
    let end = Instant::now() + Duration::from_secs(60);
    loop {
        if let Some(s) = up.try_wait() {
            panic!("pliant up exited ({s}):\n{}", up.stderr_text());
        }
        let out = status(ns);
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        let alive = text
            .lines()
            .filter(|l| l.trim_end().ends_with("alive"))
            .count();
        if out.status.success() && alive == 3 && text.contains("controller: Running") {
            return text;
        }
        assert!(
            Instant::now() < end,
            "not all alive:\n{text}\n{}",
            up.stderr_text()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The PID `pliant up` printed for `name`; waits for the line (the children
/// can be up before the supervisor has printed its table).
fn pid_of(up: &ChildGuard, name: &str) -> i32 {
    let end = Instant::now() + Duration::from_secs(30);
    loop {
        let stderr = up.stderr_text();
        let found = stderr.lines().find_map(|l| {
            let mut w = l.split_whitespace();
            (w.next() == Some(name) && w.next() == Some("pid"))
                .then(|| w.next().and_then(|p| p.parse().ok()))
                .flatten()
        });
        if let Some(pid) = found {
            return pid;
        }
        assert!(Instant::now() < end, "no pid line for {name} in:\n{stderr}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn up_status_set_and_a_clean_stop() {
    let _machine = tests::shared();
    let ns = TestNamespace::new("up");
    let dir = tempfile::tempdir().unwrap();
    let mut up = start_up(&ns, dir.path());
    let text = wait_all_alive(&ns, &mut up);
    for role in ["sim-plant", "hal", "controller"] {
        assert!(text.contains(role), "{text}");
    }
    assert!(
        text.contains(&format!("pliant/{}/hal/sensors", ns.ns)) && text.contains(" up"),
        "{text}"
    );
    let q = "0.1,0.3,3.14,-2.2,0.1,0.9,1.5";
    let out = run_with_timeout(
        &bin("pliant"),
        &args(&[
            "set",
            "--ns",
            &ns.ns,
            "--iceoryx2-prefix",
            &ns.prefix,
            "joint",
            q,
        ]),
        Duration::from_secs(60),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("setpoint accepted"));
    up.signal(libc::SIGINT);
    let s = up
        .wait_timeout(Duration::from_secs(30))
        .expect("pliant up stops on SIGINT");
    assert!(s.success(), "{s}: {}", up.stderr_text());
    assert!(up.stderr_text().contains("all processes stopped"));
    // Nothing of the namespace runs any more.
    assert_eq!(status(&ns).status.code(), Some(1));
    assert_clean(&ns);
}

#[test]
fn up_stops_everything_when_one_process_dies_and_says_which() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    let ns = TestNamespace::new("updie");
    let dir = tempfile::tempdir().unwrap();
    let mut up = start_up(&ns, dir.path());
    wait_all_alive(&ns, &mut up);
    let hal = pid_of(&up, "hal");
    // SAFETY: kill(2) on a process our child started.
    unsafe { libc::kill(hal, libc::SIGKILL) };
    let s = up
        .wait_timeout(Duration::from_secs(30))
        .expect("pliant up stops when a child dies");
    assert_eq!(s.code(), Some(1), "{}", up.stderr_text());
    let err = up.stderr_text();
    assert!(
        err.contains("hal exited") && err.contains("stopped the others"),
        "{err}"
    );
    let end = Instant::now() + Duration::from_secs(30);
    while status(&ns).status.code() != Some(1) {
        assert!(
            Instant::now() < end,
            "processes still alive after pliant up stopped"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    // The killed HAL left stale resources; the next start removes them, and
    // so does an explicit dead-node clean-up, which we run here.
    let mut cfg = wire::ipc::config(None).unwrap();
    wire::ipc::set_prefix(&mut cfg, &ns.prefix).unwrap();
    {
        let node = wire::ipc::open_node("cleanup", &cfg).unwrap();
        wire::ipc::cleanup_dead_nodes(&node);
    }
    assert_clean(&ns);
}

/// Issue 24: one control period. A system file at 2 ms (`[controller] dt`,
/// `[plant] control_period`) runs `pliant up --realtime` at 2 ms in all
/// three processes: the HAL ticks every 2 ms (the sensor stamps' spacing
/// and the period they carry), and the plant's device time keeps pace with
/// the wall clock (at 1 kHz it would run twice as fast: 2 ms per 1 ms tick).
#[test]
fn a_2_ms_system_file_runs_the_realtime_loop_at_2_ms() {
    let _machine = tests::exclusive();
    let ns = TestNamespace::new("up2ms");
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("system.toml");
    std::fs::write(
        &file,
        "[controller]\ndt = 0.002\n\n[plant]\ncontrol_period = 0.002\nsubsteps = 20\n",
    )
    .unwrap();
    let a = args(&[
        "up",
        "--realtime",
        "--config",
        file.to_str().unwrap(),
        "--ns",
        &ns.ns,
        "--iceoryx2-prefix",
        &ns.prefix,
    ]);
    let mut up = ChildGuard::spawn("pliant-up", &bin("pliant"), &a, dir.path());
    wait_all_alive(&ns, &mut up);
    let node = ns.node("up2ms-test");
    let sensors = wire::ipc::Receiver::create(
        &node,
        &wire::service::sensors(&ns.namespace()),
        wire::service::Buffer::All,
    )
    .unwrap();
    let truth = wire::ipc::Receiver::create(
        &node,
        &wire::service::truth(&ns.namespace()),
        wire::service::Buffer::All,
    )
    .unwrap();
    let (mut stamps, mut device) = (Vec::new(), Vec::new());
    let end = Instant::now() + Duration::from_millis(1500);
    while Instant::now() < end {
        while let Some(s) = sensors.take_next().unwrap() {
            assert_eq!(s.period_ns, 2_000_000, "sensor seq {}", s.seq);
            stamps.push((s.seq, s.stamp_ns));
        }
        while let Some(t) = truth.take_next().unwrap() {
            device.push((t.stamp_ns, t.device_time_ns));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(up.is_running(), "pliant up stopped:\n{}", up.stderr_text());
    // The stamps' spacing, between consecutive sequence numbers.
    let mut gaps: Vec<u64> = stamps
        .windows(2)
        .filter(|w| w[1].0 == w[0].0 + 1)
        .map(|w| w[1].1 - w[0].1)
        .collect();
    assert!(
        gaps.len() > 300,
        "{} consecutive sensor samples",
        gaps.len()
    );
    gaps.sort_unstable();
    let median = gaps[gaps.len() / 2];
    assert!(
        (1_800_000..=2_200_000).contains(&median),
        "median sensor spacing {median} ns, expected 2 ms"
    );
    // Device time against the monotonic clock, first to last truth seen.
    let (first, last) = (device[0], device[device.len() - 1]);
    let ratio = (last.1 - first.1) as f64 / (last.0 - first.0) as f64;
    assert!(
        (0.8..=1.25).contains(&ratio),
        "device time advanced {ratio:.3} s per wall second ({} truth samples)",
        device.len()
    );
    assert!(
        up.stderr_text().contains("realtime (2000 us period"),
        "{}",
        up.stderr_text()
    );
    drop((sensors, truth, node));
    up.signal(libc::SIGINT);
    let s = up
        .wait_timeout(Duration::from_secs(30))
        .expect("pliant up stops on SIGINT");
    assert!(s.success(), "{s}: {}", up.stderr_text());
    assert_clean(&ns);
}

/// One `pliant demo` in `dir` in namespace `ns`: (exit status, stdout,
/// stderr).
fn demo(ns: &TestNamespace, dir: &std::path::Path) -> (std::process::ExitStatus, String, String) {
    let argv = args(&["demo", "--ns", &ns.ns, "--plot", "demo.svg"]);
    let mut run = ChildGuard::spawn_env(
        "demo",
        &bin("pliant"),
        &argv,
        dir,
        &[("PLIANT_IOX2_PREFIX", ns.prefix.clone().into())],
    );
    let status = run.wait_timeout(Duration::from_secs(600));
    let (out, err) = (run.stdout_text(), run.stderr_text());
    let status = status.unwrap_or_else(|| panic!("pliant demo did not end in 600 s:\n{err}"));
    (status, out, err)
}

/// The HAL misses the demo reports on stderr (`..., N HAL misses`).
fn hal_misses(err: &str) -> u64 {
    let line = err
        .lines()
        .find(|l| l.starts_with("loop: "))
        .unwrap_or_else(|| panic!("no loop line:\n{err}"));
    let before = line.split(" HAL misses").next().unwrap();
    before.rsplit(' ').next().unwrap().parse().unwrap()
}

#[test]
fn demo_twice_prints_the_same_figures_to_the_last_digit() {
    let _machine = tests::shared();
    let ns = TestNamespace::new("demo2");
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let (s1, out1, err1) = demo(&ns, a.path());
    assert_eq!(s1.code(), Some(0), "{out1}\n{err1}");
    let (s2, out2, err2) = demo(&ns, b.path());
    assert_eq!(s2.code(), Some(0), "{out2}\n{err2}");
    println!("{out1}");
    // The table: a row per bound, every phase, figures to five digits.
    let rows = out1.lines().filter(|l| l.ends_with(" yes")).count();
    assert_eq!(rows, 16, "{out1}");
    for phase in [
        "hold",
        "joint step",
        "task move",
        "push",
        "release",
        "observer",
        "contact",
    ] {
        assert!(
            out1.lines().any(|l| l.starts_with(phase)),
            "no {phase} row:\n{out1}"
        );
    }
    let (m1, m2) = (hal_misses(&err1), hal_misses(&err2));
    // A HAL that gave up waiting for its controller (an overloaded
    // machine) held a current once: that run is not reproducible.
    if m1 == 0 && m2 == 0 {
        assert_eq!(out1, out2, "two demos printed different figures");
        let svg = |d: &tempfile::TempDir| std::fs::read(d.path().join("demo.svg")).unwrap();
        assert!(svg(&a) == svg(&b), "two demos drew different plots");
    } else {
        eprintln!("HAL misses ({m1}, {m2}): identity not checked");
    }
    assert_clean(&ns);
}
