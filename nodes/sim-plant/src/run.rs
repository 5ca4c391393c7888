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
//! Per pass: no allocation, no lock, no formatting (except the one-time
//! report of a bad wrench or command).

use core::time::Duration;
use std::time::Instant;

use anyhow::anyhow;
use model::math::Vector6;
use node::{CommonArgs, TimingMode};
use sim_plant::{Command, Plant};
use wire::ipc::{IpcNode, Receiver, RecvError, Sender};
use wire::service::{self, Buffer};
use wire::{Currents, Readings, Truth, Wrench, monotonic_ns};

use crate::Setup;
use crate::log::TrueStateLog;
use crate::samples::{fill_readings, fill_truth};

/// Wall time between re-publications of unchanged readings while idle.
const REPUBLISH: Duration = Duration::from_millis(10);

/// Longest single wait, so that a termination request is seen promptly
/// even if the signal does not interrupt the wait.
const WAIT_SLICE: Duration = Duration::from_millis(10);

/// How the process ended abnormally.
pub enum RunError {
    /// Could not start (exit code 1).
    Startup(anyhow::Error),
    /// A port failed while running (exit code 3).
    Fault(anyhow::Error),
}

/// Counters reported at stop.
#[derive(Debug, Default)]
struct Stats {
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
}

/// The ports of the plant process.
struct Ports {
    readings: Sender<Readings>,
    truth: Sender<Truth>,
    currents: Receiver<Currents>,
    wrench: Receiver<Wrench>,
}

/// What a wait for a command ended with.
enum Wait {
    /// A command to apply now, and when it was taken from the queue
    /// (CLOCK_MONOTONIC, ns: [`Readings::currents_taken_ns`]).
    Command(Currents, u64),
    /// The deadline passed without one.
    Deadline,
    /// SIGINT/SIGTERM.
    Terminated,
}

/// True once SIGINT or SIGTERM arrived (iceoryx2's handlers record it).
fn terminated(node: &IpcNode) -> bool {
    node.wait(Duration::ZERO).is_err()
}

