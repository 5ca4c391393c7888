//! The harness itself: guarded children stop and report, namespaces are
//! unique and give their prefix back, watchdogs fire.

use std::time::Duration;

use test_support::{ChildGuard, TestNamespace, args, run_with_timeout, wait_until};

#[test]
fn namespaces_are_unique_and_leave_nothing() {
    let a = TestNamespace::new("a");
    let b = TestNamespace::new("b");
    assert_ne!(a.prefix, b.prefix);
    assert_ne!(a.ns, b.ns);
    {
        let _node = a.node("harness");
        assert!(!a.leftovers().is_empty(), "a live node has files");
    }
    a.assert_used_and_clean();
    assert!(b.leftovers().is_empty());
}

#[test]
fn a_child_is_stopped_on_drop_and_its_output_captured() {
    let dir = tempfile::tempdir().unwrap();
    let sh = std::path::Path::new("/bin/sh");
    let mut g = ChildGuard::spawn(
        "sleeper",
        sh,
        &args(&["-c", "echo started; echo oops >&2; exec sleep 600"]),
        dir.path(),
    );
    wait_until(
        Duration::from_secs(20),
        || "no output".into(),
        || g.stdout_text() == "started\n",
    );
    assert!(g.is_running());
    assert!(g.stderr_text().contains("oops"));
    let s = g.stop().expect("reaped");
    assert!(!s.success(), "killed by SIGTERM: {s}");
    assert_eq!(g.pid(), 0);
    assert!(!g.signal(libc::SIGTERM), "a reaped child is not signalled");
}

#[test]
fn run_with_timeout_captures_and_the_watchdog_fires() {
    let out = run_with_timeout(
        std::path::Path::new("/bin/sh"),
        &args(&["-c", "echo out; echo err >&2; exit 3"]),
        Duration::from_secs(20),
    );
    assert_eq!(out.status.code(), Some(3));
    assert_eq!(out.stdout, b"out\n");
    assert_eq!(out.stderr, b"err\n");
    let hung = std::panic::catch_unwind(|| {
        run_with_timeout(
            std::path::Path::new("/bin/sleep"),
            &args(&["600"]),
            Duration::from_millis(200),
        )
    });
    assert!(hung.is_err(), "a hung child makes the test fail");
}
