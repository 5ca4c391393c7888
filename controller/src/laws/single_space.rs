//! The formulation's law held to one space: [`JointSpaceLaw`] and
//! [`TaskSpaceLaw`] share [`Controller`]'s friction observer and nominal
//! plant (they run the very same step, so their numbers are
//! [`Controller`]'s in that mode) and refuse the other kind of setpoint.

use crate::checks::setpoint_kind;
use crate::config::{ControllerConfig, HoldMode};
use crate::io::{Goal, Reading, Setpoint, SetpointError, StepError};
use crate::law::{Law, LawStatus};
use crate::laws::Controller;
use crate::laws::compliant::status_of;
use crate::params::ConfigError;
use model::math::Real;
use model::{FrameId, Model};

macro_rules! single_mode_law {
    (
        $(#[$doc:meta])*
        $name:ident, $mode:ident, $law_name:literal, $accepted:literal
    ) => {
        $(#[$doc])*
        #[derive(Debug, Clone)]
        pub struct $name {
            inner: Controller,
        }

        impl $name {
            /// Validate `config` against `model` and allocate every buffer
            /// (as [`Controller::new`]; the configuration's `hold` is not used).
            pub fn new(config: &ControllerConfig, model: Model) -> Result<Self, ConfigError> {
                Ok(Self {
                    inner: Controller::new(config, model)?,
                })
            }

            /// The shared core: parameters, nominal state, last output.
            pub fn controller(&self) -> &Controller {
                &self.inner
            }
        }

        impl Law for $name {
            fn name(&self) -> &str {
                $law_name
            }

            fn model(&self) -> &Model {
                self.inner.model()
            }

            fn dt(&self) -> Real {
                self.inner.params().dt
            }

            fn task_frame(&self) -> FrameId {
                self.inner.params().frame
            }

            /// [`Controller::start`], holding in this law's own space.
            fn start(&mut self, reading: &Reading<'_>) -> Result<(), StepError> {
                self.inner.start_holding(reading, HoldMode::$mode)
            }

            /// Refuses the other kind ([`SetpointError::NotSupported`]);
            /// otherwise as [`Controller::set_setpoint`].
            fn set_setpoint(&mut self, setpoint: &Setpoint<'_>) -> Result<(), SetpointError> {
                if !matches!(setpoint, Setpoint::$mode { .. }) {
                    return Err(SetpointError::NotSupported {
                        kind: setpoint_kind(setpoint),
                        law: $law_name,
                        accepted: $accepted,
                    });
                }
                self.inner.set_setpoint(setpoint)
            }

            /// As [`Law::set_setpoint`], with the goal's timing.
            fn set_goal(&mut self, goal: &Goal<'_>) -> Result<(), SetpointError> {
                if !matches!(goal.setpoint, Setpoint::$mode { .. }) {
                    return self.set_setpoint(&goal.setpoint);
                }
                self.inner.set_goal(goal)
            }

            fn step(&mut self, reading: &Reading<'_>, tau_c: &mut [Real]) -> Result<(), StepError> {
                Law::step(&mut self.inner, reading, tau_c)
            }

            fn stop(&mut self) {
                self.inner.stop();
            }

            fn status(&self) -> LawStatus<'_> {
                status_of(self.inner.output())
            }
        }
    };
}

single_mode_law!(
    /// The joint-space compliant law, eqs. (1)–(7): τ_task from eq. (2),
    /// nominal plant (3)–(5), friction observer (6), command (7), with the
    /// enabled extensions. Holds q_d = q_s after a start; refuses task
    /// setpoints.
    JointSpaceLaw,
    Joint,
    "joint-space",
    "joint"
);

single_mode_law!(
    /// The task-space compliant law, eqs. (1), (2'), (2.1'), (3)–(7): τ_task
    /// from the task-frame error x_e at q_n, with the same nominal plant and
    /// friction observer. Holds x_d = FK(q_s) after a start; refuses joint
    /// setpoints.
    TaskSpaceLaw,
    Task,
    "task-space",
    "task"
);
