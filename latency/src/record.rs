//! The join of the loop's samples into per-hop durations: pure bookkeeping
//! over the stamps the processes already write, fed one sample at a time in
//! each service's publish order (services may interleave arbitrarily).
//!
//! Every duration is a difference of two CLOCK_MONOTONIC stamps written by
//! the loop processes themselves (comparable across processes of one host);
//! the recorder never reads the clock, so its own scheduling does not enter
//! any figure.

use std::collections::BTreeMap;

use wire::{Currents, Readings, Sensors, Status, Torques};

use super::stats::LatencyHistogram;

/// Pending half-joins kept per map before the oldest is dropped: far more
/// than the samples in flight between two polls of the recorder.
const PENDING_CAP: usize = 4096;

/// The histograms of one measurement, ns.
///
/// Three groups whose parts add up sample by sample (same samples, same
/// count): readings → sensors (`hal_tick_wait + plant_to_hal_transport +
/// hal_forward = plant_to_hal`), sensors → command at the HAL
/// (`hal_to_controller_transport + controller_answer +
/// controller_to_hal_transport = end_to_end`), currents → readings
/// (`hal_to_plant_transport + plant_step = hal_to_plant`).
#[derive(Debug, Clone, Default)]
pub struct Hops {
    /// Readings published (plant) → sensors made from them published (HAL).
    pub plant_to_hal: LatencyHistogram,
    /// Readings published → the HAL starts reading (its tick), when later.
    pub hal_tick_wait: LatencyHistogram,
    /// Readings published, or the HAL ready if later → the HAL has them.
    pub plant_to_hal_transport: LatencyHistogram,
    /// The HAL has the readings → sensors published (conversion, publish).
    pub hal_forward: LatencyHistogram,
    /// Sensors published → taken by the controller.
    pub hal_to_controller_transport: LatencyHistogram,
    /// Sensors taken by the controller → its command handed to iceoryx2.
    pub controller_answer: LatencyHistogram,
    /// Command handed to iceoryx2 (controller) → taken by the HAL.
    pub controller_to_hal_transport: LatencyHistogram,
    /// Currents published (HAL) → taken by the plant.
    pub hal_to_plant_transport: LatencyHistogram,
    /// Currents taken by the plant → the readings after its step published.
    pub plant_step: LatencyHistogram,
    /// Sensors published (HAL) → control law started (controller).
    pub hal_to_controller: LatencyHistogram,
    /// Command stamped (controller, end of the law) → command taken (HAL).
    pub controller_to_hal: LatencyHistogram,
    /// Currents published (HAL) → next readings published (plant; includes its step).
    pub hal_to_plant: LatencyHistogram,
    /// Sensors published → the command answering them taken by the HAL.
    pub end_to_end: LatencyHistogram,
    /// The control law's step (`Status::compute_ns`).
    pub controller_compute: LatencyHistogram,
    /// Between consecutive sensor samples (HAL publish stamps).
    pub cycle_period: LatencyHistogram,
}

/// Counters of what the recorder saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Seen {
    /// First and last sensor seq of the current HAL instance.
    pub sensor_seq_first: Option<u64>,
    /// Last sensor seq.
    pub sensor_seq_last: u64,
    /// Distinct sensor seqs seen.
    pub sensors_seen: u64,
    /// Sensor seqs skipped (queue overflow, or joined mid-cycle).
    pub sensors_lost: u64,
    /// `Status::commands` of the first and last status seen.
    pub commands_first: Option<u64>,
    /// Last `Status::commands`.
    pub commands_last: u64,
    /// `Sensors::deadline_misses` at the first and last sample.
    pub misses_first: Option<u64>,
    /// Last `Sensors::deadline_misses`.
    pub misses_last: u64,
    /// Currents with the HELD flag (periods without a new command).
    pub held: u64,
    /// Longest run of consecutive HELD currents.
    pub longest_miss_run: u64,
    /// Currents seqs skipped.
    pub currents_lost: u64,
    /// Torques seqs skipped (queue overflow while the tool was not scheduled).
    pub torques_lost: u64,
    /// Status seqs skipped.
    pub status_lost: u64,
    /// Readings seqs skipped.
    pub readings_lost: u64,
    /// Times the sensors came from a new HAL instance (pending joins reset).
    pub hal_switches: u64,
    /// Nominal period from the sensor samples, ns.
    pub period_ns: u64,
    /// Samples whose stamps are out of order (a later stamp before an
    /// earlier one) or missing (0): not recorded; must stay 0 on one host.
    pub inverted: u64,
}

