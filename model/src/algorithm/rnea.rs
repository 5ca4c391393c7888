//! Recursive Newton-Euler: inverse dynamics.

use crate::data::Data;
use crate::math::{JointVector, Vector6, cross_force, cross_motion, spatial};
use crate::model::Model;

use super::kinematics::forward_kinematics;

fn rnea_impl(
    model: &Model,
    data: &mut Data,
    q: &JointVector,
    qd: &JointVector,
    qdd: Option<&JointVector>,
) {
    debug_assert_eq!(qd.len(), model.nv(), "qd has the wrong length");
    forward_kinematics(model, data, q);
    data.v[0] = Vector6::zeros();
    // Gravity as an upward acceleration of the base.
    data.a[0] = spatial(&nalgebra::Vector3::zeros(), &(-model.gravity));
    for (i, j) in model.joints.iter().enumerate() {
        let (b, p) = (i + 1, j.parent_body);
        let vj = data.s[i] * qd[i];
        data.v[b] = data.v[p] + vj;
        let mut a = data.a[p] + cross_motion(&data.v[b], &vj);
        if let Some(qdd) = qdd {
            a += data.s[i] * qdd[i];
        }
        data.a[b] = a;
        let ine = model.bodies_c[b].to_world(&data.o_mi[b]);
        data.o_inertia[b] = ine;
        data.f[b] = ine.mul_motion(&a) + cross_force(&data.v[b], &ine.mul_motion(&data.v[b]));
    }
    for i in (0..model.nq()).rev() {
        let b = i + 1;
        data.tau[i] = data.s[i].dot(&data.f[b]);
        let p = model.joints[i].parent_body;
        if p > 0 {
            let fb = data.f[b];
            data.f[p] += fb;
        }
    }
}

/// Inverse dynamics τ = M(q) q̈ + C(q, q̇) q̇ + g(q): joint torques (Nm or N)
/// for positions `q`, velocities `qd` and accelerations `qdd`.
/// Result: `data.tau`.
pub fn rnea<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &JointVector,
    qd: &JointVector,
    qdd: &JointVector,
) -> &'a JointVector {
    debug_assert_eq!(qdd.len(), model.nv(), "qdd has the wrong length");
    rnea_impl(model, data, q, qd, Some(qdd));
    &data.tau
}

/// Bias torques C(q, q̇) q̇ + g(q) (Nm or N), RNEA with q̈ = 0.
/// Result: `data.nle`.
pub fn nonlinear_effects<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &JointVector,
    qd: &JointVector,
) -> &'a JointVector {
    rnea_impl(model, data, q, qd, None);
    data.nle.copy_from(&data.tau);
    &data.nle
}
