//! The example against a real system: `pliant up --lockstep` in a fresh
//! namespace and prefix, then `raw-subscriber` reads its status samples;
//! everything is stopped and nothing may be left in shared memory.
//! Needs the workspace's binaries (`cargo test --workspace` builds them).

use std::process::Command;
use std::time::Duration;

use test_support::{ChildGuard, TestNamespace, args, bin, run_command_with_timeout};

const EXAMPLE: &str = env!("CARGO_BIN_EXE_raw-subscriber");

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// `value` of the word `key=value` in `line`.
fn field<'a>(line: &'a str, key: &str) -> &'a str {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(key).and_then(|r| r.strip_prefix('=')))
        .unwrap_or_else(|| panic!("no {key}= in {line:?}"))
}

fn entries(list: &str) -> usize {
    list.trim_matches(['[', ']']).split(',').count()
}

#[test]
fn prints_status_samples_of_a_running_system() {
    let ns = TestNamespace::new("rawsub");
    let dir = tempfile::tempdir().unwrap();
    let mut a = args(&["up", "--lockstep", "--quiet"]);
    a.extend(ns.process_args());
    let mut up = ChildGuard::spawn("pliant-up", &bin("pliant"), &a, dir.path())
        .stop_with(libc::SIGINT, Duration::from_secs(30));

    // The prefix through the environment, as the Pliant processes read it.
    let mut cmd = Command::new(EXAMPLE);
    cmd.args(["--ns", &ns.ns, "--samples", "200", "--timeout", "120"])
        .env("PLIANT_IOX2_PREFIX", &ns.prefix);
    let out = run_command_with_timeout(cmd, Duration::from_secs(180));
    assert!(
        out.status.success(),
        "{}\npliant up:\n{}",
        text(&out.stderr),
        up.stderr_text()
    );
    let stdout = text(&out.stdout);
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 200, "{stdout}");
    let mut prev_seq = 0;
    for l in &lines {
        assert_eq!(field(l, "n_joints"), "7", "{l}");
        assert_eq!(entries(field(l, "q_n")), 7, "{l}");
        assert_eq!(entries(field(l, "tau_task")), 7, "{l}");
        assert!(
            ["waiting_for_sensors", "running"].contains(&field(l, "state")),
            "{l}"
        );
        let seq: u64 = field(l, "seq").parse().unwrap();
        assert!(seq > prev_seq, "seq goes up: {l}");
        prev_seq = seq;
    }
    let last = lines.last().unwrap();
    assert_eq!(field(last, "state"), "running", "{stdout}");
    assert_ne!(field(last, "hal"), "0x0000000000000000", "{last}");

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
fn says_so_when_nothing_runs_and_names_bad_values() {
    let ns = TestNamespace::new("rawsub_none");
    let out = run_command_with_timeout(
        {
            let mut c = Command::new(EXAMPLE);
            c.args(ns.process_args())
                .args(["--samples", "1", "--timeout", "1"]);
            c
        },
        Duration::from_secs(60),
    );
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.contains("is a Pliant system running"), "{err}");
    assert!(err.contains(&ns.ns), "{err}");

    let bad = run_command_with_timeout(
        {
            let mut c = Command::new(EXAMPLE);
            c.args(["--samples", "0"]);
            c
        },
        Duration::from_secs(60),
    );
    assert_eq!(bad.status.code(), Some(1));
    let err = text(&bad.stderr);
    assert!(
        err.contains("--samples \"0\"") && err.contains("1..=1000000"),
        "{err}"
    );
    ns.assert_clean();
}
