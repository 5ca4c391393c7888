//! The black box of the HAL and the controller against a running lockstep
//! system (real binaries, real shared memory): after ~1 s of device time
//! the plant is stopped, the HAL counts its device lost (exit 3) and the
//! controller its sensors; each prints `black box: PATH`, and the files are
//! read back with the `mcap` crate's reader.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde_json::Value;
use tests::{Extra, args};
use wire::{Sensors, Status, Torques};

/// `--black-box-seconds` of both: shorter than the run, so the ring wraps.
const SECONDS: &str = "0.5";
/// Periods that holds at the Gen3's 1 ms.
const PERIODS: usize = 500;

/// The path after `<role>: black box: ` in `stderr`, if printed.
fn printed_path(stderr: &str, role: &str) -> Option<PathBuf> {
    let key = format!("{role}: black box: ");
    stderr
        .lines()
        .find_map(|l| l.strip_prefix(&key))
        .map(|p| PathBuf::from(p.trim()))
}

/// A black box file's messages per topic (log time, JSON), and its
/// metadata records by name.
struct BlackBoxFile {
    topics: BTreeMap<String, Vec<(u64, Value)>>,
    meta: BTreeMap<String, BTreeMap<String, String>>,
}

fn read(path: &Path) -> BlackBoxFile {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary section");
    for c in summary.channels.values() {
        assert_eq!(c.message_encoding, "json", "{}", c.topic);
        assert_eq!(c.schema.as_ref().unwrap().encoding, "jsonschema");
    }
    let meta = summary
        .metadata_indexes
        .iter()
        .map(|m| {
            let m = mcap::read::metadata(&bytes, m).unwrap();
            (m.name, m.metadata)
        })
        .collect();
    let mut topics: BTreeMap<String, Vec<(u64, Value)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        topics
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, serde_json::from_slice(&m.data).unwrap()));
    }
    BlackBoxFile { topics, meta }
}

/// Checks the sensors (and torques, and status if `with_status`) of a
/// black box: a full ring of consecutive periods, device time stepping by
/// the period, finite values keyed by the robot's joints, commands
/// answering their period's sample.
fn check_loop_channels(f: &BlackBoxFile, ns: &str, joints: &[String], with_status: bool) {
    let topic = |name: &str| format!("pliant/{ns}/{name}");
    let sensors: Vec<Sensors> = f.topics[&topic("hal/sensors")]
        .iter()
        .map(|(t, v)| {
            let s: Sensors = recording::schema::decode(&serde_json::to_vec(v).unwrap(), joints)
                .expect("a sensors message");
            assert_eq!(*t, s.device_time_ns, "log time = device time");
            let keys: Vec<&String> = v["q_s"].as_object().unwrap().keys().collect();
            let mut want: Vec<&String> = joints.iter().collect();
            want.sort();
            let mut got = keys.clone();
            got.sort();
            assert_eq!(got, want, "q_s keyed by the robot's joint names");
            s
        })
        .collect();
    assert_eq!(sensors.len(), PERIODS, "a full ring after ~1 s");
    for w in sensors.windows(2) {
        assert_eq!(w[1].seq, w[0].seq + 1, "consecutive sensor seq");
        assert_eq!(
            w[1].device_time_ns - w[0].device_time_ns,
            w[0].period_ns,
            "device time steps by the period"
        );
    }
    for s in &sensors {
        let n = s.n_joints as usize;
        assert_eq!(n, joints.len());
        for v in s.q_s[..n].iter().chain(&s.qd_s[..n]).chain(&s.tau_s[..n]) {
            assert!(v.is_finite(), "non-finite sensor value in seq {}", s.seq);
        }
    }
    let torques: Vec<Torques> = f.topics[&topic("controller/torques")]
        .iter()
        .map(|(_, v)| recording::schema::decode(&serde_json::to_vec(v).unwrap(), joints).unwrap())
        .collect();
    assert_eq!(torques.len(), PERIODS, "every period answered");
    for (t, s) in torques.iter().zip(&sensors) {
        assert_eq!(
            t.sensor_seq, s.seq,
            "the command answers its period's sample"
        );
        assert!(t.tau_c[..joints.len()].iter().all(|v| v.is_finite()));
    }
    let status = f.topics.get(&topic("controller/status"));
    if with_status {
        let status: Vec<Status> = status
            .expect("the controller keeps its status")
            .iter()
            .map(|(_, v)| {
                recording::schema::decode(&serde_json::to_vec(v).unwrap(), joints).unwrap()
            })
            .collect();
        assert_eq!(status.len(), PERIODS);
        for (st, s) in status.iter().zip(&sensors) {
            assert_eq!(st.sensor_seq, s.seq);
            assert_eq!(st.state, wire::ControllerState::Running as u32);
        }
    } else {
        assert!(status.is_none(), "the HAL keeps no status");
    }
}

