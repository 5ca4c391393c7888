//! `pliant record`: every service of a namespace into one MCAP file that
//! Foxglove opens and plots without plugins.
//!
//! - **Channels**: one per service, its topic the service name
//!   (`pliant/<ns>/hal/sensors`), its schema the sample's versioned type
//!   name with a JSON Schema ([`schema`]: every field, joint arrays keyed by
//!   the robot's joint names, active joints only, the unit of each field in
//!   its description), messages in JSON.
//! - **Log time = device time**, so a lockstep recording is deterministic:
//!   readings, truth, sensors and status carry it; a current command gets
//!   the device time of the readings it answers, a torque command that of
//!   the sensors it answers; a tool's sample (setpoint, wrench, reply,
//!   requests) that of the newest sensor sample when the recorder took it.
//!   Publish time is the publisher's CLOCK_MONOTONIC stamp.
//! - **Window**: from the first sensor sample taken, `duration` of device
//!   time; the recording ends once every loop channel (readings, truth,
//!   currents, sensors, torques, status) has passed its end, so each
//!   holds every period of the window.
//! - **The system**: the attachment `pliant/system.json` ([`SystemInfo`]:
//!   each loop process's command line and configuration file, read from
//!   the running processes) and a metadata record `pliant` (robot, ns,
//!   joints, timing).
//! - **Without disturbing the loop**: plain subscribers with the service's
//!   largest queue (256) and no event listener, drained in a poll loop
//!   every 100 µs when idle; a separate thread encodes, compresses (LZ4,
//!   4 MiB chunks) and writes, so taking never waits for the disk. Gaps in
//!   the sequence numbers of a loop channel are counted as lost
//!   ([`ChannelCount::lost`]).

pub mod attach;
pub mod plot;
pub mod system;

// The schemas, the sample types and the MCAP writer live in the
// `recording` crate (the loop processes' black box writes them too); these
// paths stay.
pub use recording::{sample, schema, sink};

use std::path::PathBuf;
use std::sync::mpsc;
use std::time::Duration;

use anyhow::{Context, Result, bail};

pub use attach::{ChannelCount, End};
pub use system::SystemInfo;

use ::system::TargetArgs;

/// What to record.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// The namespace (and iceoryx2 prefix).
    pub robot: TargetArgs,
    /// Device time to record, s (None: until SIGINT/SIGTERM).
    pub duration_s: Option<f64>,
    /// The MCAP file written.
    pub out: PathBuf,
    /// Services to record, by path under the namespace (`hal/sensors`) or
    /// last segment (`sensors`); None: all.
    pub services: Option<Vec<String>>,
    /// Recording a system that is not started yet (`pliant replay`).
    pub before_start: Option<BeforeStart>,
    /// Told the window's start (device time, ns) once it is known: at once
    /// with [`BeforeStart`] (every service is subscribed then), else when
    /// the first sensor samples are taken.
    pub started: Option<mpsc::Sender<u64>>,
}

/// How `pliant replay` records the system it is about to start: the
/// services are created and subscribed before any process exists, so the
/// window can start at a given device time without missing a period.
#[derive(Debug, Clone)]
pub struct BeforeStart {
    /// The window's start, ns of device time.
    pub start_ns: u64,
    /// The system description stored in the file (read from the running
    /// processes otherwise, which do not exist yet).
    pub info: SystemInfo,
    /// How long the system may take to publish its first sensor sample.
    pub first_sample: Duration,
}

/// What a recording holds.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Report {
    /// The file.
    pub path: PathBuf,
    /// Per channel recorded.
    pub channels: Vec<ChannelCount>,
    /// Messages written.
    pub messages: u64,
    /// Samples of loop channels not taken (must be 0).
    pub lost: u64,
    /// File size, bytes.
    pub bytes: u64,
    /// First and last log time, s of device time.
    pub span_s: Option<(f64, f64)>,
    /// Why it ended.
    pub end: End,
}

/// Records the system of `opts.robot` (see the module docs).
pub fn record(opts: &RecordOptions) -> Result<Report> {
    if let Some(d) = opts.duration_s
        && !(d > 0.0 && d <= 86_400.0)
    {
        bail!("--duration {d}: accepted 0 < S <= 86400 (s of device time)");
    }
    let name = opts.robot.namespace()?;
    let defs = sample::channels(&name);
    let selected: Vec<bool> = match &opts.services {
        None => vec![true; defs.len()],
        Some(list) => {
            let mut sel = vec![false; defs.len()];
            for want in list {
                let i = defs
                    .iter()
                    .position(|d| {
                        d.short_name() == want || d.short_name().rsplit('/').next() == Some(want)
                    })
                    .with_context(|| {
                        format!(
                            "--services {want}: no such service; accepted: {}",
                            defs.iter()
                                .map(|d| d.short_name())
                                .collect::<Vec<_>>()
                                .join(", ")
                        )
                    })?;
                sel[i] = true;
            }
            sel
        }
    };
    let info = match &opts.before_start {
        Some(b) => b.info.clone(),
        None => system::capture(&opts.robot)?,
    };
    let node = wire::ipc::open_node(
        &node::node_name("pliant-record", &name),
        &opts.robot.iceoryx2()?,
    )?;
    let mut sink = sink::Sink::create(&opts.out, &defs, &selected, &info)?;
    let (tx, rx) = mpsc::channel::<attach::Item>();
    let writer = std::thread::spawn(move || -> Result<()> {
        for item in rx {
            sink.write(&item)?;
        }
        sink.finish()
    });
    let window = attach::Window {
        duration_ns: opts.duration_s.map(|s| (s * 1e9).round() as u64),
        idle: Duration::from_secs(5),
        first_sample: opts
            .before_start
            .as_ref()
            .map_or(Duration::from_secs(5), |b| b.first_sample),
        start_ns: opts.before_start.as_ref().map(|b| b.start_ns),
        create: opts.before_start.is_some(),
    };
    let polled = attach::poll(
        &node,
        &name,
        &defs,
        &selected,
        window,
        &tx,
        opts.started.clone(),
    );
    drop(tx);
    let written = writer
        .join()
        .map_err(|_| anyhow::anyhow!("the recording's writer panicked"))?;
    let polled = match polled {
        Ok(p) => p,
        Err(e) => {
            // Nothing was recorded: leave no empty file behind.
            let _ = std::fs::remove_file(&opts.out);
            return Err(e);
        }
    };
    written.with_context(|| format!("writing {}", opts.out.display()))?;
    let channels: Vec<ChannelCount> = polled
        .counts
        .into_iter()
        .zip(&selected)
        .filter_map(|(c, &s)| s.then_some(c))
        .collect();
    Ok(Report {
        path: opts.out.clone(),
        messages: channels.iter().map(|c| c.messages).sum(),
        lost: channels.iter().map(|c| c.lost + c.unjoined).sum(),
        channels,
        bytes: std::fs::metadata(&opts.out)?.len(),
        span_s: polled.span.map(|(a, b)| (a as f64 * 1e-9, b as f64 * 1e-9)),
        end: polled.end,
    })
}
