//! The fastest natural frequency of the linearised plant, for the substep
//! check: ω_max² is the largest eigenvalue of M_full⁻¹ K_full.
//!
//! Elastic: coordinates (q, θ), M_full = diag(M(q), B),
//! K_full = [[Ks + K_stop + K_c, −Ks], [−Ks, Ks]] (K_stop on joints with end
//! stops, since the link may sit in one; K_c = k Σ Jᵀ J over the contact
//! spheres with the stiffest obstacle's k, as if every sphere pressed in
//! every direction at once). Rigid: M(q) + B against K_stop + K_c.
//! Gravity and velocity terms are slow beside the springs and are left out.

use crate::params::PlantParams;
use model::math::{JointMatrix, JointVector};
use model::{Data, Model, crba};

/// ω_max (rad/s) at link position `q`, with stops `(lower, upper)`, rotor
/// inertia `b` in use and `k_contact`, the joint-space stiffness contact
/// can add to the link (Nm/rad; `None`: no scene). Allocates
/// (construction only).
pub fn max_natural_frequency(
    model: &Model,
    params: &PlantParams,
    stops: &[(f64, f64)],
    b: &JointVector,
    q: &JointVector,
    k_contact: Option<&JointMatrix>,
) -> f64 {
    let n = model.nq();
    let mut data = Data::new(model);
    let m = crba(model, &mut data, q).clone();
    let k_stop = |i: usize| {
        if stops[i].0.is_finite() || stops[i].1.is_finite() {
            params.limits.stiffness
        } else {
            0.0
        }
    };
    let (mass, stiff) = if params.switches.rigid {
        let mut mass = m;
        let mut stiff = JointMatrix::zeros(n, n);
        for i in 0..n {
            mass[(i, i)] += b[i];
            stiff[(i, i)] = k_stop(i);
        }
        (mass, stiff)
    } else {
        let mut mass = JointMatrix::zeros(2 * n, 2 * n);
        let mut stiff = JointMatrix::zeros(2 * n, 2 * n);
        mass.view_mut((0, 0), (n, n)).copy_from(&m);
        for (i, j) in params.joint.iter().enumerate() {
            mass[(n + i, n + i)] = b[i];
            stiff[(i, i)] = j.stiffness + k_stop(i);
            stiff[(i, n + i)] = -j.stiffness;
            stiff[(n + i, i)] = -j.stiffness;
            stiff[(n + i, n + i)] = j.stiffness;
        }
        (mass, stiff)
    };
    let mut stiff = stiff;
    if let Some(k) = k_contact {
        let mut link = stiff.view_mut((0, 0), (n, n));
        link += k;
    }
    let Some(chol) = mass.cholesky() else {
        return f64::INFINITY;
    };
    // Invertible in exact arithmetic; a diagonal that underflowed is a mode
    // no substep resolves.
    let Some(l_inv) = chol.l().try_inverse() else {
        return f64::INFINITY;
    };
    let a = &l_inv * stiff * l_inv.transpose();
    let a = (&a + a.transpose()) * 0.5;
    // Extreme (finite) inertias or stiffnesses can overflow: such a mode is
    // not resolvable by any substep, and NaN must not read as "slow".
    if !a.iter().all(|x| x.is_finite()) {
        return f64::INFINITY;
    }
    let lambda = a.symmetric_eigenvalues().max();
    if lambda.is_nan() {
        return f64::INFINITY;
    }
    lambda.max(0.0).sqrt()
}