#[test]
// Long because it is one system run checked step by step: each check
// reads the state the previous step left, and a system per check would
// multiply the test's time.
fn hal_and_controller_write_their_black_box_when_the_plant_stops() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().to_str().unwrap();
    let bb = ["--black-box-seconds", SECONDS, "--black-box-dir", dir];
    let mut hal = args(&bb);
    // Lost within a test's patience (the System raises it for load).
    hal.extend(args(&["--device-timeout", "300"]));
    let mut s = tests::start(
        "black-box",
        &Extra {
            hal,
            controller: args(&bb),
            ..Default::default()
        },
    );
    s.wait_running(tests::STARTUP).unwrap();
    s.advance(1.0).unwrap();
    let ns = s.processes.ns.ns.clone();

    // Stop the plant (SIGTERM: it leaves no stale ports behind).
    let mut plant = s.processes.take("sim-plant");
    plant.stop();
    let mut hal = s.processes.take("hal");
    let (status, hal_err) = hal.wait_exit(Duration::from_secs(60));
    assert_eq!(
        status.code(),
        Some(3),
        "the HAL exits on device loss:\n{hal_err}"
    );
    let hal_file = printed_path(&hal_err, "hal")
        .unwrap_or_else(|| panic!("the HAL printed no black box:\n{hal_err}"));
    let ctl = s.processes.child("controller");
    let ctl_file = test_support::wait_for(
        Duration::from_secs(60),
        || format!("controller stderr:\n{}", ctl.stderr_text()),
        || printed_path(&ctl.stderr_text(), "controller"),
    );
    let ctl_name = ctl_file.file_name().unwrap().to_string_lossy().to_string();
    assert!(
        ctl_name.starts_with("controller-sensors_lost-"),
        "{ctl_name}"
    );
    let hal_name = hal_file.file_name().unwrap().to_string_lossy().to_string();
    assert!(hal_name.starts_with("hal-device_lost-"), "{hal_name}");
    for f in [&hal_file, &ctl_file] {
        assert_eq!(f.parent(), Some(out.path()), "--black-box-dir");
    }

    let joints: Vec<String> = model::Model::gen3()
        .joints()
        .iter()
        .map(|j| j.name.clone())
        .collect();
    for (file, role, fault, with_status) in [
        (&hal_file, "hal", "device_lost", false),
        (&ctl_file, "controller", "sensors_lost", true),
    ] {
        let f = read(file);
        let m = &f.meta["pliant/black_box"];
        assert_eq!(m["role"], role);
        assert_eq!(m["fault"], fault);
        assert_eq!(m["periods"], PERIODS.to_string());
        assert_eq!(m["period_ns"], "1000000");
        assert!(!m["detail"].is_empty());
        let p = &f.meta["pliant"];
        assert_eq!(p["ns"], ns);
        assert_eq!(p["joints"], joints.join(","));
        check_loop_channels(&f, &ns, &joints, with_status);
        println!(
            "{role}: {} ({} bytes), fault {fault}: {}",
            file.display(),
            std::fs::metadata(file).unwrap().len(),
            m["detail"]
        );
    }

    // `pliant plot` draws a black box as it draws a recording.
    let svg = out.path().join("bb.svg");
    let plot = test_support::run_with_timeout(
        &tests::bin("pliant"),
        &args(&[
            "plot",
            ctl_file.to_str().unwrap(),
            "--signals",
            "sensors.q_s,torques.tau_c,status.tau_c",
            "--out",
            svg.to_str().unwrap(),
        ]),
        Duration::from_secs(60),
    );
    assert!(
        plot.status.success(),
        "pliant plot: {}",
        String::from_utf8_lossy(&plot.stderr)
    );
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));

    // The controller goes on (sensors may return); stop it cleanly.
    let mut ctl = s.processes.children.remove(0);
    let st = ctl.stop().unwrap();
    assert!(st.success(), "controller: {st}\n{}", ctl.stderr_text());
    s.into_processes().ns.assert_used_and_clean();
}

#[test]
fn the_hal_writes_its_black_box_when_the_controller_stops_answering() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().to_str().unwrap();
    let mut s = tests::start(
        "black-box-wd",
        &Extra {
            // 20 periods unanswered at 20 ms each: the watchdog within 0.5 s.
            hal: args(&[
                "--black-box-seconds",
                SECONDS,
                "--black-box-dir",
                dir,
                "--lockstep-timeout",
                "20",
            ]),
            ..Default::default()
        },
    );
    s.wait_running(tests::STARTUP).unwrap();
    s.advance(1.0).unwrap();
    let mut ctl = s.processes.take("controller");
    assert!(ctl.stop().unwrap().success(), "{}", ctl.stderr_text());
    // The HAL goes on in the safe state; its writer thread writes the file.
    let hal = s.processes.child("hal");
    let file = test_support::wait_for(
        Duration::from_secs(60),
        || format!("HAL stderr:\n{}", hal.stderr_text()),
        || printed_path(&hal.stderr_text(), "hal"),
    );
    let name = file.file_name().unwrap().to_string_lossy().to_string();
    assert!(name.starts_with("hal-watchdog-"), "{name}");
    let f = read(&file);
    assert_eq!(f.meta["pliant/black_box"]["fault"], "watchdog");
    let ns = s.processes.ns.ns.clone();
    let sensors = &f.topics[&format!("pliant/{ns}/hal/sensors")];
    let torques = &f.topics[&format!("pliant/{ns}/controller/torques")];
    assert_eq!(sensors.len(), PERIODS);
    // The periods the watchdog counted have no answer; the ones before do.
    let unanswered = sensors.len() - torques.len();
    assert!(
        (20..PERIODS).contains(&unanswered),
        "{unanswered} unanswered periods of {PERIODS}"
    );
    let seqs: Vec<u64> = sensors
        .iter()
        .map(|(_, v)| v["seq"].as_u64().unwrap())
        .collect();
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "consecutive seq");
    let last_answered = torques.last().unwrap().1["sensor_seq"].as_u64().unwrap();
    assert_eq!(
        last_answered,
        seqs[PERIODS - 1 - unanswered],
        "the unanswered periods are the last ones"
    );
    s.into_processes().stop_and_check_clean();
}
