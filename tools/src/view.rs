//! `pliant view`: the services of a running namespace, live, on a Foxglove
//! WebSocket server (the `foxglove` crate's), with the channels of
//! `pliant record`.
//!
//! - **Channels**: one per service, its topic the service name
//!   (`pliant/<ns>/hal/sensors`), its schema the sample's versioned type
//!   name with the recorder's JSON Schema, messages in the recorder's JSON
//!   ([`crate::record::schema`]); one more, `pliant/<ns>/view/latency`
//!   ([`LATENCY_TOPIC`]), per torque command the hops it took in ns, made
//!   here from the stamps the loop wrote (Foxglove's message paths cannot
//!   subtract two fields).
//! - **Log time = device time**, as in a recording (the recorder's poll
//!   loop, [`crate::record::attach::poll`], takes the samples and joins
//!   their times).
//! - **Without disturbing the loop**: the recorder's plain subscribers; a
//!   separate thread encodes only what a client subscribed to and hands it
//!   to the server, whose queue per client (see [`BACKLOG`]) drops the
//!   oldest messages of a client too slow to read them.
//! - **Layout**: [`layout`] is a Foxglove layout with Plot panels of joint
//!   positions against the setpoint, commanded torques, the friction
//!   observer's torque and the latency figures, for one namespace and its
//!   joints; `tools/foxglove/pliant.json` is the one for gen3.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, bail};
use foxglove::{Context, FoxgloveError, PartialMetadata, RawChannel, Schema, WebSocketServer};
use serde_json::{Value, json};

use crate::record::attach::{self, Item};
use crate::record::sample::{self, AnySample, ChannelDef, Codecs};
use crate::record::schema::{MESSAGE_ENCODING, SCHEMA_ENCODING};
use crate::record::system;
use ::system::TargetArgs;

/// Messages queued per client before the oldest are dropped: 1 s of every
/// loop channel at 1 kHz, with room to spare.
pub const BACKLOG: usize = 16_384;

/// The derived channel's path under the namespace.
pub const LATENCY_TOPIC: &str = "view/latency";
/// The derived channel's schema name.
pub const LATENCY_SCHEMA: &str = "pliant.view.Latency.v1";

/// What to serve, and where.
#[derive(Debug, Clone)]
pub struct ViewOptions {
    /// The namespace (and iceoryx2 prefix).
    pub robot: TargetArgs,
    /// Address to listen on (an IP address or host name).
    pub bind: String,
    /// TCP port (0: any free one; the one taken is in [`Listening`]).
    pub port: u16,
    /// How long to wait for the first sensor sample before giving up (no
    /// system running in the namespace).
    pub first_sample: Duration,
}

/// The server, once it listens.
#[derive(Debug, Clone)]
pub struct Listening {
    /// The address as given.
    pub bind: String,
    /// The port taken.
    pub port: u16,
    /// Topics advertised, in channel order.
    pub topics: Vec<String>,
}

impl Listening {
    /// The URL a Foxglove client opens (`ws://127.0.0.1:8765`).
    pub fn url(&self) -> String {
        if self.bind.contains(':') {
            format!("ws://[{}]:{}", self.bind, self.port)
        } else {
            format!("ws://{}:{}", self.bind, self.port)
        }
    }
}

/// What a session forwarded.
#[derive(Debug, Clone, Default)]
pub struct Forwarded {
    /// Samples taken from the services.
    pub taken: u64,
    /// Messages handed to the server (samples a client subscribed to,
    /// and latency messages).
    pub sent: u64,
}

/// Per-second figures for the caller's progress line.
#[derive(Debug, Clone, Copy, Default)]
pub struct Tick {
    /// Samples taken in the last second.
    pub taken: u64,
    /// Messages handed to the server in the last second.
    pub sent: u64,
    /// Clients connected.
    pub clients: usize,
}

/// The per-command hops of [`LATENCY_TOPIC`], ns: each the difference of
/// two CLOCK_MONOTONIC stamps the loop processes wrote (the control law's
/// own step is `status.compute_ns`).
const LATENCY_FIELDS: [(&str, &str); 4] = [
    (
        "plant_to_hal_ns",
        "readings published (plant) -> the sensors made from them published (HAL), ns",
    ),
    (
        "hal_to_controller_ns",
        "sensors published (HAL) -> taken by the controller, ns",
    ),
    (
        "controller_answer_ns",
        "sensors taken by the controller -> its command handed to iceoryx2, ns",
    ),
    (
        "sensors_to_command_ns",
        "sensors published (HAL) -> the command answering them handed to iceoryx2, ns",
    ),
];

