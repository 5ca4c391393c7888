//! Preallocated results and scratch space of the algorithms.

use crate::math::{Inertia, Isometry3, JointMatrix, JointVector, Matrix6, Vector3, Vector6};
use crate::model::Model;

/// Every buffer an algorithm needs, sized once for one [`Model`]. After
/// [`Data::new`] no algorithm allocates.
///
/// Spatial quantities (`v`, `a`, `f`, inertias, `s`) are in world axes at the
/// world origin, angular part first.
#[derive(Debug, Clone)]
pub struct Data {
    /// World placement of each body frame (index 0 = root), from the last
    /// kinematics call.
    pub o_mi: Vec<Isometry3>,
    /// Motion subspace of each joint in world axes at the world origin.
    pub s: Vec<Vector6>,
    /// Spatial velocity of each body (index 0 = root), world.
    pub v: Vec<Vector6>,
    /// Spatial acceleration of each body, world (gravity included as a base acceleration).
    pub a: Vec<Vector6>,
    /// Spatial force each body's joint transmits, world.
    pub f: Vec<Vector6>,
    /// Body inertias in world axes at the world origin.
    pub o_inertia: Vec<Inertia>,
    /// Articulated (ABA) or composite (CRBA) inertia per body, world.
    pub o_ia: Vec<Matrix6>,
    /// ABA bias force per body, world.
    pub p_a: Vec<Vector6>,
    /// ABA `U = I^A S` per joint.
    pub u: Vec<Vector6>,
    /// ABA `D = Sᵀ U` per joint.
    pub d: Vec<f64>,
    /// ABA `u = τ - Sᵀ p` per joint.
    pub u_bias: Vec<f64>,
    /// Subtree mass per body (gravity), kg.
    pub sub_m: Vec<f64>,
    /// Subtree first mass moment per body in world, kg·m (gravity).
    pub sub_h: Vec<Vector3>,
    /// Generalised gravity g(q), Nm or N.
    pub g: JointVector,
    /// Joint torques from RNEA, Nm or N.
    pub tau: JointVector,
    /// Bias C(q, q̇) q̇ + g(q), Nm or N.
    pub nle: JointVector,
    /// Joint accelerations from ABA, rad/s² or m/s².
    pub ddq: JointVector,
    /// Joint-space mass matrix M(q) from CRBA (full, symmetric), kg·m².
    pub m: JointMatrix,
}

impl Data {
    /// Buffers for `model`.
    pub fn new(model: &Model) -> Self {
        let n = model.nq();
        let nb = n + 1;
        Self {
            o_mi: vec![Isometry3::identity(); nb],
            s: vec![Vector6::zeros(); n],
            v: vec![Vector6::zeros(); nb],
            a: vec![Vector6::zeros(); nb],
            f: vec![Vector6::zeros(); nb],
            o_inertia: vec![Inertia::zero(); nb],
            o_ia: vec![Matrix6::zeros(); nb],
            p_a: vec![Vector6::zeros(); nb],
            u: vec![Vector6::zeros(); n],
            d: vec![0.0; n],
            u_bias: vec![0.0; n],
            sub_m: vec![0.0; nb],
            sub_h: vec![Vector3::zeros(); nb],
            g: JointVector::zeros(n),
            tau: JointVector::zeros(n),
            nle: JointVector::zeros(n),
            ddq: JointVector::zeros(n),
            m: JointMatrix::zeros(n, n),
        }
    }
}
