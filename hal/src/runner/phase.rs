//! The HAL loop's period as [`Node::step`] runs it: one method per phase
//! (see [`Phase`]), each saying what comes next.

use core::time::Duration;

use super::{HalLoop, LoopEnd, LoopFault, LoopStats};
use crate::backend::Hal;
use node::{Input, Next, Node, TimingMode, Woke, is_interrupt};
use wire::ipc::RecvError;
use wire::monotonic_ns;

/// What a device poll found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Poll {
    New,
    Repeat,
    Nothing,
}

/// Where the loop is in its period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Phase {
    /// A period begins: look for a release and the cycle count, then for
    /// the device's measurement.
    Top,
    /// Waiting for a new device measurement; real time: until `window_end`.
    Device { window_end: Option<u64> },
    /// Lockstep spin-then-block for the device's measurement: polling it
    /// until `until`, since `since` (ns, the readings' ready stamp).
    DeviceSpin { until: u64, since: u64 },
    /// The spin of spin-then-block: polling for the answer until `until`.
    Spin { until: u64, deadline: Option<u64> },
    /// Sleeping on the command event until `deadline` (None: for ever).
    Answer { deadline: Option<u64>, waited: bool },
    /// Real time: waiting for the next tick.
    Pause,
}

/// What a phase asks for: go on to the phase it set, hand `node::run` a
/// [`Next`], or sleep on the command event (the one wait that borrows the
/// loop, made in [`Node::step`] so that the phases borrow nothing).
pub(super) enum Then {
    Continue,
    Next(Next<'static, LoopEnd>),
    WaitCommand(Option<u64>),
}

impl<H: Hal> HalLoop<'_, H> {
    /// Looks for a release and the cycle count, then waits for the device's
    /// next measurement. Lockstep: the plant steps only on our current
    /// command, so it answers the last one. Real time: normally already
    /// there (the plant stepped right after our last current command).
    fn top(&mut self) -> Then {
        if self.release_requested() {
            return Then::Next(Next::Stop(LoopEnd::Released));
        }
        if self.cycles_done() {
            return Then::Next(Next::Stop(LoopEnd::CyclesDone));
        }
        let window_end = (self.settings.timing == TimingMode::Realtime)
            .then(|| self.tick_ns + self.settings.command_window_ns);
        if window_end.is_none() && self.spins() && self.stats.cycles > 0 {
            // Lockstep: the plant is stepping on the command just sent; its
            // answer takes a few µs, a wake-up from sleep more than that
            // (module docs).
            let since = monotonic_ns();
            self.phase = Phase::DeviceSpin {
                until: since.saturating_add(self.spin_ns),
                since,
            };
            return Then::Continue;
        }
        self.phase = Phase::Device { window_end };
        self.polled = Poll::Nothing;
        Then::Next(Next::wait(Input::Own, window_end))
    }

    /// Polls the device (no system call: the readings queue is shared
    /// memory, and its event stays undrained, so the plant's notifications
    /// cost it none either) until `until`, yielding between polls, then
    /// waits as without the spin.
    fn device_spin(&mut self, until: u64, since: u64) -> Result<Then, LoopFault> {
        self.polled = self.poll_device(Duration::ZERO, since)?;
        if self.polled == Poll::New {
            self.phase = Phase::Device { window_end: None };
            return Ok(Then::Continue);
        }
        if monotonic_ns() < until {
            return Ok(Then::Next(Next::Poll));
        }
        self.phase = Phase::Device { window_end: None };
        self.polled = Poll::Nothing;
        Ok(Then::Next(Next::wait(Input::Own, None)))
    }

    /// A new measurement is published and its answer awaited; without one
    /// lockstep starts the period again, real time waits to the window's
    /// end and then ends the period unanswered.
    fn device(&mut self, window_end: Option<u64>) -> Result<Then, LoopFault> {
        if self.polled == Poll::New {
            self.publish_sensors(true)?;
            if self.paced {
                // The period begins at the measurement: the answer is due
                // within the window after it.
                self.tick_ns = self.sample.source_taken_ns;
            }
            let deadline = match window_end {
                Some(_) if self.paced => Some(self.tick_ns + self.settings.command_window_ns),
                Some(end) => Some(end),
                None => self
                    .answered
                    .then(|| monotonic_ns() + self.settings.lockstep_timeout_ns),
            };
            self.phase = self.await_answer(deadline);
            return Ok(Then::Continue);
        }
        self.check_device()?;
        Ok(Then::Next(match window_end {
            // Lockstep: a new period, after a look for a stop.
            None => {
                self.phase = Phase::Top;
                Next::Again
            }
            Some(end) if monotonic_ns() >= end => self.finish_period(None)?,
            Some(end) => Next::wait(Input::Own, Some(end)),
        }))
    }

