//! Building `BaseCyclic.Refresh` commands for low-level servoing.
//!
//! In torque or current mode each actuator's commanded `position` must
//! follow its measured position, or the following-error safety trips; it is
//! also what the actuator holds if the stream stops. So every command is
//! built from the latest [`Feedback`]: `position` is the measured value,
//! copied bit for bit (degrees, no round trip through radians).
//!
//! Both effort fields are filled with the same effort, `torque_joint` (Nm)
//! and `current_motor` = `torque_joint` / k_t (A), so that an actuator left
//! in the other effort mode receives the same command rather than zero.
//!
//! `frame_id` increments on every command and wraps from 65535 to 0 (as
//! Kinova's low-level examples do); each actuator's `command_id` is set to
//! the frame id, as in the same examples.

use hal::ValidCommand;
use hal::actuator::{Actuators, CommandRejected, check_torque};

use super::messages::{ActuatorCommand, Command, Feedback};

/// Largest `frame_id` before it wraps to 0.
pub const FRAME_ID_MAX: u32 = 65_535;

/// Why a refresh command was not built. The previous command and the frame
/// id are left unchanged.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum RefreshBuildError {
    /// The joint torques were refused (length, finiteness or limit).
    #[error(transparent)]
    Rejected(#[from] CommandRejected),
    /// A motor current is NaN or infinite.
    #[error("command current[{joint}] = {value} A is not finite")]
    CurrentNonFinite {
        /// Joint index (0-based).
        joint: usize,
        /// The value, A.
        value: f64,
    },
    /// A motor current exceeds the joint's current limit.
    #[error("command current[{joint}] = {value} A exceeds the joint's limit ±{limit} A")]
    CurrentOutOfLimit {
        /// Joint index (0-based).
        joint: usize,
        /// The value, A.
        value: f64,
        /// The limit, A.
        limit: f64,
    },
    /// The feedback does not have one entry per actuator.
    #[error("feedback has {got} actuators, the arm has {expected}")]
    FeedbackLength {
        /// Actuators of the arm.
        expected: usize,
        /// Entries in the feedback.
        got: usize,
    },
    /// A measured position is NaN or infinite, so it cannot be followed.
    #[error("feedback actuators[{joint}].position = {value} deg is not finite")]
    FeedbackNonFinite {
        /// Joint index (0-based).
        joint: usize,
        /// The value, degrees.
        value: f32,
    },
}

/// Builds successive refresh commands in one preallocated [`Command`].
#[derive(Debug, Clone)]
pub struct RefreshBuilder {
    actuators: Actuators,
    command: Command,
}

impl RefreshBuilder {
    /// A builder for an arm with these actuator constants (one command entry
    /// per joint). The first command built has `frame_id` 1.
    pub fn new(actuators: Actuators) -> Self {
        let n = actuators.n_joints();
        Self {
            actuators,
            command: Command {
                frame_id: 0,
                actuators: vec![ActuatorCommand::default(); n],
            },
        }
    }

    /// Number of actuators commanded.
    pub fn n_joints(&self) -> usize {
        self.actuators.n_joints()
    }

    /// The frame id of the last command built (0 before the first).
    pub fn frame_id(&self) -> u32 {
        self.command.frame_id
    }

    /// Sets the frame id of the last command built, so the next one is
    /// `frame_id + 1` (wrapping); values above [`FRAME_ID_MAX`] wrap to 0.
    pub fn set_frame_id(&mut self, frame_id: u32) {
        self.command.frame_id = frame_id % (FRAME_ID_MAX + 1);
    }

    /// The last command built.
    pub fn command(&self) -> &Command {
        &self.command
    }

    fn check_feedback(&self, feedback: &Feedback) -> Result<(), RefreshBuildError> {
        let expected = self.n_joints();
        if feedback.actuators.len() != expected {
            return Err(RefreshBuildError::FeedbackLength {
                expected,
                got: feedback.actuators.len(),
            });
        }
        for (joint, a) in feedback.actuators.iter().enumerate() {
            if !a.position.is_finite() {
                return Err(RefreshBuildError::FeedbackNonFinite {
                    joint,
                    value: a.position,
                });
            }
        }
        Ok(())
    }

