//! Extensions beyond the formulation, each off unless configured (defaults in
//! brackets; the config sections are in `config/defaults.toml`):
//!
//! | extension | where it acts | default |
//! |---|---|---|
//! | [`torque_limit`]: \|τ_c,i\| <= max_i (URDF effort unless given) | on τ_c, last | **on**: the HAL refuses commands beyond the URDF effort, which would brake the arm |
//! | [`torque_rate_limit`]: \|τ_c(t+1) - τ_c(t)\| <= max_rate Δt | on τ_c, before the torque limit | off |
//! | [`null_space_torque`]: Nᵀ (-K (q_n - q_posture) - D q̇_n), task space only | added to τ_task | off |
//! | [`filter_q_d`] / [`filter_x_d`]: first-order setpoint filter | on q_d or x_d, before eq. (2) | off |
//! | [`shortest_path`]: continuous joints aim within π of q_n | on q_d, before eq. (2) | **on**: q_d + 2πk are one pose; the long way round is a needless full turn |
//! | [`joint_limit_push`]: a spring away from finite limits within a margin | added to τ_task | off |
//!
//! The terms added to τ_task enter the nominal motor plant (eq. 3) and τ_c
//! (eq. 7) alike, so the friction observer keeps comparing the robot with a
//! nominal plant driven by the same torque. The limits act on τ_c only: the
//! nominal state does not depend on τ_c, so saturation cannot wind it up.
//! Nothing here allocates.

use crate::equations::rotation_vector;
use model::math::{Isometry3, Jacobian, JointVector, Matrix6, Real, UnitQuaternion, Vector6};
use std::f64::consts::TAU;

/// `x` wrapped into [-π, π], rad.
#[inline]
pub fn wrap_to_pi(x: Real) -> Real {
    x - TAU * (x / TAU).round()
}

/// Shortest path: for each joint with `mask[i]` (continuous joints), the
/// target q_d,i is replaced by the equivalent q_from,i + wrap(q_d,i - q_from,i),
/// within π of `q_from` (rad); other joints are copied. Result in `out`.
#[inline]
pub fn shortest_path(
    mask: &[bool],
    q_from: &JointVector,
    q_d: &JointVector,
    out: &mut JointVector,
) {
    for i in 0..q_d.len() {
        out[i] = if mask[i] {
            q_from[i] + wrap_to_pi(q_d[i] - q_from[i])
        } else {
            q_d[i]
        };
    }
}

/// First-order filter of a joint target: q_f ← q_f + β (q_d - q_f), with
/// shortest-path steps for the joints in `mask` (β = 1 - exp(-Δt/T)).
#[inline]
pub fn filter_q_d(beta: Real, mask: &[bool], q_d: &JointVector, q_f: &mut JointVector) {
    for i in 0..q_d.len() {
        let step = if mask[i] {
            wrap_to_pi(q_d[i] - q_f[i])
        } else {
            q_d[i] - q_f[i]
        };
        q_f[i] += beta * step;
    }
}

/// First-order filter of a pose target: the position moves β of the way, the
/// orientation β of the rotation vector log(R_d R_fᵀ) (a geodesic step).
#[inline]
pub fn filter_x_d(beta: Real, x_d: &Isometry3, x_f: &mut Isometry3) {
    x_f.translation.vector += beta * (x_d.translation.vector - x_f.translation.vector);
    let r = rotation_vector(&(x_d.rotation * x_f.rotation.inverse()));
    x_f.rotation = UnitQuaternion::from_scaled_axis(r * beta) * x_f.rotation;
    // Keep the quaternion unit over millions of products.
    x_f.rotation.renormalize_fast();
}

/// Joint-limit push, added to `tau`: for a joint with finite limits whose
/// q_n is within `margin` (rad) of a limit, `stiffness (margin - distance)`
/// (Nm) away from it.
#[inline]
pub fn joint_limit_push(
    margin: Real,
    stiffness: Real,
    lower: &JointVector,
    upper: &JointVector,
    q_n: &JointVector,
    tau: &mut JointVector,
) {
    for i in 0..q_n.len() {
        let d_lower = q_n[i] - lower[i];
        if d_lower < margin {
            tau[i] += stiffness * (margin - d_lower);
        }
        let d_upper = upper[i] - q_n[i];
        if d_upper < margin {
            tau[i] -= stiffness * (margin - d_upper);
        }
    }
}

/// Null-space torque, added to `tau`: Nᵀ τ_0 with
/// τ_0 = -K (q_n - q_posture) - D q̇_n (Nm), N = I - J⁺ J and the damped
/// pseudo-inverse J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹, so Nᵀ τ_0 = τ_0 - Jᵀ (J Jᵀ + λ² I)⁻¹ J τ_0.
/// This is the static (not inertia-weighted) projector: it removes the part
/// of τ_0 that J would turn into a task-space wrench. Continuous joints in
/// `mask` use the shortest posture error. `tau_0` is scratch of length n.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn null_space_torque(
    j: &Jacobian,
    lambda: Real,
    stiffness: &JointVector,
    damping: &JointVector,
    mask: &[bool],
    q_posture: &JointVector,
    q_n: &JointVector,
    qd_n: &JointVector,
    tau_0: &mut JointVector,
    tau: &mut JointVector,
) {
    for i in 0..q_n.len() {
        let e = if mask[i] {
            wrap_to_pi(q_n[i] - q_posture[i])
        } else {
            q_n[i] - q_posture[i]
        };
        tau_0[i] = -stiffness[i] * e - damping[i] * qd_n[i];
    }
    null_space_apply(j, lambda, tau_0, tau);
}

