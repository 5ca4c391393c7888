//! `pliant view` against a running lockstep system (real binaries, real
//! shared memory), read by a WebSocket client of this test speaking
//! Foxglove's protocol (`foxglove.sdk.v1`): `serverInfo` and `advertise`
//! (JSON text frames), `subscribe`, then binary `messageData` frames
//! (opcode 0x01, u32 subscription id, u64 log time in ns, the payload; all
//! little endian), whose JSON payloads are decoded with the recorder's
//! decoder.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use tests::{ChildGuard, Extra, bin};
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

/// The subprotocol the foxglove crate's server speaks.
const SUBPROTOCOL: &str = "foxglove.sdk.v1";
/// Messages of each subscribed loop channel the test decodes.
const WANT: usize = 300;

fn joints() -> Vec<String> {
    let pkg = robots::Package::resolve("gen3").unwrap();
    let model = system::config::package_model(&pkg).unwrap();
    model.joints().iter().map(|j| j.name.clone()).collect()
}

fn view_args(s: &tests::TestSession, extra: &[&str]) -> Vec<String> {
    let mut a = tests::args(&[
        "view",
        "--ns",
        &s.processes.ns.ns,
        "--iceoryx2-prefix",
        &s.processes.ns.prefix,
        "--quiet",
    ]);
    a.extend(tests::args(extra));
    a
}

