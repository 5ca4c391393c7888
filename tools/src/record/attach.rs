//! The poll side of the recorder: plain iceoryx2 subscribers with the
//! service's largest queue and no event listener (as `pliant latency`), so
//! the loop's publishers do nothing more than put one more queue entry per
//! sample; the log time of every sample; losses.

use std::collections::{BTreeMap, HashMap};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use wire::ipc::IpcNode;
use wire::service::Namespace;

pub use recording::sample::Item;
pub use recording::tap::{Tap, create_tap, open_tap};

use super::sample::{AnySample, ChannelDef, Timing};

/// What the recorder took and missed on one channel.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct ChannelCount {
    /// The service.
    pub service: String,
    /// Messages written.
    pub messages: u64,
    /// Samples of a loop channel never taken (gaps in `seq` between
    /// recorded messages of one publisher): the recorder fell behind.
    pub lost: u64,
    /// Unchanged re-publishes (the same `seq` again: a lockstep plant
    /// repeats its readings while no command comes), written once.
    pub repeats: u64,
    /// Samples that broke the wire contract (skipped).
    pub invalid: u64,
    /// Commands whose answered sample the recorder never had, after the
    /// start (0 unless samples were lost).
    pub unjoined: u64,
}

/// When to stop.
#[derive(Debug, Clone, Copy)]
pub struct Window {
    /// Device time to record, ns (None: until stopped).
    pub duration_ns: Option<u64>,
    /// Give up when nothing arrives for this long (wall clock).
    pub idle: Duration,
    /// Give up when no sensor sample comes within this long of the start.
    pub first_sample: Duration,
    /// The window starts at this device time, ns (None: at the first
    /// sensor sample taken, once every tap has been open a few rounds).
    pub start_ns: Option<u64>,
    /// Create the services that do not exist yet (the tap is then there
    /// before any publisher: `pliant replay`).
    pub create: bool,
}

/// How a recording ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum End {
    /// The device-time window is complete on every loop channel.
    Complete,
    /// SIGINT or SIGTERM.
    Stopped,
    /// Nothing arrived for [`Window::idle`]: the system stopped.
    Idle,
}

/// The poll loop's result.
#[derive(Debug, Clone)]
pub struct Polled {
    /// Per channel, in list order.
    pub counts: Vec<ChannelCount>,
    /// First and last log time written, ns.
    pub span: Option<(u64, u64)>,
    /// Why it stopped.
    pub end: End,
}

/// Rounds with sensor samples that pass before the window starts: a sample
/// taken after them was published after every subscription existed, and so
/// was everything it was made from (the readings, their truth) and
/// everything that answers it, so each channel holds the whole window.
const WARM_ROUNDS: u32 = 3;

/// Cap of the seq → device time maps: far more than the samples in flight
/// between two polls.
const JOIN_CAP: usize = 1 << 16;

