//! The plant's loop over iceoryx2.
//!
//! Protocol (the loop protocol of issue 5):
//! - Readings carry `seq` = 1, 2, … (1 = the start state, published at once).
//!   Every step publishes the next seq; Truth of the same period carries the
//!   same seq.
//! - A Currents sample answers the readings whose seq it carries in
//!   `readings_seq`. **Lockstep**: the plant steps once per Currents whose
//!   `readings_seq` equals its latest readings seq and never on wall time;
//!   any other Currents is stale and ignored (counted). **Realtime**: the
//!   plant steps with the command when one matches, and with no command
//!   (`step(None)`: the previous current is held, and the plant's brake
//!   timeout engages after `brake.timeout`) when none arrived within 1.5
//!   control periods of the last commanded step (half a period of grace
//!   for the HAL's jitter), then once per period while none comes. A command that answers the readings
//!   *before* such a timeout step is late, not stale: it has not been applied
//!   yet, so it is applied in the next step (each readings seq is answered at
//!   most once).
//! - While no step happens (lockstep without commands), the latest readings
//!   and truth are re-published unchanged (same seq) every 10 ms of wall
//!   time, so that a HAL started later gets them; the dedupe makes repeats
//!   harmless.
//! - The plant starts braked; a command with the BRAKE flag clear releases
//!   the brakes.
//! - Wrenches are taken without blocking on every loop pass; zero duration
//!   releases the push; an invalid one is counted and ignored (reported once).
//!
//! The loop itself is [`node::run()`]: [`Loop`] is the plant's [`Node`].
//! Why it waits as it does: in lockstep the plant follows the commands and
//! never wall time (only the re-publication is timed); in real time the
//! deadline is the plant's own watchdog for a missing command (the brake
//! timeout builds on it). It spins with --busy-poll. In lockstep it
//! spins-then-blocks (`--spin-us`, polls yielding the CPU): the next command
//! follows each published reading after a few µs of HAL and controller
//! work, sooner than a wake-up from sleep (≈ 13–18 µs on the reference VM).
//! The spin leaves the currents event undrained, so neither side pays a
//! system call for it; the first wait after the spin drains it.
//!
//! Per pass: no allocation, no lock, no formatting (except the one-time
//! report of a bad wrench or command).

use core::convert::Infallible;

use anyhow::anyhow;
use model::math::Vector6;
use node::{CommonArgs, Exit, Input, Next, Node, RunOptions, TimingMode, Woke, is_interrupt};
use sim_plant::{Command, Plant};
use wire::ipc::{Receiver, RecvError, Sender};
use wire::schedule::Schedule;
use wire::service::{self, Buffer};
use wire::{
    Contact, Currents, LINK_NAME_CAPACITY, MAX_CONTACTS, OBSTACLE_NAME_CAPACITY, Readings, Truth,
    Wrench, monotonic_ns, pad_name,
};

use crate::log::TrueStateLog;
use crate::samples::{fill_readings, fill_truth};
use crate::setup::{Setup, start_line};

/// Wall time between re-publications of unchanged readings while idle, ns.
const REPUBLISH_NS: u64 = 10_000_000;

/// How the process ended abnormally.
pub enum RunError {
    /// Could not start (exit code 1).
    Startup(anyhow::Error),
    /// A port failed while running (exit code 3).
    Fault(anyhow::Error),
}

/// Counters reported at stop.
#[derive(Debug, Default, Clone, Copy)]
pub struct Stats {
    /// Steps with a matching current command.
    steps_commanded: u64,
    /// Steps without one (realtime only).
    steps_idle: u64,
    /// Currents ignored because they answer an older readings seq.
    stale: u64,
    /// Currents the plant refused (wrong joint count, non-finite current).
    rejected: u64,
    /// Unchanged readings re-published while idle.
    republished: u64,
    /// Wrenches applied (including releases).
    wrenches: u64,
    /// Wrenches refused (unknown link, non-finite values).
    wrenches_rejected: u64,
    /// Steps that ended with the arm touching its scene.
    contact_steps: u64,
}

/// The ports of the plant process.
struct Ports {
    readings: Sender<Readings>,
    truth: Sender<Truth>,
    contacts: Sender<Contact>,
    currents: Receiver<Currents>,
    wrench: Receiver<Wrench>,
}