/// The port a running `pliant view` printed (`view: url=... port=P ...`).
fn wait_port(view: &mut ChildGuard) -> u16 {
    let end = Instant::now() + Duration::from_secs(60);
    loop {
        if let Some(line) = view
            .stdout_text()
            .lines()
            .find(|l| l.starts_with("view: url="))
        {
            return tests::field(line, "port").parse().unwrap();
        }
        assert!(
            view.is_running(),
            "pliant view exited:\n{}",
            view.stderr_text()
        );
        assert!(Instant::now() < end, "pliant view did not listen");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn connect(port: u16) -> WebSocket<TcpStream> {
    let stream = TcpStream::connect(("127.0.0.1", port)).unwrap();
    // A bounded wait per read, so the test pumps the system meanwhile.
    stream
        .set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let mut req = format!("ws://127.0.0.1:{port}")
        .into_client_request()
        .unwrap();
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", SUBPROTOCOL.parse().unwrap());
    let (ws, resp) = tungstenite::client(req, stream).expect("WebSocket handshake");
    assert_eq!(
        resp.headers()["Sec-WebSocket-Protocol"],
        SUBPROTOCOL,
        "the server negotiated Foxglove's subprotocol"
    );
    ws
}

/// The next frame, or None after the read timeout.
fn next(ws: &mut WebSocket<TcpStream>) -> Option<Message> {
    match ws.read() {
        Ok(m) => Some(m),
        Err(tungstenite::Error::Io(e))
            if matches!(
                e.kind(),
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
            ) =>
        {
            None
        }
        Err(e) => panic!("WebSocket read: {e}"),
    }
}

/// One `messageData` frame: (subscription id, log time ns, payload).
fn message_data(b: &[u8]) -> (u32, u64, &[u8]) {
    assert!(b.len() >= 13, "messageData frame of {} bytes", b.len());
    assert_eq!(b[0], 0x01, "opcode messageData");
    let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
    let t = u64::from_le_bytes(b[5..13].try_into().unwrap());
    (sub, t, &b[13..])
}

#[test]
// Long because it is one system run checked step by step: each check
// reads the state the previous step left, and a system per check would
// multiply the test's time.
fn serves_the_recorders_channels_to_a_foxglove_client() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    let mut s = tests::start("view", &Extra::default());
    s.wait_running(tests::STARTUP).unwrap();
    let joints = joints();
    let robot = s.processes.ns.namespace();
    let defs = tools::record::sample::channels(&robot);

    // Port 0: the server takes a free port and prints it.
    let mut view = ChildGuard::spawn(
        "pliant-view",
        &bin("pliant"),
        &view_args(&s, &["--port", "0"]),
        s.processes.dir.path(),
    )
    .stop_with(libc::SIGINT, Duration::from_secs(10));
    let port = wait_port(&mut view);
    let out = view.stdout_text();
    assert!(
        out.contains(&format!("ws://127.0.0.1:{port}")),
        "the URL to open:\n{out}"
    );
    let mut ws = connect(port);

    // serverInfo, then the channels.
    let mut info = None;
    let mut channels: BTreeMap<String, Value> = BTreeMap::new();
    let want_topics: BTreeSet<String> = defs
        .iter()
        .map(|d| d.service.clone())
        .chain([format!("pliant/{}/view/latency", s.processes.ns.ns)])
        .collect();
    let end = Instant::now() + Duration::from_secs(30);
    while info.is_none() || channels.len() < want_topics.len() {
        assert!(
            Instant::now() < end,
            "no full advertisement; got {:?}",
            channels.keys()
        );
        s.pump().unwrap();
        let Some(Message::Text(t)) = next(&mut ws) else {
            continue;
        };
        let v: Value = serde_json::from_str(&t).unwrap();
        match v["op"].as_str() {
            Some("serverInfo") => info = Some(v),
            Some("advertise") => {
                for c in v["channels"].as_array().unwrap() {
                    channels.insert(c["topic"].as_str().unwrap().to_string(), c.clone());
                }
            }
            _ => {}
        }
    }
    let info = info.unwrap();
    assert!(
        info["name"].as_str().unwrap().contains(&s.processes.ns.ns),
        "{info}"
    );
    assert_eq!(
        channels.keys().cloned().collect::<BTreeSet<_>>(),
        want_topics,
        "the recorder's channels and the latency channel"
    );
    for d in &defs {
        let c = &channels[&d.service];
        assert_eq!(c["encoding"], "json", "{}", d.service);
        assert_eq!(c["schemaName"], d.type_name, "{}", d.service);
        assert_eq!(c["schemaEncoding"], "jsonschema", "{}", d.service);
        let schema: Value = serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
        assert_eq!(schema["type"], "object", "{}", d.service);
        assert_eq!(
            schema,
            (d.schema)(&joints),
            "{}: the recorder's JSON Schema",
            d.service
        );
    }

    // Subscribe to sensors, status and latency.
    let id = |topic: &str| channels[&format!("pliant/{}/{topic}", s.processes.ns.ns)]["id"].clone();
    let subscribe = json!({
        "op": "subscribe",
        "subscriptions": [
            {"id": 1, "channelId": id("hal/sensors")},
            {"id": 2, "channelId": id("controller/status")},
            {"id": 3, "channelId": id("view/latency")},
        ],
    });
    ws.send(Message::Text(subscribe.to_string().into()))
        .unwrap();

    let mut sensors: Vec<(u64, wire::Sensors)> = Vec::new();
    let mut status: Vec<(u64, wire::Status)> = Vec::new();
    let mut latency: Vec<Value> = Vec::new();
    let mut seen: HashMap<u64, wire::Status> = HashMap::new();
    let end = Instant::now() + Duration::from_secs(120);
    while sensors.len() < WANT || status.len() < WANT || latency.len() < WANT {
        assert!(
            Instant::now() < end,
            "messages: {} sensors, {} status, {} latency",
            sensors.len(),
            status.len(),
            latency.len()
        );
        while let Ok(Some(st)) = s.status_rx.take_next() {
            seen.insert(st.seq, st);
        }
        s.pump().unwrap();
        let Some(Message::Binary(b)) = next(&mut ws) else {
            continue;
        };
        let (sub, t, payload) = message_data(&b);
        match sub {
            1 => {
                let v: Value = serde_json::from_slice(payload).unwrap();
                let keys: Vec<&String> = v["q_s"].as_object().unwrap().keys().collect();
                let mut want: Vec<&String> = joints.iter().collect();
                want.sort();
                assert_eq!(keys, want, "q_s keyed by the robot's joint names");
                let x: wire::Sensors =
                    tools::record::schema::decode(payload, &joints).expect("a sensors message");
                sensors.push((t, x));
            }
            2 => {
                let x: wire::Status =
                    tools::record::schema::decode(payload, &joints).expect("a status message");
                status.push((t, x));
            }
            3 => latency.push(serde_json::from_slice(payload).unwrap()),
            other => panic!("subscription {other} was never asked for"),
        }
    }

    for (t, x) in &sensors {
        assert_eq!(*t, x.device_time_ns, "log time = device time");
        assert_eq!(x.n_joints as usize, joints.len());
        for v in [&x.q_s, &x.qd_s, &x.tau_s] {
            assert!(v[..joints.len()].iter().all(|a| a.is_finite()));
        }
    }
    assert!(
        sensors
            .windows(2)
            .all(|w| w[1].1.seq > w[0].1.seq && w[1].1.device_time_ns > w[0].1.device_time_ns),
        "sensor seq and device time increase"
    );
    for (t, x) in &status {
        assert_eq!(*t, x.device_time_ns, "log time = device time");
    }
    assert!(status.windows(2).all(|w| w[1].1.seq > w[0].1.seq));
    // Bit for bit the samples the test's own subscriber saw.
    let compared = status
        .iter()
        .filter_map(|(_, x)| seen.get(&x.seq).map(|own| assert_eq!(own, x)))
        .count();
    println!(
        "decoded {} sensors, {} status ({compared} compared bit for bit), {} latency; \
         first latency {}",
        sensors.len(),
        status.len(),
        latency.len(),
        latency[0]
    );
    assert!(
        compared >= WANT / 2,
        "only {compared} status samples compared"
    );
    for v in &latency {
        let hop = |k: &str| v[k].as_u64().unwrap_or_else(|| panic!("{k} in {v}"));
        assert_eq!(
            hop("hal_to_controller_ns") + hop("controller_answer_ns"),
            hop("sensors_to_command_ns"),
            "{v}"
        );
        let _ = hop("plant_to_hal_ns");
    }

    // A second server on the same port: a clear error naming it.
    let o = tests::run_with_timeout(
        &bin("pliant"),
        &view_args(&s, &["--port", &port.to_string()]),
        Duration::from_secs(60),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!("--port {port}")) && err.contains("in use"),
        "{err}"
    );

    // Ctrl-C: exit 0 and the figures.
    drop(ws);
    view.signal(libc::SIGINT);
    let (st, stderr) = view.wait_exit(Duration::from_secs(30));
    let out = view.stdout_text();
    assert!(
        st.success(),
        "pliant view after SIGINT: {st}\n{out}\n{stderr}"
    );
    let last = out
        .lines()
        .find(|l| l.starts_with("view: stopped"))
        .unwrap();
    assert!(
        tests::field(last, "sent").parse::<u64>().unwrap() >= 3 * WANT as u64,
        "{last}"
    );
    s.into_processes().stop_and_check_clean();
}

#[test]
fn writes_the_layout_and_refuses_an_empty_namespace() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    let ns = tests::TestNamespace::new("viewnone");
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("layout.json");
    let run = |extra: &[&str]| {
        let mut a = tests::args(&["view", "--ns", &ns.ns, "--iceoryx2-prefix", &ns.prefix]);
        a.extend(tests::args(extra));
        tests::run_with_timeout(&bin("pliant"), &a, Duration::from_secs(60))
    };
    let o = run(&["--layout", file.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let layout: Value = serde_json::from_slice(&std::fs::read(&file).unwrap()).unwrap();
    let joints = joints();
    let topics = tools::view::advertised(&ns.namespace(), &joints);
    let n = tools::view::check_layout(&layout, &topics).unwrap();
    assert_eq!(n, 33, "message paths of the layout");

    // Nothing runs in the namespace: a clear error once the wait is over.
    let o = run(&["--port", "0", "--wait", "1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("no sensor sample") && err.contains(&ns.ns),
        "{err}"
    );
    let o = run(&["--wait", "0"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--wait 0") && err.contains("accepted"),
        "{err}"
    );
    ns.assert_clean();
}
