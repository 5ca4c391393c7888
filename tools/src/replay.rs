//! `pliant replay`: run a lockstep recording again and show that the new
//! run equals it.
//!
//! A lockstep system is deterministic (the plant steps once per command,
//! the sensor noise is seeded) except for *when* a tool's sample is taken:
//! a setpoint is taken in whichever period the controller is in when it
//! arrives, a wrench in whichever plant step. The recording tells which:
//! - a setpoint accepted in the period whose status first shows its `seq` as
//!   `setpoint_seq`; one refused in the period whose status counts one more
//!   in `setpoints_rejected` (matched in order with the refusing replies);
//! - a wrench in the step whose truth carries [`wire::Truth::WRENCH_TAKEN`]
//!   (matched in order with the recorded wrenches).
//!
//! The replay writes those as schedules ([`wire::schedule`]), starts the
//! recorded system (each loop process's recorded command line and
//! configuration file, under a prefix of its own) with
//! `controller --setpoints` and `sim-plant --wrenches`, records it over the
//! same device-time window (subscribed before any process starts, so no
//! period is missed), and compares every message of the loop channels
//! (readings, truth, currents, sensors, torques, status): the same count,
//! log times and field values, bit for bit. Left out of the comparison are
//! the fields that are wall-clock readings by design, listed in
//! [`WALL_CLOCK_FIELDS`] (CLOCK_MONOTONIC stamps, the controller's compute
//! time, the HAL's per-start instance id), and the status numbers
//! ([`WALL_CLOCK_CHANNEL_FIELDS`]: they count the idle statuses before the
//! first sensor sample too).
//!
//! Refused: a recording not made in lockstep; one whose controller had
//! taken a setpoint before the window (its state at the start depends on an
//! input the file does not hold); one with live configuration changes
//! (`pliant set gains/law`), which are not replayed yet.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use serde_json::Value;
use wire::schedule::{ScheduledSetpoint, ScheduledWrench, to_lines};
use wire::{SetpointReply, Status, Truth};

use crate::record::schema;
use crate::record::system::{ProcessInfo, SYSTEM_ATTACHMENT, SystemInfo};
use crate::record::{self, BeforeStart, RecordOptions};
use system::TargetArgs;
use system::plan::sibling;
use system::supervise::{ProcessSpec, Supervisor};

/// Fields that read the wall clock (or a per-start id) by design: they
/// differ between any two runs and are not compared.
pub const WALL_CLOCK_FIELDS: &[&str] = &[
    "stamp_ns",
    "source_stamp_ns",
    "sensor_stamp_ns",
    "sensor_taken_ns",
    "sent_ns",
    "currents_taken_ns",
    "last_command_arrival_ns",
    "source_ready_ns",
    "source_taken_ns",
    "compute_ns",
    "hal_instance_id",
];

/// Fields that depend on wall time on one channel only: (service path,
/// field). The controller numbers every status it publishes, also the idle
/// ones it sends while it waits for its first sensor sample, and how many
/// of those come before the loop starts depends on how fast the processes
/// start (in lockstep too).
pub const WALL_CLOCK_CHANNEL_FIELDS: &[(&str, &str)] = &[("controller/status", "seq")];

/// The loop channels compared, by service path under the namespace.
pub const COMPARED: &[&str] = &[
    "plant/readings",
    "plant/truth",
    "hal/currents",
    "hal/sensors",
    "controller/torques",
    "controller/status",
];

/// What to replay.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The recording.
    pub input: PathBuf,
    /// The replay's own recording.
    pub out: PathBuf,
    /// Namespace (default: the recording's) and iceoryx2 prefix of the
    /// replayed system.
    pub robot: TargetArgs,
}

/// One compared channel.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ChannelResult {
    /// Service path under the namespace.
    pub service: String,
    /// Messages in the window, original.
    pub original: usize,
    /// Messages in the window, replay.
    pub replay: usize,
    /// Messages equal in log time and every compared field.
    pub equal: usize,
}

