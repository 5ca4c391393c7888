//! Issue 12, as a user meets it with the real binaries:
//! - `pliant set pose 5 0 0.4 1 0 0 0` (5 m from the base of a 1.2 m arm)
//!   is refused by the controller with the bound it breaks, `pliant set`
//!   exits non-zero, and the arm keeps holding;
//! - `pliant demo` and `pliant latency bench` leave nothing in /dev/shm or
//!   /tmp/iceoryx2: neither under the prefix they made for the run, nor in
//!   the total of their prefix family (`pdemo*`, `plbench*`).
//!
//! Needs the workspace's binaries (`cargo test --workspace` builds them).

use std::path::Path;
use std::time::Duration;

use tests::{ChildGuard, Extra, args, bin, run_with_timeout};

/// The arm's joints.
const N: usize = 7;

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn a_pose_out_of_reach_is_refused_and_the_arm_keeps_holding() {
    let _machine = tests::shared();
    let mut s = tests::start("reach", &Extra::default());
    s.wait_running(tests::STARTUP).unwrap();
    s.advance(0.2).unwrap();
    let q0 = s.truth().q;
    let before = s.status();
    let out = run_with_timeout(
        &bin("pliant"),
        &args(&[
            "set",
            "--ns",
            &s.processes.ns.ns,
            "--iceoryx2-prefix",
            &s.processes.ns.prefix,
            "--timeout",
            "20",
            "pose",
            "5",
            "0",
            "0.4",
            "1",
            "0",
            "0",
            "0",
        ]),
        Duration::from_secs(60),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    println!("pliant set pose 5 0 0.4 1 0 0 0: {:?}; {err}", out.status);
    // Refused by the controller (exit 1), not by the CLI (exit 2).
    assert_eq!(out.status.code(), Some(1), "{err}");
    for text in [
        "the controller refused the setpoint",
        "(5, 0, 0.4) m",
        "accepted: <=",
        "reach",
        "keeps its previous goal",
    ] {
        assert!(err.contains(text), "{text:?} not in {err}");
    }
    // The arm keeps holding where it was.
    let mut drift: f64 = 0.0;
    s.advance_with(1.0, |t| {
        drift = drift.max(max_abs_diff(&t.q[..N], &q0[..N]))
    })
    .unwrap();
    println!("after the refused pose: drift {drift:.2e} rad");
    assert!(drift <= 1e-3, "the arm moved: {drift} rad");
    let after = s.status();
    assert_eq!(after.setpoints_rejected, before.setpoints_rejected + 1);
    assert_eq!(after.setpoint_seq, before.setpoint_seq, "goal unchanged");
    // A reachable pose near the arm's is taken (the answer path works both ways).
    let p = after.x_n_position;
    let r = after.x_n_orientation;
    let near: Vec<String> = [p[0] + 0.02, p[1], p[2], r[0], r[1], r[2], r[3]]
        .iter()
        .map(|v| format!("{v:.9}"))
        .collect();
    let mut argv = args(&[
        "set",
        "--ns",
        &s.processes.ns.ns,
        "--iceoryx2-prefix",
        &s.processes.ns.prefix,
        "--timeout",
        "20",
        "pose",
    ]);
    argv.extend(near);
    let ok = run_with_timeout(&bin("pliant"), &argv, Duration::from_secs(60));
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    assert!(String::from_utf8_lossy(&ok.stdout).contains("setpoint accepted"));
    s.into_processes().stop_and_check_clean();
}

/// Entries (files and directories) under /dev/shm and /tmp/iceoryx2,
/// recursively, whose name starts with `prefix`.
fn entries(prefix: &str) -> Vec<String> {
    fn walk(dir: &Path, prefix: &str, out: &mut Vec<String>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if e.file_name().to_string_lossy().starts_with(prefix) {
                out.push(p.display().to_string());
            }
            if p.is_dir() {
                walk(&p, prefix, out);
            }
        }
    }
    let mut out = Vec::new();
    walk(Path::new("/dev/shm"), prefix, &mut out);
    walk(Path::new("/tmp/iceoryx2"), prefix, &mut out);
    out.sort();
    out
}

/// The iceoryx2 config of `prefix` (for the failure guard).
fn config(prefix: &str) -> wire::iceoryx2::config::Config {
    let mut cfg = wire::ipc::config(None).unwrap();
    wire::ipc::set_prefix(&mut cfg, prefix).unwrap();
    cfg
}

#[test]
fn demo_and_bench_leave_nothing_behind() {
    let _machine = tests::shared();
    // `pliant demo`: its per-run prefix is pdemo<pid>_.
    let family = "pdemo";
    let total_before = entries(family);
    let dir = tempfile::tempdir().unwrap();
    let plot = dir.path().join("demo.svg");
    let robot = format!("hyg{}", std::process::id());
    let argv = args(&["demo", "--ns", &robot, "--plot", plot.to_str().unwrap()]);
    // Dropped in order: the demo (stopped and reaped), then the guard that
    // gives its prefix back should the test fail half way.
    let mut run = (
        ChildGuard::spawn("demo", &bin("pliant"), &argv, dir.path()),
        None::<wire::ipc::PrefixGuard>,
    );
    let prefix =
        std::env::var("PLIANT_IOX2_PREFIX").unwrap_or_else(|_| format!("pdemo{}_", run.0.pid()));
    run.1 = Some(wire::ipc::PrefixGuard::new(&config(&prefix)));
    let status = run.0.wait_timeout(Duration::from_secs(300));
    let err = run.0.stderr_text();
    assert!(status.is_some(), "pliant demo did not end in 300 s:\n{err}");
    let status = status.unwrap();
    // 0: all bounds met, 1: a bound missed (reported), 2: it could not run.
    assert!(
        matches!(status.code(), Some(0 | 1)),
        "pliant demo: {status}\n{err}\n{}",
        run.0.stdout_text()
    );
    assert!(plot.exists(), "the demo ran to its end");
    let left = entries(&prefix);
    assert!(left.is_empty(), "pliant demo left under {prefix}: {left:?}");
    let total_after = entries(family);
    println!(
        "pliant demo ({status}): {} entries under {prefix}, {} -> {} under {family}*",
        left.len(),
        total_before.len(),
        total_after.len()
    );
    assert!(
        total_after.iter().all(|e| total_before.contains(e)),
        "new entries under {family}*: {total_after:?} (before: {total_before:?})"
    );

    // `pliant latency bench`: its prefix is plbench<pid>_<ns>_, reported in
    // its JSON.
    let family = "plbench";
    let total_before = entries(family);
    let json = dir.path().join("bench.json");
    let out = run_with_timeout(
        &bin("pliant"),
        &args(&[
            "latency",
            "bench",
            "--iterations",
            "200",
            "--json",
            json.to_str().unwrap(),
        ]),
        Duration::from_secs(120),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let prefix = report["iceoryx2_prefix"].as_str().unwrap().to_string();
    assert!(prefix.starts_with(family), "{prefix}");
    let left = entries(&prefix);
    assert!(left.is_empty(), "pliant latency bench left: {left:?}");
    let total_after = entries(family);
    println!(
        "pliant latency bench: {} entries under {prefix}, {} -> {} under {family}*",
        left.len(),
        total_before.len(),
        total_after.len()
    );
    assert!(
        total_after.iter().all(|e| total_before.contains(e)),
        "new entries under {family}*: {total_after:?} (before: {total_before:?})"
    );
}
