//! The README's example system configuration, read out of README.md exactly
//! as written, is accepted by `pliant config check` and starts a whole
//! system with `pliant up --lockstep --config system.toml` (the harness adds
//! its own `--robot` and `--iceoryx2-prefix`); a bad file starts nothing and
//! `pliant up` says why on its last line.

use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::time::{Duration, Instant};

use system::Connect;
use tests::{ChildGuard, TestNamespace, args, assert_clean, bin};

/// The first ```toml block of README.md's "## Configuration" section.
fn readme_example() -> String {
    let readme = Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md");
    let text = std::fs::read_to_string(&readme).expect("README.md");
    let section = text
        .split("\n## Configuration\n")
        .nth(1)
        .expect("README has a '## Configuration' section");
    let section = section.split("\n## ").next().unwrap();
    let start = section
        .find("```toml\n")
        .expect("the Configuration section has a ```toml block")
        + "```toml\n".len();
    let len = section[start..].find("```").expect("the block ends");
    section[start..start + len].to_string()
}

/// Runs `pliant ARGS` in `dir` to completion (60 s watchdog): status, stdout, stderr.
fn pliant(dir: &Path, a: &[&str]) -> (ExitStatus, String, String) {
    let mut g = ChildGuard::spawn("pliant", &bin("pliant"), &args(a), dir);
    let s = g
        .wait_timeout(Duration::from_secs(60))
        .unwrap_or_else(|| panic!("pliant {a:?} did not finish:\n{}", g.stderr_text()));
    (s, g.stdout_text(), g.stderr_text())
}

fn write_example(dir: &Path) -> PathBuf {
    let file = dir.join("system.toml");
    std::fs::write(&file, readme_example()).unwrap();
    file
}

#[test]
fn readme_example_passes_config_check_and_show() {
    let dir = tempfile::tempdir().unwrap();
    write_example(dir.path());
    let (s, out, err) = pliant(dir.path(), &["config", "check", "system.toml"]);
    assert!(s.success(), "{s}: {out}{err}");
    assert!(out.contains("system.toml: OK"), "{out}");
    let (s, out, err) = pliant(dir.path(), &["config", "show", "system.toml"]);
    assert!(s.success(), "{s}: {err}");
    // The example's values, merged, with units in comments.
    assert!(out.contains("seed = 7"), "{out}");
    assert!(out.contains("frictionless = true"), "{out}");
    assert!(out.contains("dt = 0.001  # s"), "{out}");
    assert!(
        out.contains("current_limit = [8.0, 8.0, 8.0, 8.0, 4.0, 4.0, 4.0]  # A"),
        "{out}"
    );
    // What `show` prints is itself a valid system file with the same result.
    std::fs::write(dir.path().join("shown.toml"), &out).unwrap();
    let (s, out2, err) = pliant(dir.path(), &["config", "show", "shown.toml"]);
    assert!(s.success(), "{s}: {err}");
    assert_eq!(out2, out);
    let (s, defaults, _) = pliant(dir.path(), &["config", "show"]);
    assert!(s.success());
    assert!(defaults.contains("seed = 0") && defaults.contains("frictionless = false"));
}

fn status_text(ns: &TestNamespace, dir: &Path) -> (bool, String) {
    let (s, out, _) = pliant(
        dir,
        &["status", "--ns", &ns.ns, "--iceoryx2-prefix", &ns.prefix],
    );
    (s.success(), out)
}

