//! `pliant latency`: attach to a running system and measure it.
//!
//! The tool opens plain iceoryx2 subscribers (queue = the service maximum,
//! as [`Buffer::All`](wire::service::Buffer::All)) on sensors, torques,
//! status, currents and readings, and **no event listener**: a listener
//! would make every publisher in the loop signal one more process per
//! sample. It polls the queues every millisecond instead, so the loop pays
//! only for one more queue entry per sample (the services use safe
//! overflow: a slow tool loses its oldest samples, the loop never blocks).

use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use wire::WireSample;
use wire::iceoryx2::port::subscriber::Subscriber;
use wire::iceoryx2::prelude::ServiceName;
use wire::iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use wire::iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use wire::ipc::{self, IpcNode, Service};
use wire::service::{self, ServiceSpec};

use super::record::Recorder;
use super::stats::{LatencyHistogram, Summary};
use node::TargetArgs;

/// Schema name written in [`Report::schema`].
pub const SCHEMA: &str = "pliant-latency/v1";

/// How long to wait for the first sensor sample before saying the system
/// is not running.
pub const FIRST_SAMPLE_TIMEOUT: Duration = Duration::from_secs(3);

/// Interval between polls of the queues. 256 samples per queue give 256 ms
/// of slack at 1 kHz.
const POLL: Duration = Duration::from_millis(1);

/// Why a measurement could not be made.
#[derive(Debug, thiserror::Error)]
pub enum AttachError {
    /// Bad robot name or iceoryx2 settings.
    #[error(transparent)]
    Setup(#[from] anyhow::Error),
    /// The namespace has no services: nothing runs there.
    #[error(
        "no Pliant system is running for robot '{robot}' (iceoryx2 prefix {prefix}): service {service} does not exist; start one with `pliant up`"
    )]
    NotRunning {
        /// Robot name.
        robot: String,
        /// iceoryx2 prefix (or "default").
        prefix: String,
        /// The service looked for.
        service: String,
    },
    /// A service could not be opened for another reason.
    #[error("cannot open service {service}: {reason}")]
    Open {
        /// The service.
        service: String,
        /// What iceoryx2 said.
        reason: String,
    },
    /// The services exist but no sensor sample came.
    #[error(
        "no Pliant system is running for robot '{robot}' (iceoryx2 prefix {prefix}): no sensor sample within {waited_ms} ms (stopped, or stuck before its first command)"
    )]
    NoSamples {
        /// Robot name.
        robot: String,
        /// iceoryx2 prefix.
        prefix: String,
        /// Time waited, ms.
        waited_ms: u64,
    },
    /// Receiving failed.
    #[error("receive on {service} failed: {reason}")]
    Receive {
        /// The service.
        service: String,
        /// What iceoryx2 said.
        reason: String,
    },
}

/// A subscriber with the factory it came from (kept alive beside it).
struct Tap<T: WireSample> {
    name: String,
    sub: Subscriber<Service, T, ()>,
    _factory: PortFactory<Service, T, ()>,
}

impl<T: WireSample> Tap<T> {
    /// Opens (never creates) the service of `spec`.
    fn open(node: &IpcNode, spec: &ServiceSpec<T>, who: &Who) -> Result<Self, AttachError> {
        let open_err = |reason: String| AttachError::Open {
            service: spec.name.clone(),
            reason,
        };
        let name = ServiceName::new(&spec.name).map_err(|e| open_err(format!("{e:?}")))?;
        let factory = node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .open()
            .map_err(|e| match e {
                PublishSubscribeOpenError::DoesNotExist => AttachError::NotRunning {
                    robot: who.robot.clone(),
                    prefix: who.prefix.clone(),
                    service: spec.name.clone(),
                },
                e => open_err(format!("{e:?}")),
            })?;
        let sub = factory
            .subscriber_builder()
            .buffer_size(spec.max_buffer)
            .create()
            .map_err(|e| open_err(format!("{e:?}")))?;
        Ok(Self {
            name: spec.name.clone(),
            sub,
            _factory: factory,
        })
    }

    /// Hands every queued sample to `f`, oldest first; returns how many.
    /// Samples breaking the wire contract are skipped.
    fn drain(&self, mut f: impl FnMut(&T)) -> Result<u64, AttachError> {
        let mut n = 0;
        loop {
            match self.sub.receive() {
                Ok(Some(s)) => {
                    let v = *s.payload();
                    if v.check().is_ok() {
                        f(&v);
                        n += 1;
                    }
                }
                Ok(None) => return Ok(n),
                Err(e) => {
                    return Err(AttachError::Receive {
                        service: self.name.clone(),
                        reason: format!("{e:?}"),
                    });
                }
            }
        }
    }
}

