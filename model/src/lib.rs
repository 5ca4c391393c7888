//! Robot model from URDF and the rigid-body algorithms Pliant's controller and
//! plant need, on nalgebra, in `f64`, with no allocation once a [`Data`] exists.
//!
//! The split follows Pinocchio: a [`Model`] is immutable once built (from a URDF
//! or the embedded Kinova Gen3), a [`Data`] holds every result and scratch
//! buffer, and each algorithm is a free function `algorithm(&model, &mut data, ..)`
//! whose result lands in a named field of `Data` and is also returned.
//!
//! ```
//! use model::{Data, Model, gravity};
//! use nalgebra::DVector;
//!
//! let model = Model::gen3();
//! let mut data = Data::new(&model);
//! let q = DVector::zeros(model.nq());
//! let g = gravity(&model, &mut data, &q);
//! assert_eq!(g.len(), 7);
//! ```
//!
//! Conventions (they bite, so they are stated once here):
//! - World = the URDF root link's frame. Gravity defaults to (0, 0, -9.81) m/s²
//!   in world axes and is configurable with [`Model::set_gravity`].
//! - Body 0 is the root (fixed); joint `i` (0-based) moves body `i + 1`.
//! - Joint vectors are ordered as [`Model::joints`], a depth-first walk of the
//!   kinematic tree from the root (for a serial chain: base to tip).
//! - Frame Jacobians are 6×n, rows linear (0..3) then angular (3..6).

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod algorithm;
pub mod config;
mod data;
mod error;
pub mod math;
mod model;
mod package;
mod urdf;

pub use algorithm::aba::aba;
pub use algorithm::crba::{crba, crba_and_nonlinear_effects};
pub use algorithm::gravity::gravity;
pub use algorithm::jacobian::{ReferenceFrame, frame_jacobian};
pub use algorithm::kinematics::{forward_kinematics, frame_placement};
pub use algorithm::rnea::{nonlinear_effects, rnea};
pub use data::Data;
pub use error::ModelError;
pub use model::{Frame, FrameId, Joint, JointKind, Model};