/// Open the node and ports, run until SIGINT/SIGTERM, write the log, print
/// the summary.
pub fn run(common: &CommonArgs, setup: Setup) -> Result<(), RunError> {
    let startup = |e: anyhow::Error| RunError::Startup(e);
    let robot = common.target.namespace().map_err(|e| startup(e.into()))?;
    let node = common
        .open_node("sim-plant")
        .map_err(|e| startup(e.into()))?;
    let ports = Ports {
        readings: Sender::create(&node, &service::readings(&robot))
            .map_err(|e| startup(e.into()))?,
        truth: Sender::create(&node, &service::truth(&robot)).map_err(|e| startup(e.into()))?,
        contacts: Sender::create(&node, &service::contacts(&robot))
            .map_err(|e| startup(e.into()))?,
        currents: Receiver::create(&node, &service::currents(&robot), Buffer::Latest)
            .map_err(|e| startup(e.into()))?,
        wrench: Receiver::create(&node, &service::wrench(&robot), Buffer::Latest)
            .map_err(|e| startup(e.into()))?,
    };
    common.apply_realtime().map_err(|e| startup(e.into()))?;
    wire::log_line!("{}", start_line(common, &setup.plant, setup.log.as_ref()));

    let spin_ns = if common.timing == TimingMode::Lockstep && !common.busy_poll {
        common.spin_us * 1_000
    } else {
        0
    };
    let mut lp = Loop::new(setup, ports, common.timing, spin_ns);
    let summary = node::run(&mut lp, &node, &RunOptions::new(common.busy_poll));
    let result = match summary.outcome {
        Ok(Exit::Signal) => Ok(()),
        Ok(Exit::Node(never)) => match never {},
        Err(e) => Err(e),
    };
    let Loop {
        plant,
        log,
        ports,
        stats: s,
        ..
    } = lp;
    drop(ports);

    let log_result = log.as_ref().map(|l| (l.write(), l));
    wire::log_line!(
        "sim-plant: stopped at t = {:.3} s after {} steps ({} commanded, {} without command), \
         {} stale and {} refused commands ignored, {} re-publications, {} wrenches ({} refused), {} steps in contact{}",
        plant.true_state().t,
        s.steps_commanded + s.steps_idle,
        s.steps_commanded,
        s.steps_idle,
        s.stale,
        s.rejected,
        s.republished,
        s.wrenches,
        s.wrenches_rejected,
        s.contact_steps,
        match &log_result {
            None => String::new(),
            Some((Ok(()), l)) => format!(
                ", log {} ({} rows, {} dropped)",
                l.path().display(),
                l.rows(),
                l.dropped()
            ),
            Some((Err(e), l)) => format!(", log {} NOT written: {e}", l.path().display()),
        }
    );
    result.map_err(RunError::Fault)?;
    if let Some((Err(e), l)) = log_result {
        return Err(RunError::Fault(anyhow!(
            "--log {}: {e}",
            l.path().display()
        )));
    }
    Ok(())
}

/// Loop state: the plant, its ports, the samples it publishes
/// (preallocated) and the dedupe bookkeeping. A [`Node`]: each step takes
/// the queued commands and steps the plant once for the one that answers
/// the latest readings, or on the deadline (see the module docs); it waits
/// on the currents event.
struct Loop {
    /// Lockstep spin-then-block budget after each published reading, ns
    /// (0: off).
    spin_ns: u64,
    /// The current spin ends here (CLOCK_MONOTONIC ns; 0: none).
    spin_until: u64,
    plant: Plant,
    log: Option<TrueStateLog>,
    ports: Ports,
    timing: TimingMode,
    period_ns: u64,
    readings: Readings,
    truth: Truth,
    /// Seq of the latest readings published.
    latest: u64,
    /// Highest readings seq a command has been applied for.
    answered: u64,
    /// Seq of the last Currents applied (0 = none).
    currents_seq: u64,
    /// When that Currents sample was taken from the queue, ns (0 = none).
    currents_taken_ns: u64,
    /// CLOCK_MONOTONIC of the last step and the last publication, ns.
    last_step_ns: u64,
    last_publish_ns: u64,
    /// The wait for a command ends here (CLOCK_MONOTONIC, ns); set when a
    /// pass begins.
    deadline_ns: u64,
    /// The last step ended a pass (a plant step, a re-publication or a
    /// refused command): the next one begins a new pass.
    pass_done: bool,
    stats: Stats,
    /// The last step had no command ([`Readings::UNCOMMANDED`]).
    uncommanded: bool,
    reported_bad_wrench: bool,
    reported_bad_command: bool,
    /// Wrenches due at given device times (`--wrenches`).
    schedule: Schedule<Wrench>,
    /// A wrench was taken since the last step: the next truth says so
    /// ([`Truth::WRENCH_TAKEN`]).
    wrench_taken: bool,
    /// The contact sample being filled.
    contact: Contact,
    /// Per contact sphere, its link's name as the wire writes it.
    sphere_links: Vec<[u8; LINK_NAME_CAPACITY]>,
    /// Per obstacle, its name as the wire writes it.
    obstacle_names: Vec<[u8; OBSTACLE_NAME_CAPACITY]>,
    /// The last step published contacts: the next without any says so
    /// (a `count` 0 sample).
    touching: bool,
}