    /// Advances the ids and writes the positions, then lets `effort` fill
    /// each actuator's `(torque_joint, current_motor)` from its index.
    fn write(&mut self, feedback: &Feedback, effort: impl Fn(usize) -> (f64, f64)) -> &Command {
        let id = if self.command.frame_id >= FRAME_ID_MAX {
            0
        } else {
            self.command.frame_id + 1
        };
        self.command.frame_id = id;
        for (j, (cmd, fb)) in self
            .command
            .actuators
            .iter_mut()
            .zip(&feedback.actuators)
            .enumerate()
        {
            let (tau, current) = effort(j);
            *cmd = ActuatorCommand {
                command_id: id,
                flags: 0,
                position: fb.position,
                velocity: 0.0,
                torque_joint: tau as f32,
                current_motor: current as f32,
            };
        }
        &self.command
    }

    /// A command holding the measured position with zero effort: the first
    /// refresh after entering low-level servoing, sent before any actuator
    /// leaves position mode.
    pub fn hold_position(&mut self, feedback: &Feedback) -> Result<&Command, RefreshBuildError> {
        self.check_feedback(feedback)?;
        Ok(self.write(feedback, |_| (0.0, 0.0)))
    }

    /// A command for joint torques `tau` (Nm, joint convention, one per
    /// joint), position following the feedback. Limits checked, nothing
    /// clamped.
    pub fn torque(
        &mut self,
        feedback: &Feedback,
        tau: &[f64],
    ) -> Result<&Command, RefreshBuildError> {
        check_torque(&self.actuators, tau)?;
        self.check_feedback(feedback)?;
        // The closure cannot borrow self while write() does: copy k_t into
        // a fixed array (Actuators holds at most MAX_JOINTS), no allocation.
        let n = self.n_joints();
        let mut k = [0.0; wire::MAX_JOINTS];
        k[..n].copy_from_slice(self.actuators.torque_constant());
        Ok(self.write(feedback, |j| (tau[j], tau[j] / k[j])))
    }

    /// A command for what the HAL loop checked and converted (its joint
    /// torques, Nm, and motor currents, A), position following the
    /// feedback: only the feedback is checked here. The `kortex` backend's
    /// every effort refresh.
    pub fn effort(
        &mut self,
        feedback: &Feedback,
        command: &ValidCommand,
    ) -> Result<&Command, RefreshBuildError> {
        let n = self.n_joints();
        if command.tau_c().len() != n {
            // Checked against the same actuators by the loop: cannot happen
            // unless a command is given to the builder of another arm.
            return Err(CommandRejected::WrongLength {
                expected: n,
                got: command.tau_c().len(),
            }
            .into());
        }
        self.check_feedback(feedback)?;
        let (tau, current) = (command.tau_c(), command.current());
        Ok(self.write(feedback, |j| (tau[j], current[j])))
    }

    /// A command for motor currents `current` (A, one per joint), position
    /// following the feedback. Limits checked, nothing clamped.
    pub fn current(
        &mut self,
        feedback: &Feedback,
        current: &[f64],
    ) -> Result<&Command, RefreshBuildError> {
        let n = self.n_joints();
        if current.len() != n {
            return Err(CommandRejected::WrongLength {
                expected: n,
                got: current.len(),
            }
            .into());
        }
        for (joint, &value) in current.iter().enumerate() {
            if !value.is_finite() {
                return Err(RefreshBuildError::CurrentNonFinite { joint, value });
            }
            let limit = self.actuators.current_limit()[joint];
            if value.abs() > limit {
                return Err(RefreshBuildError::CurrentOutOfLimit {
                    joint,
                    value,
                    limit,
                });
            }
        }
        self.check_feedback(feedback)?;
        // As in torque(): k_t copied so write() can borrow self.
        let mut k = [0.0; wire::MAX_JOINTS];
        k[..n].copy_from_slice(self.actuators.torque_constant());
        Ok(self.write(feedback, |j| (current[j] * k[j], current[j])))
    }
}