/// The replay's outcome.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ReplayReport {
    /// The replay's recording.
    pub out: PathBuf,
    /// Setpoints and wrenches scheduled.
    pub setpoints: usize,
    /// Wrenches scheduled.
    pub wrenches: usize,
    /// The compared window, ns of device time.
    pub window_ns: (u64, u64),
    /// Per loop channel.
    pub channels: Vec<ChannelResult>,
    /// The first difference found, if any.
    pub first_difference: Option<String>,
}

impl ReplayReport {
    /// Every compared message equal, and as many.
    pub fn identical(&self) -> bool {
        self.first_difference.is_none()
            && self
                .channels
                .iter()
                .all(|c| c.original == c.replay && c.equal == c.original)
    }
}

/// A message of a recording: service path, log time, JSON payload.
struct Msg {
    log_time: u64,
    data: Vec<u8>,
}

/// A recording, read whole.
struct Recording {
    info: SystemInfo,
    /// Per service path under the namespace, in file order.
    channels: BTreeMap<String, Vec<Msg>>,
}

fn read_recording(path: &Path) -> Result<Recording> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let summary = mcap::Summary::read(&bytes)
        .with_context(|| format!("{}: not an MCAP file", path.display()))?
        .with_context(|| format!("{}: no summary section", path.display()))?;
    let att = summary
        .attachment_indexes
        .iter()
        .find(|a| a.name == SYSTEM_ATTACHMENT)
        .with_context(|| {
            format!(
                "{}: no {SYSTEM_ATTACHMENT} attachment: not a recording of `pliant record`",
                path.display()
            )
        })?;
    let att = mcap::read::attachment(&bytes, att)?;
    let info: SystemInfo = serde_json::from_slice(&att.data)
        .with_context(|| format!("{}: {SYSTEM_ATTACHMENT}", path.display()))?;
    let prefix = format!("pliant/{}/", info.ns);
    let mut channels: BTreeMap<String, Vec<Msg>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes)? {
        let m = m?;
        let service = m
            .channel
            .topic
            .strip_prefix(&prefix)
            .unwrap_or(&m.channel.topic)
            .to_string();
        channels.entry(service).or_default().push(Msg {
            log_time: m.log_time,
            data: m.data.into_owned(),
        });
    }
    Ok(Recording { info, channels })
}

impl Recording {
    fn msgs(&self, service: &str) -> &[Msg] {
        self.channels.get(service).map_or(&[], Vec::as_slice)
    }

    fn decode<T: schema::Recordable>(&self, service: &str) -> Result<Vec<(u64, T)>> {
        self.msgs(service)
            .iter()
            .map(|m| {
                schema::decode::<T>(&m.data, &self.info.joints)
                    .map(|s| (m.log_time, s))
                    .with_context(|| format!("{service} message at {} ns", m.log_time))
            })
            .collect()
    }
}

