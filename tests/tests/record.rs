//! `pliant record` against a running lockstep system (real binaries, real
//! shared memory), read back with the `mcap` crate's reader and plain JSON.

use std::collections::{BTreeMap, HashMap};
use std::time::{Duration, Instant};

use serde_json::Value;
use tests::{ChildGuard, Extra, args, bin};

/// Loop channels: one message per control period.
const LOOP: [&str; 6] = [
    "plant/readings",
    "plant/truth",
    "hal/currents",
    "hal/sensors",
    "controller/torques",
    "controller/status",
];

/// Runs `pliant record` on `s` for `duration` s of device time into
/// `out`, taking every status sample the test's own subscriber sees
/// meanwhile; returns the recorder's stdout and those samples by seq.
pub(crate) fn record(
    s: &mut tests::TestSession,
    duration: &str,
    out: &std::path::Path,
) -> (String, HashMap<u64, wire::Status>) {
    let a = tests::args(&[
        "record",
        "--ns",
        &s.processes.ns.ns,
        "--iceoryx2-prefix",
        &s.processes.ns.prefix,
        "--duration",
        duration,
        "--out",
        out.to_str().unwrap(),
    ]);
    let mut rec = ChildGuard::spawn("pliant-record", &bin("pliant"), &a, s.processes.dir.path());
    let mut seen = HashMap::new();
    let end = Instant::now() + Duration::from_secs(120);
    while rec.is_running() {
        assert!(Instant::now() < end, "pliant record did not finish");
        while let Ok(Some(st)) = s.status_rx.take_next() {
            seen.insert(st.seq, st);
        }
        s.pump().unwrap();
        std::thread::sleep(Duration::from_micros(200));
    }
    let (status, stderr) = rec.wait_exit(Duration::from_secs(5));
    let stdout = rec.stdout_text();
    assert!(
        status.success(),
        "pliant record failed ({status}):\n{stdout}\n{stderr}"
    );
    (stdout, seen)
}

