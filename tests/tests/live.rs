//! Live gains and law switch under a running lockstep system (issue 15),
//! with the commands a user types: `pliant set gains`, `pliant set law`,
//! `pliant config show --live`. The torque step across each change is
//! checked twice: as the controller reports it, and from the status
//! stream the test records itself (every command, in order).

use std::time::Duration;

use tests::{Extra, TestNamespace, args, bin, run_with_timeout};
use wire::{ControllerState, Setpoint};

/// One command of the controller: the sensor sample it answers and τ_c.
type Command = (u64, Vec<f64>);

/// The number after `key` in `text` (e.g. "across the change 1.2e-3 Nm").
fn number_after(text: &str, key: &str) -> f64 {
    let i = text
        .find(key)
        .unwrap_or_else(|| panic!("no {key:?} in:\n{text}"));
    text[i + key.len()..]
        .split_whitespace()
        .next()
        .unwrap()
        .trim_end_matches([',', ';'])
        .parse()
        .unwrap_or_else(|e| panic!("{key:?} in {text}: {e}"))
}

fn pliant_args(ns: &TestNamespace, cmd: &[&str]) -> Vec<String> {
    let mut a = args(cmd);
    a.extend(args(&["--ns", &ns.ns, "--iceoryx2-prefix", &ns.prefix]));
    a.extend(args(&["--timeout", "30"]));
    a
}

/// Runs `pliant CMD...` on a thread while this one records every command
/// the controller sends; returns (exit code, stdout, stderr).
fn run_recording(
    sys: &mut tests::TestSession,
    cmd: &[&str],
    log: &mut Vec<Command>,
) -> (i32, String, String) {
    let a = pliant_args(&sys.processes.ns, cmd);
    let worker =
        std::thread::spawn(move || run_with_timeout(&bin("pliant"), &a, Duration::from_secs(120)));
    while !worker.is_finished() {
        drain(sys, log);
        std::thread::sleep(Duration::from_micros(300));
    }
    let out = worker.join().unwrap();
    // The blend ends before the reply: its commands are in the queue.
    drain(sys, log);
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn drain(sys: &mut tests::TestSession, log: &mut Vec<Command>) {
    for c in &mut sys.processes.children {
        if let Some(s) = c.try_wait() {
            panic!("{} exited early ({s}):\n{}", c.name, c.stderr_text());
        }
    }
    while let Ok(Some(s)) = sys.status_rx.take_next() {
        if s.controller_state() == Ok(ControllerState::Running) {
            log.push((s.sensor_seq, s.tau_c().to_vec()));
        }
        sys.last_status = Some(s);
    }
    while let Ok(Some(t)) = sys.truth_rx.take_next() {
        sys.last_truth = Some(t);
    }
}

fn step(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0, |m: f64, (x, y)| m.max((x - y).abs()))
}

/// From the recorded commands: the largest step over the `window` periods
/// before the one answering `first` (as the controller counts them: the
/// periods of earlier blends, in `blended`, are not the law's own
/// variation and are skipped), and over the `blend` commands from it.
fn steps_around(
    log: &[Command],
    first: u64,
    window: usize,
    blend: usize,
    blended: &[(u64, u64)],
) -> (f64, f64) {
    let i = log
        .iter()
        .position(|(seq, _)| *seq == first)
        .unwrap_or_else(|| panic!("no command answered sensor sample {first}"));
    let own: Vec<usize> = (1..i)
        .rev()
        .filter(|&k| !blended.iter().any(|&(a, b)| (a..b).contains(&log[k].0)))
        .take(window)
        .collect();
    assert_eq!(own.len(), window, "{i} commands recorded before the change");
    // Every command from the window's start to the blend's end is there.
    let from = own.last().copied().unwrap_or(i) - 1;
    for w in log[from..i + blend].windows(2) {
        assert_eq!(w[1].0, w[0].0 + 1, "a command is missing from the record");
    }
    let before = own
        .iter()
        .map(|&k| step(&log[k].1, &log[k - 1].1))
        .fold(0.0, f64::max);
    let during = (i..i + blend)
        .map(|k| step(&log[k].1, &log[k - 1].1))
        .fold(0.0, f64::max);
    (before, during)
}

