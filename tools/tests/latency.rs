//! `pliant latency` and `pliant latency bench` as real processes: against a
//! lockstep system started with `pliant up`, against an empty namespace,
//! and the self-contained bench. Each test has its own robot name and
//! iceoryx2 prefix and checks that nothing is left in shared memory.
//!
//! Needs the workspace's binaries (`cargo test --workspace` builds them).

use std::process::{Command, Output};
use std::time::Duration;

use serde_json::Value;
use test_support::{
    ChildGuard, TestNamespace, assert_clean_prefix, bin, leftovers, run_command_with_timeout,
};

const PLIANT: &str = env!("CARGO_BIN_EXE_pliant");

/// The bench spins on both cores in busy-poll mode, and the measured
/// systems run in real time: each test has the machine to itself.
fn serial() -> std::sync::RwLockWriteGuard<'static, ()> {
    test_support::exclusive()
}

/// Runs `pliant args` with `prefix`, killed after 300 s.
fn pliant(args: &[&str], prefix: &str) -> Output {
    let mut cmd = Command::new(PLIANT);
    cmd.args(args).env("PLIANT_IOX2_PREFIX", prefix);
    run_command_with_timeout(cmd, Duration::from_secs(300))
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn u(v: &Value, key: &str) -> u64 {
    v[key]
        .as_u64()
        .unwrap_or_else(|| panic!("key {key} missing or not an integer in {v}"))
}

const SUMMARY_KEYS: [&str; 9] = [
    "count",
    "min_ns",
    "p50_ns",
    "p90_ns",
    "p99_ns",
    "p99_9_ns",
    "p99_99_ns",
    "max_ns",
    "mean_ns",
];

/// Checks a summary's keys and order; returns its count.
fn check_summary(name: &str, s: &Value, positive: bool) -> u64 {
    let obj = s
        .as_object()
        .unwrap_or_else(|| panic!("{name}: expected a summary, got {s}"));
    let mut keys: Vec<_> = obj.keys().map(String::as_str).collect();
    keys.sort_unstable();
    let mut want = SUMMARY_KEYS.to_vec();
    want.sort_unstable();
    assert_eq!(keys, want, "{name}");
    let ordered: Vec<u64> = SUMMARY_KEYS[1..8].iter().map(|k| u(s, k)).collect();
    assert!(
        ordered.windows(2).all(|w| w[0] <= w[1]),
        "{name}: {ordered:?}"
    );
    if positive {
        assert!(ordered[0] > 0, "{name}: min must be positive: {ordered:?}");
    }
    assert!(u(s, "count") > 0, "{name}");
    u(s, "count")
}

/// The three process binaries `pliant up` starts (panics naming the build
/// command when one is absent).
fn binaries_built() {
    for b in ["sim-plant", "hal", "controller"] {
        bin(b);
    }
}

#[test]
// Long because it is one system run checked step by step: each check
// reads the state the previous step left, and a system per check would
// multiply the test's time.
fn measures_a_running_lockstep_system() {
    let _serial = serial();
    binaries_built();
    let ns = TestNamespace::new("up");
    let (robot, prefix) = (ns.ns.clone(), ns.prefix.clone());
    let dir = tempfile::tempdir().unwrap();
    let mut cmd = Command::new(PLIANT);
    cmd.args(["up", "--lockstep", "--quiet", "--ns", &robot])
        .env("PLIANT_IOX2_PREFIX", &prefix);
    let mut up = ChildGuard::start("up", cmd, Some(dir.path()))
        .stop_with(libc::SIGINT, Duration::from_secs(20));
    let json = dir.path().join("lat.json");
    let plot = dir.path().join("lat.svg");
    let args = [
        "latency",
        "--ns",
        &robot,
        "--duration",
        "1",
        "--json",
        json.to_str().unwrap(),
        "--plot",
        plot.to_str().unwrap(),
    ];
    // The processes need a moment to create their services: retry while
    // the tool says nothing runs (watchdog 60 s of tries).
    let mut tries = 0;
    let out = loop {
        let out = pliant(&args, &prefix);
        if out.status.success() || tries >= 60 {
            break out;
        }
        assert!(
            text(&out.stderr).contains("no Pliant system is running"),
            "{}",
            text(&out.stderr)
        );
        tries += 1;
        std::thread::sleep(Duration::from_millis(500));
    };
    assert!(
        out.status.success(),
        "pliant latency failed: {}\npliant up: {}",
        text(&out.stderr),
        up.stderr_text()
    );
    let stdout = text(&out.stdout);
    for row in [
        "HAL → controller transport",
        "controller take → send",
        "of which compute",
        "controller → HAL transport",
        "end to end",
        "HAL → plant transport",
        "plant step",
        "HAL tick wait",
        "plant → HAL transport",
        "HAL readings → sensors",
        "cycle period",
        "cycle jitter",
    ] {
        assert!(
            stdout.lines().any(|l| l.trim_start().starts_with(row)),
            "table lacks {row}:\n{stdout}"
        );
    }

    let r: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(r["schema"], "pliant-latency/v1");
    assert_eq!(r["robot"], robot.as_str());
    assert_eq!(r["iceoryx2_prefix"], prefix.as_str());
    let w = &r["window"];
    let m = &r["metrics"];
    let first = u(w, "sensor_seq_first");
    let last = u(w, "sensor_seq_last");
    let cycles = u(w, "cycles");
    let seen = u(w, "sensors_seen");
    let lost = u(w, "sensors_lost");
    assert_eq!(cycles, last - first + 1);
    assert!(cycles > 50, "a lockstep second has many cycles: {cycles}");
    assert_eq!(seen + lost, cycles, "every seq is seen or counted lost");
    assert!(
        lost * 20 <= cycles,
        "the tool kept up: {lost} of {cycles} lost"
    );
    assert_eq!(u(w, "hal_switches"), 0);
    assert_eq!(u(w, "inverted_stamps"), 0);
    assert_eq!(u(w, "period_nominal_ns"), 1_000_000);

    let mut counts = std::collections::HashMap::new();
    for key in [
        "plant_to_hal",
        "hal_to_controller",
        "controller_to_hal",
        "hal_to_plant",
        "end_to_end",
        "controller_compute",
        "cycle_period",
    ] {
        counts.insert(key, check_summary(key, &m[key], true));
    }
    for key in [
        "plant_to_hal_transport",
        "hal_forward",
        "hal_to_controller_transport",
        "controller_answer",
        "controller_to_hal_transport",
        "hal_to_plant_transport",
        "plant_step",
    ] {
        counts.insert(key, check_summary(key, &m[key], true));
    }
    // In lockstep the HAL reads before the plant publishes: often 0.
    counts.insert(
        "hal_tick_wait",
        check_summary("hal_tick_wait", &m["hal_tick_wait"], false),
    );
    check_summary("cycle_jitter", &m["cycle_jitter"], false);
    // Each whole and its parts come from the same samples: equal counts,
    // every part at most the whole at every percentile, and the means add
    // up (HdrHistogram keeps 3 digits: within 0.1 % each).
    for (whole, parts) in [
        (
            "end_to_end",
            &[
                "hal_to_controller_transport",
                "controller_answer",
                "controller_to_hal_transport",
            ][..],
        ),
        (
            "hal_to_plant",
            &["hal_to_plant_transport", "plant_step"][..],
        ),
        (
            "plant_to_hal",
            &["hal_tick_wait", "plant_to_hal_transport", "hal_forward"][..],
        ),
    ] {
        let mean = |k: &str| m[k]["mean_ns"].as_f64().unwrap();
        let mut sum = 0.0;
        for part in parts {
            assert_eq!(counts[part], counts[whole], "{part} vs {whole}");
            for q in &SUMMARY_KEYS[1..8] {
                assert!(
                    u(&m[*part], q) <= u(&m[whole], q),
                    "{part} {q} {} > {whole} {q} {}",
                    u(&m[*part], q),
                    u(&m[whole], q)
                );
            }
            sum += mean(part);
        }
        assert!(
            (sum - mean(whole)).abs() <= 0.002 * mean(whole) + 3.0,
            "{parts:?} add up to {sum} ns, {whole} is {} ns",
            mean(whole)
        );
    }
    // The controller's turn contains its law: with no status lost, every
    // command of the turn's samples has its compute among the law's.
    if u(w, "status_lost") == 0 {
        assert!(u(&m["controller_answer"], "min_ns") >= u(&m["controller_compute"], "min_ns"));
    }
    assert_eq!(counts["controller_to_hal"], counts["end_to_end"]);
    assert!(m["jitter_reference"] == "median" || m["jitter_reference"] == "nominal");
    // One sample per cycle; joins may miss the cycles cut by the window's
    // edges and those lost, and the plant's readings may run one cycle
    // past the last sensor sample seen.
    assert_eq!(counts["plant_to_hal"], seen);
    // seen - 1 pairs of consecutive samples, minus one per gap.
    let periods = counts["cycle_period"];
    assert!(
        periods < seen && periods + 1 + lost >= seen,
        "{periods} periods, {seen} seen"
    );
    // A period that timed out (lockstep timeout on a starved machine) has
    // no command: a miss, not a lost sample.
    let misses =
        u(&r["deadline_misses"], "count").max(u(&r["deadline_misses"], "held_commands_seen"));
    let dropped =
        u(w, "torques_lost") + u(w, "status_lost") + u(w, "currents_lost") + u(w, "readings_lost");
    let slack = 3 + 2 * (lost + dropped) + misses;
    for key in [
        "end_to_end",
        "controller_to_hal",
        "hal_to_controller",
        "controller_compute",
        "hal_to_plant",
    ] {
        let n = counts[key];
        assert!(
            n <= cycles + 1 && n + slack >= cycles,
            "{key}: {n} samples for {cycles} cycles (slack {slack}: window {w}, misses {})",
            r["deadline_misses"]
        );
    }
    let commands = u(w, "commands_last") - u(w, "commands_first") + 1;
    assert!(
        counts["controller_compute"].abs_diff(commands) <= slack,
        "compute {} vs {commands} commands",
        counts["controller_compute"]
    );
    // Nothing is the sum of more than its parts: e2e is at least each leg.
    let p = |k: &str| u(&m[k], "min_ns");
    assert!(p("end_to_end") >= p("controller_compute"));
    let d = &r["deadline_misses"];
    for k in ["count", "held_commands_seen", "longest_run"] {
        u(d, k);
    }
    let svg = std::fs::read_to_string(&plot).unwrap();
    // Per distribution with samples, its colour twice: the step curve and
    // the legend's line (the first six have samples in any run).
    assert!(svg.starts_with("<svg"));
    for c in [
        "#1F77B4", "#FF7F0E", "#2CA02C", "#D62728", "#9467BD", "#8C564B",
    ] {
        let n = svg
            .split("<polyline")
            .skip(1)
            .filter(|p| {
                p.split('>')
                    .next()
                    .unwrap_or("")
                    .contains(&format!("stroke=\"{c}\""))
            })
            .count();
        assert!(n >= 2, "colour {c}: {n} polylines");
    }

    let status = up.stop().expect("pliant up status");
    assert!(status.success(), "pliant up: {status}");
    assert_clean_prefix(&prefix);
}

#[test]
fn says_so_when_nothing_runs() {
    let _serial = serial();
    let ns = TestNamespace::new("none");
    let (robot, prefix) = (ns.ns.clone(), ns.prefix.clone());
    let out = pliant(&["latency", "--ns", &robot, "--duration", "1"], &prefix);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(err.contains("no Pliant system is running"), "{err}");
    assert!(err.contains(&robot), "{err}");
    let bad = pliant(&["latency", "--ns", &robot, "--duration", "0"], &prefix);
    assert!(!bad.status.success());
    assert!(
        text(&bad.stderr).contains("--duration"),
        "{}",
        text(&bad.stderr)
    );
    assert_clean_prefix(&prefix);
}

#[test]
fn bench_prints_the_ratio_and_cleans_up() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("bench.json");
    let out = pliant(
        &[
            "latency",
            "bench",
            "--iterations",
            "2000",
            "--json",
            json.to_str().unwrap(),
        ],
        "unused_",
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("ratio pliant/raw"), "{stdout}");
    assert!(stdout.contains("timer 1 kHz wake-up lateness"), "{stdout}");
    let r: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(r["schema"], "pliant-latency-bench/v1");
    assert_eq!(u(&r, "iterations"), 2000);
    let cases = r["cases"].as_array().unwrap();
    let modes: Vec<_> = cases.iter().map(|c| c["mode"].as_str().unwrap()).collect();
    for m in ["event", "busy_poll", "paced_1khz"] {
        assert_eq!(
            modes.iter().filter(|x| **x == m).count(),
            2,
            "{m}: hop and round trip"
        );
    }
    for c in cases {
        let name = format!("{} {}", c["mode"], c["measure"]);
        assert_eq!(check_summary(&name, &c["pliant"], true), 2000);
        assert_eq!(check_summary(&name, &c["raw"], true), 2000);
        let p50 = c["ratio"]["p50"].as_f64().unwrap();
        assert!(p50 > 0.0 && p50.is_finite(), "{name}: {p50}");
    }
    assert_eq!(check_summary("timer", &r["timer_lateness"], false), 2000);
    assert_eq!(r["leftover_files"].as_array().unwrap().len(), 0);
    let prefix = r["iceoryx2_prefix"].as_str().unwrap();
    assert!(prefix.starts_with("plbench"));
    assert!(leftovers(prefix).is_empty(), "{:?}", leftovers(prefix));
}
