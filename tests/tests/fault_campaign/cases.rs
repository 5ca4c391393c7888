//! The fault classes, one test each.

use super::*;

#[test]
fn hundred_kill_9_under_pliant_up_restart_recover_and_hold() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    let seed: u64 = std::env::var("PLIANT_FAULT_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0x5eed_1212);
    let mut rng = Rng(seed | 1);
    let mut sys = Up::start("kill100", "--lockstep");
    let names = ["sim-plant", "hal", "controller"];
    let mut figures: HashMap<&str, Figures> = HashMap::new();
    for i in 0..100 {
        // Between faults: a random 10..200 periods of normal holding.
        sys.steps(10 + rng.below(190) as usize);
        let name = names[rng.below(3) as usize];
        let pid = sys.pid(name);
        let from = sys.obs.cmds.len() - 1;
        let s0 = sys.obs.steps.len();
        let (starts, epoch) = (sys.obs.controller_starts, sys.obs.status_epoch);
        let hal = sys.obs.cmds[from].hal;
        sys.signal(pid, libc::SIGKILL);
        sys.wait_replaced(name, pid);
        sys.wait_recovered(
            from,
            &format!("recovery from kill {i} of {name}"),
            |o, c| match name {
                "controller" => o.controller_starts > starts,
                "hal" => c.hal != hal,
                _ => o.status_epoch > epoch,
            },
        );
        let to = sys.obs.cmds.len() - 1;
        figures
            .entry(name)
            .or_default()
            .add(sys.obs.window(from, to, s0));
        let log = sys.log();
        sys.obs
            .assert_invariants(&format!("after kill {i} of {name}\n{log}"));
    }
    let (verified, _) = sys.obs.check_commands();
    let unseen_hals: HashSet<u64> = sys
        .obs
        .cmds
        .iter()
        .map(|c| c.hal)
        .filter(|h| !sys.obs.hal_order.contains(h))
        .collect();
    println!(
        "HAL instances that drove the arm but whose currents the test never received: {}",
        unseen_hals.len()
    );
    println!(
        "kill -9 campaign (seed {seed:#x}): {} plant steps, {verified} verified against a current command \
         ({} currents and {} truth samples not seen), link deviation at most {:.2e} rad, {} controller starts, {} HAL instances",
        sys.obs.steps.len(),
        sys.obs.currents_lost,
        sys.obs.truth_lost,
        sys.obs.max_dev,
        sys.obs.controller_starts,
        sys.obs.hal_order.len()
    );
    println!(
        "| fault | runs | recovered | brakes engaged (device time after the last command) | periods without a controller command | … without any command (plant) |"
    );
    println!("|---|---|---|---|---|---|");
    for name in names {
        if let Some(f) = figures.get(name) {
            println!("{}", f.row(&format!("kill -9 {name} (lockstep)")));
        }
    }
    let total: u32 = figures.values().map(|f| f.runs).sum();
    assert_eq!(total, 100);
    assert!(verified > 1000, "only {verified} steps verified");
    sys.stop();
}