/// Polls the taps of `defs` until the window is done, sending every
/// message to `tx`. Opens services that appear later every 100 ms.
///
/// `selected[i]` says whether channel `i` is written; the sensors and the
/// readings are taken either way (they give the others their log times).
// Long because it is the recorder's one loop: opening late services,
// draining each tap in order and closing the window share its counters;
// split, each part would need all of them.
pub fn poll(
    node: &IpcNode,
    robot: &Namespace,
    defs: &[ChannelDef],
    selected: &[bool],
    window: Window,
    tx: &mpsc::Sender<Item>,
    on_start: Option<mpsc::Sender<u64>>,
) -> Result<Polled> {
    let needed: Vec<bool> = defs
        .iter()
        .zip(selected)
        .map(|(d, &sel)| {
            sel || d.type_name == <wire::Sensors as wire::WireSample>::TYPE_NAME
                || d.type_name == <wire::Readings as wire::WireSample>::TYPE_NAME
        })
        .collect();
    let mut taps: Vec<Option<Box<dyn Tap>>> = Vec::with_capacity(defs.len());
    for (d, &need) in defs.iter().zip(&needed) {
        let open = if window.create { d.create } else { d.open };
        taps.push(if need { open(node, robot)? } else { None });
    }

    let mut counts: Vec<ChannelCount> = defs
        .iter()
        .map(|d| ChannelCount {
            service: d.service.clone(),
            ..Default::default()
        })
        .collect();
    let mut readings_time: BTreeMap<u64, u64> = BTreeMap::new();
    let mut sensors_time: BTreeMap<(u64, u64), u64> = BTreeMap::new();
    let mut last_seq: HashMap<(usize, u64), u64> = HashMap::new();
    let mut passed = vec![false; defs.len()];
    let mut newest_sensors: Option<u64> = None;
    let mut t0: Option<u64> = window.start_ns;
    let mut span: Option<(u64, u64)> = None;
    let mut pending: Vec<(usize, AnySample)> = Vec::new();
    let mut ready: Vec<(usize, u64, AnySample)> = Vec::new();
    let mut early: Vec<(usize, u64, AnySample)> = Vec::new();
    let mut bufs: Vec<Vec<AnySample>> = defs.iter().map(|_| Vec::with_capacity(256)).collect();
    let order: Vec<usize> = {
        let (lp, tools): (Vec<usize>, Vec<usize>) =
            (0..defs.len()).partition(|&i| defs[i].loop_channel);
        lp.into_iter().rev().chain(tools).collect()
    };
    let sensors_index = defs
        .iter()
        .position(|d| d.type_name == <wire::Sensors as wire::WireSample>::TYPE_NAME)
        .expect("sensors are a channel");
    let mut warm = 0u32;
    let mut on_start = on_start;
    if let Some(t0) = t0
        && let Some(tx) = on_start.take()
    {
        // A given start: the taps are open, whoever waits for them starts
        // the system now.
        let _ = tx.send(t0);
    }
    let started = Instant::now();
    let mut last_sample = Instant::now();
    let mut last_open = Instant::now();
    let end = loop {
        if node::stop_requested(node) {
            break End::Stopped;
        }
        if last_open.elapsed() >= Duration::from_millis(100) {
            last_open = Instant::now();
            for (i, d) in defs.iter().enumerate() {
                if taps[i].is_none() && needed[i] {
                    taps[i] = (d.open)(node, robot)?;
                }
            }
        }
        // Take answers before what they answer (the list's order), so every
        // answer taken has its source taken too; then handle sources first.
        let mut got = 0usize;
        for (i, tap) in taps.iter().enumerate() {
            if let Some(tap) = tap {
                counts[i].invalid += tap.drain(&mut bufs[i])?;
                got += bufs[i].len();
            }
        }
        if t0.is_none() && !bufs[sensors_index].is_empty() {
            warm += 1;
            if warm > WARM_ROUNDS {
                t0 = bufs[sensors_index]
                    .iter()
                    .filter_map(AnySample::device_time)
                    .min();
                if let Some(t0) = t0
                    && let Some(tx) = on_start.take()
                {
                    let _ = tx.send(t0);
                }
            }
        }
        for &i in &order {
            let d = &defs[i];
            for s in bufs[i].drain(..) {
                // The maps are fed before the window filter: answers join
                // on what came before the start too.
                let log_time = match (d.timing, &s) {
                    (Timing::Own, AnySample::Readings(r)) => {
                        if readings_time
                            .keys()
                            .next_back()
                            .is_some_and(|&k| k >= r.seq)
                        {
                            readings_time.clear(); // a restarted plant counts from 1
                        }
                        readings_time.insert(r.seq, r.device_time_ns);
                        if readings_time.len() > JOIN_CAP {
                            readings_time.pop_first();
                        }
                        Some(r.device_time_ns)
                    }
                    (Timing::Own, AnySample::Sensors(r)) => {
                        sensors_time.insert((r.hal_instance_id, r.seq), r.device_time_ns);
                        if sensors_time.len() > JOIN_CAP {
                            sensors_time.pop_first();
                        }
                        newest_sensors = Some(
                            newest_sensors
                                .map_or(r.device_time_ns, |n: u64| n.max(r.device_time_ns)),
                        );
                        Some(r.device_time_ns)
                    }
                    (Timing::Own, s) => s.device_time(),
                    (Timing::AnswersReadings, AnySample::Currents(c)) => {
                        let t = readings_time.get(&c.readings_seq).copied();
                        if t.is_none() && t0.is_some() && c.readings_seq != 0 {
                            counts[i].unjoined += 1;
                        }
                        t
                    }
                    (Timing::AnswersSensors, AnySample::Torques(c)) => {
                        let t = sensors_time
                            .get(&(c.hal_instance_id, c.sensor_seq))
                            .copied();
                        if t.is_none() && t0.is_some() {
                            counts[i].unjoined += 1;
                        }
                        t
                    }
                    (Timing::Newest, _) => match newest_sensors {
                        Some(t) => Some(t),
                        None => {
                            pending.push((i, s));
                            None
                        }
                    },
                    _ => None,
                };
                let Some(log_time) = log_time else { continue };
                ready.push((i, log_time, s));
            }
        }
        if t0.is_none() {
            // Kept for the start: an input of the first window sample can
            // be taken a round before that sample.
            early.append(&mut ready);
        }
        if let Some(start) = t0 {
            for (i, log_time, s) in early.drain(..).chain(ready.drain(..)) {
                if log_time < start || !selected[i] {
                    continue;
                }
                if let Some(dur) = window.duration_ns
                    && log_time > start + dur
                {
                    passed[i] = true;
                    continue;
                }
                if defs[i].loop_channel || matches!(s, AnySample::SetpointReply(_)) {
                    let publisher = match &s {
                        AnySample::Sensors(x) => x.hal_instance_id,
                        AnySample::Currents(x) => x.hal_instance_id,
                        _ => 0,
                    };
                    let seq = s.seq();
                    match last_seq.insert((i, publisher), seq) {
                        Some(prev) if seq == prev => {
                            counts[i].repeats += 1;
                            continue;
                        }
                        Some(prev) if seq > prev + 1 => counts[i].lost += seq - prev - 1,
                        _ => {}
                    }
                }
                send(tx, &mut counts[i], &mut span, i, log_time, s)?;
            }
        }
        if let (Some(start), false) = (t0, pending.is_empty()) {
            for (i, s) in pending.drain(..).filter(|(i, _)| selected[*i]) {
                send(tx, &mut counts[i], &mut span, i, start, s)?;
            }
        }
        if got > 0 {
            last_sample = Instant::now();
        }
        if window.duration_ns.is_some()
            && defs
                .iter()
                .enumerate()
                .all(|(i, d)| !d.loop_channel || !selected[i] || taps[i].is_none() || passed[i])
            && t0.is_some()
        {
            break End::Complete;
        }
        if t0.is_none() && started.elapsed() > window.first_sample {
            bail!(
                "no sensor sample within {} ms: is a system running in namespace '{}'?",
                window.first_sample.as_millis(),
                robot.as_str()
            );
        }
        if last_sample.elapsed() > window.idle {
            break End::Idle;
        }
        if got == 0 {
            std::thread::sleep(Duration::from_micros(100));
        }
    };
    Ok(Polled { counts, span, end })
}

fn send(
    tx: &mpsc::Sender<Item>,
    count: &mut ChannelCount,
    span: &mut Option<(u64, u64)>,
    channel: usize,
    log_time: u64,
    sample: AnySample,
) -> Result<()> {
    tx.send(Item {
        channel,
        log_time,
        publish_time: sample.stamp_ns(),
        sample,
    })
    .map_err(|_| anyhow::anyhow!("the recording's writer stopped"))?;
    count.messages += 1;
    *span = Some(span.map_or((log_time, log_time), |(a, b)| {
        (a.min(log_time), b.max(log_time))
    }));
    Ok(())
}