/// Checks one change's printout against the record; returns the sensor
/// samples its blend covered.
fn check_handover(out: &str, log: &[Command], blended: &[(u64, u64)]) -> (u64, u64) {
    assert!(
        out.contains("change accepted: applied at sensor sample"),
        "{out}"
    );
    let first = number_after(out, "applied at sensor sample") as u64;
    let across = number_after(out, "torque step across the change");
    let normal = number_after(out, "normal period-to-period step");
    let window = number_after(out, "largest over the") as usize;
    let blend = number_after(out, "blended over") as usize;
    assert!(normal > 0.0, "{out}");
    assert!(
        across <= normal,
        "step {across} Nm > normal {normal} Nm:\n{out}"
    );
    assert!(blend >= 1, "{out}");
    // The record agrees with the controller's own figures (printed to 5
    // digits, so compared to 1e-4 relative).
    let (before, during) = steps_around(log, first, window, blend, blended);
    assert!(
        (before - normal).abs() <= 1e-4 * normal,
        "normal {normal} Nm reported, {before} Nm recorded"
    );
    assert!(
        during <= before * (1.0 + 1e-9),
        "recorded step {during} Nm across the change > normal {before} Nm"
    );
    println!("{out}recorded: normal {before:.4e} Nm, across {during:.4e} Nm");
    (first, first + blend as u64)
}

fn live_value(sys: &mut tests::TestSession, log: &mut Vec<Command>, key: &str) -> String {
    // Recording meanwhile: the status queue must not overflow while the
    // command runs (a gap in the record would hide a step).
    let (code, text, err) = run_recording(sys, &["config", "show", "--live"], log);
    assert_eq!(code, 0, "{text}\n{err}");
    assert!(
        text.contains("[controller]") && text.contains("[controller.gains]"),
        "{text}"
    );
    text.lines()
        .find_map(|l| l.strip_prefix(&format!("{key} = ")))
        .unwrap_or_else(|| panic!("no {key} in:\n{text}"))
        .to_string()
}

#[test]
fn gains_and_law_change_under_a_running_system_within_the_normal_torque_step() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    let mut sys = tests::start("live", &Extra::default());
    sys.wait_running(tests::STARTUP).unwrap();
    // Hold a joint goal where the arm is, and settle.
    sys.advance(0.1).unwrap();
    let q: Vec<f64> = sys.status().q_n().to_vec();
    let goal = Setpoint::joint(&q, None).unwrap();
    assert_eq!(
        sys.send_setpoint(goal, tests::ANSWER).unwrap(),
        system::SetpointAnswer::Accepted
    );
    sys.advance(0.5).unwrap();
    // Record the window the controller measures its normal step over
    // (500 periods), and more, before the first change.
    let mut log = Vec::new();
    let end = std::time::Instant::now() + Duration::from_secs(120);
    while log.len() < 1000 {
        drain(&mut sys, &mut log);
        assert!(std::time::Instant::now() < end, "the loop stopped");
        std::thread::sleep(Duration::from_micros(300));
    }

    // Gains: stiffer joints.
    let (code, out, err) = run_recording(&mut sys, &["set", "gains", "kp=30", "kd=3"], &mut log);
    assert_eq!(code, 0, "{out}\n{err}");
    let gains_blend = check_handover(&out, &log, &[]);
    assert_eq!(live_value(&mut sys, &mut log, "kp"), "30.0");

    // Law: joint impedance takes the joint goal.
    let (code, out, err) = run_recording(&mut sys, &["set", "law", "joint-impedance"], &mut log);
    assert_eq!(code, 0, "{out}\n{err}");
    check_handover(&out, &log, &[gains_blend]);
    assert_eq!(live_value(&mut sys, &mut log, "law"), "\"joint-impedance\"");

    // Refused here (a file's message, nothing sent): key, value, range.
    let (code, out, err) = run_recording(&mut sys, &["set", "gains", "kp=-1"], &mut log);
    assert_eq!(code, 2, "{out}\n{err}");
    assert!(
        err.contains("controller.gains.kp = -1") && err.contains("accepted"),
        "{err}"
    );
    // Refused by the controller: Cartesian impedance cannot hold a joint goal.
    let (code, out, err) =
        run_recording(&mut sys, &["set", "law", "cartesian-impedance"], &mut log);
    assert_eq!(code, 1, "{out}\n{err}");
    assert!(err.contains("refuses the current goal"), "{err}");
    // Neither changed anything.
    assert_eq!(live_value(&mut sys, &mut log, "kp"), "30.0");
    assert_eq!(live_value(&mut sys, &mut log, "law"), "\"joint-impedance\"");
    sys.advance(0.2).unwrap();
    sys.into_processes().stop_and_check_clean();
}
