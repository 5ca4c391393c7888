//! Hot swap between the `sim` and the `kortex` backends on one arm, under a
//! running controller, as a user runs it: `pliant up --realtime`, then
//! `pliant swap-hal --to kortex` (the supervisor starts `pliant
//! kortex-emulator --plant iceoryx2` in front of the plant), `--to kortex`
//! again (kortex → kortex on the same emulated arm), and `--to sim`.

use std::time::Duration;

use system::Connect;
use tests::{
    ChildGuard, SwapWatch, TestNamespace, args, assert_clean, bin, field, swap_hal, wait_handovers,
};
use wire::BackendKind;

/// Upper bound on any one wait; only a hang reaches it.
const HANG: Duration = Duration::from_secs(120);
/// Plant periods watched after each swap.
const AFTER_SWAP_PERIODS: usize = 500;
/// Largest link deviation accepted during a swap, rad.
const SWAP_DEVIATION_RAD: f64 = 1e-3;

#[test]
fn sim_to_kortex_to_kortex_to_sim_under_a_running_controller() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    let ns = TestNamespace::new("kswap");
    let dir = tempfile::tempdir().unwrap();
    let robot = ["--ns", &ns.ns, "--iceoryx2-prefix", &ns.prefix];
    let mut up_args = args(&["up", "--realtime", "--quiet"]);
    up_args.extend(args(&robot));
    let mut up = ChildGuard::spawn("pliant-up", &bin("pliant"), &up_args, dir.path());
    let client = tests::target(&ns).connect("test").expect("test node");
    let w = SwapWatch::new(&client);
    let first = w.first_hal(&mut up);
    let share = w
        .follow(&mut up, first, BackendKind::Sim, AFTER_SWAP_PERIODS)
        .commanded;
    println!(
        "sim HAL at start: {:.1} % of plant periods commanded",
        share * 100.0
    );

    let mut old = first;
    for (to, backend) in [
        ("kortex", BackendKind::Real),
        ("kortex", BackendKind::Real),
        ("sim", BackendKind::Sim),
    ] {
        let sw = swap_hal(&ns, &["--to", to], || up.stderr_text());
        let line = sw.report.as_str();
        let new = sw.hal_id("new_hal");
        assert_eq!(sw.hal_id("old_hal"), old);
        assert_ne!(new, old);
        let dev: f64 = field(line, "max_link_deviation_rad").parse().unwrap();
        assert!(
            dev <= SWAP_DEVIATION_RAD,
            "swap to {to}: link deviation {dev} rad"
        );
        // The new HAL drives the arm: the plant's periods are commanded again
        // (a kortex HAL whose arm were put back in position mode by its
        // predecessor would leave every period uncommanded).
        let share = w
            .follow(&mut up, new, backend, AFTER_SWAP_PERIODS)
            .commanded;
        println!(
            "swap to {to}: lost periods {}, torque step {} Nm (steady {} Nm), link deviation {dev:.2e} rad, brakes {}; then {:.1} % of {AFTER_SWAP_PERIODS} periods commanded",
            field(line, "lost_periods"),
            field(line, "torque_step_nm"),
            field(line, "steady_step_nm"),
            field(line, "brakes_engaged"),
            share * 100.0
        );
        // The failure this guards against commands none; a loaded machine
        // (real time, 2 cores shared with a build) was seen at 24-47 %.
        assert!(
            share > 0.1,
            "swap to {to}: only {:.1} % commanded",
            share * 100.0
        );
        old = new;
    }
    // pliant up reaps each old HAL on a later supervision tick.
    wait_handovers(&up, 3, HANG);
    let err = up.stderr_text();
    assert_eq!(
        err.matches("started kortex-emulator in front of the plant")
            .count(),
        1,
        "{err}"
    );
    drop(w);
    drop(client);
    up.signal(libc::SIGINT);
    let s = up
        .wait_timeout(Duration::from_secs(30))
        .expect("pliant up stops");
    let err = up.stderr_text();
    assert!(s.success(), "{s}: {err}");
    assert!(err.contains("all processes stopped"), "{err}");
    assert_clean(&ns);
}
