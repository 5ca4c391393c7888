//! Live law handover ([`ControlNode::offer_law`]): a law built off the loop
//! is taken at a period boundary, started from the measurement and the
//! running law, given the goal, and its command blended in within the
//! normal period-to-period step; the old law comes back in a
//! [`LawOutcome`] with the [`HandoverReport`].

use controller::{Law, Reading, StepError};
use model::math::Real;
use wire::{ControllerState, Sensors};

use crate::ControlNode;
use crate::setpoint::{SetpointRejected, goal_from_wire};

/// Periods before a live change whose largest τ_c step is the "normal"
/// period-to-period step the handover is held to (0.5 s at 1 kHz).
pub const STEP_WINDOW: usize = 500;

/// Most periods a handover is blended within the normal step (2 s at
/// 1 kHz); a gap that needs longer is finished in [`MIN_BLEND_PERIODS`]
/// more, and the report shows the larger step.
pub const MAX_BLEND_PERIODS: u32 = 2000;

/// Periods of the fixed-pace finish past [`MAX_BLEND_PERIODS`] (or when
/// there is no command history to measure a step against).
pub const MIN_BLEND_PERIODS: u32 = 10;

/// Why a law offered with [`ControlNode::offer_law`] was not taken; the
/// running law and the goal stay.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HandoverRefusal {
    /// The new law could not start from the measurement.
    #[error("the new law cannot start from the measurement: {0}")]
    Start(StepError),
    /// The new law refuses the goal the arm holds now.
    #[error(
        "the new law refuses the current goal (setpoint seq {seq}): {source}; send a setpoint it takes first"
    )]
    Goal {
        /// The goal's `seq`.
        seq: u64,
        /// What the new law said.
        source: SetpointRejected,
    },
    /// A handover is under way.
    #[error("a change is being handed over; try again when it is done")]
    Busy,
}

/// The torque figures of a handover (see [`ControlNode::offer_law`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HandoverReport {
    /// The first sensor sample the new law answered.
    pub sensor_seq: u64,
    /// Periods the two commands were blended over.
    pub blend_periods: u32,
    /// Largest |τ_new,i − τ_old,i| at the change, Nm.
    pub tau_gap: Real,
    /// Largest |τ_c,i(t) − τ_c,i(t−1)| over joints during the blend, Nm.
    pub tau_step_max: Real,
    /// Largest |τ_c,i(t) − τ_c,i(t−1)| over joints in the window before, Nm.
    pub tau_step_normal: Real,
    /// Periods in that window (up to [`STEP_WINDOW`]).
    pub window_periods: u32,
    /// The blend ended early (sensors lost, or the old law failed).
    pub interrupted: bool,
}

/// What became of a law offered with [`ControlNode::offer_law`]. Every
/// variant hands a law back to be dropped off the loop's thread.
#[derive(Debug)]
pub enum LawOutcome<L> {
    /// Running: handed over at a period boundary and blended in; `old` is
    /// the law that ran before.
    Applied {
        /// The previous law.
        old: Box<L>,
        /// The handover's torque figures.
        report: HandoverReport,
    },
    /// Not running: the new law runs from the next start; `old` is the
    /// previous one.
    Deferred {
        /// The previous law.
        old: Box<L>,
    },
    /// Refused; nothing changed.
    Refused {
        /// The law offered.
        new: Box<L>,
        /// Why.
        reason: HandoverRefusal,
    },
}

/// A handover in progress: the old law still steps and its command is
/// blended into the new one's.
#[derive(Debug)]
pub(crate) struct Blend<L> {
    pub(crate) old: Box<L>,
    /// Blended periods so far.
    k: u32,
    /// The new law's weight in the last blended command, 0..=1.
    w: Real,
    report: HandoverReport,
}

