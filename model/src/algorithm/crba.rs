//! Composite rigid-body algorithm: the joint-space mass matrix.

use crate::data::Data;
use crate::math::{JointMatrix, JointVector};
use crate::model::Model;

use super::kinematics::forward_kinematics;
use super::rnea::nonlinear_effects;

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
    composite_pass(model, data);
    &data.m
}

/// M(q) (as [`crba`]) and the bias C(q, q̇) q̇ + g(q) (as
/// [`nonlinear_effects`], Nm or N) in one call, sharing the forward
/// kinematics and the world-frame body inertias: about 20 % cheaper than the
/// two calls. Results: `data.m`, `data.nle`, bit-identical to the two calls.
pub fn crba_and_nonlinear_effects<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &JointVector,
    qd: &JointVector,
) -> (&'a JointMatrix, &'a JointVector) {
    // RNEA leaves `o_inertia[b]` = body b's world-frame inertia, which is
    // where the composite pass starts.
    nonlinear_effects(model, data, q, qd);
    composite_pass(model, data);
    let data: &'a Data = data;
    (&data.m, &data.nle)
}

/// The backward pass of CRBA from the world-frame body inertias in
/// `data.o_inertia` (overwritten by the composites) into `data.m`.
fn composite_pass(model: &Model, data: &mut Data) {
    let n = model.nq();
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
