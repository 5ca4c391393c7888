//! The README's `pliant demo --robot panda --hal franka-emulated` line, run
//! exactly as written: the demo's phases in real time through the franka
//! backend and the emulated arm, every phase within its bound. Its own
//! test, so that its 24 s of real time run beside the other tests (its
//! processes at the SCHED_FIFO priority the line gives them) and not in
//! the README test, which has the machine alone; that test leaves every
//! line marked `run by tests/tests/franka_demo.rs` to this one.

use std::ffi::OsString;
use std::time::Duration;

use tests::readme::{self, COMMAND_LANGS};
use tests::{ChildGuard, TestNamespace, assert_clean, bin};

/// The mark on the README line this test runs.
const MARK: &str = "run by tests/tests/franka_demo.rs";

#[test]
fn the_readme_demo_through_the_franka_backend_meets_every_bound() {
    let _machine = tests::shared();
    let mut lines = Vec::new();
    for b in readme::all_blocks()
        .into_iter()
        .filter(|b| COMMAND_LANGS.contains(&b.lang.as_str()))
    {
        for c in readme::commands(&b).unwrap() {
            if c.comment.as_deref().is_some_and(|m| m.contains(MARK)) {
                lines.push(c);
            }
        }
    }
    let [c] = lines.as_slice() else {
        panic!(
            "README.md has {} lines marked `{MARK}`: accepted one",
            lines.len()
        );
    };
    let [words] = c.list.as_slice() else {
        panic!("README line {}: one simple command expected", c.line);
    };
    assert_eq!(words[0], "pliant", "README line {}", c.line);
    assert!(
        words.windows(2).any(|w| w == ["--hal", "franka-emulated"]),
        "README line {}: {}",
        c.line,
        c.source
    );
    let ns = TestNamespace::new("fdemo");
    let dir = tempfile::tempdir().unwrap();
    let env = [("PLIANT_IOX2_PREFIX", OsString::from(&ns.prefix))];
    let mut g = ChildGuard::spawn_env("pliant-demo", &bin("pliant"), &words[1..], dir.path(), &env);
    let status = g
        .wait_timeout(Duration::from_secs(180))
        .unwrap_or_else(|| panic!("the demo hung:\n{}", g.stderr_text()));
    let (out, err) = (g.stdout_text(), g.stderr_text());
    println!("{out}");
    assert!(status.success(), "{status}:\n{out}\n{err}");
    assert!(out.contains("all phases met their bounds"), "{out}");
    // Every phase of the real-arm list, none of the observer-off ones.
    for phase in [
        "hold",
        "joint step",
        "observer",
        "task move",
        "push",
        "release",
    ] {
        assert!(
            out.lines().any(|l| l.starts_with(phase)),
            "no {phase} row:\n{out}"
        );
    }
    assert!(!out.contains("observer off"), "{out}");
    // Through the backend: the emulator served one client and stopped it
    // without a reflex.
    let summary = err
        .lines()
        .find(|l| l.starts_with("franka-emulator: stopped:"))
        .unwrap_or_else(|| panic!("no emulator summary in:\n{err}"));
    assert!(summary.contains("1 clients"), "{summary}");
    assert!(summary.contains(" 0 reflexes"), "{summary}");
    assert!(dir.path().join("pliant-demo.svg").exists());
    drop(g);
    assert_clean(&ns);
}