/// The schedules that make a new run take every input in the period the
/// recorded one took it (see the module docs).
fn schedules(rec: &Recording) -> Result<(Vec<ScheduledSetpoint>, Vec<ScheduledWrench>)> {
    let status: Vec<(u64, Status)> = rec.decode("controller/status")?;
    let setpoints: Vec<(u64, wire::Setpoint)> = rec.decode("tools/setpoint")?;
    let replies: Vec<(u64, SetpointReply)> = rec.decode("controller/setpoint_reply")?;
    let truth: Vec<(u64, Truth)> = rec.decode("plant/truth")?;
    let wrenches: Vec<(u64, wire::Wrench)> = rec.decode("tools/wrench")?;
    if !rec.msgs("tools/config_request").is_empty() {
        bail!(
            "the recording holds {} live configuration requests (pliant set gains / law): replaying those is not supported yet",
            rec.msgs("tools/config_request").len()
        );
    }
    let Some((_, first)) = status.first() else {
        bail!("the recording has no controller status: nothing to replay");
    };
    if first.setpoint_seq != 0 || first.setpoints_rejected != 0 {
        bail!(
            "the controller had taken setpoints before the recording began (status setpoint_seq = {}, setpoints_rejected = {} at device time {:.3} s): replay needs a recording that starts before the first setpoint",
            first.setpoint_seq,
            first.setpoints_rejected,
            first.device_time_ns as f64 * 1e-9
        );
    }
    let find_sp = |seq: u64| -> Result<wire::Setpoint> {
        setpoints
            .iter()
            .rev()
            .find(|(_, s)| s.seq == seq)
            .map(|(_, s)| *s)
            .with_context(|| format!("setpoint seq {seq} was taken but is not in the recording"))
    };
    let mut refused = replies
        .iter()
        .filter(|(_, r)| r.verdict == SetpointReply::REFUSED)
        .map(|(_, r)| r.setpoint_seq);
    let mut sp_out = Vec::new();
    let (mut seq, mut rejected) = (0u64, 0u64);
    for (_, st) in &status {
        if st.setpoints_rejected > rejected {
            for _ in rejected..st.setpoints_rejected {
                let s = refused.next().context(
                    "the status counts a refused setpoint whose reply is not in the recording",
                )?;
                sp_out.push(
                    ScheduledSetpoint::from_setpoint(st.device_time_ns, &find_sp(s)?)
                        .map_err(anyhow::Error::msg)?,
                );
            }
            rejected = st.setpoints_rejected;
        }
        if st.setpoint_seq != seq {
            seq = st.setpoint_seq;
            sp_out.push(
                ScheduledSetpoint::from_setpoint(st.device_time_ns, &find_sp(seq)?)
                    .map_err(anyhow::Error::msg)?,
            );
        }
    }
    // A wrench acts from the start of the step whose truth is flagged: the
    // device time of the truth before it.
    let mut w_out = Vec::new();
    let mut recorded = wrenches.iter();
    let mut prev_time: Option<u64> = None;
    let period = sensor_period_ns(rec)?;
    for (_, t) in &truth {
        if t.flags & Truth::WRENCH_TAKEN != 0 {
            let (_, w) = recorded.next().with_context(|| {
                format!(
                    "the plant took a wrench at device time {:.3} s that is not in the recording",
                    t.device_time_ns as f64 * 1e-9
                )
            })?;
            let at = prev_time.unwrap_or(t.device_time_ns.saturating_sub(period));
            w_out.push(ScheduledWrench::from_wrench(at, w).map_err(anyhow::Error::msg)?);
        }
        prev_time = Some(t.device_time_ns);
    }
    // Wrenches left over were taken after the window ends (or replaced by
    // a later one first): neither acted inside it, and the comparison of
    // every truth message would show it if one had.
    Ok((sp_out, w_out))
}

fn sensor_period_ns(rec: &Recording) -> Result<u64> {
    let s: Vec<(u64, wire::Sensors)> = rec.decode("hal/sensors")?;
    s.first()
        .map(|(_, s)| s.period_ns)
        .context("the recording has no sensor sample")
}

/// The window: from the first sensor sample to the last log time that
/// every compared channel reached; and the replay's recording duration.
fn window(rec: &Recording) -> Result<(u64, u64, u64)> {
    let t0 = rec
        .msgs("hal/sensors")
        .iter()
        .map(|m| m.log_time)
        .min()
        .context("the recording has no sensor sample")?;
    let mut common_end = u64::MAX;
    let mut last = t0;
    for svc in COMPARED {
        let end = rec
            .msgs(svc)
            .iter()
            .map(|m| m.log_time)
            .max()
            .with_context(|| format!("the recording has no {svc} channel"))?;
        common_end = common_end.min(end);
        last = last.max(end);
    }
    Ok((t0, common_end, last - t0))
}

/// The recorded command line of `p` without what the replay sets itself.
fn replay_args(p: &ProcessInfo) -> Vec<String> {
    const WITH_VALUE: &[&str] = &[
        "--robot",
        "--ns",
        "--iceoryx2-prefix",
        "--iceoryx2-config",
        "--config",
        "--setpoints",
        "--wrenches",
        "--log",
        "--pin",
        "--fifo",
    ];
    let mut out = Vec::new();
    let mut it = p.args.iter();
    while let Some(a) = it.next() {
        if WITH_VALUE.contains(&a.as_str()) {
            it.next();
        } else if a == "--mlock" || WITH_VALUE.iter().any(|f| a.starts_with(&format!("{f}="))) {
        } else {
            out.push(a.clone());
        }
    }
    out
}

