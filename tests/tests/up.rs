//! `pliant up`, `status` and `set` as a user runs them: the supervisor starts
//! the three processes, shows their state, and stops all of them cleanly.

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
