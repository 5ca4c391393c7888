//! The `hal` binary's work, generic over the [`Hal`] backend: it owns the
//! clock (lockstep or real-time ticks), forwards each new device
//! measurement as a [`Sensors`] sample, applies the command that answers it
//! and guards the arm with the watchdog. [`HalLoop`] is a [`node::Node`]: the
//! waiting (on the device, on the command event, on the tick) is
//! [`node::run()`]'s, the HAL says per step what it waits for.
//!
//! Sequence rule (makes lockstep exact): only a *new* device measurement
//! (a new [`Hal::device_seq`]) becomes a new sensor sample; only a
//! [`Torques`] sample whose `sensor_seq` and `hal_instance_id` are this HAL's
//! latest is applied (others are stale: ignored, not rejected); every
//! period ends with exactly one current command to the device.
//!
//! Hot swap: with [`HalLoop::with_control`] the loop looks (without
//! blocking) once per period, and on every wait slice, for a
//! [`HalControl::RELEASE`] naming its instance; it then returns
//! [`LoopEnd::Released`] without commanding anything more, and the binary
//! drops its ports so that the successor can take the one-publisher currents
//! service.
//!
//! Spin-then-block: once the controller has answered, the loop, having
//! published a sensor sample, polls the command queue for up to
//! [`HalLoop::with_spin_ns`] (default `--spin-us`
//! [`DEFAULT_SPIN_US`]), yielding the CPU
//! between polls, and only then sleeps on the iceoryx2 event. Why: waking
//! a sleeping process costs more than the whole answer on a shared CPU (a
//! context switch through the event socket, several listener calls), and a
//! wake-up across CPUs costs about 30 µs on the reference VM. The spin is
//! bounded per period and yields, so a controller on the same CPU at the
//! same SCHED_FIFO priority runs at once; the command queue is read from
//! shared memory without a system call. Lockstep results do not depend on
//! it (only how the HAL waits changes, not what it applies).
//!
//! In lockstep the HAL also spins for the plant's readings after each
//! current command (the plant answers in a few µs): with the controller
//! and the plant spinning for their inputs too, no process sleeps in a
//! period that goes as fast as the work allows. The spins yield the CPU, so
//! three spinning processes on two CPUs still leave the one at work a CPU.
//!
//! Timeouts: every wait on the command event ends on time
//! ([`Receiver::wait_event`]): iceoryx2 0.10's own timed wait is a socket
//! receive timeout, which Linux rounds up to whole scheduler ticks (a
//! 100 µs timeout took 5.5–12 ms on the reference VM), so a late answer
//! made the HAL oversleep its command window by several periods.
//!
//! Why the HAL waits as it does: the device's input is behind the backend
//! (a readings receiver for sim, a UDP socket for kortex), so the device
//! wait is the node's own input ([`node::Node::wait_input`], a timed
//! [`Hal::read_sensors`]); the command wait is the torques event, with a
//! deadline in real time and in lockstep once the controller has
//! answered; real time ticks on an absolute grid ([`node::Input::Deadline`]).
//!
//! Checks: every answer goes through [`Checked`] (instance id, control
//! mode, joint count, finiteness, torque and current limits, once for every
//! backend); a backend only ever sees a [`ValidCommand`].
//!
//! Allocation: none per cycle beyond iceoryx2's own; error paths format.

mod checked;
mod phase;
mod types;

pub use checked::{Checked, ValidCommand};
pub use types::{LoopEnd, LoopEvent, LoopFault, LoopSettings, LoopStats, PeriodObserver};

use core::time::Duration;

use crate::backend::{CommandError, DeviceError, Hal};
use node::{DEFAULT_SPIN_US, Exit, Next, RunOptions, TimingMode, Watchdog, is_interrupt};
use phase::{Phase, Poll};
use wire::ipc::{IpcNode, Receiver, RecvError, Sender};
use wire::{HalControl, Sensors, Torques, monotonic_ns};