/// Inserts `(key, mine)` into `pending_mine` unless `pending_other` holds
/// the partner, which is then removed and returned.
fn join<A, B>(
    pending_mine: &mut BTreeMap<u64, A>,
    pending_other: &mut BTreeMap<u64, B>,
    key: u64,
    mine: A,
) -> Option<(A, B)> {
    if let Some(other) = pending_other.remove(&key) {
        return Some((mine, other));
    }
    pending_mine.entry(key).or_insert(mine);
    while pending_mine.len() > PENDING_CAP {
        pending_mine.pop_first();
    }
    None
}

/// Seqs skipped between `*last` and `seq` (0 for the first, a repeat or a
/// restart); updates `*last`.
fn gap(last: &mut u64, seq: u64) -> u64 {
    let skipped = if *last != 0 && seq > *last + 1 {
        seq - *last - 1
    } else {
        0
    };
    if seq > *last || seq < last.saturating_sub(1_000_000) {
        *last = seq;
    }
    skipped
}

/// What the joins keep of a command: its HAL instance and stamps, ns.
#[derive(Debug, Clone, Copy)]
struct Cmd {
    hal: u64,
    /// End of the law (`Torques::stamp_ns`).
    stamp: u64,
    sensor_stamp: u64,
    sensor_taken: u64,
    sent: u64,
}

impl Cmd {
    fn of(t: &Torques) -> Self {
        Self {
            hal: t.hal_instance_id,
            stamp: t.stamp_ns,
            sensor_stamp: t.sensor_stamp_ns,
            sensor_taken: t.sensor_taken_ns,
            sent: t.sent_ns,
        }
    }
}

/// True when every stamp is set and each is no earlier than the one before.
fn ordered(stamps: &[u64]) -> bool {
    stamps.iter().all(|&s| s != 0) && stamps.windows(2).all(|w| w[0] <= w[1])
}

/// The join state; see the module docs.
#[derive(Debug, Default)]
pub struct Recorder {
    /// The histograms so far.
    pub hops: Hops,
    /// The counters so far.
    pub seen: Seen,
    hal_id: u64,
    last_sensor: Option<(u64, u64)>,
    last_command_seq: u64,
    /// Torques by sensor_seq, for the HAL arrival join.
    torques_a: BTreeMap<u64, Cmd>,
    /// HAL arrivals by sensor_seq: (hal id, arrival).
    arrivals: BTreeMap<u64, (u64, u64)>,
    /// Torques by sensor_seq, for the status join.
    torques_b: BTreeMap<u64, Cmd>,
    /// Command statuses by sensor_seq: (hal id, stamp, compute).
    statuses: BTreeMap<u64, (u64, u64, u64)>,
    /// Currents by seq: stamp.
    currents: BTreeMap<u64, u64>,
    /// First readings after each currents seq: (stamp, currents taken).
    readings: BTreeMap<u64, (u64, u64)>,
    last_readings_currents_seq: u64,
    last_currents_seq: u64,
    last_torques_seq: u64,
    last_status_seq: u64,
    last_readings_seq: u64,
    miss_run: u64,
    /// Where the window starts ([`Recorder::window`]).
    window: Window,
}

/// The start of a recorder's window.
#[derive(Debug, Default, Clone, Copy)]
enum Window {
    /// Everything counts ([`Recorder::new`]).
    #[default]
    All,
    /// From the next sensor sample on.
    Opening,
    /// From the cycle of sensor seq `seq`, published at `stamp_ns`.
    From { seq: u64, stamp_ns: u64 },
}

impl Recorder {
    /// An empty recorder.
    pub fn new() -> Self {
        Self::default()
    }

    /// A recorder whose window starts at the first sensor sample it is
    /// given: the queues of the other services still hold samples of
    /// earlier cycles, and a hop of a cycle before that sample (a command
    /// answering an earlier seq, currents sent before it) is left out
    /// rather than counted in the window.
    pub fn window() -> Self {
        Self {
            window: Window::Opening,
            ..Self::default()
        }
    }