impl Node for Loop {
    type End = Infallible;
    type Fault = anyhow::Error;
    type Stats = Stats;

    /// The start state goes out at once (readings seq 1).
    fn start(&mut self, _now_ns: u64) -> anyhow::Result<()> {
        self.publish_new()
    }

    /// One pass of the loop protocol: apply the newest wrench and set the
    /// deadline when a pass begins; then look at every queued command in
    /// arrival order (stale ones are counted and skipped) and step once for
    /// one that answers, or act on the passed deadline, or wait. The
    /// notifications are drained before the samples are taken, so no
    /// wake-up is lost.
    fn step(&mut self, _woke: Woke) -> anyhow::Result<Next<'_, Infallible>> {
        if self.pass_done {
            self.pass_done = false;
            self.poll_wrench()?;
            self.deadline_ns = match self.timing {
                TimingMode::Lockstep => self.last_publish_ns + REPUBLISH_NS,
                // After a commanded step, half a period of grace: the HAL's
                // next command comes one tick later, give or take its jitter,
                // and a timeout step that races it (it did in 7 % of the
                // periods with no grace) steps the plant twice within
                // microseconds and runs the physics in the middle of the
                // loop's wake-ups. Without commands, one step per period.
                TimingMode::Realtime if self.uncommanded => self.last_step_ns + self.period_ns,
                TimingMode::Realtime => self.last_step_ns + self.period_ns * 3 / 2,
            };
            if self.spin_ns > 0 {
                self.spin_until = monotonic_ns().saturating_add(self.spin_ns);
            }
        }
        // Within the spin only the queue is looked at; a sleep follows a
        // drain, so no wake-up is lost.
        let spinning = self.spin_until > 0 && monotonic_ns() < self.spin_until;
        if !spinning {
            match self.ports.currents.drain_events() {
                Ok(_) => {}
                // A signal: the run loop looks for the stop request.
                Err(e) if is_interrupt(&e) => return Ok(Next::Again),
                Err(e) => return Err(e.into()),
            }
        }
        loop {
            match self.ports.currents.take_next() {
                Ok(Some(c)) if self.accepts(&c) => {
                    let taken_ns = monotonic_ns();
                    self.apply(c, taken_ns)?;
                    self.pass_done = true;
                    return Ok(Next::Again);
                }
                Ok(Some(_)) => self.stats.stale += 1,
                Ok(None) => break,
                // A sample that breaks the wire contract is a bad command.
                Err(RecvError::Malformed { source, .. }) => self.bad_command(source),
                Err(e) => return Err(e.into()),
            }
        }
        if monotonic_ns() >= self.deadline_ns {
            self.on_deadline()?;
            self.pass_done = true;
            return Ok(Next::Again);
        }
        if spinning {
            return Ok(Next::Poll);
        }
        Ok(Next::wait(
            Input::Event(&self.ports.currents),
            Some(self.deadline_ns),
        ))
    }

    fn wait_failed(&mut self, error: RecvError) -> anyhow::Result<()> {
        Err(error.into())
    }

    fn stats(&self) -> Stats {
        self.stats
    }
}

impl Loop {
    fn new(setup: Setup, ports: Ports, timing: TimingMode, spin_ns: u64) -> Self {
        let Setup {
            plant,
            mut log,
            wrenches,
        } = setup;
        let dt = plant.params().control_period;
        let n = plant.nq();
        if let Some(l) = log.as_mut() {
            l.record(plant.true_state());
        }
        let now = monotonic_ns();
        let sphere_links = plant
            .params()
            .contact_sphere
            .iter()
            .map(|s| pad_name(&s.link))
            .collect();
        let obstacle_names = plant
            .params()
            .scene
            .obstacle
            .iter()
            .map(|o| pad_name(&o.name))
            .collect();
        Self {
            contact: Contact::ZERO,
            sphere_links,
            obstacle_names,
            touching: false,
            spin_ns,
            spin_until: 0,
            readings: Readings::new(n).expect("joint count checked at start-up"),
            truth: Truth::new(n).expect("joint count checked at start-up"),
            plant,
            log,
            ports,
            timing,
            period_ns: (dt * 1e9).round() as u64,
            latest: 0,
            answered: 0,
            currents_seq: 0,
            currents_taken_ns: 0,
            last_step_ns: now,
            last_publish_ns: now,
            deadline_ns: now,
            pass_done: true,
            stats: Stats::default(),
            uncommanded: false,
            reported_bad_wrench: false,
            reported_bad_command: false,
            schedule: wrenches,
            wrench_taken: false,
        }
    }

