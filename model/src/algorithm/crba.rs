//! Composite rigid-body algorithm: the joint-space mass matrix.

use crate::data::Data;
use crate::math::{JointMatrix, JointVector};
use crate::model::Model;

use super::kinematics::forward_kinematics;

/// M(q), the symmetric positive-definite joint-space inertia matrix (kg·m²,
/// kg for prismatic rows), both triangles filled. Result: `data.m`.
///
/// Composite inertias are sums of world-frame inertias, so the backward pass
/// needs no transforms; entry (i, j) is `s_jᵀ (I^c_i s_i)` for j on the path
/// from i to the root.
pub fn crba<'a>(model: &Model, data: &'a mut Data, q: &JointVector) -> &'a JointMatrix {
    forward_kinematics(model, data, q);
    let n = model.nq();
    for b in 1..=n {
        data.o_inertia[b] = model.bodies_c[b].to_world(&data.o_mi[b]);
    }
    for i in (0..n).rev() {
        let b = i + 1;
        let f = data.o_inertia[b].mul_motion(&data.s[i]);
        let mut next = Some(i);
        while let Some(j) = next {
            let mij = data.s[j].dot(&f);
            data.m[(i, j)] = mij;
            data.m[(j, i)] = mij;
            next = model.joints[j].parent;
        }
        let p = model.joints[i].parent_body;
        if p > 0 {
            let c = data.o_inertia[b];
            data.o_inertia[p] = data.o_inertia[p] + c;
        }
    }
    // Joints on different branches of a tree do not couple.
    if model
        .joints
        .iter()
        .enumerate()
        .any(|(i, j)| j.parent.is_some_and(|p| p + 1 != i))
    {
        zero_uncoupled(model, &mut data.m);
    }
    &data.m
}

/// Zero the entries of joints neither of which supports the other (only
/// trees with branches have them; the loop above never writes them).
fn zero_uncoupled(model: &Model, m: &mut JointMatrix) {
    let n = model.nq();
    for i in 0..n {
        for k in 0..i {
            // k < i; k supports i when it is on i's path to the root.
            let mut next = model.joints[i].parent;
            let mut supports = false;
            while let Some(j) = next {
                if j == k {
                    supports = true;
                    break;
                }
                next = model.joints[j].parent;
            }
            if !supports {
                m[(i, k)] = 0.0;
                m[(k, i)] = 0.0;
            }
        }
    }
}
