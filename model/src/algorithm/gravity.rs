//! Generalised gravity g(q).

use crate::data::Data;
use crate::math::{JointVector, Vector3};
use crate::model::Model;

use super::kinematics::forward_kinematics;

/// g(q): the joint torques (Nm, or N for prismatic joints) that hold the
/// robot still against gravity at `q`; equal to RNEA(q, 0, 0).
///
/// Cheaper than RNEA: one backward pass accumulates each subtree's mass and
/// first mass moment in world axes; joint `i` carries the gravity wrench of its
/// subtree. Result: `data.g`.
pub fn gravity<'a>(model: &Model, data: &'a mut Data, q: &JointVector) -> &'a JointVector {
    forward_kinematics(model, data, q);
    let n = model.nq();
    for b in 1..=n {
        let ine = &model.bodies[b];
        let o = &data.o_mi[b];
        data.sub_m[b] = ine.m;
        data.sub_h[b] = o.rotation * ine.h + o.translation.vector * ine.m;
    }
    let g = model.gravity;
    for i in (0..n).rev() {
        let b = i + 1;
        let (m, h) = (data.sub_m[b], data.sub_h[b]);
        let s = &data.s[i];
        // Gravity wrench on the subtree at the world origin: (h × g, m g);
        // the joint supplies its negative projection.
        let n_o: Vector3 = h.cross(&g);
        let f = g * m;
        data.g[i] =
            -(s[0] * n_o.x + s[1] * n_o.y + s[2] * n_o.z + s[3] * f.x + s[4] * f.y + s[5] * f.z);
        let p = model.joints[i].parent_body;
        if p > 0 {
            data.sub_m[p] += m;
            data.sub_h[p] += h;
        }
    }
    &data.g
}