    /// Whether a hop of the cycle of sensor seq `seq` is outside the window.
    /// (Before the first sensors, every hop is: its sensors, if any, were
    /// drained before the window.)
    fn before_window(&self, seq: u64) -> bool {
        match self.window {
            Window::All => false,
            Window::Opening => true,
            Window::From { seq: first, .. } => seq < first,
        }
    }

    /// Whether currents published at `stamp` (ns) precede the window.
    fn sent_before_window(&self, stamp: u64) -> bool {
        match self.window {
            Window::All => false,
            Window::Opening => true,
            Window::From { stamp_ns, .. } => stamp < stamp_ns,
        }
    }

    fn diff(&mut self, later: u64, earlier: u64) -> Option<u64> {
        if later >= earlier {
            Some(later - earlier)
        } else {
            self.seen.inverted += 1;
            None
        }
    }

    fn reset_joins(&mut self) {
        self.torques_a.clear();
        self.arrivals.clear();
        self.torques_b.clear();
        self.statuses.clear();
        self.currents.clear();
        self.readings.clear();
        self.last_sensor = None;
        self.last_command_seq = 0;
        self.seen.sensor_seq_first = None;
        self.seen.misses_first = None;
    }

    /// A sensor sample (HAL → controller).
    pub fn on_sensors(&mut self, s: &Sensors) {
        if s.hal_instance_id != self.hal_id {
            // The first HAL seen keeps what arrived before its first sample.
            if self.hal_id != 0 {
                self.seen.hal_switches += 1;
                self.reset_joins();
            }
            self.hal_id = s.hal_instance_id;
        }
        if let Window::Opening = self.window {
            self.window = Window::From {
                seq: s.seq,
                stamp_ns: s.stamp_ns,
            };
        }
        self.seen.period_ns = s.period_ns;
        self.seen.misses_first.get_or_insert(s.deadline_misses);
        self.seen.misses_last = s.deadline_misses;
        // The arrival of the command answering an earlier sample, reported
        // once per command (later samples repeat it until the next one).
        let k = s.last_command_sensor_seq;
        if k != 0 && k != self.last_command_seq && !self.before_window(k) {
            self.last_command_seq = k;
            let id = self.hal_id;
            if let Some(((_, arrival), cmd)) = join(
                &mut self.arrivals,
                &mut self.torques_a,
                k,
                (id, s.last_command_arrival_ns),
            ) {
                self.arrival_matched(arrival, cmd);
            }
        }
        // Repeats (lockstep, before the first answer) keep their seq.
        match self.last_sensor {
            Some((seq, _)) if s.seq <= seq => return,
            Some((seq, stamp)) => {
                let gap = s.seq - seq - 1;
                self.seen.sensors_lost += gap;
                if gap == 0
                    && let Some(d) = self.diff(s.stamp_ns, stamp)
                {
                    self.hops.cycle_period.record(d);
                }
            }
            None => {}
        }
        self.last_sensor = Some((s.seq, s.stamp_ns));
        self.seen.sensor_seq_first.get_or_insert(s.seq);
        self.seen.sensor_seq_last = s.seq;
        self.seen.sensors_seen += 1;
        let (published, ready, taken) = (s.source_stamp_ns, s.source_ready_ns, s.source_taken_ns);
        // The readings waited for the HAL only if it started reading after
        // they were published; transport runs from the later of the two.
        let start = published.max(ready);
        if ordered(&[published, start, taken, s.stamp_ns]) && ready != 0 {
            let h = &mut self.hops;
            h.plant_to_hal.record(s.stamp_ns - published);
            h.hal_tick_wait.record(start - published);
            h.plant_to_hal_transport.record(taken - start);
            h.hal_forward.record(s.stamp_ns - taken);
        } else {
            self.seen.inverted += 1;
        }
    }

    fn arrival_matched(&mut self, arrival: u64, c: Cmd) {
        if c.hal != self.hal_id {
            return;
        }
        // The parts and the whole from the same command, or none of them.
        let h = &mut self.hops;
        if ordered(&[c.sensor_stamp, c.sensor_taken, c.sent, arrival]) && c.stamp <= arrival {
            h.hal_to_controller_transport
                .record(c.sensor_taken - c.sensor_stamp);
            h.controller_answer.record(c.sent - c.sensor_taken);
            h.controller_to_hal_transport.record(arrival - c.sent);
            h.controller_to_hal.record(arrival - c.stamp);
            h.end_to_end.record(arrival - c.sensor_stamp);
        } else {
            self.seen.inverted += 1;
        }
    }