/// The blend weight for this period: the largest w in [0, 1] for which
/// every joint's command τ_i(w) = o_i + w (t_i − o_i) stays within
/// `max_step` of the last command `last_i` (at least `w_prev` whenever
/// `w_prev` itself fits). When the laws' own motion this period would
/// carry w_prev's command past the budget, w steps back as far as brings
/// it inside: the gap between the laws absorbs their motion instead of
/// the command jumping. `w_prev` when no w in [0, 1] fits (both laws
/// move by more than the budget, the same way).
fn largest_weight(w_prev: Real, max_step: Real, old: &[Real], new: &[Real], last: &[Real]) -> Real {
    // A hair inside the bound, so that rounding in o + w d never puts the
    // step above it.
    let max_step = max_step * (1.0 - 1e-6);
    let (mut lo, mut hi): (Real, Real) = (0.0, 1.0);
    for ((o, t), l) in old.iter().zip(new).zip(last) {
        let d = t - o;
        if d.abs() < Real::EPSILON {
            continue;
        }
        // |o + w d - l| <= s  <=>  w between (l - s - o)/d and (l + s - o)/d.
        let (a, b) = ((l - max_step - o) / d, (l + max_step - o) / d);
        let (a, b) = if d > 0.0 { (a, b) } else { (b, a) };
        lo = lo.max(a);
        hi = hi.min(b);
    }
    if lo <= hi { hi } else { w_prev }
}

impl<L: Law> ControlNode<L> {
    /// Offers a new law (the running law rebuilt with new gains, or
    /// another law), to be taken at a period boundary. While running, the
    /// next sensor sample starts it with [`Law::take_over`] from the
    /// running law and the measurement, re-applies the goal to it (a law
    /// that refuses the goal is refused), and from then on both laws step
    /// and their commands are blended, τ_c = τ_old + w (τ_new − τ_old). The
    /// weight w goes each period as far towards 1 as keeps every joint's
    /// |τ_c(t) − τ_c(t−1)| within the normal step (the largest one in the
    /// last [`STEP_WINDOW`] periods); in a period where the laws' own
    /// change already uses that, w waits or steps back. The handover is bumpless by
    /// construction: the blend moves the command no faster than it moved
    /// anyway. Past [`MAX_BLEND_PERIODS`] w finishes in
    /// [`MIN_BLEND_PERIODS`] steps and the report shows the step. Not
    /// running: the new law replaces the old one at once and starts at the
    /// next start. Either way the result comes out of
    /// [`Self::take_law_outcome`]. `Err` hands the law back when a handover
    /// is under way. Allocates nothing.
    pub fn offer_law(&mut self, mut new: Box<L>) -> Result<(), Box<L>> {
        if self.incoming.is_some() || self.blend.is_some() || self.outcome.is_some() {
            return Err(new);
        }
        if self.state == ControllerState::Running {
            self.incoming = Some(new);
        } else {
            core::mem::swap(&mut self.ctl, &mut *new);
            self.outcome = Some(LawOutcome::Deferred { old: new });
        }
        Ok(())
    }

    /// The result of the last [`Self::offer_law`], once it is known (at
    /// once when not running, after the blend when running).
    pub fn take_law_outcome(&mut self) -> Option<LawOutcome<L>> {
        self.outcome.take()
    }

    /// Whether a law offered is waiting or being blended in.
    pub fn handover_pending(&self) -> bool {
        self.incoming.is_some() || self.blend.is_some()
    }

    /// The largest τ_c step in the window, Nm, and the window's length.
    fn normal_step(&self) -> (Real, usize) {
        let m = self.steps[..self.steps_len]
            .iter()
            .fold(0.0, |m: Real, &x| m.max(x));
        (m, self.steps_len)
    }