/// The loop state; see the module docs.
pub struct HalLoop<'a, H: Hal> {
    node: &'a IpcNode,
    /// The backend behind the loop's checks and counters.
    hal: Checked<H>,
    sensors_tx: Sender<Sensors>,
    torques_rx: Receiver<Torques>,
    control_rx: Option<Receiver<HalControl>>,
    settings: LoopSettings,
    /// The sensor sample of the current period (re-published unchanged but
    /// for `stamp_ns` while waiting for the first answer in lockstep).
    sample: Sensors,
    scratch: Sensors,
    seq: u64,
    forwarded_device_seq: Option<u64>,
    /// The controller answered at least once (valid or not).
    answered: bool,
    /// A valid command was applied at least once.
    commanded: bool,
    /// Consecutive periods without a valid command.
    missing: u32,
    in_safe_state: bool,
    /// Since when a device measurement is due (disarmed before the first
    /// measurement: the device is not expected yet).
    device_watchdog: Watchdog,
    /// A current command went to the device since its latest new
    /// measurement: from then on only a new measurement shows it alive (a
    /// restarted plant re-publishes its start state, unchanged, until it
    /// hears a command; when that command was lost, the repeats must not
    /// keep the loop waiting for ever).
    device_commanded: bool,
    /// Spin-then-block budget per period, ns (0: sleep on the event at once).
    spin_ns: u64,
    stats: LoopStats,
    phase: Phase,
    /// Real time: the current tick, CLOCK_MONOTONIC ns (paced by the
    /// device: when its next measurement is due).
    tick_ns: u64,
    /// Real time with a device that keeps the clock
    /// ([`Hal::paced_by_device`]): each period begins at a measurement.
    paced: bool,
    /// The last device poll (of [`node::Node::wait_input`]).
    polled: Poll,
    /// Told about every period (the black box).
    observer: Option<&'a mut dyn PeriodObserver>,
    /// The last answer was refused (a run of refusals is one event).
    rejecting: bool,
}

impl<'a, H: Hal> HalLoop<'a, H> {
    /// A loop around `hal`, publishing on `sensors_tx` and reading commands
    /// from `torques_rx`; `node` reports stop requests.
    pub fn new(
        node: &'a IpcNode,
        hal: H,
        sensors_tx: Sender<Sensors>,
        torques_rx: Receiver<Torques>,
        settings: LoopSettings,
    ) -> Self {
        let id = hal.identity();
        let paced = settings.timing == TimingMode::Realtime && hal.paced_by_device();
        let sample =
            Sensors::new(hal.n_joints(), id.backend).expect("a Hal holds 1..=MAX_JOINTS joints");
        Self {
            node,
            hal: Checked::new(hal),
            sensors_tx,
            torques_rx,
            control_rx: None,
            settings,
            sample,
            scratch: sample,
            seq: 0,
            forwarded_device_seq: None,
            answered: false,
            commanded: false,
            missing: 0,
            in_safe_state: false,
            device_watchdog: Watchdog::new(settings.device_timeout_ns),
            device_commanded: false,
            spin_ns: DEFAULT_SPIN_US * 1_000,
            stats: LoopStats::default(),
            phase: Phase::Top,
            tick_ns: 0,
            paced,
            polled: Poll::Nothing,
            observer: None,
            rejecting: false,
        }
    }

    /// Tell `observer` about every period and every fault survived.
    pub fn with_observer(mut self, observer: &'a mut dyn PeriodObserver) -> Self {
        self.observer = Some(observer);
        self
    }

    /// Poll for the answering command for up to `spin_ns` per period before
    /// sleeping on the event (see the module docs; `--spin-us`); 0 turns
    /// the spin off. Default [`DEFAULT_SPIN_US`] µs. Without effect with
    /// `busy_poll`, which spins anyway.
    pub fn with_spin_ns(mut self, spin_ns: u64) -> Self {
        self.spin_ns = spin_ns;
        self
    }

    /// Also obey release requests from `control_rx` (see the module docs).
    pub fn with_control(mut self, control_rx: Receiver<HalControl>) -> Self {
        self.control_rx = Some(control_rx);
        self
    }

    /// True when a release request for this instance is queued. Looks
    /// without blocking; requests for other instances and malformed samples
    /// are dropped.
    fn release_requested(&self) -> bool {
        let Some(rx) = &self.control_rx else {
            return false;
        };
        let me = self.hal.identity().instance_id;
        let mut release = false;
        let mut seen = false;
        loop {
            match rx.take_next() {
                Ok(Some(c)) => {
                    seen = true;
                    release |= c.request == HalControl::RELEASE && c.instance_id == me;
                }
                Ok(None) => break,
                Err(RecvError::Malformed { .. }) => seen = true,
                Err(_) => break,
            }
        }
        if seen {
            // Nobody sleeps on this event: drain it only when a request
            // came, so that the empty look, once per period and per wait
            // slice, costs no system call. An undrained listener does not
            // fill up: iceoryx2 signals it again only once it was drained.
            let _ = rx.drain_events();
        }
        release
    }

