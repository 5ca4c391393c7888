//! `pliant up --realtime --robot panda --hal franka-emulated`: the whole
//! system through the `franka` backend (`hal --backend franka`) against
//! `pliant franka-emulator --plant iceoryx2` on loopback, as a user runs
//! it: the arm held, then hot swaps franka → sim → franka under the
//! running controller, each swap's lost periods and torque step reported.

use std::time::{Duration, Instant};

use system::Connect;
use tests::{ChildGuard, TestNamespace, args, assert_clean, bin, field, swap_hal, wait_handovers};
use wire::ipc::Receiver;
use wire::service::{self, Buffer};
use wire::{BackendKind, Readings, Sensors, Status, Truth};

/// Upper bound on any one wait; only a hang reaches it.
const HANG: Duration = Duration::from_secs(120);
/// Plant periods watched while holding and after each swap.
const PERIODS: usize = 1000;
/// Largest link drift from where the hold began, rad. Wider than the
/// Gen3's 1e-3: the robot's own friction compensation is a smooth model
/// over the plant's stiction, and the law's observer takes the rest.
const HOLD_RAD: f64 = 3e-3;

struct Watch {
    truth: Receiver<Truth>,
    sensors: Receiver<Sensors>,
    status: Receiver<Status>,
}

impl Watch {
    /// Waits until the controller answers HAL `id` and a sensors sample of
    /// `id` says `backend`; then watches PERIODS plant periods: the share a
    /// command drove and the largest link drift from the first.
    fn follow(&self, up: &mut ChildGuard, id: u64, backend: BackendKind) -> (f64, f64) {
        let end = Instant::now() + HANG;
        let (mut answered, mut seen_backend) = (false, false);
        while !(answered && seen_backend) {
            while let Ok(Some(s)) = self.status.take_next() {
                answered |= s.hal_instance_id == id;
            }
            while let Ok(Some(s)) = self.sensors.take_next() {
                if s.hal_instance_id == id {
                    assert_eq!(s.backend_kind, backend.code(), "HAL {id:#x}");
                    seen_backend = true;
                }
            }
            assert!(
                up.try_wait().is_none(),
                "pliant up exited:\n{}",
                up.stderr_text()
            );
            assert!(
                Instant::now() < end,
                "HAL {id:#x} not followed:\n{}",
                up.stderr_text()
            );
            std::thread::sleep(Duration::from_millis(2));
        }
        while let Ok(Some(_)) = self.truth.take_next() {}
        let (mut periods, mut commanded, mut drift) = (0usize, 0usize, 0.0f64);
        let mut q0: Option<Vec<f64>> = None;
        while periods < PERIODS {
            while let Ok(Some(t)) = self.truth.take_next() {
                periods += 1;
                commanded += usize::from(t.flags & Readings::UNCOMMANDED == 0);
                let q = &t.q[..t.n_joints as usize];
                match &q0 {
                    None => q0 = Some(q.to_vec()),
                    Some(q0) => {
                        for (a, b) in q.iter().zip(q0) {
                            drift = drift.max((a - b).abs());
                        }
                    }
                }
            }
            while let Ok(Some(_)) = self.status.take_next() {}
            while let Ok(Some(_)) = self.sensors.take_next() {}
            assert!(
                up.try_wait().is_none(),
                "pliant up exited:\n{}",
                up.stderr_text()
            );
            assert!(Instant::now() < end, "plant stalled:\n{}", up.stderr_text());
            std::thread::sleep(Duration::from_millis(5));
        }
        (commanded as f64 / periods as f64, drift)
    }
}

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
    let w = Watch {
        truth: Receiver::create(&client.node, &service::truth(&client.ns), Buffer::All).unwrap(),
        sensors: Receiver::create(&client.node, &service::sensors(&client.ns), Buffer::All)
            .unwrap(),
        status: client.status().unwrap(),
    };
    let end = Instant::now() + HANG;
    let first = loop {
        if let Ok(Some(s)) = w.status.take_next()
            && s.hal_instance_id != 0
            && s.commands > 100
        {
            break s.hal_instance_id;
        }
        assert!(
            up.try_wait().is_none(),
            "pliant up exited:\n{}",
            up.stderr_text()
        );
        assert!(Instant::now() < end, "not running:\n{}", up.stderr_text());
        std::thread::sleep(Duration::from_millis(5));
    };
    let (share, drift) = w.follow(&mut up, first, BackendKind::Real);
    println!(
        "franka HAL at start: {:.1} % of plant periods commanded, drift {drift:.2e} rad",
        share * 100.0
    );
    assert!(drift < HOLD_RAD, "held, drifted {drift} rad");
    assert!(share > 0.1, "only {:.1} % commanded", share * 100.0);

    let mut old = first;
    for (to, backend) in [("sim", BackendKind::Sim), ("franka", BackendKind::Real)] {
        let sw = swap_hal(&ns, &["--to", to], || up.stderr_text());
        let line = sw.report.as_str();
        let new = sw.hal_id("new_hal");
        assert_eq!(sw.hal_id("old_hal"), old);
        assert_ne!(new, old);
        let (share, drift) = w.follow(&mut up, new, backend);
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