/// The JSON Schema of [`LATENCY_TOPIC`].
pub fn latency_schema() -> Value {
    let mut props = serde_json::Map::new();
    props.insert(
        "sensor_seq".into(),
        json!({"type": "integer", "description": "seq of the sensor sample the command answered"}),
    );
    for (name, d) in LATENCY_FIELDS {
        props.insert(
            name.into(),
            json!({"type": "integer", "minimum": 0, "description": d}),
        );
    }
    json!({
        "title": LATENCY_SCHEMA,
        "description": "the hops of one torque command, from the loop's own stamps (pliant view)",
        "type": "object",
        "properties": props,
    })
}

/// The hops of one command; `None` while a stamp it needs is missing or
/// out of order (a restarted process, a sample not taken).
fn latency_of(t: &wire::Torques, sensors: &VecDeque<(u64, u64, u64, u64)>) -> Option<Value> {
    let &(_, _, stamp, source) = sensors
        .iter()
        .rev()
        .find(|(hal, seq, _, _)| *hal == t.hal_instance_id && *seq == t.sensor_seq)?;
    if !(source <= stamp
        && stamp == t.sensor_stamp_ns
        && t.sensor_stamp_ns <= t.sensor_taken_ns
        && t.sensor_taken_ns <= t.sent_ns)
    {
        return None;
    }
    Some(json!({
        "sensor_seq": t.sensor_seq,
        "plant_to_hal_ns": stamp - source,
        "hal_to_controller_ns": t.sensor_taken_ns - t.sensor_stamp_ns,
        "controller_answer_ns": t.sent_ns - t.sensor_taken_ns,
        "sensors_to_command_ns": t.sent_ns - t.sensor_stamp_ns,
    }))
}

fn channel(ctx: &Arc<Context>, topic: &str, name: &str, schema: &Value) -> Result<Arc<RawChannel>> {
    ctx.channel_builder(topic)
        .message_encoding(MESSAGE_ENCODING)
        .schema(Schema::new(
            name,
            SCHEMA_ENCODING,
            serde_json::to_vec(schema).expect("a JSON value serialises"),
        ))
        .build_raw()
        .with_context(|| format!("cannot make the channel {topic}"))
}

