//! Per-cycle bookkeeping the run loop keeps for every node.

/// What [`crate::run()`] counted: steps, waits and the compute time of the
/// steps (the time inside [`crate::Node::step`], ns). Plain integers: kept
/// without allocation on the per-cycle path.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CycleStats {
    /// Calls of [`crate::Node::step`].
    pub steps: u64,
    /// Steps that asked for [`crate::Next::Again`] (work done).
    pub busy_steps: u64,
    /// Sleeps on an input or a deadline.
    pub waits: u64,
    /// Polls (spin-then-block's spin and --busy-poll passes).
    pub polls: u64,
    /// Sum of the step times, ns.
    pub step_ns_sum: u64,
    /// Longest step, ns.
    pub step_ns_max: u64,
}

impl CycleStats {
    /// Mean step time, µs (0 before the first step).
    pub fn step_mean_us(&self) -> f64 {
        if self.steps == 0 {
            0.0
        } else {
            self.step_ns_sum as f64 / self.steps as f64 / 1e3
        }
    }

    pub(crate) fn record_step(&mut self, ns: u64) {
        self.steps += 1;
        self.step_ns_sum = self.step_ns_sum.saturating_add(ns);
        self.step_ns_max = self.step_ns_max.max(ns);
    }
}