    /// Polls for the answer (and, as every wait slice does, for a release)
    /// until `until`, yielding the CPU between polls (a controller on this
    /// CPU runs in the yield). Leaves the torques event undrained: the
    /// sleep that may follow then returns at once and drains it, and
    /// meanwhile the controller's notifications cost it no system call.
    fn spin(&mut self, until: u64, deadline: Option<u64>) -> Result<Then, LoopFault> {
        if self.release_requested() {
            return Ok(Then::Next(Next::Stop(LoopEnd::Released)));
        }
        if let Some(answer) = self.take_answer()? {
            return Ok(Then::Next(self.finish_period(Some(answer))?));
        }
        if monotonic_ns() < until {
            return Ok(Then::Next(Next::Poll));
        }
        self.phase = Phase::Answer {
            deadline,
            waited: false,
        };
        Ok(Then::Continue)
    }

    /// Sleeps on the command event until the answer or `deadline`; while
    /// waiting for the first answer (no deadline) keeps re-publishing the
    /// sample, so that the device and a late controller stay in the loop.
    fn answer(
        &mut self,
        woke: Woke,
        deadline: Option<u64>,
        waited: bool,
    ) -> Result<Then, LoopFault> {
        if waited && deadline.is_none() && woke != Woke::Input {
            match self.poll_device(Duration::ZERO, monotonic_ns())? {
                Poll::New => self.publish_sensors(true)?,
                Poll::Repeat | Poll::Nothing => self.publish_sensors(false)?,
            }
            self.check_device()?;
        }
        if self.release_requested() {
            return Ok(Then::Next(Next::Stop(LoopEnd::Released)));
        }
        // Drain before taking (ipc ordering rule).
        match self.torques_rx.drain_events() {
            Ok(_) => {}
            Err(e) if is_interrupt(&e) => {}
            Err(e) => return Err(e.into()),
        }
        if let Some(answer) = self.take_answer()? {
            return Ok(Then::Next(self.finish_period(Some(answer))?));
        }
        if deadline.is_some_and(|d| monotonic_ns() >= d) {
            return Ok(Then::Next(self.finish_period(None)?));
        }
        self.phase = Phase::Answer {
            deadline,
            waited: true,
        };
        Ok(Then::WaitCommand(deadline))
    }
}

impl<H: Hal> Node for HalLoop<'_, H> {
    type End = LoopEnd;
    type Fault = LoopFault;
    type Stats = LoopStats;

    /// Real time: the first tick is one period from now.
    fn start(&mut self, now_ns: u64) -> Result<(), LoopFault> {
        if self.settings.timing == TimingMode::Realtime {
            self.tick_ns = now_ns + self.settings.period_ns;
            // A device that keeps the clock is read from the start.
            self.phase = if self.paced { Phase::Top } else { Phase::Pause };
        }
        Ok(())
    }

    fn step(&mut self, woke: Woke) -> Result<Next<'_, LoopEnd>, LoopFault> {
        loop {
            let then = match self.phase {
                Phase::Pause => {
                    self.phase = Phase::Top;
                    Then::Next(Next::wait(Input::Deadline, Some(self.tick_ns)))
                }
                Phase::Top => self.top(),
                Phase::DeviceSpin { until, since } => self.device_spin(until, since)?,
                Phase::Device { window_end } => self.device(window_end)?,
                Phase::Spin { until, deadline } => self.spin(until, deadline)?,
                Phase::Answer { deadline, waited } => self.answer(woke, deadline, waited)?,
            };
            match then {
                Then::Continue => {}
                Then::Next(next) => return Ok(next),
                Then::WaitCommand(deadline) => {
                    return Ok(Next::wait(Input::Event(&self.torques_rx), deadline));
                }
            }
        }
    }

    /// The device read of the current period, for up to `timeout`; `now`
    /// doubles as the readings' ready stamp (the loop starts looking here).
    fn wait_input(&mut self, timeout: Duration) -> Result<bool, LoopFault> {
        self.polled = self.poll_device(timeout, monotonic_ns())?;
        Ok(self.polled == Poll::New)
    }

    fn wait_failed(&mut self, error: RecvError) -> Result<(), LoopFault> {
        Err(error.into())
    }

    fn stats(&self) -> LoopStats {
        HalLoop::stats(self)
    }
}