    fn status_matched(&mut self, t: Cmd, st: (u64, u64, u64)) {
        let (sid, stamp, compute) = st;
        // Both carry the end of the law (t1): a status published without a
        // command (idle) has another stamp and is no match.
        if t.hal != sid || stamp != t.stamp {
            return;
        }
        self.hops.controller_compute.record(compute);
        if let Some(d) = self.diff(t.stamp.saturating_sub(compute), t.sensor_stamp) {
            self.hops.hal_to_controller.record(d);
        }
    }

    /// A command (controller → HAL).
    pub fn on_torques(&mut self, t: &Torques) {
        self.seen.torques_lost += gap(&mut self.last_torques_seq, t.seq);
        if self.before_window(t.sensor_seq) {
            return;
        }
        let v = Cmd::of(t);
        if let Some((t, (id, arrival))) =
            join(&mut self.torques_a, &mut self.arrivals, t.sensor_seq, v)
            && id == t.hal
        {
            self.arrival_matched(arrival, t);
        }
        if let Some((t, st)) = join(&mut self.torques_b, &mut self.statuses, t.sensor_seq, v) {
            self.status_matched(t, st);
        }
    }

    /// A controller status.
    pub fn on_status(&mut self, s: &Status) {
        self.seen.status_lost += gap(&mut self.last_status_seq, s.seq);
        // An idle status (no command, sensor seq 0) is of no cycle: it
        // counts once the window has opened.
        if matches!(self.window, Window::Opening)
            || (s.sensor_seq != 0 && self.before_window(s.sensor_seq))
        {
            return;
        }
        self.seen.commands_first.get_or_insert(s.commands);
        self.seen.commands_last = s.commands;
        if s.sensor_seq == 0 {
            return;
        }
        let v = (s.hal_instance_id, s.stamp_ns, s.compute_ns);
        if let Some((st, t)) = join(&mut self.statuses, &mut self.torques_b, s.sensor_seq, v) {
            self.status_matched(t, st);
        }
    }

    /// A current command (HAL → plant).
    pub fn on_currents(&mut self, c: &Currents) {
        if c.hal_instance_id != self.hal_id && self.hal_id != 0 {
            return;
        }
        if self.last_currents_seq != 0 && c.seq > self.last_currents_seq + 1 {
            self.seen.currents_lost += c.seq - self.last_currents_seq - 1;
            self.miss_run = 0;
        }
        self.last_currents_seq = c.seq;
        if c.has(Currents::HELD) {
            self.seen.held += 1;
            self.miss_run += 1;
            self.seen.longest_miss_run = self.seen.longest_miss_run.max(self.miss_run);
        } else {
            self.miss_run = 0;
        }
        if self.sent_before_window(c.stamp_ns) {
            return;
        }
        if let Some((stamp, r)) = join(&mut self.currents, &mut self.readings, c.seq, c.stamp_ns) {
            self.plant_matched(stamp, r);
        }
    }

    /// Currents published at `sent` → taken by the plant → readings published.
    fn plant_matched(&mut self, sent: u64, (readings, taken): (u64, u64)) {
        if ordered(&[sent, taken, readings]) {
            let h = &mut self.hops;
            h.hal_to_plant.record(readings - sent);
            h.hal_to_plant_transport.record(taken - sent);
            h.plant_step.record(readings - taken);
        } else {
            self.seen.inverted += 1;
        }
    }

    /// A device reading (plant → HAL).
    pub fn on_readings(&mut self, r: &Readings) {
        self.seen.readings_lost += gap(&mut self.last_readings_seq, r.seq);
        // Only the first readings after a command answer it (re-publications
        // and steps without a command repeat its seq).
        let c = r.currents_seq;
        if c == 0 || c == self.last_readings_currents_seq {
            return;
        }
        self.last_readings_currents_seq = c;
        let v = (r.stamp_ns, r.currents_taken_ns);
        if let Some((rs, stamp)) = join(&mut self.readings, &mut self.currents, c, v) {
            self.plant_matched(stamp, rs);
        }
    }
}

#[cfg(test)]
mod tests;
