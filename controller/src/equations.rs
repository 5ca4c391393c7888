//! The compliant control law, equation by equation, as in "The control law"
//! of the design (the formulation's equations (1)–(7), (2') and (2.1')).
//!
//! Each function computes one quantity, is named for it and writes into a
//! buffer the caller owns, so nothing here allocates. Joint vectors have
//! length n (rad, rad/s, rad/s², Nm; m and N for prismatic joints); matrices
//! are n×n. [`crate::Controller::step`] composes them in this order:
//!
//! | eq. | function | quantity |
//! |---|---|---|
//! | (1) | [`tau_s_f`] | τ_s^f(t) = α τ_s^f(t-1) + (1-α) τ_s(t) |
//! | (2) | [`tau_task_joint`] | τ_task(t+1) = -K_p (q_n(t) - q_d - K_s⁻¹ g(q_s(t))) - K_d (q̇_n(t) - q̇_d) + g(q_s(t)) |
//! | (2') | [`x_n`] | x_n = FK(q_n), with J_n |
//! | | [`x_e`] | task error between x_n and x_d |
//! | (2.1') | [`tau_task_task`] | τ_task(t+1) = -J_nᵀ (K_tp x_e + K_td J_n q̇_n(t)) + g(q_s(t)) |
//! | (3) | [`qdd_n`] | q̈_n(t+1) = K_r⁻¹ (τ_task(t+1) - τ_s^f(t)) |
//! | (4) | [`qd_n`] | q̇_n(t+1) = q̇_n(t) + q̈_n(t+1) Δt |
//! | (5) | [`q_n`] | q_n(t+1) = q_n(t) + q̇_n(t+1) Δt |
//! | (6) | [`f`] | f(t+1) = K_r K_l ((q̇_n(t+1) - q̇_s(t)) + K_lp (q_n(t+1) - q_s(t))) |
//! | (7) | [`tau_c`] | τ_c(t+1) = τ_task(t+1) + f(t+1) |
//!
//! # Task-space error
//!
//! x_e = (p_n - p_d, log(R_n R_dᵀ)): the position difference of the task
//! frame's origin in world axes (m) and the rotation vector (axis × angle,
//! rad, angle in [0, π]) of the orientation error, also in world axes. It is
//! the rotation vector of R_dᵀ R_n mapped to world axes, since
//! log(R_n R_dᵀ) = R_d log(R_dᵀ R_n). J_n is the frame Jacobian at the task
//! frame origin in world-aligned axes (`ReferenceFrame::LocalWorldAligned`),
//! the axes x_e is in, so for small errors d(x_e)/dt = J_n q̇_n.
//!
//! With the rotation vector, the rotational block of K_tp is the true
//! rotational stiffness: a small rotation by θ about a world axis gives the
//! restoring moment K_tp θ. The quaternion-vector error used in franka_ros-
//! style controllers (the vector part of the error quaternion, sin(θ/2) times
//! the axis) is θ/2 at small angles, so the same K_tp there gives half the
//! stiffness; it also saturates, peaking at θ = π, where the rotation vector
//! keeps growing up to π.

use model::math::{
    Isometry3, Jacobian, JointMatrix, JointVector, Matrix6, Real, UnitQuaternion, Vector3, Vector6,
};
use model::{
    Data, FrameId, Model, ReferenceFrame, forward_kinematics, frame_jacobian, frame_placement,
};

/// Eq. (1): the filtered joint torque τ_s^f(t) = α τ_s^f(t-1) + (1-α) τ_s(t), Nm.
///
/// `tau_s_f` holds τ_s^f(t-1) on entry and τ_s^f(t) on return.
#[inline]
pub fn tau_s_f(alpha: Real, tau_s: &JointVector, tau_s_f: &mut JointVector) {
    tau_s_f.axpy(1.0 - alpha, tau_s, alpha);
}

/// Eq. (2): the joint-space task torque, Nm,
/// τ_task(t+1) = -K_p (q_n(t) - q_d - K_s⁻¹ g(q_s(t))) - K_d (q̇_n(t) - q̇_d) + g(q_s(t)).
///
/// `g` is g(q_s(t)); `ks_inv` is K_s⁻¹; `e` is scratch of length n.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn tau_task_joint(
    kp: &JointMatrix,
    kd: &JointMatrix,
    ks_inv: &JointMatrix,
    q_n: &JointVector,
    qd_n: &JointVector,
    q_d: &JointVector,
    qd_d: &JointVector,
    g: &JointVector,
    e: &mut JointVector,
    tau_task: &mut JointVector,
) {
    // e = q_n - q_d - K_s⁻¹ g
    e.copy_from(q_n);
    e.axpy(-1.0, q_d, 1.0);
    e.gemv(-1.0, ks_inv, g, 1.0);
    tau_task.copy_from(g);
    tau_task.gemv(-1.0, kp, e, 1.0);
    // e = q̇_n - q̇_d
    e.copy_from(qd_n);
    e.axpy(-1.0, qd_d, 1.0);
    tau_task.gemv(-1.0, kd, e, 1.0);
}

