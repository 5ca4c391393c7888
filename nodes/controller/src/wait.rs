//! How the controller binary waits for sensors (the waits themselves are
//! [`node::run()`]'s; `run` says which).
//!
//! Real time (spin-then-block, `--spin-us` S > 0): the HAL ticks on an
//! absolute grid, so the next sample's publish time is known to within the
//! HAL's wake-up latency. The loop learns the grid
//! from the samples' stamps ([`TickGrid`]), and the run loop's poll window
//! sleeps on the event until S/2
//! before the next expected sample (a precise timeout; an early sample
//! wakes it) and polls the queue from shared memory, yielding the CPU
//! between polls, until S/2 after it; a sample outside that window is
//! waited for on the event as before, so a wrong estimate costs only the
//! spin. Why: the event wake-up path (a context switch through the
//! event socket and several listener calls, or a wake-up across CPUs at
//! about 30 µs on the reference VM) cost more than the whole control law.
//! After sending a command the loop yields once, so that a HAL spinning for
//! it on the same CPU takes it before the status is written.
//!
//! Lockstep (spin-then-block from the command on): the next sample follows
//! no clock but comes as soon as the HAL and the plant have answered the
//! command just sent, a few µs of work each, so the loop polls for it for
//! up to S right away and sleeps on the event only after that. With the
//! HAL and the plant doing the same, a lockstep period costs three hand-offs
//! through shared memory instead of four wake-ups (issue 18: 13.6 k →
//! 36–44 k periods per second on the reference VM).

use std::time::Duration;

use node::TimingMode;

/// Shortest wait on an event. iceoryx2 0.10 turns a wait below 1 us into a
/// socket timeout of zero, which blocks forever; this keeps every wait well
/// above that.
pub(crate) const MIN_WAIT: Duration = Duration::from_micros(100);

/// The HAL's real-time tick grid as seen in the sensor stamps: the stamps
/// of one HAL instance are `T0 + k·period + latency_k` with latency ≥ 0, so
/// the grid phase is the earliest stamp seen (modulo the period). A stamp
/// earlier than the grid moves it there at once; the grid moves later by
/// the smallest latency of each [`TickGrid::BLOCK`] samples (so a stall
/// that passed for an early sample is forgotten). Integer arithmetic, no
/// allocation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct TickGrid {
    /// (HAL instance, period ns) the phase belongs to.
    source: (u64, u64),
    /// The grid point (CLOCK_MONOTONIC, ns) the last sample belongs to;
    /// None before the first sample or without a period.
    last_tick_ns: Option<u64>,
    /// Smallest latency (ns) of the samples of the current block.
    block_min_ns: u64,
    /// Samples in the current block.
    block_len: u32,
}

impl TickGrid {
    /// Learns from a sample published at `stamp_ns` by HAL `instance`
    /// ticking every `period_ns` (0: no grid).
    pub(crate) fn on_sample(&mut self, stamp_ns: u64, period_ns: u64, instance: u64) {
        if period_ns == 0 {
            *self = Self::default();
            return;
        }
        let last = match self.last_tick_ns {
            Some(t) if self.source == (instance, period_ns) => t,
            // A new HAL (hot swap) or period: a new grid.
            _ => {
                *self = Self {
                    source: (instance, period_ns),
                    last_tick_ns: Some(stamp_ns),
                    ..Self::default()
                };
                return;
            }
        };
        // Offset of this stamp from the grid, in (-period/2, period/2].
        let p = i128::from(period_ns);
        let mut offset = (i128::from(stamp_ns) - i128::from(last)).rem_euclid(p);
        if offset > p / 2 {
            offset -= p;
        }
        // Earlier than the grid: the grid was learnt from late samples and
        // moves to this one; later: this sample's latency.
        if offset <= 0 {
            self.last_tick_ns = Some(stamp_ns);
            self.block_len = 0;
            return;
        }
        let latency = offset as u64;
        self.block_min_ns = if self.block_len == 0 {
            latency
        } else {
            self.block_min_ns.min(latency)
        };
        self.block_len += 1;
        let mut tick = stamp_ns - latency;
        if self.block_len >= Self::BLOCK {
            tick += self.block_min_ns;
            self.block_len = 0;
        }
        self.last_tick_ns = Some(tick);
    }

    /// Samples after which the grid follows their smallest latency.
    const BLOCK: u32 = 256;

