//! The formulation's laws as [`Law`]s: [`Controller`] (joint and task
//! space, switched by the setpoint's kind), and the single-mode
//! [`JointSpaceLaw`] and [`TaskSpaceLaw`] that share its friction observer
//! and nominal plant (they run the very same step, so their numbers are
//! [`Controller`]'s in that mode).

use crate::config::{ControllerConfig, HoldMode};
use crate::io::{Mode, Reading, Setpoint, SetpointError, StepError, StepOutput};
use crate::law::{Law, LawStatus};
use crate::laws::Controller;
use crate::params::ConfigError;
use model::math::Real;
use model::{FrameId, Model};

impl Law for Controller {
    fn name(&self) -> &str {
        "compliant (joint and task space)"
    }

    fn model(&self) -> &Model {
        Controller::model(self)
    }

    fn dt(&self) -> Real {
        self.params().dt
    }

    fn task_frame(&self) -> FrameId {
        self.params().frame
    }

    fn start(&mut self, reading: &Reading<'_>) -> Result<(), StepError> {
        Controller::start(self, reading)
    }

    fn set_setpoint(&mut self, setpoint: &Setpoint<'_>) -> Result<(), SetpointError> {
        Controller::set_setpoint(self, setpoint)
    }

    /// [`Controller::step`]; τ_c is copied into `tau_c` (length n).
    fn step(&mut self, reading: &Reading<'_>, tau_c: &mut [Real]) -> Result<(), StepError> {
        let out = Controller::step(self, reading)?;
        tau_c.copy_from_slice(out.tau_c.as_slice());
        Ok(())
    }

    fn stop(&mut self) {
        Controller::stop(self);
    }

    /// The nominal state, τ_task and f of the last step; x_n in task mode
    /// (in joint mode the node computes FK(q_n), which the step skips).
    fn status(&self) -> LawStatus<'_> {
        status_of(self.output())
    }
}

fn status_of(out: &StepOutput) -> LawStatus<'_> {
    LawStatus {
        mode: out.mode,
        q_n: Some(out.q_n.as_slice()),
        qd_n: Some(out.qd_n.as_slice()),
        tau_task: Some(out.tau_task.as_slice()),
        f: Some(out.f.as_slice()),
        x_n: (out.mode == Mode::Task).then_some(out.x_n),
    }
}

/// The kind of a setpoint, for [`SetpointError::NotSupported`].
fn kind(setpoint: &Setpoint<'_>) -> &'static str {
    match setpoint {
        Setpoint::Joint { .. } => "joint",
        Setpoint::Task { .. } => "task",
    }
}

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
                        kind: kind(setpoint),
                        law: $law_name,
                        accepted: $accepted,
                    });
                }
                self.inner.set_setpoint(setpoint)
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