    /// The backend (for its own counters at stop).
    pub fn hal(&self) -> &H {
        self.hal.backend()
    }

    /// Counters so far (the HAL's included).
    pub fn stats(&self) -> LoopStats {
        LoopStats {
            hal: self.hal.stats(),
            ..self.stats
        }
    }

    /// Runs in [`node::run()`] until a signal, `cycles` periods, a release,
    /// or a fault.
    pub fn run(&mut self) -> Result<LoopEnd, LoopFault> {
        let stop = self.node;
        let options = RunOptions::new(self.settings.busy_poll);
        match node::run(self, stop, &options).outcome? {
            Exit::Signal => Ok(LoopEnd::Signal),
            Exit::Node(end) => Ok(end),
        }
    }

    fn cycles_done(&self) -> bool {
        self.settings.cycles.is_some_and(|n| self.stats.cycles >= n)
    }

    /// Reads the device for up to `timeout`; a new measurement becomes the
    /// period's sample, stamped with `ready_ns` (CLOCK_MONOTONIC when the
    /// loop started looking for it, read by the caller) and the time the
    /// read returned ([`Sensors::source_ready_ns`], `source_taken_ns`).
    /// Keeps the device-lost clock: a new measurement restarts it, a repeat
    /// only while no command has been sent since the last new one (see
    /// `device_commanded`).
    fn poll_device(&mut self, timeout: Duration, ready_ns: u64) -> Result<Poll, LoopFault> {
        match self.hal.read_sensors(timeout, &mut self.scratch) {
            Ok(true) => {}
            Ok(false) => return Ok(Poll::Nothing),
            Err(DeviceError::Receive(e)) if is_interrupt(&e) => return Ok(Poll::Nothing),
            Err(e) => return Err(e.into()),
        }
        // One clock read: the device-lost clock and the take stamp.
        let taken_ns = monotonic_ns();
        let seq = self.hal.device_seq();
        if seq == self.forwarded_device_seq {
            if !self.device_commanded {
                self.device_watchdog.feed(taken_ns);
            }
            return Ok(Poll::Repeat);
        }
        self.device_watchdog.feed(taken_ns);
        self.device_commanded = false;
        self.forwarded_device_seq = seq;
        self.sample = self.scratch;
        self.sample.source_ready_ns = ready_ns;
        self.sample.source_taken_ns = taken_ns;
        Ok(Poll::New)
    }

    fn check_device(&self) -> Result<(), LoopFault> {
        if let Some(silent) = self.device_watchdog.expired(monotonic_ns()) {
            return Err(LoopFault::DeviceLost {
                silent_ms: silent / 1_000_000,
                timeout_ms: self.settings.device_timeout_ns / 1_000_000,
                readings: self.hal.stats().readings,
            });
        }
        Ok(())
    }

    /// Publishes the period's sample: a new sequence number for a new
    /// measurement, the same one for a repeat.
    fn publish_sensors(&mut self, new: bool) -> Result<(), LoopFault> {
        if new {
            self.seq += 1;
        }
        self.sample.seq = self.seq;
        self.sample.period_ns = self.settings.period_ns;
        self.sample.stamp_ns = monotonic_ns();
        self.sensors_tx.send(&self.sample)?;
        self.stats.sensors_published += 1;
        Ok(())
    }

    /// Looks at every queued command (a stale one may sit before the
    /// answer) and returns the answer to the current sample with its
    /// arrival time, if it is there. Shared memory only: no system call.
    fn take_answer(&mut self) -> Result<Option<(Torques, u64)>, LoopFault> {
        let me = self.hal.identity().instance_id;
        loop {
            match self.torques_rx.take_next() {
                Ok(Some(t)) if t.hal_instance_id == me && t.sensor_seq == self.seq => {
                    return Ok(Some((t, monotonic_ns())));
                }
                Ok(Some(_)) => self.stats.stale += 1,
                Ok(None) => return Ok(None),
                Err(RecvError::Malformed { .. }) => {
                    self.stats.malformed += 1;
                    self.stats.rejections += 1;
                }
                Err(e) => return Err(e.into()),
            }
        }
    }

