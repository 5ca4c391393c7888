//! Setpoint handling: a setpoint is applied at once while running and kept
//! for the next start otherwise; the last accepted one is the goal,
//! re-applied after every start; every setpoint applied is answered with a
//! [`SetpointReply`] (accepted, or refused with the bound it broke).

use controller::{Goal, Law, Setpoint, SetpointError};
use model::math::Vector3;
use nalgebra::Quaternion;
use wire::{self, ControlMode, ControllerState, SetpointReply, monotonic_ns};

use crate::ControlNode;

/// Why a setpoint was refused; the previous goal stays.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetpointRejected {
    /// The sample breaks the wire rules (mode, joint count, finite, unit quaternion).
    #[error("setpoint seq {seq}: {source}")]
    Wire {
        /// The setpoint's `seq`.
        seq: u64,
        /// The wire check's finding.
        source: wire::SetpointError,
    },
    /// The law refused it (joint or velocity limits).
    #[error("setpoint seq {seq}: {source}")]
    Law {
        /// The setpoint's `seq`.
        seq: u64,
        /// The law's finding.
        source: SetpointError,
    },
}

/// The law's view of a wire setpoint for a robot of `n` joints, after the
/// wire checks (mode, joint count, finite values, unit quaternion): the
/// goal with its velocity and time to be reached in. The quaternion
/// travels as (w, x, y, z) and becomes `Quaternion::new(w, x, y, z)`.
pub fn goal_from_wire(sp: &wire::Setpoint, n: usize) -> Result<Goal<'_>, wire::SetpointError> {
    let (setpoint, task_velocity) = match sp.validate(n)? {
        ControlMode::Joint => (
            Setpoint::Joint {
                q_d: sp.q_d(),
                qd_d: Some(sp.qd_d()),
            },
            None,
        ),
        ControlMode::Task => {
            let [w, x, y, z] = sp.x_d_orientation;
            let (v, omega) = (
                Vector3::from(sp.x_d_linear_velocity),
                Vector3::from(sp.x_d_angular_velocity),
            );
            (
                Setpoint::Task {
                    position: Vector3::from(sp.x_d_position),
                    orientation: Quaternion::new(w, x, y, z),
                },
                (v != Vector3::zeros() || omega != Vector3::zeros()).then_some((v, omega)),
            )
        }
    };
    Ok(Goal {
        setpoint,
        task_velocity,
        reach_in: sp.reach_in,
    })
}

impl<L: Law> ControlNode<L> {
    /// The last accepted setpoint (the goal re-applied after a restart).
    pub fn goal(&self) -> Option<&wire::Setpoint> {
        self.goal.as_ref()
    }

    /// Why the last refused setpoint was refused.
    pub fn last_rejection(&self) -> Option<&SetpointRejected> {
        self.last_rejection.as_ref()
    }

    /// The answer to the setpoint handled since the last call, if any (the
    /// binary publishes it, so the tool that sent the setpoint learns the
    /// verdict and, when refused, the bound it broke). A setpoint kept while
    /// not running is answered when it is applied at the next start.
    pub fn take_reply(&mut self) -> Option<&SetpointReply> {
        if !self.reply_ready {
            return None;
        }
        self.reply_ready = false;
        self.reply.seq += 1;
        self.reply.stamp_ns = monotonic_ns();
        Some(&self.reply)
    }

    /// Takes a setpoint: applied at once while running (refused → counted,
    /// previous goal kept), otherwise kept for the next start.
    pub fn on_setpoint(&mut self, sp: &wire::Setpoint) {
        if self.state == ControllerState::Running {
            self.apply(sp);
        } else {
            self.pending = Some(*sp);
        }
    }

    /// Validates and applies `sp` to the running law, counting the outcome.
    pub(crate) fn apply(&mut self, sp: &wire::Setpoint) -> bool {
        self.reply_ready = true;
        match self.try_apply(sp) {
            Ok(()) => {
                if let Some(b) = &mut self.blend
                    && let Ok(goal) = goal_from_wire(sp, self.n)
                {
                    // The old law follows too while its command is mixed
                    // in; should it refuse, it keeps its target.
                    let _ = b.old.set_goal(&goal);
                }
                self.goal = Some(*sp);
                self.stats.setpoints_accepted += 1;
                self.reply.fill(sp.seq, None);
                true
            }
            Err(e) => {
                self.stats.setpoints_rejected += 1;
                self.reply.fill(sp.seq, Some(&e));
                self.last_rejection = Some(e);
                false
            }
        }
    }

    pub(crate) fn try_apply(&mut self, sp: &wire::Setpoint) -> Result<(), SetpointRejected> {
        let goal = goal_from_wire(sp, self.n).map_err(|source| SetpointRejected::Wire {
            seq: sp.seq,
            source,
        })?;
        self.ctl
            .set_goal(&goal)
            .map_err(|source| SetpointRejected::Law {
                seq: sp.seq,
                source,
            })
    }

    /// Counts a setpoint sample that broke the wire contract (e.g. an
    /// unknown mode code) as refused; the previous goal stays.
    pub fn on_malformed_setpoint(&mut self, source: wire::WireError) {
        self.stats.setpoints_rejected += 1;
        self.last_rejection = Some(SetpointRejected::Wire {
            seq: 0,
            source: source.into(),
        });
    }
}