struct Who {
    robot: String,
    prefix: String,
}

/// What `pliant latency` measured; the JSON document (see the module docs
/// of [the crate docs](crate) for the schema).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Report {
    /// Always [`SCHEMA`].
    pub schema: String,
    /// Robot namespace.
    pub robot: String,
    /// iceoryx2 prefix (`null`: iceoryx2's default).
    pub iceoryx2_prefix: Option<String>,
    /// Wall time measured, s (shorter than asked when stopped by Ctrl-C).
    pub duration_s: f64,
    /// What was seen, for checking counts.
    pub window: Window,
    /// Per-hop and loop distributions, ns.
    pub metrics: Metrics,
    /// Deadline misses.
    pub deadline_misses: Misses,
}

/// Sequence ranges and counters of the measured window.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Window {
    /// First sensor seq seen.
    pub sensor_seq_first: u64,
    /// Last sensor seq seen.
    pub sensor_seq_last: u64,
    /// `sensor_seq_last - sensor_seq_first + 1`: HAL periods with a new
    /// measurement in the window.
    pub cycles: u64,
    /// Distinct sensor seqs seen (`cycles - sensors_lost` without a HAL switch).
    pub sensors_seen: u64,
    /// Sensor seqs never seen.
    pub sensors_lost: u64,
    /// `Status::commands` of the first status seen.
    pub commands_first: u64,
    /// `Status::commands` of the last status seen.
    pub commands_last: u64,
    /// Currents seqs never seen.
    pub currents_lost: u64,
    /// Torques seqs never seen (the tool was not scheduled for > 256 samples).
    pub torques_lost: u64,
    /// Status seqs never seen.
    pub status_lost: u64,
    /// Readings seqs never seen.
    pub readings_lost: u64,
    /// HAL instance changes during the window.
    pub hal_switches: u64,
    /// Nominal control period from the sensor samples, ns.
    pub period_nominal_ns: u64,
    /// Samples with stamps out of order or missing (not recorded; 0 on one host).
    pub inverted_stamps: u64,
}

/// The distributions (`null` when no sample of that kind was seen). The
/// `*_transport` keys are publish stamp → the subscriber's take stamp; the
/// older publish-to-publish keys (`plant_to_hal`, `hal_to_controller`,
/// `controller_to_hal`, `hal_to_plant`) are kept as they were.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Metrics {
    /// Readings published (plant) → sensors published (HAL): tick wait,
    /// transport and the HAL's forwarding together.
    pub plant_to_hal: Option<Summary>,
    /// Readings published → the HAL starts reading, when it starts later
    /// (real time: asleep until its tick), else 0.
    #[serde(default)]
    pub hal_tick_wait: Option<Summary>,
    /// Readings published, or the HAL's start of reading if later → the HAL
    /// has them.
    #[serde(default)]
    pub plant_to_hal_transport: Option<Summary>,
    /// The HAL has the readings → the sensors made from them published.
    #[serde(default)]
    pub hal_forward: Option<Summary>,
    /// Sensors published (HAL) → taken by the controller.
    #[serde(default)]
    pub hal_to_controller_transport: Option<Summary>,
    /// Sensors taken by the controller → its command handed to iceoryx2
    /// (setpoint look, law, status bookkeeping).
    #[serde(default)]
    pub controller_answer: Option<Summary>,
    /// Command handed to iceoryx2 (controller) → taken by the HAL.
    #[serde(default)]
    pub controller_to_hal_transport: Option<Summary>,
    /// Currents published (HAL) → taken by the plant.
    #[serde(default)]
    pub hal_to_plant_transport: Option<Summary>,
    /// Currents taken by the plant → the readings after its step published.
    #[serde(default)]
    pub plant_step: Option<Summary>,
    /// Sensors published → control law started (controller).
    pub hal_to_controller: Option<Summary>,
    /// Control law done (command stamped) → command taken by the HAL.
    pub controller_to_hal: Option<Summary>,
    /// Currents published (HAL) → next readings published (plant, step included).
    pub hal_to_plant: Option<Summary>,
    /// Sensors published → the answering command taken by the HAL.
    pub end_to_end: Option<Summary>,
    /// The control law's step.
    pub controller_compute: Option<Summary>,
    /// Between consecutive sensor publishes.
    pub cycle_period: Option<Summary>,
    /// |period − reference| (see `jitter_reference`).
    pub cycle_jitter: Option<Summary>,
    /// The reference of `cycle_jitter`, ns.
    pub jitter_reference_ns: u64,
    /// `"nominal"` (the period stamped by the HAL; real time) or
    /// `"median"` (the median period, when it is far from nominal: lockstep
    /// runs as fast as it can).
    pub jitter_reference: String,
}