    /// The poll window `(from, until)` (ns) around the next expected
    /// sample, `spin_ns` long, or None without a grid.
    pub(crate) fn window(&self, spin_ns: u64) -> Option<(u64, u64)> {
        let next = self.last_tick_ns? + self.source.1;
        Some((next.saturating_sub(spin_ns / 2), next + spin_ns / 2))
    }
}

/// How the loop waits for sensors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct WaitPlan {
    /// Spin on the queue (--busy-poll).
    pub(crate) busy_poll: bool,
    /// Spin-then-block budget per period, ns (0: off; forced 0 with
    /// busy_poll).
    pub(crate) spin_ns: u64,
    /// Real time: poll around the expected sample (see the module docs).
    pub(crate) realtime: bool,
}

impl WaitPlan {
    pub(crate) fn new(busy_poll: bool, spin_us: u64, timing: TimingMode) -> Self {
        Self {
            busy_poll,
            spin_ns: if busy_poll { 0 } else { spin_us * 1_000 },
            realtime: timing == TimingMode::Realtime,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 1_000_000;

    #[test]
    fn tick_grid_learns_the_earliest_phase_and_predicts_the_next_tick() {
        let mut g = TickGrid::default();
        assert_eq!(g.window(50_000), None, "no grid before a sample");
        // HAL grid at 10 ms + k ms; latencies 30, 12, 40 µs, one period
        // skipped (an overrun) between the second and the third.
        g.on_sample(10 * P + 30_000, P, 7);
        assert_eq!(g.window(50_000), Some((11 * P + 5_000, 11 * P + 55_000)));
        g.on_sample(11 * P + 12_000, P, 7);
        // Earlier than the learnt grid: the grid moves to it.
        assert_eq!(g.window(50_000), Some((12 * P - 13_000, 12 * P + 37_000)));
        g.on_sample(13 * P + 40_000, P, 7);
        // Later: latency, the grid stays (modulo the period).
        assert_eq!(g.window(50_000), Some((14 * P - 13_000, 14 * P + 37_000)));
        // A new HAL instance: a new grid from its first sample.
        g.on_sample(14 * P + 500_000, P, 8);
        assert_eq!(g.window(0), Some((15 * P + 500_000, 15 * P + 500_000)));
        // No period (not ticking): no grid.
        g.on_sample(16 * P, 0, 8);
        assert_eq!(g.window(50_000), None);
    }

    #[test]
    fn tick_grid_recovers_from_a_stall_taken_for_an_early_sample() {
        let mut g = TickGrid::default();
        g.on_sample(P + 10_000, P, 1);
        // A 960 µs stall looks like a sample 30 µs before the next tick.
        g.on_sample(2 * P + 970_000, P, 1);
        assert_eq!(g.window(0), Some((3 * P + 970_000, 3 * P + 970_000)));
        // The next samples show 30..40 µs of latency on that wrong grid;
        // after one block the grid follows their smallest latency.
        for k in 0..TickGrid::BLOCK as u64 {
            g.on_sample((4 + k) * P + 10_000 + (k % 10) * 1_000, P, 1);
        }
        let last = 3 + TickGrid::BLOCK as u64;
        assert_eq!(
            g.window(0),
            Some(((last + 1) * P + 10_000, (last + 1) * P + 10_000))
        );
    }

    #[test]
    fn tick_grid_offsets_wrap_to_the_nearest_tick() {
        let mut g = TickGrid::default();
        g.on_sample(5 * P + 20_000, P, 1);
        // 0.9 periods later than the grid is 0.1 periods before the next
        // tick: the grid moves earlier, it does not count 900 µs latency.
        g.on_sample(6 * P + 920_000 - P, P, 1);
        let (from, until) = g.window(10_000).unwrap();
        assert_eq!((from, until), (6 * P + 915_000, 6 * P + 925_000));
    }

    #[test]
    fn wait_plan_spins_only_without_busy_poll_and_polls_only_in_real_time() {
        let p = WaitPlan::new(false, 50, TimingMode::Realtime);
        assert_eq!((p.spin_ns, p.realtime), (50_000, true));
        assert_eq!(WaitPlan::new(true, 50, TimingMode::Realtime).spin_ns, 0);
        assert!(!WaitPlan::new(false, 50, TimingMode::Lockstep).realtime);
        use clap::Parser as _;
        let cli = crate::process::Cli::parse_from(["controller"]);
        assert_eq!(cli.common.spin_us, node::DEFAULT_SPIN_US);
        assert!(crate::process::Cli::try_parse_from(["controller", "--spin-us", "1001"]).is_err());
    }
}