    /// Ends the period with exactly one current command: the answer if valid,
    /// else the previous current, or the safe state before the first valid
    /// command and once the watchdog has expired.
    fn end_period(&mut self, answer: Option<(Torques, u64)>) -> Result<(), LoopFault> {
        if let Some(o) = &mut self.observer {
            o.period(&self.sample, answer.as_ref().map(|(t, _)| t));
        }
        self.stats.cycles += 1;
        if self.device_watchdog.armed() && !self.device_commanded {
            // The device answers the first command after its latest
            // measurement: its silence counts from now, and not again from
            // the next commands (in real time one goes every period, so a
            // dead device would never time out).
            self.device_watchdog.feed_no_earlier(monotonic_ns());
            self.device_commanded = true;
        }
        match answer {
            Some((command, arrival_ns)) => {
                self.answered = true;
                match self.hal.write_command(&command, arrival_ns) {
                    Ok(()) => {
                        self.commanded = true;
                        self.missing = 0;
                        self.in_safe_state = false;
                        self.rejecting = false;
                        return Ok(());
                    }
                    Err(CommandError::Rejected(_)) => {
                        self.stats.rejections += 1;
                        if !self.rejecting {
                            self.rejecting = true;
                            self.notify(LoopEvent::CommandRejected);
                        }
                    }
                    Err(CommandError::Device(e)) => return Err(e.into()),
                }
            }
            None if self.commanded => self.stats.misses += 1,
            None => {}
        }
        self.missing = self.missing.saturating_add(1);
        if !self.commanded || self.missing >= self.settings.watchdog_periods {
            if !self.in_safe_state {
                self.in_safe_state = true;
                self.stats.safe_state_entries += 1;
                if self.commanded {
                    self.notify(LoopEvent::Watchdog);
                }
            }
            self.hal.safe_state()?;
        } else {
            self.hal.hold()?;
        }
        Ok(())
    }

    fn notify(&mut self, event: LoopEvent) {
        if let Some(o) = &mut self.observer {
            o.event(event, &self.sample);
        }
    }

    /// The current sensor sample (the last published).
    pub fn sample(&self) -> &Sensors {
        &self.sample
    }

    /// A new sample went out: wait for its answer. Before the controller's
    /// first answer in lockstep the plant must not move, so the wait has no
    /// deadline; once it has answered, the spin comes first (see the
    /// module docs).
    fn await_answer(&mut self, deadline: Option<u64>) -> Phase {
        if self.spins() && self.answered {
            let until = monotonic_ns().saturating_add(self.spin_ns);
            let until = deadline.map_or(until, |d| d.min(until));
            Phase::Spin { until, deadline }
        } else {
            Phase::Answer {
                deadline,
                waited: false,
            }
        }
    }

    /// Spin-then-block is on (a budget, and no --busy-poll, which spins
    /// anyway).
    fn spins(&self) -> bool {
        self.spin_ns > 0 && !self.settings.busy_poll
    }

    /// The period ended with `answer`: lockstep begins the next at once
    /// (after a look for a stop), real time waits for the next tick.
    fn finish_period(
        &mut self,
        answer: Option<(Torques, u64)>,
    ) -> Result<Next<'static, LoopEnd>, LoopFault> {
        self.end_period(answer)?;
        if self.settings.timing == TimingMode::Lockstep {
            self.phase = Phase::Top;
            return Ok(Next::Again);
        }
        let period = self.settings.period_ns;
        self.tick_ns += period;
        let now = monotonic_ns();
        if self.paced {
            // The next measurement is due a period after this one; look
            // for it at once (it comes on the device's clock, not ours).
            if now >= self.tick_ns + period {
                self.stats.overruns += 1;
            }
            self.phase = Phase::Top;
            return Ok(Next::Again);
        }
        if now >= self.tick_ns {
            // Overran: skip to the next tick still ahead (absolute grid).
            let behind = (now - self.tick_ns) / period + 1;
            self.stats.overruns += behind;
            self.tick_ns += behind * period;
        }
        self.phase = Phase::Top;
        Ok(Next::wait(node::Input::Deadline, Some(self.tick_ns)))
    }
}
