//! [`AnyLaw`]: the built-in laws behind one type, chosen by name (the
//! controller binary's `--law`).

use crate::config::ControllerConfig;
use crate::io::{Goal, Reading, Setpoint, SetpointError, StepError};
use crate::law::{Law, LawStatus};
use crate::laws::Controller;
use crate::laws::impedance::{
    CARTESIAN_IMPEDANCE, CartesianImpedanceLaw, JOINT_IMPEDANCE, JointImpedanceLaw,
};
use crate::params::ConfigError;
use model::math::Real;
use model::{FrameId, Model};
use thiserror::Error;

/// The compliant law's name: the formulation, joint and task space
/// ([`Controller`]), the default.
pub const COMPLIANT: &str = "compliant";

/// The names [`AnyLaw::new`] accepts, the default first.
pub const LAW_NAMES: &[&str] = &[COMPLIANT, JOINT_IMPEDANCE, CARTESIAN_IMPEDANCE];

/// [`AnyLaw::new`] failed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum AnyLawError {
    /// No built-in law of that name.
    #[error("law '{name}' is unknown; accepted: {accepted}", accepted = LAW_NAMES.join(", "))]
    UnknownLaw {
        /// The name given.
        name: String,
    },
    /// The configuration does not fit the robot.
    #[error(transparent)]
    Config(#[from] ConfigError),
}

/// One of the built-in laws, chosen at run time; implements [`Law`] by
/// delegating to it (a `match` per call; nothing allocates).
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)] // One per process, built once.
pub enum AnyLaw {
    /// `compliant`: the formulation, joint and task space by the setpoint's kind.
    Compliant(Controller),
    /// `joint-impedance`: PD on the measured q plus gravity.
    JointImpedance(JointImpedanceLaw),
    /// `cartesian-impedance`: task-space impedance on the measured state.
    CartesianImpedance(CartesianImpedanceLaw),
}

impl AnyLaw {
    /// The law named `name` (one of [`LAW_NAMES`]) for `model`, validating
    /// `config` against it.
    pub fn new(name: &str, config: &ControllerConfig, model: Model) -> Result<Self, AnyLawError> {
        Ok(match name {
            COMPLIANT => Self::Compliant(Controller::new(config, model)?),
            JOINT_IMPEDANCE => Self::JointImpedance(JointImpedanceLaw::new(config, model)?),
            CARTESIAN_IMPEDANCE => {
                Self::CartesianImpedance(CartesianImpedanceLaw::new(config, model)?)
            }
            _ => {
                return Err(AnyLawError::UnknownLaw {
                    name: name.to_string(),
                });
            }
        })
    }

    /// The name it was built by (one of [`LAW_NAMES`]).
    pub fn law_name(&self) -> &'static str {
        match self {
            Self::Compliant(_) => COMPLIANT,
            Self::JointImpedance(_) => JOINT_IMPEDANCE,
            Self::CartesianImpedance(_) => CARTESIAN_IMPEDANCE,
        }
    }

    fn inner(&self) -> &dyn Law {
        match self {
            Self::Compliant(l) => l,
            Self::JointImpedance(l) => l,
            Self::CartesianImpedance(l) => l,
        }
    }

    fn inner_mut(&mut self) -> &mut dyn Law {
        match self {
            Self::Compliant(l) => l,
            Self::JointImpedance(l) => l,
            Self::CartesianImpedance(l) => l,
        }
    }
}

impl Law for AnyLaw {
    fn name(&self) -> &str {
        self.inner().name()
    }

    fn model(&self) -> &Model {
        self.inner().model()
    }

    fn dt(&self) -> Real {
        self.inner().dt()
    }

    fn task_frame(&self) -> FrameId {
        self.inner().task_frame()
    }

    fn start(&mut self, reading: &Reading<'_>) -> Result<(), StepError> {
        self.inner_mut().start(reading)
    }

    fn set_setpoint(&mut self, setpoint: &Setpoint<'_>) -> Result<(), SetpointError> {
        self.inner_mut().set_setpoint(setpoint)
    }

    fn set_goal(&mut self, goal: &Goal<'_>) -> Result<(), SetpointError> {
        self.inner_mut().set_goal(goal)
    }

    fn step(&mut self, reading: &Reading<'_>, tau_c: &mut [Real]) -> Result<(), StepError> {
        self.inner_mut().step(reading, tau_c)
    }

    /// The formulation's law continues the previous one's nominal state
    /// when both are the formulation's ([`Controller::take_over`]); any
    /// other pair starts from the measurement.
    fn take_over(&mut self, previous: &Self, reading: &Reading<'_>) -> Result<(), StepError> {
        match (self, previous) {
            (Self::Compliant(new), Self::Compliant(old)) => new.take_over(old, reading),
            (new, _) => new.inner_mut().start(reading),
        }
    }

    fn set_real_hardware(&mut self, real: bool) {
        self.inner_mut().set_real_hardware(real);
    }

    fn stop(&mut self) {
        self.inner_mut().stop();
    }

    fn status(&self) -> LawStatus<'_> {
        self.inner().status()
    }
}