#[test]
fn readme_example_starts_a_system_with_pliant_up() {
    // Three spinning processes: never beside a test that holds the machine.
    let _machine = tests::shared();
    let ns = TestNamespace::new("readmecfg");
    let dir = tempfile::tempdir().unwrap();
    write_example(dir.path());
    let a = [
        "up",
        "--lockstep",
        "--config",
        "system.toml",
        "--ns",
        &ns.ns,
        "--iceoryx2-prefix",
        &ns.prefix,
    ];
    let mut up = ChildGuard::spawn("pliant-up", &bin("pliant"), &args(&a), dir.path());
    // Running: three processes alive and the controller's status arriving;
    // advancing: the plant's time grows between two looks.
    let client = system::TargetArgs {
        robot: robots::DEFAULT_ROBOT.into(),
        ns: Some(ns.ns.clone()),
        iceoryx2_config: None,
        iceoryx2_prefix: Some(ns.prefix.clone()),
    }
    .connect("readme-config-test")
    .unwrap();
    let status = client.status().unwrap();
    let end = Instant::now() + Duration::from_secs(60);
    let mut first: Option<u64> = None;
    let mut latest: Option<u64> = None;
    loop {
        if let Some(s) = up.try_wait() {
            panic!("pliant up exited ({s}):\n{}", up.stderr_text());
        }
        while let Ok(Some(s)) = status.take_next() {
            if first.is_none() && s.device_time_ns > 0 {
                first = Some(s.device_time_ns);
            }
            latest = Some(s.device_time_ns);
        }
        // 50 ms of simulated time between the first and the latest status.
        if let (Some(t0), Some(t)) = (first, latest)
            && t > t0 + 50_000_000
        {
            break;
        }
        assert!(
            Instant::now() < end,
            "no advancing controller status (first {first:?}, latest {latest:?}):\n{}",
            up.stderr_text()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let (ok, text) = status_text(&ns, dir.path());
    assert!(ok && text.contains("controller: Running"), "{text}");
    assert_eq!(
        text.lines()
            .filter(|l| l.trim_end().ends_with("alive"))
            .count(),
        3,
        "{text}"
    );
    drop(status);
    drop(client);
    up.signal(libc::SIGINT);
    let s = up
        .wait_timeout(Duration::from_secs(30))
        .expect("pliant up stops on SIGINT");
    assert!(s.success(), "{s}: {}", up.stderr_text());
    let err = up.stderr_text();
    assert!(err.contains("all processes stopped"), "{err}");
    assert!(
        err.contains("seed 7") && err.contains("frictionless"),
        "the plant did not run the example's [plant] table:\n{err}"
    );
    assert_clean(&ns);
}

/// The README's example error: the ```text block after "`[plant] substeps = 1` gives".
fn readme_error_line() -> String {
    let readme = Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md");
    let text = std::fs::read_to_string(&readme).expect("README.md");
    let at = text
        .find("`[plant] substeps = 1` gives")
        .expect("README shows the substeps error");
    let rest = &text[at..];
    let start = rest.find("```text\n").expect("a ```text block") + "```text\n".len();
    let len = rest[start..].find("\n```").expect("the block ends");
    rest[start..start + len].to_string()
}

#[test]
fn a_bad_file_starts_nothing_and_up_says_why_last() {
    let ns = TestNamespace::new("badcfg");
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("system.toml"), "[plant]\nsubsteps = 1\n").unwrap();
    let (s, _, err) = pliant(
        dir.path(),
        &[
            "up",
            "--lockstep",
            "--config",
            "system.toml",
            "--ns",
            &ns.ns,
            "--iceoryx2-prefix",
            &ns.prefix,
        ],
    );
    assert_eq!(s.code(), Some(2), "{err}");
    let last = err.lines().last().unwrap_or_default();
    // Exactly the line the README shows.
    assert_eq!(last, readme_error_line(), "{err}");
    assert!(
        last.contains("system.toml, line 2")
            && last.contains("plant.substeps = 1")
            && last.contains("stability check")
            && last.contains("substeps >="),
        "{err}"
    );
    // Nothing was started: no process printed anything, nothing is alive.
    assert!(
        !err.contains(" pid ") && !err.contains("sim-plant:") && !err.contains("controller:"),
        "{err}"
    );
    let (ok, text) = status_text(&ns, dir.path());
    assert!(!ok, "{text}");
    let (s, out, err) = pliant(dir.path(), &["config", "check", "system.toml"]);
    assert_eq!(s.code(), Some(1), "{out}");
    assert!(
        err.contains("system.toml, line 2: plant.substeps = 1"),
        "{err}"
    );
    assert_clean(&ns);
}

#[test]
fn each_process_accepts_a_partial_file_of_its_own() {
    // What the issue found: a partial [plant] gave `missing field`. Each
    // binary merges its own file over the defaults by the same rule.
    let files = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = files.path().join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let plant = write("plant.toml", "[switches]\nfrictionless = true\n");
    let hal = write("hal.toml", "current_limit = [8, 8, 8, 8, 4, 4, 4]\n");
    let controller = write("controller.toml", "[gains]\nkd = 3.0\n");
    let extra = tests::Extra {
        plant: args(&["--config", &plant]),
        hal: args(&["--config", &hal]),
        controller: args(&["--config", &controller]),
    };
    let mut sys = tests::start("partialcfg", &extra);
    sys.wait_running(tests::STARTUP).unwrap();
    sys.advance(0.05).unwrap();
    let plant_err = sys.processes.child("sim-plant").stderr_text();
    assert!(plant_err.contains("switches: frictionless"), "{plant_err}");
    sys.into_processes().stop_and_check_clean();
}

/// The README's `[gripper]` block (the Franka section's) is the built-in
/// Panda's, key for key: what a user copies into a package is what runs.
#[test]
fn readme_gripper_block_is_the_built_in_pandas() {
    let readme = Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md");
    let text = std::fs::read_to_string(&readme).expect("README.md");
    let start = text
        .find("```toml\n[gripper]\n")
        .expect("README has a ```toml block of [gripper]")
        + "```toml\n".len();
    let len = text[start..].find("```").expect("the block ends");
    let table: toml::Table = toml::from_str(&text[start..start + len]).unwrap();
    let shown: robots::GripperSection = table["gripper"].clone().try_into().unwrap();
    let panda = robots::Package::builtin("panda").unwrap();
    assert_eq!(Some(shown), panda.gripper);
}