/// Eq. (2'): the nominal pose x_n = FK(q_n) of `frame` (world from frame) and
/// the Jacobian J_n (6×n, rows linear then angular, world-aligned axes at the
/// frame origin) into `j_n`. Uses `data` for the kinematics.
#[inline]
pub fn x_n(
    model: &Model,
    data: &mut Data,
    frame: FrameId,
    q_n: &JointVector,
    j_n: &mut Jacobian,
) -> Isometry3 {
    forward_kinematics(model, data, q_n);
    frame_jacobian(model, data, frame, ReferenceFrame::LocalWorldAligned, j_n);
    frame_placement(model, data, frame)
}

/// The task-space error x_e = (p_n - p_d in m, log(R_n R_dᵀ) in rad), world axes;
/// see the module docs for why the rotation vector.
#[inline]
pub fn x_e(x_n: &Isometry3, x_d: &Isometry3) -> Vector6 {
    let p = x_n.translation.vector - x_d.translation.vector;
    let r = rotation_vector(&(x_n.rotation * x_d.rotation.inverse()));
    Vector6::new(p.x, p.y, p.z, r.x, r.y, r.z)
}

/// Eq. (2.1'): the task-space task torque, Nm,
/// τ_task(t+1) = -J_nᵀ (K_tp x_e + K_td J_n q̇_n(t)) + g(q_s(t)).
#[inline]
pub fn tau_task_task(
    j_n: &Jacobian,
    ktp: &Matrix6,
    ktd: &Matrix6,
    x_e: &Vector6,
    qd_n: &JointVector,
    g: &JointVector,
    tau_task: &mut JointVector,
) {
    let mut xd_n = Vector6::zeros();
    xd_n.gemv(1.0, j_n, qd_n, 0.0);
    let w = ktp * x_e + ktd * xd_n;
    tau_task.copy_from(g);
    tau_task.gemv_tr(-1.0, j_n, &w, 1.0);
}

/// Eq. (3): the nominal motor acceleration q̈_n(t+1) = K_r⁻¹ (τ_task(t+1) - τ_s^f(t)), rad/s².
///
/// `e` is scratch of length n.
#[inline]
pub fn qdd_n(
    kr_inv: &JointMatrix,
    tau_task: &JointVector,
    tau_s_f: &JointVector,
    e: &mut JointVector,
    qdd_n: &mut JointVector,
) {
    e.copy_from(tau_task);
    e.axpy(-1.0, tau_s_f, 1.0);
    qdd_n.gemv(1.0, kr_inv, e, 0.0);
}

/// Eq. (4): q̇_n(t+1) = q̇_n(t) + q̈_n(t+1) Δt, rad/s. `qd_n` holds q̇_n(t) on entry.
#[inline]
pub fn qd_n(dt: Real, qdd_n: &JointVector, qd_n: &mut JointVector) {
    qd_n.axpy(dt, qdd_n, 1.0);
}

/// Eq. (5): q_n(t+1) = q_n(t) + q̇_n(t+1) Δt, rad. `q_n` holds q_n(t) on entry;
/// `qd_n` is q̇_n(t+1) (semi-implicit Euler, as the formulation writes it).
#[inline]
pub fn q_n(dt: Real, qd_n: &JointVector, q_n: &mut JointVector) {
    q_n.axpy(dt, qd_n, 1.0);
}

/// Eq. (6): the nominal friction, Nm,
/// f(t+1) = K_r K_l ((q̇_n(t+1) - q̇_s(t)) + K_lp (q_n(t+1) - q_s(t))).
///
/// `e1`, `e2` are scratch of length n.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn f(
    kr: &JointMatrix,
    kl: &JointMatrix,
    klp: &JointMatrix,
    qd_n: &JointVector,
    qd_s: &JointVector,
    q_n: &JointVector,
    q_s: &JointVector,
    e1: &mut JointVector,
    e2: &mut JointVector,
    f: &mut JointVector,
) {
    // e1 = q_n - q_s; e2 = (q̇_n - q̇_s) + K_lp e1
    e1.copy_from(q_n);
    e1.axpy(-1.0, q_s, 1.0);
    e2.copy_from(qd_n);
    e2.axpy(-1.0, qd_s, 1.0);
    e2.gemv(1.0, klp, e1, 1.0);
    // f = K_r (K_l e2)
    e1.gemv(1.0, kl, e2, 0.0);
    f.gemv(1.0, kr, e1, 0.0);
}

/// Eq. (7): the joint torque command τ_c(t+1) = τ_task(t+1) + f(t+1), Nm.
#[inline]
pub fn tau_c(tau_task: &JointVector, f: &JointVector, tau_c: &mut JointVector) {
    tau_c.copy_from(tau_task);
    *tau_c += f;
}

/// The rotation vector (axis × angle, rad, angle in [0, π]) of `q`: SO(3)'s
/// log map. Uses atan2 of the half angle, accurate at small angles where
/// `2 acos(w)` loses half the digits.
#[inline]
pub fn rotation_vector(q: &UnitQuaternion) -> Vector3 {
    let (mut w, mut v) = (q.w, q.imag());
    // q and -q are one rotation; w >= 0 picks the angle in [0, π].
    if w < 0.0 {
        w = -w;
        v = -v;
    }
    let s = v.norm();
    if s < Real::EPSILON {
        // θ ≈ 2 s / w: first order, the next term is O(s³).
        v * (2.0 / w)
    } else {
        v * (2.0 * s.atan2(w) / s)
    }
}
