//! The built-in laws, each a [`crate::Law`]:
//!
//! - [`compliant`]: the formulation's law, [`Controller`]: joint space
//!   (eqs. (1)–(7)) and task space (eqs. (1), (2'), (2.1'), (3)–(7)) in one,
//!   switched by the setpoint's kind: the `controller` binary's default.
//! - [`single_space`]: [`JointSpaceLaw`] and [`TaskSpaceLaw`], the same law
//!   held to one space (the other kind of setpoint is refused).
//! - [`impedance`]: two baselines on the measured state, for comparison,
//!   [`JointImpedanceLaw`] and [`CartesianImpedanceLaw`].
//!
//! [`crate::AnyLaw`] picks one of them by name.

pub mod compliant;
pub mod impedance;
pub mod single_space;

pub use compliant::Controller;
pub use impedance::{CartesianImpedanceLaw, JointImpedanceLaw};
pub use single_space::{JointSpaceLaw, TaskSpaceLaw};