    /// Takes the incoming law over at this period: start it, give it the
    /// goal, and begin the blend; or refuse it.
    pub(crate) fn begin_handover(&mut self, mut new: Box<L>, s: &Sensors) {
        let reading = Reading {
            q_s: s.q_s(),
            qd_s: s.qd_s(),
            tau_s: s.tau_s(),
        };
        if let Err(e) = new.take_over(&self.ctl, &reading) {
            self.outcome = Some(LawOutcome::Refused {
                new,
                reason: HandoverRefusal::Start(e),
            });
            return;
        }
        new.set_real_hardware(self.real_hardware);
        if let Some(goal) = self.goal {
            let taken = goal_from_wire(&goal, self.n)
                .map_err(|source| SetpointRejected::Wire {
                    seq: goal.seq,
                    source,
                })
                .and_then(|g| {
                    new.set_goal(&g).map_err(|source| SetpointRejected::Law {
                        seq: goal.seq,
                        source,
                    })
                });
            if let Err(source) = taken {
                self.outcome = Some(LawOutcome::Refused {
                    new,
                    reason: HandoverRefusal::Goal {
                        seq: goal.seq,
                        source,
                    },
                });
                return;
            }
        }
        core::mem::swap(&mut self.ctl, &mut *new);
        let (normal, window) = self.normal_step();
        self.blend = Some(Blend {
            old: new,
            k: 0,
            w: 0.0,
            report: HandoverReport {
                sensor_seq: s.seq,
                tau_step_normal: normal,
                window_periods: window as u32,
                ..HandoverReport::default()
            },
        });
    }

    /// Ends the blend: the old law goes out with the report.
    pub(crate) fn end_blend(&mut self, interrupted: bool) {
        if let Some(mut b) = self.blend.take() {
            b.report.blend_periods = b.k;
            b.report.interrupted = interrupted;
            self.outcome = Some(LawOutcome::Applied {
                old: b.old,
                report: b.report,
            });
        }
    }

    /// During a blend: step the old law and mix its command into τ_c (the
    /// new law's, already in the torque sample): τ = τ_old + w (τ_new −
    /// τ_old) with the largest w ≥ the previous one that keeps every
    /// joint's step from the last command within the normal step.
    pub(crate) fn blend_step(&mut self, reading: &Reading<'_>) {
        let n = self.n;
        let Some(b) = &mut self.blend else { return };
        let old_ok = b.old.step(reading, &mut self.tau_old[..n]).is_ok()
            && self.tau_old[..n].iter().all(|x| x.is_finite());
        if !old_ok {
            // The new law's command alone: it is finite and running.
            self.end_blend(true);
            return;
        }
        let tau = &mut self.torques.tau_c[..n];
        let old = &self.tau_old[..n];
        if b.k == 0 {
            b.report.tau_gap = tau
                .iter()
                .zip(old)
                .fold(0.0, |m: Real, (a, o)| m.max((a - o).abs()));
        }
        b.k += 1;
        let w = if b.k > MAX_BLEND_PERIODS || !self.have_last {
            // Past the longest blend (or nothing to measure a step from):
            // finish at a fixed pace; the report shows the step.
            (b.w + 1.0 / Real::from(MIN_BLEND_PERIODS)).min(1.0)
        } else {
            largest_weight(b.w, b.report.tau_step_normal, old, tau, &self.tau_last[..n])
        };
        b.w = w;
        for (t, o) in tau.iter_mut().zip(old) {
            *t = o + w * (*t - o);
        }
    }

    /// Records the step from the last command to this one: into the window
    /// while no blend runs, into the blend's report during one.
    pub(crate) fn record_step(&mut self) {
        let n = self.n;
        let tau = &self.torques.tau_c[..n];
        if self.have_last {
            let step = tau
                .iter()
                .zip(&self.tau_last[..n])
                .fold(0.0, |m: Real, (a, b)| m.max((a - b).abs()));
            match &mut self.blend {
                Some(b) => b.report.tau_step_max = b.report.tau_step_max.max(step),
                None => {
                    self.steps[self.steps_next] = step;
                    self.steps_next = (self.steps_next + 1) % STEP_WINDOW;
                    self.steps_len = (self.steps_len + 1).min(STEP_WINDOW);
                }
            }
        }
        self.tau_last[..n].copy_from_slice(tau);
        self.have_last = true;
        if let Some(b) = &self.blend
            && b.w >= 1.0
        {
            self.end_blend(false);
        }
    }
}
