//! The example against a real system: `pliant up --lockstep` in a fresh
//! namespace and prefix, then `hot-swap` replaces its HAL; the report must
//! name a new instance, the controller must run with it, and `pliant up`
//! must have handed over and reaped the old HAL. Everything is stopped and
//! nothing may be left in shared memory.
//! Needs the workspace's binaries (`cargo test --workspace` builds them).

use std::process::Command;
use std::time::Duration;

use test_support::{ChildGuard, TestNamespace, args, bin, run_command_with_timeout, wait_until};

const EXAMPLE: &str = env!("CARGO_BIN_EXE_hot-swap");

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// `value` of the word `key=value` in `line`.
fn field<'a>(line: &'a str, key: &str) -> &'a str {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(key).and_then(|r| r.strip_prefix('=')))
        .unwrap_or_else(|| panic!("no {key}= in {line:?}"))
}

fn hex(v: &str) -> u64 {
    u64::from_str_radix(v.trim_start_matches("0x"), 16).unwrap_or_else(|e| panic!("{v}: {e}"))
}

#[test]
fn swaps_the_hal_under_a_running_controller() {
    let ns = TestNamespace::new("hotswap");
    let dir = tempfile::tempdir().unwrap();
    let mut a = args(&["up", "--lockstep", "--quiet"]);
    a.extend(ns.process_args());
    let mut up = ChildGuard::spawn("pliant-up", &bin("pliant"), &a, dir.path())
        .stop_with(libc::SIGINT, Duration::from_secs(30));

    let mut cmd = Command::new(EXAMPLE);
    cmd.args(ns.process_args())
        .args(["--timeout", "120", "--settle", "50"]);
    let out = run_command_with_timeout(cmd, Duration::from_secs(180));
    assert!(
        out.status.success(),
        "{}\npliant up:\n{}",
        text(&out.stderr),
        up.stderr_text()
    );
    let stdout = text(&out.stdout);
    let report = stdout
        .lines()
        .find(|l| l.starts_with("old_hal="))
        .unwrap_or_else(|| panic!("no report line in {stdout:?}"));
    let (old, new) = (hex(field(report, "old_hal")), hex(field(report, "new_hal")));
    assert_ne!(old, 0, "{report}");
    assert_ne!(new, 0, "{report}");
    assert_ne!(old, new, "{report}");
    assert_eq!(field(report, "controller"), "running", "{report}");
    assert_eq!(hex(field(report, "status_hal")), new, "{report}");
    assert!(field(report, "statuses_new_hal").parse::<u64>().unwrap() >= 50);
    assert!(field(report, "sensors_new_hal").parse::<u64>().unwrap() > 0);

    // The supervisor handed over and the old HAL exited cleanly.
    wait_until(
        Duration::from_secs(60),
        || format!("no clean handover in:\n{}", up.stderr_text()),
        || {
            let e = up.stderr_text();
            e.contains("HAL handed over")
                && e.contains("exited after the handover (exit status: 0)")
        },
    );
    assert!(up.try_wait().is_none(), "pliant up kept running");

    up.signal(libc::SIGINT);
    let s = up
        .wait_timeout(Duration::from_secs(30))
        .expect("pliant up stops on SIGINT");
    assert!(s.success(), "{s}: {}", up.stderr_text());
    drop(up);
    // pliant up gives the prefix back itself on exit: only check.
    ns.assert_clean();
}

#[test]
fn refuses_without_a_supervisor_and_names_bad_values() {
    let ns = TestNamespace::new("hotswap_none");
    let mut c = Command::new(EXAMPLE);
    c.args(ns.process_args()).args(["--timeout", "1"]);
    let out = run_command_with_timeout(c, Duration::from_secs(60));
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.contains("no controller following a HAL"), "{err}");
    assert!(err.contains(&ns.ns), "{err}");

    let mut c = Command::new(EXAMPLE);
    c.args(["--settle", "0"]);
    let bad = run_command_with_timeout(c, Duration::from_secs(60));
    assert_eq!(bad.status.code(), Some(1));
    let err = text(&bad.stderr);
    assert!(
        err.contains("--settle \"0\"") && err.contains("1..=100000"),
        "{err}"
    );
    ns.assert_clean();
}
