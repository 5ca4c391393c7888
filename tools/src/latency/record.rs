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
mod tests {
    use super::*;

    const HAL: u64 = 77;

    /// HdrHistogram keeps 3 significant digits: equal within 0.1 %.
    fn near(got: u64, want: u64) {
        assert!(got.abs_diff(want) * 1000 <= want, "{got} vs {want}");
    }

    fn sensors(seq: u64, stamp: u64, last_cmd: u64, arrival: u64) -> Sensors {
        Sensors {
            seq,
            stamp_ns: stamp,
            source_stamp_ns: stamp - 3_000,
            // Readings waited 0.5 µs for the HAL, 1.5 µs transport, 1 µs forward.
            source_ready_ns: stamp - 2_500,
            source_taken_ns: stamp - 1_000,
            hal_instance_id: HAL,
            period_ns: 1_000_000,
            last_command_sensor_seq: last_cmd,
            last_command_arrival_ns: arrival,
            ..Sensors::default()
        }
    }

    /// One lockstep-like cycle k at base time t: sensors at t, taken by the
    /// controller at t + 2 µs, law from t + 5 µs to t + 25 µs, command sent
    /// at t + 27 µs and taken at t + 32 µs, currents at t + 33 µs, taken by
    /// the plant at t + 40 µs, readings at t + 90 µs.
    fn cycle(r: &mut Recorder, k: u64, t: u64, order: u8) {
        let (s, tq, st, c, rd) = samples(k, t);
        if order == 0 {
            r.on_sensors(&s);
            r.on_torques(&tq);
            r.on_status(&st);
            r.on_currents(&c);
            r.on_readings(&rd);
        } else {
            r.on_readings(&rd);
            r.on_status(&st);
            r.on_currents(&c);
            r.on_torques(&tq);
            r.on_sensors(&s);
        }
    }

    /// The five samples of cycle k at base time t.
    fn samples(k: u64, t: u64) -> (Sensors, Torques, Status, Currents, Readings) {
        let prev_arrival = if k > 1 { t - 1_000_000 + 32_000 } else { 0 };
        let s = sensors(k, t, k - 1, prev_arrival);
        let tq = Torques {
            seq: k,
            stamp_ns: t + 25_000,
            sensor_seq: k,
            sensor_stamp_ns: t,
            hal_instance_id: HAL,
            sensor_taken_ns: t + 2_000,
            sent_ns: t + 27_000,
            ..Torques::default()
        };
        let st = Status {
            seq: k,
            stamp_ns: t + 25_000,
            sensor_seq: k,
            hal_instance_id: HAL,
            compute_ns: 20_000,
            commands: k,
            ..Status::default()
        };
        let c = Currents {
            seq: k,
            stamp_ns: t + 33_000,
            hal_instance_id: HAL,
            flags: if k.is_multiple_of(10) {
                Currents::HELD
            } else {
                0
            },
            ..Currents::default()
        };
        let rd = Readings {
            seq: k + 1,
            stamp_ns: t + 90_000,
            currents_seq: k,
            currents_taken_ns: t + 40_000,
            ..Readings::default()
        };
        (s, tq, st, c, rd)
    }

    /// The queues of the other services hold samples of cycles before the
    /// window's first sensors (the tool waited on the sensors alone): they
    /// are left out, and every cycle from the first sensors on counts.
    #[test]
    fn a_window_starts_at_its_first_sensors() {
        let t = |k: u64| 1_000_000_000 + k * 1_000_000;
        let mut r = Recorder::window();
        for k in 8..=10 {
            let (_, tq, st, c, rd) = samples(k, t(k));
            r.on_torques(&tq);
            r.on_status(&st);
            r.on_currents(&c);
            r.on_readings(&rd);
        }
        for k in 11..=20 {
            cycle(&mut r, k, t(k), 0);
        }
        let h = &r.hops;
        assert_eq!(r.seen.sensors_seen, 10);
        // Commands 11..=19 are reported by sensors 12..=20; sensors 11
        // reports cycle 10's, before the window.
        assert_eq!(h.end_to_end.len(), 9);
        assert_eq!(h.hal_to_controller.len(), 10);
        assert_eq!(h.controller_compute.len(), 10);
        assert_eq!(h.hal_to_plant.len(), 10);
    }

    #[test]
    fn joins_every_hop_whatever_the_arrival_order() {
        for order in [0, 1] {
            let mut r = Recorder::new();
            for k in 1..=100 {
                cycle(&mut r, k, 1_000_000_000 + k * 1_000_000, order);
            }
            let h = &r.hops;
            assert_eq!(h.plant_to_hal.len(), 100);
            near(h.plant_to_hal.quantile(0.5), 3_000);
            assert_eq!(h.hal_to_controller.len(), 100);
            near(h.hal_to_controller.quantile(0.5), 5_000);
            near(h.controller_compute.quantile(0.5), 20_000);
            // The arrival of command k is reported by sensors k + 1.
            assert_eq!(h.end_to_end.len(), 99, "order {order}");
            near(h.end_to_end.quantile(0.99), 32_000);
            near(h.controller_to_hal.quantile(0.5), 7_000);
            assert_eq!(h.hal_to_plant.len(), 100);
            near(h.hal_to_plant.quantile(0.5), 57_000);
            // The parts, from the same samples as their whole.
            for (part, n, want) in [
                (&h.hal_tick_wait, 100, 500),
                (&h.plant_to_hal_transport, 100, 1_500),
                (&h.hal_forward, 100, 1_000),
                (&h.hal_to_controller_transport, 99, 2_000),
                (&h.controller_answer, 99, 25_000),
                (&h.controller_to_hal_transport, 99, 5_000),
                (&h.hal_to_plant_transport, 100, 7_000),
                (&h.plant_step, 100, 50_000),
            ] {
                assert_eq!(part.len(), n, "order {order}");
                near(part.quantile(0.5), want);
            }
            assert_eq!(h.cycle_period.len(), 99);
            assert!((h.cycle_period.quantile(0.5) as i64 - 1_000_000).abs() < 1_000);
            assert_eq!(r.seen.held, 10);
            assert_eq!(r.seen.longest_miss_run, 1);
            assert_eq!(r.seen.sensors_seen, 100);
            assert_eq!(r.seen.sensors_lost, 0);
            assert_eq!(r.seen.inverted, 0);
        }
    }