/// The stalled process is still the one running (`pliant up` restarts only
/// dead processes), then resumed: the system recovers.
#[test]
// Long because it is one system run checked step by step: each check
// reads the state the previous step left, and a system per check would
// multiply the test's time.
fn sigstop_beyond_the_peers_watchdog_then_sigcont_recovers() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    const RUNS: usize = 2;
    let mut sys = Up::start("stop", "--realtime");
    let control = Receiver::<HalControl>::create(
        &sys.client.node,
        &service::hal_control(&sys.client.ns),
        Buffer::All,
    )
    .unwrap();
    let mut rows: Vec<(String, Figures)> = Vec::new();

    // The controller: the HAL holds, then its watchdog brakes the arm; a
    // second controller is refused meanwhile; the stalled one resumes.
    let mut f = Figures::default();
    for _ in 0..RUNS {
        sys.steps(200);
        let pid = sys.pid("controller");
        let from = sys.obs.cmds.len() - 1;
        let s0 = sys.obs.steps.len();
        let starts = sys.obs.controller_starts;
        let n0 = sys.obs.steps.len();
        sys.signal(pid, libc::SIGSTOP);
        sys.wait("the HAL's watchdog brakes the arm", |o| {
            o.steps.len() > n0 + 2 * HAL_WATCHDOG as usize
                && o.last_truth
                    .is_some_and(|t| t.flags & Readings::BRAKES_ENGAGED != 0)
        });
        let out = run_with_timeout(
            &bin("controller"),
            &tests::common(&sys.ns, "realtime"),
            Duration::from_secs(60),
        );
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        assert_eq!(
            out.status.code(),
            Some(1),
            "a second controller beside a stalled one: {err}"
        );
        sys.signal(pid, libc::SIGCONT);
        sys.wait_recovered(from, "the stalled controller resumes", |_, _| true);
        assert_eq!(
            sys.pid("controller"),
            pid,
            "the stalled controller was replaced"
        );
        assert_eq!(
            sys.obs.controller_starts, starts,
            "another controller commanded (its counter restarted)"
        );
        let to = sys.obs.cmds.len() - 1;
        f.add(sys.obs.window(from, to, s0));
        sys.obs.assert_invariants(&sys.log());
    }
    rows.push(("SIGSTOP controller, then SIGCONT (real time)".into(), f));

    // The HAL: the plant brakes on its own timeout and the controller
    // reports SensorsLost; the resumed HAL (or, had it judged the device
    // lost, its restarted successor) drives again.
    let mut f = Figures::default();
    for _ in 0..RUNS {
        sys.steps(200);
        let pid = sys.pid("hal");
        let from = sys.obs.cmds.len() - 1;
        let s0 = sys.obs.steps.len();
        let n0 = sys.obs.steps.len();
        sys.signal(pid, libc::SIGSTOP);
        sys.wait("brakes and SensorsLost", |o| {
            o.steps.len() > n0 + 60
                && o.last_truth
                    .is_some_and(|t| t.flags & Readings::BRAKES_ENGAGED != 0)
                && o.last_status
                    .is_some_and(|s| state(&s) == ControllerState::SensorsLost)
        });
        sys.signal(pid, libc::SIGCONT);
        sys.wait_recovered(from, "the stalled HAL resumes", |_, _| true);
        let to = sys.obs.cmds.len() - 1;
        f.add(sys.obs.window(from, to, s0));
        sys.obs.assert_invariants(&sys.log());
    }
    rows.push(("SIGSTOP HAL, then SIGCONT (real time)".into(), f));

    // The HAL stalled while a swap replaces it: the new HAL cannot take the
    // arm from a stalled owner; the resumed old HAL sees the release and
    // leaves; the new one drives, and the old one never again.
    let mut f = Figures::default();
    for _ in 0..RUNS {
        sys.steps(200);
        let pid = sys.pid("hal");
        let from = sys.obs.cmds.len() - 1;
        let s0 = sys.obs.steps.len();
        let old = sys.obs.cmds[from].hal;
        let n0 = sys.obs.steps.len();
        sys.signal(pid, libc::SIGSTOP);
        sys.wait("SensorsLost", |o| {
            o.steps.len() > n0 + 60
                && o.last_status
                    .is_some_and(|s| state(&s) == ControllerState::SensorsLost)
        });
        let mut swap = spawn_swap(&sys);
        let end = Instant::now() + WATCHDOG;
        let mut released = false;
        while !released {
            sys.pump();
            while let Ok(Some(c)) = control.take_next() {
                released |= c.request == HalControl::RELEASE && c.instance_id == old;
            }
            assert!(Instant::now() < end, "no release request:\n{}", sys.log());
            std::thread::sleep(Duration::from_millis(1));
        }
        // The owner is stalled: the new HAL waits and commands nothing.
        let n1 = sys.obs.steps.len();
        sys.wait("steps while the owner is stalled", |o| {
            o.steps.len() > n1 + 50
        });
        assert_eq!(
            sys.obs.last_cur_hal, old,
            "a HAL drove the arm while its owner was stalled"
        );
        sys.signal(pid, libc::SIGCONT);
        let s = swap.wait_timeout(WATCHDOG).expect("swap-hal finishes");
        assert!(
            s.success(),
            "swap-hal: {}\n{}\n{}",
            swap.stderr_text(),
            swap.stdout_text(),
            sys.log()
        );
        sys.wait_recovered(from, "the new HAL drives", |_, c| c.hal != old);
        let end = Instant::now() + WATCHDOG;
        while sys.pids("hal").len() != 1 {
            assert!(Instant::now() < end, "old HAL still there:\n{}", sys.log());
            std::thread::sleep(Duration::from_millis(10));
        }
        let to = sys.obs.cmds.len() - 1;
        f.add(sys.obs.window(from, to, s0));
        sys.obs.assert_invariants(&sys.log());
    }
    assert!(
        sys.log().contains("released to a successor"),
        "{}",
        sys.log()
    );
    rows.push(("SIGSTOP HAL, swap-hal, SIGCONT (real time)".into(), f));

    // The plant: the HAL's watchdog commands the brakes (no measurement, no
    // answer) and the controller reports SensorsLost; the resumed plant
    // brakes, and is driven again. (In real time the HAL sends a command
    // every period, so its device timeout, counted from the last command
    // sent, never expires: it keeps its safe state instead of exiting.)
    let mut f = Figures::default();
    for _ in 0..RUNS {
        sys.steps(200);
        let pid = sys.pid("sim-plant");
        let from = sys.obs.cmds.len() - 1;
        let s0 = sys.obs.steps.len();
        let brakes = sys.obs.brake_commands;
        sys.signal(pid, libc::SIGSTOP);
        sys.wait("the HAL's safe state and SensorsLost", |o| {
            o.brake_commands > brakes
                && o.last_status
                    .is_some_and(|s| state(&s) == ControllerState::SensorsLost)
        });
        sys.signal(pid, libc::SIGCONT);
        sys.wait_recovered(from, "the resumed plant is driven", |_, _| true);
        assert_eq!(sys.pid("sim-plant"), pid, "the stalled plant was replaced");
        let to = sys.obs.cmds.len() - 1;
        f.add(sys.obs.window(from, to, s0));
        sys.obs.assert_invariants(&sys.log());
    }
    rows.push(("SIGSTOP plant, then SIGCONT (real time)".into(), f));

    // The plant restarted (kill -9) under the running controller.
    let mut f = Figures::default();
    for _ in 0..RUNS {
        sys.steps(200);
        let pid = sys.pid("sim-plant");
        let ctl = sys.pid("controller");
        let from = sys.obs.cmds.len() - 1;
        let s0 = sys.obs.steps.len();
        let epoch = sys.obs.status_epoch;
        sys.signal(pid, libc::SIGKILL);
        sys.wait_replaced("sim-plant", pid);
        sys.wait_recovered(from, "the restarted plant is driven", |o, _| {
            o.status_epoch > epoch
        });
        assert_eq!(sys.pid("controller"), ctl, "the controller was restarted");
        let to = sys.obs.cmds.len() - 1;
        f.add(sys.obs.window(from, to, s0));
        sys.obs.assert_invariants(&sys.log());
    }
    rows.push((
        "kill -9 plant under a running controller (real time)".into(),
        f,
    ));

    print_table(
        &format!(
            "SIGSTOP campaign: plant stepped without a command with brakes released {} periods in all, \
             at most {} in a row, link speed meanwhile at most {:.2e} rad/s, link deviation at most {:.2e} rad",
            sys.obs.uncommanded_free,
            sys.obs.max_uncommanded_run,
            sys.obs.max_uncommanded_qd,
            sys.obs.max_dev
        ),
        &rows,
    );
    drop(control);
    sys.stop();
}