/// Strips the wall-clock fields of a message on service `svc`; the rest,
/// as canonical JSON text.
fn deterministic(svc: &str, data: &[u8]) -> Result<String> {
    let mut v: Value = serde_json::from_slice(data)?;
    if let Some(o) = v.as_object_mut() {
        for f in WALL_CLOCK_FIELDS {
            o.remove(*f);
        }
        for (_, f) in WALL_CLOCK_CHANNEL_FIELDS.iter().filter(|(c, _)| *c == svc) {
            o.remove(*f);
        }
    }
    Ok(serde_json::to_string(&v)?)
}

fn compare(
    orig: &Recording,
    new: &Recording,
    from: u64,
    to: u64,
) -> Result<(Vec<ChannelResult>, Option<String>)> {
    let mut out = Vec::new();
    let mut first: Option<String> = None;
    for svc in COMPARED {
        let a: Vec<&Msg> = orig
            .msgs(svc)
            .iter()
            .filter(|m| (from..=to).contains(&m.log_time))
            .collect();
        let b: Vec<&Msg> = new
            .msgs(svc)
            .iter()
            .filter(|m| (from..=to).contains(&m.log_time))
            .collect();
        let mut equal = 0;
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            let (dx, dy) = (deterministic(svc, &x.data)?, deterministic(svc, &y.data)?);
            if x.log_time == y.log_time && dx == dy {
                equal += 1;
            } else if first.is_none() {
                first = Some(format!(
                    "{svc} message {i}: original at {} ns {dx}; replay at {} ns {dy}",
                    x.log_time, y.log_time
                ));
            }
        }
        if a.len() != b.len() && first.is_none() {
            first = Some(format!(
                "{svc}: {} messages in the original window, {} in the replay",
                a.len(),
                b.len()
            ));
        }
        out.push(ChannelResult {
            service: svc.to_string(),
            original: a.len(),
            replay: b.len(),
            equal,
        });
    }
    Ok((out, first))
}