/// τ += τ_0 - Jᵀ (J Jᵀ + λ² I)⁻¹ J τ_0.
#[inline]
fn null_space_apply(j: &Jacobian, lambda: Real, tau_0: &JointVector, tau: &mut JointVector) {
    // J Jᵀ summed column by column: `j * j.transpose()` would allocate.
    let mut a = Matrix6::identity() * (lambda * lambda);
    for c in 0..j.ncols() {
        let col = j.fixed_view::<6, 1>(0, c);
        a += col * col.transpose();
    }
    let mut y = Vector6::zeros();
    y.gemv(1.0, j, tau_0, 0.0);
    // J Jᵀ + λ² I is positive definite for λ > 0 (validated); only a
    // non-finite J could fail here, and then no null-space torque is added.
    let Some(ch) = a.cholesky() else { return };
    let z = ch.solve(&y);
    *tau += tau_0;
    tau.gemv_tr(-1.0, j, &z, 1.0);
}

/// Torque-rate limit: each τ_c,i moves at most `max_step_i` (Nm per cycle)
/// from `tau_prev_i`. Returns how many joints were limited.
#[inline]
pub fn torque_rate_limit(
    max_step: &JointVector,
    tau_prev: &JointVector,
    tau_c: &mut JointVector,
) -> usize {
    let mut limited = 0;
    for i in 0..tau_c.len() {
        let lo = tau_prev[i] - max_step[i];
        let hi = tau_prev[i] + max_step[i];
        if tau_c[i] < lo || tau_c[i] > hi {
            tau_c[i] = tau_c[i].clamp(lo, hi);
            limited += 1;
        }
    }
    limited
}

/// Torque limit: |τ_c,i| <= `max_i` (Nm). Returns how many joints were limited.
#[inline]
pub fn torque_limit(max: &JointVector, tau_c: &mut JointVector) -> usize {
    let mut limited = 0;
    for i in 0..tau_c.len() {
        if tau_c[i].abs() > max[i] {
            tau_c[i] = tau_c[i].clamp(-max[i], max[i]);
            limited += 1;
        }
    }
    limited
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_and_shortest_path() {
        assert!((wrap_to_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_to_pi(-0.3) + 0.3).abs() < 1e-15);
        let mut out = JointVector::zeros(2);
        shortest_path(
            &[true, false],
            &JointVector::from_vec(vec![3.0, 3.0]),
            &JointVector::from_vec(vec![-3.0, -3.0]),
            &mut out,
        );
        assert!((out[0] - (-3.0 + TAU)).abs() < 1e-12, "{out}");
        assert_eq!(out[1], -3.0);
    }

    #[test]
    fn limits_count_and_clamp() {
        let mut t = JointVector::from_vec(vec![5.0, -5.0, 0.5]);
        assert_eq!(torque_limit(&JointVector::from_element(3, 1.0), &mut t), 2);
        assert_eq!(t.as_slice(), &[1.0, -1.0, 0.5]);
        let mut t = JointVector::from_vec(vec![5.0, -5.0, 0.5]);
        assert_eq!(
            torque_rate_limit(
                &JointVector::from_element(3, 1.0),
                &JointVector::zeros(3),
                &mut t
            ),
            2
        );
        assert_eq!(t.as_slice(), &[1.0, -1.0, 0.5]);
    }

    #[test]
    fn limit_push_hand_numbers() {
        let lower = JointVector::from_vec(vec![-1.0, -1.0, Real::NEG_INFINITY]);
        let upper = JointVector::from_vec(vec![1.0, 1.0, Real::INFINITY]);
        let q = JointVector::from_vec(vec![-0.95, 0.98, 100.0]);
        let mut tau = JointVector::zeros(3);
        joint_limit_push(0.1, 50.0, &lower, &upper, &q, &mut tau);
        assert!((tau[0] - 50.0 * 0.05).abs() < 1e-12);
        assert!((tau[1] + 50.0 * 0.08).abs() < 1e-12);
        assert_eq!(tau[2], 0.0);
    }

    #[test]
    fn null_space_torque_makes_no_task_wrench() {
        // A 3-joint Jacobian of rank 2: the projected torque must make no
        // task-space wrench, J τ ≈ 0 (up to λ² / σ²).
        let mut j = Jacobian::zeros(3);
        j[(0, 0)] = 1.0;
        j[(0, 1)] = 0.5;
        j[(1, 1)] = 1.0;
        j[(1, 2)] = 0.3;
        let mut tau = JointVector::zeros(3);
        let mut tau_0 = JointVector::zeros(3);
        let ones = JointVector::from_element(3, 1.0);
        let q_n = JointVector::from_vec(vec![0.3, -0.2, 0.5]);
        null_space_torque(
            &j,
            1e-6,
            &ones,
            &ones,
            &[false; 3],
            &JointVector::zeros(3),
            &q_n,
            &JointVector::zeros(3),
            &mut tau_0,
            &mut tau,
        );
        let wrench_dirs = j.rows(0, 2) * &tau;
        assert!(
            wrench_dirs.norm() < 1e-6 * tau_0.norm().max(1.0),
            "{wrench_dirs}"
        );
        assert!(tau.norm() > 1e-3, "the null-space part of τ_0 survives");
    }
}