/// `pliant swap-hal --to sim` for `sys`, not waited for.
fn spawn_swap(sys: &Up) -> ChildGuard {
    let a = args(&[
        "swap-hal",
        "--to",
        "sim",
        "--ns",
        &sys.ns.ns,
        "--iceoryx2-prefix",
        &sys.ns.prefix,
    ]);
    ChildGuard::spawn("swap-hal", &bin("pliant"), &a, sys.dir.path())
}

/// The old or the new HAL killed in the middle of a swap (as soon as the
/// new HAL process exists, or once the release request is out): `pliant
/// up` restarts what died, and one HAL drives the arm again.
#[test]
fn a_hal_killed_in_the_middle_of_a_swap_recovers() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    swap_kills(
        "swapkill",
        &[("new", "started"), ("new", "released"), ("old", "started")],
    );
}

/// The old HAL killed once the release is out, i.e. often while it drops
/// its ports and node after letting go of the arm: now and then the arm's
/// ownership service `hal/owner` stays half-removed, every new HAL exits
/// with `PublishSubscribeOpenError(HangsInCreation)`, and `pliant up
/// --restart` restarts it forever (the issue 12 fault-campaign report).
#[test]
fn the_old_hal_killed_once_released_recovers() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    swap_kills("swapkillold", &[("old", "released")]);
}