/// Open the node and ports, run until SIGINT/SIGTERM, write the log, print
/// the summary.
pub fn run(common: &CommonArgs, setup: Setup) -> Result<(), RunError> {
    let startup = |e: anyhow::Error| RunError::Startup(e);
    let robot = common.robot_name().map_err(|e| startup(e.into()))?;
    let node = common
        .open_node("sim-plant")
        .map_err(|e| startup(e.into()))?;
    let ports = Ports {
        readings: Sender::create(&node, &service::readings(&robot))
            .map_err(|e| startup(e.into()))?,
        truth: Sender::create(&node, &service::truth(&robot)).map_err(|e| startup(e.into()))?,
        currents: Receiver::create(&node, &service::currents(&robot), Buffer::Latest)
            .map_err(|e| startup(e.into()))?,
        wrench: Receiver::create(&node, &service::wrench(&robot), Buffer::Latest)
            .map_err(|e| startup(e.into()))?,
    };
    common.apply_realtime().map_err(|e| startup(e.into()))?;
    wire::log_line!(
        "{}",
        crate::start_line(common, &setup.plant, setup.log.as_ref())
    );

    let mut lp = Loop::new(setup, common.timing, common.busy_poll);
    let result = lp.run(&node, &ports);
    drop(ports);

    let log_result = lp.log.as_ref().map(|l| (l.write(), l));
    let s = &lp.stats;
    wire::log_line!(
        "sim-plant: stopped at t = {:.3} s after {} steps ({} commanded, {} without command), \
         {} stale and {} refused commands ignored, {} re-publications, {} wrenches ({} refused){}",
        lp.plant.true_state().t,
        s.steps_commanded + s.steps_idle,
        s.steps_commanded,
        s.steps_idle,
        s.stale,
        s.rejected,
        s.republished,
        s.wrenches,
        s.wrenches_rejected,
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

/// Loop state: the plant, the samples it publishes (preallocated) and the
/// dedupe bookkeeping.
struct Loop {
    plant: Plant,
    log: Option<TrueStateLog>,
    timing: TimingMode,
    busy_poll: bool,
    period: Duration,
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
    last_step: Instant,
    last_publish: Instant,
    stats: Stats,
    /// The last step had no command ([`Readings::UNCOMMANDED`]).
    uncommanded: bool,
    reported_bad_wrench: bool,
    reported_bad_command: bool,
}

impl Loop {
    fn new(setup: Setup, timing: TimingMode, busy_poll: bool) -> Self {
        let Setup { plant, mut log } = setup;
        let dt = plant.params().control_period;
        let n = plant.nq();
        if let Some(l) = log.as_mut() {
            l.record(plant.true_state());
        }
        let now = Instant::now();
        Self {
            readings: Readings::new(n).expect("joint count checked at start-up"),
            truth: Truth::new(n).expect("joint count checked at start-up"),
            plant,
            log,
            timing,
            busy_poll,
            period: Duration::from_secs_f64(dt),
            period_ns: (dt * 1e9).round() as u64,
            latest: 0,
            answered: 0,
            currents_seq: 0,
            currents_taken_ns: 0,
            last_step: now,
            last_publish: now,
            stats: Stats::default(),
            uncommanded: false,
            reported_bad_wrench: false,
            reported_bad_command: false,
        }
    }

    fn run(&mut self, node: &IpcNode, ports: &Ports) -> anyhow::Result<()> {
        self.publish_new(ports)?;
        loop {
            if terminated(node) {
                return Ok(());
            }
            self.poll_wrench(ports)?;
            let deadline = match self.timing {
                TimingMode::Lockstep => self.last_publish + REPUBLISH,
                // After a commanded step, half a period of grace: the HAL's
                // next command comes one tick later, give or take its jitter,
                // and a timeout step that races it (it did in 7 % of the
                // periods with no grace) steps the plant twice within
                // microseconds and runs the physics in the middle of the
                // loop's wake-ups. Without commands, one step per period.
                TimingMode::Realtime if self.uncommanded => self.last_step + self.period,
                TimingMode::Realtime => self.last_step + self.period * 3 / 2,
            };
            match self.wait_command(node, ports, deadline)? {
                Wait::Terminated => return Ok(()),
                Wait::Command(c, taken_ns) => {
                    // A wrench sent just before this command acts in this step.
                    self.poll_wrench(ports)?;
                    let cmd = Command {
                        current: c.current(),
                        brake: c.has(Currents::BRAKE),
                    };
                    if let Err(e) = self.plant.step(Some(&cmd)) {
                        self.bad_command(e);
                        continue;
                    }
                    self.answered = c.readings_seq;
                    self.currents_seq = c.seq;
                    self.currents_taken_ns = taken_ns;
                    self.stats.steps_commanded += 1;
                    self.uncommanded = false;
                    self.after_step(ports)?;
                }
                Wait::Deadline => match self.timing {
                    TimingMode::Lockstep => {
                        ports.readings.send(&self.readings)?;
                        ports.truth.send(&self.truth)?;
                        self.last_publish = Instant::now();
                        self.stats.republished += 1;
                    }
                    TimingMode::Realtime => {
                        self.plant
                            .step(None)
                            .map_err(|e| anyhow!("step without command: {e}"))?;
                        self.stats.steps_idle += 1;
                        self.uncommanded = true;
                        self.after_step(ports)?;
                    }
                },
            }
        }
    }

    /// Log, publish the next readings seq.
    fn after_step(&mut self, ports: &Ports) -> anyhow::Result<()> {
        self.last_step = Instant::now();
        if let Some(l) = self.log.as_mut() {
            l.record(self.plant.true_state());
        }
        self.publish_new(ports)
    }

    /// Publish the plant's current readings and truth under the next seq.
    fn publish_new(&mut self, ports: &Ports) -> anyhow::Result<()> {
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
        ports.readings.send(&self.readings)?;
        fill_truth(&self.plant, self.latest, self.period_ns, &mut self.truth);
        self.truth.flags |= uncommanded;
        ports.truth.send(&self.truth)?;
        self.last_publish = Instant::now();
        Ok(())
    }

    /// Does `c` answer readings that no command has answered yet, recently
    /// enough? Lockstep: exactly the latest. Realtime: the latest, or the one
    /// before it when no command answered that one (it arrived just after a
    /// timeout step).
    fn accepts(&self, c: &Currents) -> bool {
        match self.timing {
            TimingMode::Lockstep => c.readings_seq == self.latest,
            TimingMode::Realtime => {
                c.readings_seq > self.answered
                    && c.readings_seq <= self.latest
                    && c.readings_seq + 1 >= self.latest
            }
        }
    }

    /// Wait until a command to apply arrives, `deadline` passes, or a
    /// termination request arrives. Every queued command is looked at in
    /// arrival order; stale ones are counted and skipped. Notifications are
    /// drained before the samples are taken, so no wake-up is lost.
    fn wait_command(
        &mut self,
        node: &IpcNode,
        ports: &Ports,
        deadline: Instant,
    ) -> anyhow::Result<Wait> {
        loop {
            match ports.currents.drain_events() {
                Ok(_) => {}
                Err(_) if terminated(node) => return Ok(Wait::Terminated),
                Err(e) => return Err(e.into()),
            }
            loop {
                match ports.currents.take_next() {
                    Ok(Some(c)) if self.accepts(&c) => {
                        return Ok(Wait::Command(c, monotonic_ns()));
                    }
                    Ok(Some(_)) => self.stats.stale += 1,
                    Ok(None) => break,
                    // A sample that breaks the wire contract is a bad command.
                    Err(RecvError::Malformed { source, .. }) => self.bad_command(source),
                    Err(e) => return Err(e.into()),
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(Wait::Deadline);
            }
            if self.busy_poll {
                core::hint::spin_loop();
                continue;
            }
            match ports.currents.wait_event((deadline - now).min(WAIT_SLICE)) {
                Ok(w) if w.is_empty() && terminated(node) => return Ok(Wait::Terminated),
                Ok(_) => {}
                // A signal interrupts the wait with an error: not a fault.
                Err(_) if terminated(node) => return Ok(Wait::Terminated),
                Err(e) => return Err(e.into()),
            }
        }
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
    fn poll_wrench(&mut self, ports: &Ports) -> anyhow::Result<()> {
        let w = match ports.wrench.take_latest() {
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
        ports.wrench.drain_events()?;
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
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::Model;
    use sim_plant::PlantParams;

    fn lp(timing: TimingMode) -> Loop {
        let plant = Plant::new(Model::gen3(), PlantParams::gen3()).unwrap();
        Loop::new(Setup { plant, log: None }, timing, false)
    }

    fn answering(readings_seq: u64) -> Currents {
        Currents {
            readings_seq,
            ..Currents::new(7).unwrap()
        }
    }

    #[test]
    fn lockstep_accepts_only_the_latest_readings() {
        let mut l = lp(TimingMode::Lockstep);
        l.latest = 5;
        l.answered = 4;
        assert!(l.accepts(&answering(5)));
        for stale in [0, 3, 4, 6] {
            assert!(!l.accepts(&answering(stale)), "readings_seq {stale}");
        }
    }

    #[test]
    fn realtime_applies_a_late_command_once() {
        let mut l = lp(TimingMode::Realtime);
        // Readings 4 were answered; 5 came from a timeout step; 6 is the latest.
        l.latest = 6;
        l.answered = 4;
        assert!(l.accepts(&answering(6)));
        assert!(l.accepts(&answering(5)), "late by one timeout step");
        for stale in [0, 4, 7] {
            assert!(!l.accepts(&answering(stale)), "readings_seq {stale}");
        }
        // Once 5 was applied (giving readings 7), neither 4 nor 5 again.
        l.answered = 5;
        l.latest = 7;
        assert!(!l.accepts(&answering(5)));
        assert!(l.accepts(&answering(6)) && l.accepts(&answering(7)));
    }
}
