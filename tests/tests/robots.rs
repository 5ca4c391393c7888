//! Issue 14 as a user meets it, with the real binaries: the built-in Panda
//! runs the demo; `pliant robot init` on four public arm URDFs (UR5e
//! 6-DOF, KUKA LBR iiwa 14, UFACTORY xArm6 and the 5-DOF SO-101, Pliant's
//! own files written from their published figures, `tests/fixtures/urdf/`)
//! and on the Panda with its hand as the end frame writes packages that
//! `pliant demo --robot DIR` passes without edits, its contact phase
//! included (issue 28).
//!
//! Each demo runs under an iceoryx2 prefix of its own and the test gives
//! the prefix back (and kills the demo) on every way out. The demos run one
//! at a time (three processes each, up to 32 plant substeps per period):
//! four at once on a 2-core machine only measure the scheduler.

use std::path::{Path, PathBuf};
use std::time::Duration;

use tests::{ChildGuard, args, bin};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/urdf")
        .join(name)
}

/// The iceoryx2 config of `prefix`.
fn config(prefix: &str) -> wire::iceoryx2::config::Config {
    let mut cfg = wire::ipc::config(None).unwrap();
    wire::ipc::set_prefix(&mut cfg, prefix).unwrap();
    cfg
}

/// One demo at a time.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// `pliant demo --robot ROBOT` exits 0; returns its table (stdout).
fn demo(robot: &str, tag: &str, dir: &Path) -> String {
    let (code, out, err) = demo_run(robot, tag, dir);
    assert_eq!(code, Some(0), "pliant demo --robot {robot}:\n{out}\n{err}");
    out
}

/// `pliant demo --robot ROBOT` to its end: exit code, table, stderr.
fn demo_run(robot: &str, tag: &str, dir: &Path) -> (Option<i32>, String, String) {
    // Beside other shared holders, never beside a real-time test that
    // holds the machine alone (a lockstep demo spins both cores).
    let _machine = tests::shared();
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let prefix = format!("trob{tag}{}_", std::process::id());
    // As the README runs it: the plot goes to the working directory.
    let plot = dir.join("pliant-demo.svg");
    let argv = args(&["demo", "--robot", robot]);
    // Dropped in order: the demo (killed and reaped), then the prefix guard.
    let mut run = (
        ChildGuard::spawn_env(
            &format!("demo-{tag}"),
            &bin("pliant"),
            &argv,
            dir,
            &[("PLIANT_IOX2_PREFIX", prefix.clone().into())],
        ),
        wire::ipc::PrefixGuard::new(&config(&prefix)),
    );
    let status = run.0.wait_timeout(Duration::from_secs(600));
    let (out, err) = (run.0.stdout_text(), run.0.stderr_text());
    assert!(
        status.is_some(),
        "pliant demo --robot {robot} did not end in 600 s:\n{err}"
    );
    assert!(plot.exists());
    println!("pliant demo --robot {robot}:\n{out}");
    (status.unwrap().code(), out, err)
}

/// `pliant robot init URDF --out DIR [EXTRA...]`, expected to succeed.
fn init(urdf: &Path, out: &Path, extra: &[&str]) -> String {
    let o = std::process::Command::new(bin("pliant"))
        .args(["robot", "init"])
        .arg(urdf)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        o.status.success(),
        "pliant robot init {}: {}\n{text}\n{}",
        urdf.display(),
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    text
}

#[test]
fn the_builtin_panda_passes_the_demo() {
    let dir = tempfile::tempdir().unwrap();
    let (code, out, err) = demo_run("panda", "panda", dir.path());
    assert_eq!(code, Some(0), "{out}\n{err}");
    // The built-in package's plant: the Panda's 7 joints.
    assert!(err.contains("sim-plant: robot panda, 7 joints"), "{err}");
    assert!(out.contains("all phases met their bounds"), "{out}");
}

fn init_then_demo(urdf: &str, joints: usize) {
    init_then_demo_from(&fixture(urdf), joints, &[]);
}

fn init_then_demo_from(path: &Path, joints: usize, extra: &[&str]) {
    let (dir, pkg, tag) = init_package(path, joints, extra);
    demo(pkg.to_str().unwrap(), &tag, dir.path());
}

/// `pliant robot init` on `path` into a new folder: (the folder, the
/// package, a tag for the demo's prefix), the report checked.
fn init_package(
    path: &Path,
    joints: usize,
    extra: &[&str],
) -> (tempfile::TempDir, PathBuf, String) {
    let urdf = path.file_name().unwrap().to_str().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let pkg = dir.path().join("pkg");
    let report = init(path, &pkg, extra);
    println!("{report}");
    assert!(pkg.join("robot.toml").is_file() && pkg.join(urdf).is_file());
    assert!(
        report.contains(&format!("{joints} driven joints")),
        "{report}"
    );
    assert!(report.contains("observer bound"), "{report}");
    // The package reads back with the joint count the URDF has.
    let p = robots::Package::from_dir(&pkg).unwrap();
    assert_eq!(p.robot.home.len(), joints);
    let tag = urdf
        .trim_end_matches(".urdf")
        .replace(|c: char| !c.is_ascii_alphanumeric(), "");
    (dir, pkg, tag)
}

#[test]
fn init_then_demo_ur5e_six_joints() {
    init_then_demo("ur5e.urdf", 6);
}

#[test]
fn init_then_demo_iiwa14() {
    init_then_demo("iiwa14.urdf", 7);
}

#[test]
fn init_then_demo_xarm6() {
    init_then_demo("xarm6.urdf", 6);
}

/// Issue 28's first arm: the SO-101 of example-robot-data, 5 joints of
/// 10 Nm, its jaw locked (off the chain to `--end-frame
/// gripper_frame_link`). Its push is read against the stiffness its 5
/// joints realise of K_tp (`tools::demo::push_stiffness`), its contact
/// goals are poses it can take (`tools::contact_phase::reachable`), and
/// its friction has no Stribeck dip (`robot init` derives breakaway =
/// Coulomb): with the Gen3's 1.3 × Coulomb, the shoulder_lift joint,
/// creeping as the arm slides, stuck and slipped at the friction
/// observer's rate and hopped the wrist off the table (smallest force
/// 0 N, ripple 4.0 N for a 0.8 N press; 0.50 N and 0.70 N without the
/// dip). Every phase passes, the slide's included.
#[test]
fn init_then_demo_so101_five_joints() {
    let (dir, pkg, tag) = init_package(
        &fixture("so101.urdf"),
        5,
        &["--end-frame", "gripper_frame_link"],
    );
    let toml = std::fs::read_to_string(pkg.join("robot.toml")).unwrap();
    assert!(toml.contains("coulomb = 0.3\nbreakaway = 0.3\n"), "{toml}");
    let out = demo(pkg.to_str().unwrap(), &tag, dir.path());
    let slide = out
        .lines()
        .find(|l| l.starts_with("contact     slide: smallest normal force"))
        .unwrap_or_else(|| panic!("no slide row:\n{out}"));
    assert!(slide.ends_with(" yes"), "{out}");
}

/// Issue 28's second: the Panda with its hand, the hand's frame as the
/// end frame (the fingers off the chain, locked): the built-in package's
/// own URDF through `pliant robot init --end-frame panda_hand`.
#[test]
fn init_then_demo_panda_with_its_hand() {
    let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("../robots/panda/panda.urdf");
    init_then_demo_from(&urdf, 7, &["--end-frame", "panda_hand"]);
}
