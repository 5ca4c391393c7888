//! `pliant up --realtime --robot panda --hal franka-emulated`: the whole
//! system through the `franka` backend (`hal --backend franka`) against
//! `pliant franka-emulator --plant iceoryx2` on loopback, as a user runs
//! it: the arm held, then hot swaps franka → sim → franka under the
//! running controller, each swap's lost periods and torque step reported.

use std::time::Duration;

use system::Connect;
use tests::{
    ChildGuard, SwapWatch, TestNamespace, args, assert_clean, bin, field, swap_hal, wait_handovers,
};
use wire::BackendKind;

/// Upper bound on any one wait; only a hang reaches it.
const HANG: Duration = Duration::from_secs(120);
/// Plant periods watched while holding and after each swap.
const PERIODS: usize = 1000;
/// Largest link drift from where the hold began, rad. Wider than the
/// Gen3's 1e-3: the robot's own friction compensation is a smooth model
/// over the plant's stiction, and the law's observer takes the rest.
const HOLD_RAD: f64 = 3e-3;

#[test]
// Long because it is one system run checked step by step (hold, then
// each swap on the state the previous one left).
fn up_with_the_emulated_panda_holds_and_swaps_franka_sim_franka() {
    // Real time: the machine alone.
    let _machine = tests::exclusive();
    let ns = TestNamespace::new("fup");
    let dir = tempfile::tempdir().unwrap();
    let mut up_args = args(&[
        "up",
        "--realtime",
        "--robot",
        "panda",
        "--hal",
        "franka-emulated",
        "--quiet",
    ]);
    up_args.extend(args(&["--ns", &ns.ns, "--iceoryx2-prefix", &ns.prefix]));
    let mut up = ChildGuard::spawn("pliant-up", &bin("pliant"), &up_args, dir.path());
    let client = tests::target(&ns).connect("test").expect("test node");
    let w = SwapWatch::new(&client);
    let first = w.first_hal(&mut up);
    let f = w.follow(&mut up, first, BackendKind::Real, PERIODS);
    let (share, drift) = (f.commanded, f.drift);
    println!(
        "franka HAL at start: {:.1} % of plant periods commanded, drift {drift:.2e} rad",
        share * 100.0
    );
    assert!(drift < HOLD_RAD, "held, drifted {drift} rad");
    assert!(share > 0.1, "only {:.1} % commanded", share * 100.0);

    // The package's hand: its node (`pliant gripper serve`) publishes the
    // emulated hand's state, and a command without --address goes to the
    // hand it names, while the arm's loop runs on.
    let target = [
        "--ns",
        ns.ns.as_str(),
        "--iceoryx2-prefix",
        ns.prefix.as_str(),
    ];
    let mut a = args(&["gripper", "move", "0.03", "--speed", "0.1"]);
    a.extend(args(&target));
    let o = tests::run_with_timeout(&bin("pliant"), &a, HANG);
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        o.status.success(),
        "{out} {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let j: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(j["status"], "success", "{j}");
    assert!((j["width_m"].as_f64().unwrap() - 0.03).abs() < 1e-9, "{j}");
    let mut a = args(&["status"]);
    a.extend(args(&target));
    let o = tests::run_with_timeout(&bin("pliant"), &a, HANG);
    let status = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        status.contains("gripper: width 0.0300 m of 0.0800 m, not grasped"),
        "{status}"
    );
    assert!(
        status.contains("  gripper "),
        "the hand's node is listed: {status}"
    );

    let mut old = first;
    for (to, backend) in [("sim", BackendKind::Sim), ("franka", BackendKind::Real)] {
        let sw = swap_hal(&ns, &["--to", to], || up.stderr_text());
        let line = sw.report.as_str();
        let new = sw.hal_id("new_hal");
        assert_eq!(sw.hal_id("old_hal"), old);
        assert_ne!(new, old);
        let f = w.follow(&mut up, new, backend, PERIODS);
        let (share, drift) = (f.commanded, f.drift);
        println!(
            "swap to {to}: lost periods {}, torque step {} Nm (steady {} Nm), link deviation {} rad; then {:.1} % of {PERIODS} periods commanded, drift {drift:.2e} rad",
            field(line, "lost_periods"),
            field(line, "torque_step_nm"),
            field(line, "steady_step_nm"),
            field(line, "max_link_deviation_rad"),
            share * 100.0
        );
        let dev: f64 = field(line, "max_link_deviation_rad").parse().unwrap();
        assert!(dev < HOLD_RAD, "swap to {to}: link deviation {dev} rad");
        assert!(
            drift < HOLD_RAD,
            "after the swap to {to}: drifted {drift} rad"
        );
        // A HAL that does not drive would leave every period uncommanded.
        assert!(
            share > 0.1,
            "swap to {to}: only {:.1} % commanded",
            share * 100.0
        );
        old = new;
    }
    wait_handovers(&up, 2, HANG);
    drop(w);
    drop(client);
    up.signal(libc::SIGINT);
    let s = up
        .wait_timeout(Duration::from_secs(30))
        .expect("pliant up stops");
    let err = up.stderr_text();
    assert!(s.success(), "{s}: {err}");
    assert!(err.contains("all processes stopped"), "{err}");
    // The emulator's summary: two clients (the first franka HAL and the
    // one swapped back in), no reflex.
    let summary = err
        .lines()
        .find(|l| l.starts_with("franka-emulator: stopped:"))
        .unwrap_or_else(|| panic!("no emulator summary in:\n{err}"));
    assert!(summary.contains("2 clients"), "{summary}");
    assert!(summary.contains(" 0 reflexes"), "{summary}");
    assert_clean(&ns);
}
