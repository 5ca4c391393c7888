//! The one run loop: steps a [`Node`] and owns everything between the
//! steps: the stop signals, the waits (on an iceoryx2 event, on the node's
//! own input, on an absolute deadline), spin-then-block, --busy-poll, and
//! the per-cycle bookkeeping ([`CycleStats`]).
//!
//! Stop requests (SIGINT/SIGTERM) are looked for before every step, except
//! after a poll of spin-then-block (bounded by the node, at most a period)
//! and after a wait that an input ended (work came: the node answers it and
//! asks for [`Next::Again`], and the look follows then). So a loop that
//! answers one input per cycle pays one look per cycle, as the three loops
//! did before they shared this one, and a signal is seen within one wait
//! slice even when nothing arrives.
//!
//! Per pass: no allocation, no lock, no formatting; two clock reads for the
//! step time.

use core::time::Duration;

use wire::ipc::IpcNode;
use wire::monotonic_ns;

use crate::lifecycle::{Input, Next, Node, Woke};
use crate::stats::CycleStats;
use crate::{is_interrupt, sleep_until};

/// Where stop requests come from.
pub trait StopSignal {
    /// True once a stop was asked for (acted on at the first `true`).
    fn stop_requested(&self) -> bool;
}

impl StopSignal for IpcNode {
    fn stop_requested(&self) -> bool {
        crate::stop_requested(self)
    }
}

/// Longest single wait by default, so that a stop request is seen within it
/// even if the signal does not interrupt the wait.
pub const DEFAULT_SLICE: Duration = Duration::from_millis(10);

/// Waits left before a poll window shorter than this are not slept: the
/// loop polls at once rather than arm a timer for less than a wake-up costs.
pub const MIN_SLEEP_NS: u64 = 20_000;

/// How the loop waits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunOptions {
    /// Spin instead of sleeping (`--busy-poll`): waits on inputs become
    /// polls, deadline waits become spins until the deadline.
    pub busy_poll: bool,
    /// Longest single sleep on an input.
    pub slice: Duration,
}

impl RunOptions {
    /// Options for `--busy-poll` on or off, with [`DEFAULT_SLICE`].
    pub fn new(busy_poll: bool) -> Self {
        Self {
            busy_poll,
            slice: DEFAULT_SLICE,
        }
    }
}

/// Why the loop ended without a fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit<E> {
    /// SIGINT or SIGTERM.
    Signal,
    /// The node asked to stop ([`Next::Stop`]).
    Node(E),
}

/// How a run ended, and what the loop counted.
#[derive(Debug)]
pub struct RunSummary<E, F> {
    /// The clean end, or the node's fault.
    pub outcome: Result<Exit<E>, F>,
    /// Steps, waits, step times.
    pub cycles: CycleStats,
}

/// Start `node`, step it until a stop request from `stop`, its own
/// [`Next::Stop`] or a fault, then [`Node::stop`] it. See the module docs.
pub fn run<N: Node>(
    node: &mut N,
    stop: &impl StopSignal,
    options: &RunOptions,
) -> RunSummary<N::End, N::Fault> {
    let mut cycles = CycleStats::default();
    let outcome = run_steps(node, stop, options, &mut cycles);
    node.stop();
    RunSummary { outcome, cycles }
}

// Long because it is the one run loop of every process: waiting, stop
// signals, watchdogs and per-cycle stats interleave in each cycle, and
// their order is the contract, read top to bottom.
fn run_steps<N: Node>(
    node: &mut N,
    stop: &impl StopSignal,
    options: &RunOptions,
    cycles: &mut CycleStats,
) -> Result<Exit<N::End>, N::Fault> {
    node.start(monotonic_ns())?;
    let mut woke = Woke::Again;
    let mut look = true;
    loop {
        if look && stop.stop_requested() {
            return Ok(Exit::Signal);
        }
        let t0 = monotonic_ns();
        let next = node.step(woke)?;
        let now = monotonic_ns();
        cycles.record_step(now - t0);
        (woke, look) = match next {
            Next::Again => {
                cycles.busy_steps += 1;
                (Woke::Again, true)
            }
            Next::Poll => {
                cycles.polls += 1;
                std::thread::yield_now();
                (Woke::Poll, false)
            }
            Next::Stop(end) => return Ok(Exit::Node(end)),
            Next::Wait { on, until_ns, poll } => {
                // Spin-then-block: sleep to the window, poll within it.
                if let Some((from, _)) = poll.filter(|(_, u)| now < *u && !options.busy_poll) {
                    if from >= now + MIN_SLEEP_NS {
                        cycles.waits += 1;
                        let r = match on {
                            Input::Event(e) => {
                                e.wait_event(Duration::from_nanos(from - now)).map_err(Some)
                            }
                            Input::Own => Err(None),
                            Input::Deadline => {
                                sleep_until(from);
                                Ok(false)
                            }
                        };
                        let woke = match r {
                            Ok(true) => Woke::Input,
                            Ok(false) => Woke::Timeout,
                            Err(None) => {
                                input_woke(node.wait_input(Duration::from_nanos(from - now))?)
                            }
                            Err(Some(e)) if is_interrupt(&e) => Woke::Timeout,
                            Err(Some(e)) => {
                                node.wait_failed(e)?;
                                Woke::Timeout
                            }
                        };
                        // The window's sleep is part of the spin: no look.
                        (woke, false)
                    } else {
                        cycles.polls += 1;
                        std::thread::yield_now();
                        (Woke::Poll, false)
                    }
                } else if options.busy_poll {
                    cycles.polls += 1;
                    match on {
                        Input::Deadline => {
                            let until = until_ns.unwrap_or(now);
                            while monotonic_ns() < until {
                                core::hint::spin_loop();
                            }
                            (Woke::Timeout, true)
                        }
                        Input::Event(_) => {
                            core::hint::spin_loop();
                            (Woke::Poll, true)
                        }
                        Input::Own => (input_woke(node.wait_input(Duration::ZERO)?), true),
                    }
                } else {
                    cycles.waits += 1;
                    let left = until_ns.map_or(u64::MAX, |u| u.saturating_sub(now));
                    let timeout = Duration::from_nanos(left).min(options.slice);
                    match on {
                        Input::Deadline => {
                            // Absolute: immune to the drift of relative
                            // sleeps; a signal ends it early.
                            sleep_until(until_ns.unwrap_or(now));
                            (Woke::Timeout, true)
                        }
                        Input::Event(e) => match e.wait_event(timeout) {
                            Ok(true) => (Woke::Input, false),
                            Ok(false) => (Woke::Timeout, true),
                            Err(e) if is_interrupt(&e) => (Woke::Timeout, true),
                            Err(e) => {
                                node.wait_failed(e)?;
                                (Woke::Timeout, true)
                            }
                        },
                        Input::Own => match node.wait_input(timeout)? {
                            true => (Woke::Input, false),
                            false => (Woke::Timeout, true),
                        },
                    }
                }
            }
        };
    }
}

fn input_woke(came: bool) -> Woke {
    if came { Woke::Input } else { Woke::Timeout }
}
