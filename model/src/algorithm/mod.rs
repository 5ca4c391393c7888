//! The rigid-body algorithms, one per file, each `algorithm(&model, &mut data, ..)`.
//!
//! All recursions work in world axes at the world origin (see [`crate::math`]),
//! so forward passes add parent quantities and backward passes add child
//! forces without per-joint spatial transforms.

pub mod aba;
pub mod crba;
pub mod gravity;
pub mod jacobian;
pub mod kinematics;
pub mod rnea;
