//! Articulated-body algorithm: forward dynamics.

use crate::data::Data;
use crate::math::{JointVector, Vector6, cross_force, cross_motion, spatial};
use crate::model::Model;

use super::kinematics::forward_kinematics;

/// Forward dynamics q̈ = M(q)⁻¹ (τ − C(q, q̇) q̇ − g(q)) in O(n), for joint
/// torques `tau` (Nm or N). Result (rad/s² or m/s²): `data.ddq`.
///
/// Every subtree must have inertia about its joint axis, or the articulated
/// inertia `D` is zero and the result is not finite.
pub fn aba<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &JointVector,
    qd: &JointVector,
    tau: &JointVector,
) -> &'a JointVector {
    debug_assert_eq!(qd.len(), model.nv(), "qd has the wrong length");
    debug_assert_eq!(tau.len(), model.nv(), "tau has the wrong length");
    forward_kinematics(model, data, q);
    let n = model.nq();
    data.v[0] = Vector6::zeros();
    // Pass 1: velocities, velocity-product accelerations (kept in `a`), and
    // the rigid-body inertias and bias forces.
    for (i, j) in model.joints.iter().enumerate() {
        let (b, p) = (i + 1, j.parent_body);
        let vj = data.s[i] * qd[i];
        data.v[b] = data.v[p] + vj;
        data.a[b] = cross_motion(&data.v[b], &vj);
        let ine = model.bodies_c[b].to_world(&data.o_mi[b]);
        data.o_ia[b] = ine.matrix();
        data.p_a[b] = cross_force(&data.v[b], &ine.mul_motion(&data.v[b]));
    }
    // Pass 2: articulated inertias, leaves to root.
    for i in (0..n).rev() {
        let b = i + 1;
        let s = data.s[i];
        let u = data.o_ia[b] * s;
        let d = s.dot(&u);
        let ub = tau[i] - s.dot(&data.p_a[b]);
        data.u[i] = u;
        data.d[i] = d;
        data.u_bias[i] = ub;
        let p = model.joints[i].parent_body;
        if p > 0 {
            let ia = data.o_ia[b] - u * (u.transpose() / d);
            let pa = data.p_a[b] + ia * data.a[b] + u * (ub / d);
            data.o_ia[p] += ia;
            data.p_a[p] += pa;
        }
    }
    // Pass 3: accelerations, root to leaves.
    data.a[0] = spatial(&nalgebra::Vector3::zeros(), &(-model.gravity));
    for (i, j) in model.joints.iter().enumerate() {
        let (b, p) = (i + 1, j.parent_body);
        let a = data.a[p] + data.a[b];
        let qdd = (data.u_bias[i] - data.u[i].dot(&a)) / data.d[i];
        data.ddq[i] = qdd;
        data.a[b] = a + data.s[i] * qdd;
    }
    &data.ddq
}
