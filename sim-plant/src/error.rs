//! Why a plant operation failed: building it ([`PlantError`]), a step
//! ([`StepError`]), setting its state ([`StateError`]), applying a wrench
//! ([`WrenchError`]).

use model::ModelError;
use thiserror::Error;

use crate::params::ParamsError;
use crate::plant::MAX_OMEGA_H;

/// `Plant::new` failed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PlantError {
    /// A parameter outside its range.
    #[error(transparent)]
    Params(#[from] ParamsError),
    /// The substep is too long for the stiffest mode.
    #[error(
        "substep {substep} s is too long: the fastest mode has omega_max = {omega_max:.1} rad/s, \
         accepted omega_max * h <= {MAX_OMEGA_H}, i.e. substeps >= {min_substeps}"
    )]
    SubstepTooLong {
        /// h = control_period / substeps, s.
        substep: f64,
        /// Fastest natural frequency, rad/s.
        omega_max: f64,
        /// Fewest substeps per control period that pass.
        min_substeps: u64,
    },
}

/// `Plant::step` refused the command (the plant did not advance).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum StepError {
    /// The current vector has the wrong length.
    #[error("current command has {given} entries, the plant has {expected} joints")]
    WrongLength {
        /// Entries given.
        given: usize,
        /// Joints.
        expected: usize,
    },
    /// A current that is NaN or infinite.
    #[error("current command joint {joint} = {value} A: accepted finite")]
    NonFiniteCurrent {
        /// Joint index (0-based).
        joint: usize,
        /// Value as given, A.
        value: f64,
    },
}

/// Setting the state failed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum StateError {
    /// A vector of the wrong length or with a non-finite entry.
    #[error(transparent)]
    Vector(#[from] ModelError),
}

/// Applying an external wrench failed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum WrenchError {
    /// No frame of that name.
    #[error(transparent)]
    UnknownFrame(#[from] ModelError),
    /// A non-finite wrench component.
    #[error("wrench component {index} = {value}: accepted finite (N for 0..3, Nm for 3..6)")]
    NonFinite {
        /// Component index.
        index: usize,
        /// Value as given.
        value: f64,
    },
    /// A duration that is not positive and finite.
    #[error("wrench duration = {0} s: accepted finite and > 0")]
    BadDuration(f64),
}
