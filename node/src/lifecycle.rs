//! The lifecycle every Pliant process's work follows: built from validated
//! configuration (the implementor's constructor), started once, stepped
//! until it stops, stopped, and asked for its counters at the end.
//!
//! A [`Node`] never blocks: [`Node::step`] does the work that is there (one
//! cycle, or part of one) and says what comes next ([`Next`]): step again
//! at once, poll (the spin of spin-then-block), wait for an input and/or a
//! deadline, or stop. [`crate::run()`] owns every wait, the stop signals and
//! the per-cycle bookkeeping, so the three processes share one loop.

use core::time::Duration;

use wire::WireSample;
use wire::ipc::{Receiver, RecvError};

/// Something a node can sleep on: an iceoryx2 event (every [`Receiver`]).
pub trait Event {
    /// Drains pending notifications and, when there were none, sleeps until
    /// one arrives or `timeout` passes (zero: only drains). True when
    /// notifications came; false on a timeout and on a signal.
    fn wait_event(&self, timeout: Duration) -> Result<bool, RecvError>;
}

impl<T: WireSample> Event for Receiver<T> {
    fn wait_event(&self, timeout: Duration) -> Result<bool, RecvError> {
        Receiver::wait_event(self, timeout).map(|w| !w.is_empty())
    }
}

/// What a node waits for when it has nothing to do.
pub enum Input<'a> {
    /// Nothing but the deadline (a tick on the absolute grid).
    Deadline,
    /// An iceoryx2 event (samples on a receiver).
    Event(&'a dyn Event),
    /// An input only the node can wait on (a device socket behind a backend):
    /// [`Node::wait_input`].
    Own,
}

/// What [`Node::step`] asks for next.
pub enum Next<'a, E> {
    /// Work remains, or a cycle just ended: step again at once (after a
    /// look for a stop request).
    Again,
    /// Spin-then-block's spin: offer the CPU (`sched_yield`) and step again,
    /// without a stop check (the node bounds the spin, at most a period).
    Poll,
    /// Nothing to do before `on` wakes the node or `until_ns` (absolute
    /// CLOCK_MONOTONIC, ns; None: no deadline) passes. A wait is never
    /// longer than [`crate::RunOptions::slice`], so a stop request is seen
    /// within it. With `poll` = (from, until) the wait is spin-then-block:
    /// until `from` it sleeps on `on` (woken early by an input), within
    /// `from..until` it polls (as [`Next::Poll`]), and after `until` it
    /// sleeps again.
    Wait {
        /// What wakes the node.
        on: Input<'a>,
        /// Deadline, CLOCK_MONOTONIC ns.
        until_ns: Option<u64>,
        /// Poll window, CLOCK_MONOTONIC ns (from, until).
        poll: Option<(u64, u64)>,
    },
    /// The node is done (no fault).
    Stop(E),
}

impl<E> Next<'_, E> {
    /// Sleep on `on` until `until_ns` (no poll window).
    pub fn wait(on: Input<'_>, until_ns: Option<u64>) -> Next<'_, E> {
        Next::Wait {
            on,
            until_ns,
            poll: None,
        }
    }
}

/// Why the node is stepped this time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Woke {
    /// After [`Next::Again`] (or the first step after [`Node::start`]).
    Again,
    /// After a poll ([`Next::Poll`] or a poll window).
    Poll,
    /// The input announced something (samples may be queued).
    Input,
    /// The wait ended without input: the deadline or a wait slice passed,
    /// or a signal interrupted it.
    Timeout,
}

/// A process's work; see the module docs. The per-cycle path (`step`,
/// `wait_input`) must not allocate, lock, log or block beyond the timeout
/// it is given.
pub trait Node {
    /// Why the node stopped without a fault (other than a stop signal).
    type End;
    /// A runtime fault (exit code 3 in every binary).
    type Fault;
    /// The node's counters, printed by the binary at stop.
    type Stats;

    /// Called once before the first step: publish the first sample, arm
    /// the first deadline. `now_ns`: CLOCK_MONOTONIC.
    fn start(&mut self, now_ns: u64) -> Result<(), Self::Fault>;

    /// Do what there is to do without blocking; say what comes next.
    fn step(&mut self, woke: Woke) -> Result<Next<'_, Self::End>, Self::Fault>;

    /// Wait up to `timeout` for the node's own input ([`Input::Own`]).
    /// True when input came. The default sleeps (a node without its own
    /// input never asks for this).
    fn wait_input(&mut self, timeout: Duration) -> Result<bool, Self::Fault> {
        std::thread::sleep(timeout);
        Ok(false)
    }

    /// A wait on an [`Input::Event`] failed (not on a signal, which counts
    /// as a timeout): a fault by default.
    fn wait_failed(&mut self, error: RecvError) -> Result<(), Self::Fault>;

    /// Called once when the loop ends, whatever the reason (a stop signal,
    /// [`Next::Stop`], a fault).
    fn stop(&mut self) {}

    /// Counters so far.
    fn stats(&self) -> Self::Stats;
}