/// Replays `opts.input` (see the module docs).
// Long because a replay is one sequence (read, check the recording's
// timing, start the system, feed the inputs at their device times,
// compare): each step needs the state the previous one built.
pub fn replay(opts: &ReplayOptions) -> Result<ReplayReport> {
    let orig = read_recording(&opts.input)?;
    let info = &orig.info;
    match info.timing.as_deref() {
        Some("lockstep") => {}
        other => bail!(
            "{}: recorded with timing {}: only a lockstep run can be repeated exactly",
            opts.input.display(),
            other.unwrap_or("unknown")
        ),
    }
    let (sp, wr) = schedules(&orig)?;
    let (t0, common_end, duration_ns) = window(&orig)?;
    let scratch = tempfile::tempdir()?;
    let mut robot = opts.robot.clone();
    robot.robot = info.robot.clone();
    if robot.ns.is_none() {
        robot.ns = Some(info.ns.clone());
    }
    let sp_file = scratch.path().join("setpoints.jsonl");
    std::fs::write(&sp_file, to_lines(&sp))?;
    let wr_file = scratch.path().join("wrenches.jsonl");
    std::fs::write(&wr_file, to_lines(&wr))?;
    let mut specs = Vec::new();
    for role in ["sim-plant", "hal", "controller"] {
        let p = info.process(role).with_context(|| {
            format!(
                "{}: the recording names no {role} process",
                opts.input.display()
            )
        })?;
        let mut args = robot.to_args();
        args.extend(replay_args(p));
        if let Some(text) = &p.config {
            let f = scratch.path().join(format!("{role}.toml"));
            std::fs::write(&f, text)?;
            args.push("--config".into());
            args.push(f.display().to_string());
        }
        match role {
            "controller" => {
                args.push("--setpoints".into());
                args.push(sp_file.display().to_string());
            }
            "sim-plant" => {
                args.push("--wrenches".into());
                args.push(wr_file.display().to_string());
            }
            _ => {}
        }
        specs.push(ProcessSpec {
            name: role.to_string(),
            program: sibling(role)?,
            args,
        });
    }
    let mut new_info = info.clone();
    new_info.ns = robot.namespace()?.as_str().to_string();
    for p in &mut new_info.processes {
        if let Some(s) = specs.iter().find(|s| s.name == p.role) {
            p.args = s.args.clone();
            p.pid = 0;
        }
    }
    let (taps_tx, taps_rx) = mpsc::channel();
    let rec_opts = RecordOptions {
        robot: robot.clone(),
        duration_s: Some(duration_ns.max(1) as f64 * 1e-9),
        out: opts.out.clone(),
        services: None,
        before_start: Some(BeforeStart {
            start_ns: t0,
            info: new_info,
            first_sample: Duration::from_secs(60),
        }),
        started: Some(taps_tx),
    };
    let recorder = std::thread::spawn(move || record::record(&rec_opts));
    if taps_rx.recv_timeout(Duration::from_secs(60)).is_err() {
        let r = recorder.join();
        return Err(match r {
            Ok(Err(e)) => e.context("the replay's recorder did not start"),
            _ => anyhow::anyhow!("the replay's recorder did not start"),
        });
    }
    let sup = Supervisor::start(&specs, Duration::from_millis(150), true);
    let recorded = recorder
        .join()
        .map_err(|_| anyhow::anyhow!("the replay's recorder panicked"))?;
    // The system stops (SIGTERM, then SIGKILL) when its supervisor goes.
    let sup = sup.context("starting the recorded system")?;
    drop(sup);
    let report = recorded.context("recording the replay")?;
    if report.lost > 0 {
        bail!(
            "the replay's recorder missed {} samples: the comparison would be incomplete",
            report.lost
        );
    }
    let new = read_recording(&opts.out)?;
    let (channels, first_difference) = compare(&orig, &new, t0, common_end)?;
    Ok(ReplayReport {
        out: opts.out.clone(),
        setpoints: sp.len(),
        wrenches: wr.len(),
        window_ns: (t0, common_end),
        channels,
        first_difference,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replay_args_drop_what_the_replay_sets() {
        let p = ProcessInfo {
            role: "hal".into(),
            pid: 1,
            args: [
                "--robot",
                "gen3",
                "--ns",
                "a",
                "--timing",
                "lockstep",
                "--config",
                "/x.toml",
                "--mlock",
                "--pin=1",
                "--device-timeout",
                "10000",
            ]
            .iter()
            .map(|s| s.to_string())
            .collect(),
            config: None,
        };
        assert_eq!(
            replay_args(&p),
            ["--timing", "lockstep", "--device-timeout", "10000"]
        );
    }

    #[test]
    fn wall_clock_fields_are_not_compared() {
        let a = br#"{"seq":3,"stamp_ns":17,"q":{"j1":-0.0},"compute_ns":5}"#;
        let b = br#"{"seq":3,"stamp_ns":99,"q":{"j1":-0.0},"compute_ns":6}"#;
        let c = br#"{"seq":3,"stamp_ns":99,"q":{"j1":0.0},"compute_ns":6}"#;
        let t = "plant/truth";
        assert_eq!(deterministic(t, a).unwrap(), deterministic(t, b).unwrap());
        // -0.0 and 0.0 differ bit for bit.
        assert_ne!(deterministic(t, b).unwrap(), deterministic(t, c).unwrap());
        // The status numbers count idle publications: not compared there,
        // but everywhere else.
        let d = br#"{"seq":4,"stamp_ns":99,"q":{"j1":-0.0},"compute_ns":6}"#;
        assert_ne!(deterministic(t, b).unwrap(), deterministic(t, d).unwrap());
        let st = "controller/status";
        assert_eq!(deterministic(st, b).unwrap(), deterministic(st, d).unwrap());
    }
}