/// Serves the system of `opts.robot` (see the module docs) until SIGINT or
/// SIGTERM. `listening` is called once the server listens; `tick` once a
/// second.
// Long because it wires the server, its channels and the polling thread
// in the order they must start; each step uses what the one before made.
pub fn view(
    opts: &ViewOptions,
    listening: impl FnOnce(&Listening),
    mut tick: impl FnMut(Tick) + Send + 'static,
) -> Result<Forwarded> {
    let name = opts.robot.namespace()?;
    // The node first: from here on SIGINT/SIGTERM is a request to stop
    // (iceoryx2 handles them), so a Ctrl-C while the server starts ends the
    // session cleanly.
    let node = wire::ipc::open_node(
        &node::node_name("pliant-view", &name),
        &opts.robot.iceoryx2()?,
    )?;
    let defs = sample::channels(&name);
    let info = system::capture(&opts.robot)?;
    let joints = info.joints.clone();

    let ctx = Context::new();
    let mut channels = Vec::with_capacity(defs.len());
    for d in &defs {
        channels.push(channel(
            &ctx,
            &d.service,
            d.type_name,
            &(d.schema)(&joints),
        )?);
    }
    let latency_topic = format!("pliant/{}/{LATENCY_TOPIC}", name.as_str());
    let latency = channel(&ctx, &latency_topic, LATENCY_SCHEMA, &latency_schema())?;

    let server = WebSocketServer::new()
        .context(&ctx)
        .name(format!("pliant view {}", name.as_str()))
        .bind(opts.bind.clone(), opts.port)
        .message_backlog_size(BACKLOG)
        .start_blocking()
        .map_err(|e| match e {
            FoxgloveError::Bind(io) => anyhow::anyhow!(
                "--port {} on --bind {}: cannot listen ({io}){}",
                opts.port,
                opts.bind,
                if io.kind() == std::io::ErrorKind::AddrInUse {
                    "; another program uses the port: pick another with --port P (1..65535, 0 = any free one)"
                } else {
                    ""
                }
            ),
            e => anyhow::anyhow!("cannot start the WebSocket server on {}:{}: {e}", opts.bind, opts.port),
        })?;
    let mut topics: Vec<String> = defs.iter().map(|d| d.service.clone()).collect();
    topics.push(latency_topic);
    listening(&Listening {
        bind: opts.bind.clone(),
        port: server.port(),
        topics,
    });

    let (tx, rx) = mpsc::channel::<Item>();
    let sensors_index = index_of::<wire::Sensors>(&defs);
    let forwarder = std::thread::spawn(move || -> Forwarded {
        let codecs = Codecs::default();
        let mut buf = Vec::with_capacity(4096);
        let mut done = Forwarded::default();
        let mut last = Forwarded::default();
        let mut second = Instant::now();
        // (hal, seq, stamp_ns, source_stamp_ns) of the newest sensor samples:
        // the commands answering them come after them (the recorder takes
        // answers before their sources, and hands sources on first).
        let mut sensors: VecDeque<(u64, u64, u64, u64)> = VecDeque::with_capacity(256);
        let mut forward = |item: &Item, done: &mut Forwarded| {
            done.taken += 1;
            match &item.sample {
                AnySample::Sensors(s) if item.channel == sensors_index => {
                    if sensors.len() == 256 {
                        sensors.pop_front();
                    }
                    sensors.push_back((s.hal_instance_id, s.seq, s.stamp_ns, s.source_stamp_ns));
                }
                AnySample::Torques(t) if latency.has_sinks() => {
                    if let Some(v) = latency_of(t, &sensors) {
                        buf.clear();
                        serde_json::to_writer(&mut buf, &v).expect("a JSON value serialises");
                        latency.log_with_meta(&buf, PartialMetadata::with_log_time(item.log_time));
                        done.sent += 1;
                    }
                }
                _ => {}
            }
            let ch = &channels[item.channel];
            // Encoding is the costly part: only what a client asked for.
            if ch.has_sinks() {
                buf.clear();
                item.sample.encode(&codecs, &joints, &mut buf);
                ch.log_with_meta(&buf, PartialMetadata::with_log_time(item.log_time));
                done.sent += 1;
            }
        };
        loop {
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(item) => forward(&item, &mut done),
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
            if second.elapsed() >= Duration::from_secs(1) {
                second = Instant::now();
                tick(Tick {
                    taken: done.taken - last.taken,
                    sent: done.sent - last.sent,
                    clients: server.client_count(),
                });
                last = done.clone();
            }
        }
        server.stop().wait_blocking();
        done
    });
    let window = attach::Window {
        duration_ns: None,
        idle: Duration::MAX,
        first_sample: opts.first_sample,
        start_ns: None,
        create: false,
    };
    let selected = vec![true; defs.len()];
    let polled = attach::poll(&node, &name, &defs, &selected, window, &tx, None);
    drop(tx);
    let done = forwarder
        .join()
        .map_err(|_| anyhow::anyhow!("the view's forwarder panicked"))?;
    polled?;
    Ok(done)
}

fn index_of<T: wire::WireSample>(defs: &[ChannelDef]) -> usize {
    defs.iter()
        .position(|d| d.type_name == T::TYPE_NAME)
        .expect("every sample type has a channel")
}

/// A topic as Foxglove's message paths write it: bare when it is letters,
/// digits, `_` and `/` only, else in double quotes.
pub fn path_topic(topic: &str) -> String {
    if topic
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/')
    {
        topic.to_string()
    } else {
        format!("\"{topic}\"")
    }
}

/// Splits a message path into its topic and its field path (`q_s.joint_1`);
/// the inverse of [`path_topic`] followed by `.field...`.
pub fn split_path(path: &str) -> Option<(&str, &str)> {
    if let Some(rest) = path.strip_prefix('"') {
        let end = rest.find('"')?;
        let fields = rest[end + 1..].strip_prefix('.')?;
        Some((&rest[..end], fields))
    } else {
        let dot = path.find('.')?;
        Some((&path[..dot], &path[dot + 1..]))
    }
}