/// Deadline misses in the window.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Misses {
    /// Growth of the HAL's `deadline_misses` counter over the window.
    pub count: u64,
    /// Currents with the HELD flag seen (a period that ended without a new command).
    pub held_commands_seen: u64,
    /// Longest run of consecutive HELD currents.
    pub longest_run: u64,
}

/// The measurement, with the histograms (for the plot) beside the report.
pub struct Measurement {
    /// The JSON document.
    pub report: Report,
    /// The histograms, for plots: (JSON key, histogram).
    pub histograms: Vec<(&'static str, LatencyHistogram)>,
}

/// |period − reference| for every recorded period.
fn jitter(period: &LatencyHistogram, nominal: u64) -> (LatencyHistogram, u64, &'static str) {
    let median = period.quantile(0.5);
    let near = nominal > 0 && (median as f64 - nominal as f64).abs() <= 0.25 * nominal as f64;
    let (reference, kind) = if near {
        (nominal, "nominal")
    } else {
        (median, "median")
    };
    let mut j = LatencyHistogram::new();
    for v in period.inner().iter_recorded() {
        let d = v.value_iterated_to().abs_diff(reference);
        j.record_n(d, v.count_at_value());
    }
    (j, reference, kind)
}

/// Attach to the system of `robot` for `duration`, calling `progress` with
/// the fraction done (0..=1) after every poll. Stops early on SIGINT/SIGTERM.
pub fn measure(
    robot: &TargetArgs,
    duration: Duration,
    mut progress: impl FnMut(f64),
) -> Result<Measurement, AttachError> {
    let name = robot.namespace().map_err(anyhow::Error::from)?;
    let cfg = robot.iceoryx2().map_err(anyhow::Error::from)?;
    let who = Who {
        robot: name.as_str().to_string(),
        prefix: robot
            .iceoryx2_prefix
            .clone()
            .unwrap_or_else(|| "default".into()),
    };
    let node = ipc::open_node(&node::node_name("pliant-latency", &name), &cfg)
        .map_err(anyhow::Error::from)?;
    let sensors = Tap::open(&node, &service::sensors(&name), &who)?;
    let torques = Tap::open(&node, &service::torques(&name), &who)?;
    let status = Tap::open(&node, &service::status(&name), &who)?;
    let currents = Tap::open(&node, &service::currents(&name), &who)?;
    let readings = Tap::open(&node, &service::readings(&name), &who)?;

    let poll = |rec: &mut Recorder| -> Result<u64, AttachError> {
        let n = sensors.drain(|s| rec.on_sensors(s))?;
        torques.drain(|t| rec.on_torques(t))?;
        status.drain(|s| rec.on_status(s))?;
        currents.drain(|c| rec.on_currents(c))?;
        readings.drain(|r| rec.on_readings(r))?;
        Ok(n)
    };
    // Wait for the loop to show itself on the sensors alone: the other
    // queues keep their samples, and the window (which starts at its first
    // sensors) leaves out those of earlier cycles, so no cycle of the
    // window has a hop drained before it.
    let wait_start = Instant::now();
    loop {
        if sensors.drain(|_| ())? > 0 {
            break;
        }
        if wait_start.elapsed() >= FIRST_SAMPLE_TIMEOUT || ipc_stop(&node) {
            return Err(AttachError::NoSamples {
                robot: who.robot,
                prefix: who.prefix,
                waited_ms: wait_start.elapsed().as_millis() as u64,
            });
        }
        std::thread::sleep(POLL);
    }
    let mut rec = Recorder::window();
    let start = Instant::now();
    loop {
        std::thread::sleep(POLL);
        poll(&mut rec)?;
        let done = start.elapsed().as_secs_f64() / duration.as_secs_f64().max(1e-9);
        progress(done.min(1.0));
        if done >= 1.0 || ipc_stop(&node) {
            break;
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    Ok(finish(rec, robot, elapsed))
}

fn ipc_stop(node: &IpcNode) -> bool {
    node::stop_requested(node)
}

/// The report of a finished recording.
pub fn finish(rec: Recorder, robot: &TargetArgs, duration_s: f64) -> Measurement {
    let s = rec.seen;
    let h = rec.hops;
    let (j, reference, kind) = jitter(&h.cycle_period, s.period_ns);
    let first = s.sensor_seq_first.unwrap_or(0);
    let report = Report {
        schema: SCHEMA.into(),
        robot: robot
            .namespace()
            .map(|n| n.as_str().to_string())
            .unwrap_or_else(|_| robot.robot.clone()),
        iceoryx2_prefix: robot.iceoryx2_prefix.clone(),
        duration_s,
        window: Window {
            sensor_seq_first: first,
            sensor_seq_last: s.sensor_seq_last,
            cycles: if s.sensors_seen > 0 {
                s.sensor_seq_last - first + 1
            } else {
                0
            },
            sensors_seen: s.sensors_seen,
            sensors_lost: s.sensors_lost,
            commands_first: s.commands_first.unwrap_or(0),
            commands_last: s.commands_last,
            currents_lost: s.currents_lost,
            torques_lost: s.torques_lost,
            status_lost: s.status_lost,
            readings_lost: s.readings_lost,
            hal_switches: s.hal_switches,
            period_nominal_ns: s.period_ns,
            inverted_stamps: s.inverted,
        },
        metrics: Metrics {
            plant_to_hal: h.plant_to_hal.summary(),
            hal_tick_wait: h.hal_tick_wait.summary(),
            plant_to_hal_transport: h.plant_to_hal_transport.summary(),
            hal_forward: h.hal_forward.summary(),
            hal_to_controller_transport: h.hal_to_controller_transport.summary(),
            controller_answer: h.controller_answer.summary(),
            controller_to_hal_transport: h.controller_to_hal_transport.summary(),
            hal_to_plant_transport: h.hal_to_plant_transport.summary(),
            plant_step: h.plant_step.summary(),
            hal_to_controller: h.hal_to_controller.summary(),
            controller_to_hal: h.controller_to_hal.summary(),
            hal_to_plant: h.hal_to_plant.summary(),
            end_to_end: h.end_to_end.summary(),
            controller_compute: h.controller_compute.summary(),
            cycle_period: h.cycle_period.summary(),
            cycle_jitter: j.summary(),
            jitter_reference_ns: reference,
            jitter_reference: kind.into(),
        },
        deadline_misses: Misses {
            count: s.misses_last - s.misses_first.unwrap_or(s.misses_last),
            held_commands_seen: s.held,
            longest_run: s.longest_miss_run,
        },
    };
    let histograms = vec![
        ("hal_tick_wait", h.hal_tick_wait),
        ("plant_to_hal_transport", h.plant_to_hal_transport),
        ("hal_to_controller_transport", h.hal_to_controller_transport),
        ("controller_compute", h.controller_compute),
        ("controller_to_hal_transport", h.controller_to_hal_transport),
        ("hal_to_plant_transport", h.hal_to_plant_transport),
        ("plant_step", h.plant_step),
        ("end_to_end", h.end_to_end),
        ("cycle_jitter", j),
    ];
    Measurement { report, histograms }
}

/// The rows of the stdout table: (label, summary), in loop order from the
/// sensor sample: the three rows above `end to end` add up to it, the two
/// plant rows to currents → readings, the last three HAL-side rows to
/// readings → sensors (the README explains each row).
pub fn table_rows(m: &Metrics) -> Vec<(&'static str, Option<&Summary>)> {
    vec![
        (
            "HAL → controller transport",
            m.hal_to_controller_transport.as_ref(),
        ),
        ("controller take → send", m.controller_answer.as_ref()),
        ("  of which compute", m.controller_compute.as_ref()),
        (
            "controller → HAL transport",
            m.controller_to_hal_transport.as_ref(),
        ),
        ("end to end", m.end_to_end.as_ref()),
        ("HAL → plant transport", m.hal_to_plant_transport.as_ref()),
        ("plant step", m.plant_step.as_ref()),
        ("HAL tick wait", m.hal_tick_wait.as_ref()),
        ("plant → HAL transport", m.plant_to_hal_transport.as_ref()),
        ("HAL readings → sensors", m.hal_forward.as_ref()),
        ("cycle period", m.cycle_period.as_ref()),
        ("cycle jitter", m.cycle_jitter.as_ref()),
    ]
}