    #[test]
    fn repeats_gaps_idle_statuses_and_miss_runs() {
        let mut r = Recorder::new();
        r.on_sensors(&sensors(1, 10_000, 0, 0));
        // A lockstep repeat of seq 1 with a later stamp: not a new cycle.
        r.on_sensors(&sensors(1, 20_000, 0, 0));
        r.on_sensors(&sensors(4, 30_000, 0, 0));
        assert_eq!(r.seen.sensors_seen, 2);
        assert_eq!(r.seen.sensors_lost, 2);
        assert_eq!(r.hops.cycle_period.len(), 0, "no period across a gap");
        // An idle status (no command, other stamp) matches no torques.
        let t = Torques {
            sensor_seq: 4,
            stamp_ns: 40_000,
            sensor_stamp_ns: 30_000,
            hal_instance_id: HAL,
            ..Torques::default()
        };
        r.on_torques(&t);
        r.on_status(&Status {
            sensor_seq: 4,
            stamp_ns: 99_000,
            hal_instance_id: HAL,
            ..Status::default()
        });
        assert_eq!(r.hops.controller_compute.len(), 0);
        for (seq, held) in [
            (1, true),
            (2, true),
            (3, false),
            (4, true),
            (5, true),
            (6, true),
        ] {
            r.on_currents(&Currents {
                seq,
                hal_instance_id: HAL,
                flags: if held { Currents::HELD } else { 0 },
                ..Currents::default()
            });
        }
        assert_eq!(r.seen.held, 5);
        assert_eq!(r.seen.longest_miss_run, 3);
        // A new HAL instance restarts the seq bookkeeping.
        let mut s = sensors(1, 50_000, 0, 0);
        s.hal_instance_id = HAL + 1;
        r.on_sensors(&s);
        assert_eq!(r.seen.hal_switches, 1);
        assert_eq!(r.seen.sensor_seq_first, Some(1));
    }
}

#[cfg(test)]
mod split_tests {
    use super::*;

    /// Readings published after the HAL started reading (lockstep): no
    /// tick wait, transport from the publish; published before (real time,
    /// the HAL asleep until its tick): the wait until the tick, transport
    /// from there. Either way the parts add up to the publish-to-publish hop.
    #[test]
    fn tick_wait_is_what_the_readings_waited_for_the_hal() {
        for (ready, wait, transport) in [(500, 0, 4_000), (900_000, 899_000, 3_000)] {
            let mut r = Recorder::new();
            r.on_sensors(&Sensors {
                seq: 1,
                source_stamp_ns: 1_000,
                source_ready_ns: ready,
                source_taken_ns: 1_000 + wait + transport,
                stamp_ns: 1_000 + wait + transport + 2_000,
                hal_instance_id: 5,
                ..Sensors::default()
            });
            let h = &r.hops;
            assert_eq!(h.hal_tick_wait.len(), 1);
            assert!(h.hal_tick_wait.quantile(0.5).abs_diff(wait) <= wait / 1000);
            assert!(h.plant_to_hal_transport.quantile(0.5).abs_diff(transport) <= transport / 1000);
            assert!(h.hal_forward.quantile(0.5).abs_diff(2_000) <= 2);
            assert_eq!(r.seen.inverted, 0);
        }
    }

    /// A sample with a missing or out-of-order stamp records none of the
    /// parts nor the whole (counts stay equal) and is counted.
    #[test]
    fn out_of_order_or_missing_stamps_record_nothing() {
        let mut r = Recorder::new();
        r.on_sensors(&Sensors {
            seq: 1,
            source_stamp_ns: 1_000,
            source_ready_ns: 0,
            source_taken_ns: 2_000,
            stamp_ns: 3_000,
            hal_instance_id: 5,
            ..Sensors::default()
        });
        r.on_currents(&Currents {
            seq: 1,
            stamp_ns: 10_000,
            hal_instance_id: 5,
            ..Currents::default()
        });
        r.on_readings(&Readings {
            seq: 2,
            currents_seq: 1,
            currents_taken_ns: 9_000,
            stamp_ns: 20_000,
            ..Readings::default()
        });
        let h = &r.hops;
        assert!(h.plant_to_hal.is_empty() && h.hal_tick_wait.is_empty());
        assert!(h.hal_to_plant.is_empty() && h.plant_step.is_empty());
        assert_eq!(r.seen.inverted, 2);
    }
}

#[cfg(test)]
mod gap_tests {
    use super::gap;

    #[test]
    fn counts_forward_gaps_only() {
        let mut last = 0;
        assert_eq!(gap(&mut last, 5), 0, "the first seq is no gap");
        assert_eq!(gap(&mut last, 6), 0);
        assert_eq!(gap(&mut last, 6), 0, "a repeat");
        assert_eq!(gap(&mut last, 9), 2);
        assert_eq!(gap(&mut last, 4), 0, "an old sample");
        assert_eq!(last, 9);
    }
}