/// The Foxglove layout of namespace `ns` with `joints`: Plot panels of
/// joint positions q_s (sensors) against the setpoint q_d, the commanded
/// torques tau_c (torques), the friction observer's torque f (status) and
/// the latency figures ([`LATENCY_TOPIC`], status.compute_ns).
pub fn layout(ns: &str, joints: &[String]) -> Value {
    let topic = |path: &str| path_topic(&format!("pliant/{ns}/{path}"));
    let series = |path: &str, field: &str, label: &str| {
        json!({
            "value": format!("{}.{field}", topic(path)),
            "enabled": true,
            "timestampMethod": "receiveTime",
            "label": label,
        })
    };
    let per_joint = |path: &str, field: &str| -> Vec<Value> {
        joints
            .iter()
            .map(|j| series(path, &format!("{field}.{j}"), &format!("{field} {j}")))
            .collect()
    };
    let plot = |title: &str, paths: Vec<Value>| {
        json!({
            "title": title,
            "paths": paths,
            "showXAxisLabels": true,
            "showYAxisLabels": true,
            "showLegend": true,
            "legendDisplay": "floating",
            "isSynced": true,
            "xAxisVal": "timestamp",
            "followingViewWidth": 10,
            "sidebarDimension": 240,
        })
    };
    let mut positions = per_joint("hal/sensors", "q_s");
    positions.extend(per_joint("tools/setpoint", "q_d"));
    let latency: Vec<Value> = LATENCY_FIELDS
        .iter()
        .map(|(f, _)| series(LATENCY_TOPIC, f, f))
        .chain([series(
            "controller/status",
            "compute_ns",
            "status compute_ns",
        )])
        .collect();
    let panels = [
        (
            "Plot!positions",
            plot("joint positions q_s against setpoint q_d, rad", positions),
        ),
        (
            "Plot!torques",
            plot(
                "commanded torque tau_c, Nm",
                per_joint("controller/torques", "tau_c"),
            ),
        ),
        (
            "Plot!friction",
            plot(
                "friction observer f, Nm",
                per_joint("controller/status", "f"),
            ),
        ),
        ("Plot!latency", plot("latency per command, ns", latency)),
    ];
    let mut config = serde_json::Map::new();
    for (id, p) in panels {
        config.insert(id.into(), p);
    }
    json!({
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {
            "direction": "column",
            "first": {
                "direction": "row",
                "first": "Plot!positions",
                "second": "Plot!torques",
                "splitPercentage": 50,
            },
            "second": {
                "direction": "row",
                "first": "Plot!friction",
                "second": "Plot!latency",
                "splitPercentage": 50,
            },
            "splitPercentage": 50,
        },
    })
}

/// Every message path of a layout (the `value` of each Plot series).
pub fn layout_paths(layout: &Value) -> Vec<String> {
    layout["configById"]
        .as_object()
        .into_iter()
        .flat_map(|c| c.values())
        .flat_map(|p| p["paths"].as_array().cloned().unwrap_or_default())
        .filter_map(|p| p["value"].as_str().map(str::to_string))
        .collect()
}

/// Checks that every message path of `layout` names a topic of `topics`
/// (topic, JSON Schema) and a field path its schema has; the errors name
/// the path.
pub fn check_layout(layout: &Value, topics: &[(String, Value)]) -> Result<usize> {
    let paths = layout_paths(layout);
    if paths.is_empty() {
        bail!("the layout has no message paths");
    }
    for p in &paths {
        let (topic, fields) =
            split_path(p).with_context(|| format!("message path {p}: no topic.field"))?;
        let (_, schema) = topics
            .iter()
            .find(|(t, _)| t == topic)
            .with_context(|| format!("message path {p}: no channel {topic}"))?;
        let mut node = schema;
        for f in fields.split('.') {
            node = node["properties"]
                .get(f)
                .with_context(|| format!("message path {p}: {topic} has no field {fields}"))?;
        }
        // A float is `["number", "null"]` (non-finite values are null).
        let numeric = |t: &Value| matches!(t.as_str(), Some("number" | "integer"));
        let ty = &node["type"];
        if !(numeric(ty) || ty.as_array().is_some_and(|a| a.iter().any(numeric))) {
            bail!(
                "message path {p}: {fields} is not a number ({})",
                node["type"]
            );
        }
    }
    Ok(paths.len())
}

/// The channels `pliant view` advertises for `robot` (topic, JSON Schema),
/// for [`check_layout`].
pub fn advertised(robot: &wire::service::Namespace, joints: &[String]) -> Vec<(String, Value)> {
    let mut v: Vec<(String, Value)> = sample::channels(robot)
        .iter()
        .map(|d| (d.service.clone(), (d.schema)(joints)))
        .collect();
    v.push((
        format!("pliant/{}/{LATENCY_TOPIC}", robot.as_str()),
        latency_schema(),
    ));
    v
}

/// Where the layout of the repository lives, from the workspace root.
pub const LAYOUT_FILE: &str = "tools/foxglove/pliant.json";

/// Writes the layout for `robot`'s namespace and joints to `path`.
pub fn write_layout(robot: &TargetArgs, path: &PathBuf) -> Result<()> {
    let ns = robot.namespace()?;
    let pkg = robot.package()?;
    let model = ::system::config::package_model(&pkg)?;
    let joints: Vec<String> = model.joints().iter().map(|j| j.name.clone()).collect();
    let mut text = serde_json::to_string_pretty(&layout(ns.as_str(), &joints))?;
    text.push('\n');
    std::fs::write(path, text).with_context(|| format!("--layout {}: cannot write", path.display()))
}

#[cfg(test)]
mod tests;