    /// Step with the command `c`, taken from the queue at `taken_ns`.
    fn apply(&mut self, c: Currents, taken_ns: u64) -> anyhow::Result<()> {
        // A wrench sent just before this command acts in this step, and so
        // does one scheduled for the step's start time.
        self.poll_wrench()?;
        self.take_scheduled();
        let cmd = Command {
            current: c.current(),
            brake: c.has(Currents::BRAKE),
        };
        if let Err(e) = self.plant.step(Some(&cmd)) {
            self.bad_command(e);
            return Ok(());
        }
        self.answered = c.readings_seq;
        self.currents_seq = c.seq;
        self.currents_taken_ns = taken_ns;
        self.stats.steps_commanded += 1;
        self.uncommanded = false;
        self.after_step()
    }

    /// No command by the deadline. Lockstep: re-publish (a HAL started
    /// later gets the readings). Realtime: step without a command.
    fn on_deadline(&mut self) -> anyhow::Result<()> {
        match self.timing {
            TimingMode::Lockstep => {
                self.ports.readings.send(&self.readings)?;
                self.ports.truth.send(&self.truth)?;
                self.last_publish_ns = monotonic_ns();
                self.stats.republished += 1;
            }
            TimingMode::Realtime => {
                self.take_scheduled();
                self.plant
                    .step(None)
                    .map_err(|e| anyhow!("step without command: {e}"))?;
                self.stats.steps_idle += 1;
                self.uncommanded = true;
                self.after_step()?;
            }
        }
        Ok(())
    }

    /// Log, publish the next readings seq.
    fn after_step(&mut self) -> anyhow::Result<()> {
        self.last_step_ns = monotonic_ns();
        if let Some(l) = self.log.as_mut() {
            l.record(self.plant.true_state());
        }
        self.publish_new()
    }

    /// Publish the plant's current readings and truth under the next seq.
    fn publish_new(&mut self) -> anyhow::Result<()> {
        self.latest += 1;
        fill_readings(
            &self.plant,
            self.latest,
            self.currents_seq,
            self.period_ns,
            &mut self.readings,
        );
        let uncommanded = if self.uncommanded {
            Readings::UNCOMMANDED
        } else {
            0
        };
        self.readings.flags |= uncommanded;
        self.readings.currents_taken_ns = self.currents_taken_ns;
        self.ports.readings.send(&self.readings)?;
        fill_truth(&self.plant, self.latest, self.period_ns, &mut self.truth);
        self.truth.flags |= uncommanded;
        if core::mem::take(&mut self.wrench_taken) {
            self.truth.flags |= Truth::WRENCH_TAKEN;
        }
        self.ports.truth.send(&self.truth)?;
        self.publish_contacts()?;
        self.last_publish_ns = monotonic_ns();
        Ok(())
    }

    /// The step's contacts, one sample each (at most [`MAX_CONTACTS`]), or
    /// one with `count` 0 on the step the last one ended; nothing while
    /// nothing touches.
    fn publish_contacts(&mut self) -> anyhow::Result<()> {
        let contacts = self.plant.contacts();
        if contacts.is_empty() && !self.touching {
            return Ok(());
        }
        self.touching = !contacts.is_empty();
        if self.touching {
            self.stats.contact_steps += 1;
        }
        let c = &mut self.contact;
        *c = Contact::ZERO;
        c.seq = self.latest;
        c.device_time_ns = self.truth.device_time_ns;
        c.count = u32::try_from(contacts.len()).unwrap_or(u32::MAX);
        if contacts.is_empty() {
            c.stamp_ns = monotonic_ns();
            self.ports.contacts.send(c)?;
            return Ok(());
        }
        for (k, a) in contacts.iter().take(MAX_CONTACTS as usize).enumerate() {
            c.index = k as u32;
            c.sphere = a.sphere as u32;
            c.obstacle = a.obstacle as u32;
            c.link_name = self.sphere_links[a.sphere];
            c.obstacle_name = self.obstacle_names[a.obstacle];
            c.point = [a.point.x, a.point.y, a.point.z];
            c.normal = [a.normal.x, a.normal.y, a.normal.z];
            c.force = [a.force.x, a.force.y, a.force.z];
            c.depth = a.depth;
            c.stamp_ns = monotonic_ns();
            self.ports.contacts.send(c)?;
        }
        Ok(())
    }