#[test]
// Long because it is one system run checked step by step: each check
// reads the state the previous step left, and a system per check would
// multiply the test's time.
fn records_a_lockstep_system_into_mcap() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    // The processes sleep for their inputs (`--spin-us 0`), as the README
    // says for recording a lockstep system: three processes spinning on a
    // 2-CPU machine leave the recorder too little of it to drain its
    // 256-sample queues.
    let slow = || args(&["--spin-us", "0"]);
    let extra = Extra {
        plant: slow(),
        hal: slow(),
        controller: slow(),
    };
    let mut s = tests::start("record", &extra);
    s.wait_running(tests::STARTUP).unwrap();
    let out = s.processes.dir.path().join("run.mcap");
    let (stdout, seen) = record(&mut s, "2", &out);
    println!("{stdout}");
    assert!(stdout.contains(" lost=0 "), "losses reported:\n{stdout}");
    let bytes = std::fs::read(&out).unwrap();

    // Summary: channels, schemas, compressed chunks, the system attachment.
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary section");
    let ns = &s.processes.ns.ns;
    let topics: BTreeMap<String, _> = summary
        .channels
        .values()
        .map(|c| (c.topic.clone(), c.clone()))
        .collect();
    for name in LOOP {
        let c = &topics[&format!("pliant/{ns}/{name}")];
        assert_eq!(c.message_encoding, "json");
        let schema = c.schema.as_ref().expect("a schema");
        assert_eq!(schema.encoding, "jsonschema");
        let js: Value = serde_json::from_slice(&schema.data).unwrap();
        assert_eq!(js["type"], "object", "{name}");
    }
    for name in [
        "tools/setpoint",
        "tools/wrench",
        "controller/setpoint_reply",
        "hal/owner",
    ] {
        assert!(
            topics.contains_key(&format!("pliant/{ns}/{name}")),
            "{name}"
        );
    }
    assert!(!summary.chunk_indexes.is_empty());
    for c in &summary.chunk_indexes {
        assert_eq!(c.compression, "lz4");
        assert!(c.compressed_size < c.uncompressed_size);
    }
    let att = summary
        .attachment_indexes
        .iter()
        .find(|a| a.name == "pliant/system.json")
        .expect("the system attachment");
    let att = mcap::read::attachment(&bytes, att).unwrap();
    let info: Value = serde_json::from_slice(&att.data).unwrap();
    let roles: Vec<&str> = info["processes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["role"].as_str().unwrap())
        .collect();
    assert_eq!(roles, ["sim-plant", "hal", "controller"]);
    assert_eq!(info["timing"], "lockstep");
    let joints: Vec<String> = info["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j.as_str().unwrap().to_string())
        .collect();
    assert_eq!(joints.len(), 7);
    let meta = summary
        .metadata_indexes
        .iter()
        .find(|m| m.name == "pliant")
        .expect("the pliant metadata record");
    let meta = mcap::read::metadata(&bytes, meta).unwrap();
    assert_eq!(meta.metadata["ns"], *ns);
    assert_eq!(meta.metadata["joints"], joints.join(","));

    // Messages: every period of the 2 s window on every loop channel.
    let mut per_topic: BTreeMap<String, Vec<(u64, Value)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let v: Value = serde_json::from_slice(&m.data).unwrap();
        per_topic
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, v));
    }
    let stats = summary.stats.as_ref().expect("statistics");
    assert_eq!(
        stats.message_count,
        per_topic.values().map(|v| v.len() as u64).sum::<u64>()
    );
    for name in LOOP {
        let msgs = &per_topic[&format!("pliant/{ns}/{name}")];
        assert_eq!(msgs.len(), 2001, "{name}: messages in 2 s at 1 kHz");
        let mut times: Vec<u64> = msgs.iter().map(|(t, _)| *t).collect();
        times.sort_unstable();
        assert!(
            times.windows(2).all(|w| w[1] - w[0] == 1_000_000),
            "{name}: one message per 1 ms of device time"
        );
        assert_eq!(times[2000] - times[0], 2_000_000_000, "{name}");
    }

    // Decoded values against the status samples the test saw itself.
    let status = &per_topic[&format!("pliant/{ns}/controller/status")];
    let mut compared = 0;
    for (log_time, v) in status {
        let Some(st) = seen.get(&v["seq"].as_u64().unwrap()) else {
            continue;
        };
        assert_eq!(*log_time, st.device_time_ns);
        assert_eq!(v["device_time_ns"].as_u64().unwrap(), st.device_time_ns);
        assert_eq!(v["commands"].as_u64().unwrap(), st.commands);
        for (field, values) in [("q_n", &st.q_n), ("f", &st.f), ("tau_c", &st.tau_c)] {
            let obj = v[field].as_object().unwrap();
            assert_eq!(obj.len(), 7, "{field}: active joints only");
            for (i, j) in joints.iter().enumerate() {
                let x = obj[j].as_f64().unwrap();
                assert_eq!(x.to_bits(), values[i].to_bits(), "{field}.{j}");
            }
        }
        let back: wire::Status =
            tools::record::schema::decode(serde_json::to_vec(v).unwrap().as_slice(), &joints)
                .unwrap();
        assert_eq!(back, *st, "decoded status equals the sample");
        compared += 1;
    }
    println!("compared {compared} status samples bit for bit");
    assert!(compared >= 100, "only {compared} status samples compared");

    // `pliant plot` draws the recording: one curve per joint, labelled by name.
    let svg = s.processes.dir.path().join("tau.svg");
    let plot = |signals: &str| {
        tests::run_with_timeout(
            &bin("pliant"),
            &tests::args(&[
                "plot",
                out.to_str().unwrap(),
                "--signals",
                signals,
                "--out",
                svg.to_str().unwrap(),
            ]),
            Duration::from_secs(60),
        )
    };
    let o = plot("controller/status.tau_c,sensors.q_s");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg"));
    for j in &joints {
        assert!(
            text.contains(&format!("tau_c {j}")),
            "legend entry tau_c {j}"
        );
        assert!(text.contains(&format!("q_s {j}")), "legend entry q_s {j}");
    }
    assert!(
        text.matches("<polyline").count() >= 14,
        "a curve per joint and signal"
    );
    // PNG: the bitmap backend with the embedded font.
    let png = s.processes.dir.path().join("tau.png");
    let o = tests::run_with_timeout(
        &bin("pliant"),
        &tests::args(&[
            "plot",
            out.to_str().unwrap(),
            "--signals",
            "status.tau_c",
            "--out",
            png.to_str().unwrap(),
        ]),
        Duration::from_secs(60),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "a PNG file");
    let o = plot("controller/nothing.x");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("no channel controller/nothing") && err.contains("hal/sensors"),
        "{err}"
    );
    s.into_processes().stop_and_check_clean();
}

#[test]
fn refuses_an_empty_namespace_and_a_bad_service() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    let ns = tests::TestNamespace::new("recnone");
    let dir = tempfile::tempdir().unwrap();
    let run = |extra: &[&str]| {
        let mut a = tests::args(&[
            "record",
            "--ns",
            &ns.ns,
            "--iceoryx2-prefix",
            &ns.prefix,
            "--out",
        ]);
        a.push(dir.path().join("x.mcap").display().to_string());
        a.extend(tests::args(extra));
        tests::run_with_timeout(&bin("pliant"), &a, Duration::from_secs(60))
    };
    let o = run(&["--duration", "1", "--services", "hal/nothing"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("--services hal/nothing") && err.contains("hal/sensors"),
        "{err}"
    );
    let o = run(&["--duration", "0"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("--duration 0") && err.contains("accepted"),
        "{err}"
    );
    // Nothing runs in the namespace: a clear error, no file left behind.
    let o = run(&["--duration", "1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("no sensor sample") && err.contains(&ns.ns),
        "{err}"
    );
    assert!(!dir.path().join("x.mcap").exists());
    ns.assert_clean();
}