/// Swaps under a lockstep `pliant up --restart`, killing `victim` (old or
/// new HAL) at `when` (the new HAL process started, or the release out),
/// twice per case.
fn swap_kills(tag: &str, cases: &[(&str, &str)]) {
    let mut sys = Up::start(tag, "--lockstep");
    let control = Receiver::<HalControl>::create(
        &sys.client.node,
        &service::hal_control(&sys.client.ns),
        Buffer::All,
    )
    .unwrap();
    let mut rows: Vec<(String, Figures)> = Vec::new();
    for &(victim, when) in cases {
        let mut f = Figures::default();
        for _ in 0..2 {
            sys.steps(100);
            let old_pid = sys.pid("hal");
            let from = sys.obs.cmds.len() - 1;
            let s0 = sys.obs.steps.len();
            let old = sys.obs.cmds[from].hal;
            while control.take_next().ok().flatten().is_some() {}
            let handovers = sys.log().matches("HAL handed over").count();
            let mut swap = spawn_swap(&sys);
            let end = Instant::now() + WATCHDOG;
            let new_pid = loop {
                sys.pump();
                let new = sys.pids("hal").into_iter().find(|&p| p != old_pid);
                let mut released = false;
                while let Ok(Some(c)) = control.take_next() {
                    released |= c.request == HalControl::RELEASE && c.instance_id == old;
                }
                // The test's subscriber may miss a new publisher's first
                // samples (as with currents): the supervisor's log says it too.
                released |= sys.log().matches("HAL handed over").count() > handovers;
                if let Some(p) = new
                    && (when == "started" || released)
                {
                    break p;
                }
                assert!(
                    Instant::now() < end,
                    "swap did not get to {when}:\n{}",
                    sys.log()
                );
                std::thread::sleep(Duration::from_micros(200));
            };
            let victim_pid = if victim == "new" { new_pid } else { old_pid };
            sys.signal(victim_pid, libc::SIGKILL);
            let s = swap.wait_timeout(WATCHDOG).expect("swap-hal finishes");
            sys.wait_recovered(from, "one HAL drives again", |_, c| {
                c.hal != old || victim == "new"
            });
            let end = Instant::now() + WATCHDOG;
            while sys.pids("hal").len() != 1 {
                sys.pump();
                assert!(Instant::now() < end, "two HALs stay:\n{}", sys.log());
                std::thread::sleep(Duration::from_millis(10));
            }
            println!(
                "kill {victim} HAL once {when}: swap-hal {s}, now HAL {:#x} (old {old:#x})",
                sys.obs.cmds.last().unwrap().hal
            );
            let to = sys.obs.cmds.len() - 1;
            f.add(sys.obs.window(from, to, s0));
            sys.obs.assert_invariants(&sys.log());
        }
        rows.push((
            format!("kill -9 {victim} HAL mid-swap, once {when} (lockstep)"),
            f,
        ));
    }
    print_table("HAL killed in the middle of a swap", &rows);
    // A HAL killed while it removed its ports can leave a service without
    // its dynamic config; the next HAL removes that leftover (wire::ipc).
    println!(
        "half-removed services repaired by a starting HAL: {}",
        sys.log()
            .matches("removed the leftover of a process killed")
            .count()
    );
    drop(control);
    sys.stop_then_next_start();
}

/// The plant stopped (SIGTERM) and restarted by `pliant up --restart`
/// under the running controller, three times: the controller is never
/// restarted and drives the new plant.
#[test]
fn the_plant_restarted_under_a_running_controller() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    let mut sys = Up::start("plantrestart", "--lockstep");
    let ctl = sys.pid("controller");
    let mut f = Figures::default();
    for _ in 0..3 {
        sys.steps(100);
        let pid = sys.pid("sim-plant");
        let from = sys.obs.cmds.len() - 1;
        let s0 = sys.obs.steps.len();
        let epoch = sys.obs.status_epoch;
        sys.signal(pid, libc::SIGTERM);
        sys.wait_replaced("sim-plant", pid);
        sys.wait_recovered(from, "the restarted plant is driven", |o, _| {
            o.status_epoch > epoch
        });
        let to = sys.obs.cmds.len() - 1;
        f.add(sys.obs.window(from, to, s0));
        sys.obs.assert_invariants(&sys.log());
    }
    assert_eq!(sys.pid("controller"), ctl, "the controller was restarted");
    assert_eq!(sys.obs.controller_starts, 0, "{}", sys.log());
    print_table(
        "plant restart",
        &[(
            "plant stopped and restarted under a running controller (lockstep)".into(),
            f,
        )],
    );
    sys.stop();
}