    fn accepts(&self, c: &Currents) -> bool {
        accepts(self.timing, self.latest, self.answered, c)
    }

    /// Count a command the plant cannot apply; say why the first time.
    #[cold]
    fn bad_command(&mut self, why: impl core::fmt::Display) {
        self.stats.rejected += 1;
        if !self.reported_bad_command {
            self.reported_bad_command = true;
            wire::log_line!("sim-plant: ignoring a current command (reported once): {why}");
        }
    }

    /// Count a wrench the plant cannot apply; say why the first time.
    #[cold]
    fn bad_wrench(&mut self, why: impl core::fmt::Display) {
        self.stats.wrenches_rejected += 1;
        if !self.reported_bad_wrench {
            self.reported_bad_wrench = true;
            wire::log_line!("sim-plant: ignoring a wrench (reported once): {why}");
        }
    }

    /// Apply the newest wrench, if one arrived.
    fn poll_wrench(&mut self) -> anyhow::Result<()> {
        let w = match self.ports.wrench.take_latest() {
            Ok(Some(w)) => w,
            Ok(None) => return Ok(()),
            Err(RecvError::Malformed { source, .. }) => {
                self.bad_wrench(source);
                return Ok(());
            }
            Err(e) => return Err(e.into()),
        };
        // Notifications are drained only when a sample came, so the wrench
        // listener never fills up and the loop pays no system call otherwise.
        self.ports.wrench.drain_events()?;
        self.take_wrench(&w);
        Ok(())
    }

    /// Take the scheduled wrench due at the start of the next step.
    fn take_scheduled(&mut self) {
        if let Some(w) = self.schedule.due(self.plant.periods() * self.period_ns) {
            self.take_wrench(&w);
        }
    }

    /// Apply (or release with zero duration) a checked wrench.
    fn take_wrench(&mut self, w: &Wrench) {
        self.wrench_taken = true;
        let applied = if w.duration_ns == 0 {
            self.plant.release_wrench();
            Ok(())
        } else {
            let link = w.link().expect("checked by the receiver");
            let wrench = Vector6::new(
                w.force[0],
                w.force[1],
                w.force[2],
                w.torque[0],
                w.torque[1],
                w.torque[2],
            );
            self.plant
                .apply_wrench(link, wrench, w.duration_ns as f64 * 1e-9)
        };
        match applied {
            Ok(()) => self.stats.wrenches += 1,
            Err(e) => self.bad_wrench(e),
        }
    }
}

/// Does `c` answer readings that no command has answered yet (`answered`:
/// the highest seq answered), recently enough (`latest`: the seq of the
/// latest readings)? Lockstep: exactly the latest. Realtime: the latest, or
/// the one before it when no command answered that one (it arrived just
/// after a timeout step).
fn accepts(timing: TimingMode, latest: u64, answered: u64, c: &Currents) -> bool {
    match timing {
        TimingMode::Lockstep => c.readings_seq == latest,
        TimingMode::Realtime => {
            c.readings_seq > answered && c.readings_seq <= latest && c.readings_seq + 1 >= latest
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn answering(readings_seq: u64) -> Currents {
        Currents {
            readings_seq,
            ..Currents::new(7).unwrap()
        }
    }

    #[test]
    fn lockstep_accepts_only_the_latest_readings() {
        let ok = |seq| accepts(TimingMode::Lockstep, 5, 4, &answering(seq));
        assert!(ok(5));
        for stale in [0, 3, 4, 6] {
            assert!(!ok(stale), "readings_seq {stale}");
        }
    }

    #[test]
    fn realtime_applies_a_late_command_once() {
        // Readings 4 were answered; 5 came from a timeout step; 6 is the latest.
        let ok = |latest, answered, seq| {
            accepts(TimingMode::Realtime, latest, answered, &answering(seq))
        };
        assert!(ok(6, 4, 6));
        assert!(ok(6, 4, 5), "late by one timeout step");
        for stale in [0, 4, 7] {
            assert!(!ok(6, 4, stale), "readings_seq {stale}");
        }
        // Once 5 was applied (giving readings 7), neither 4 nor 5 again.
        assert!(!ok(7, 5, 5));
        assert!(ok(7, 5, 6) && ok(7, 5, 7));
    }
}
