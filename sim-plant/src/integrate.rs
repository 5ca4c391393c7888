//! One integration substep: semi-implicit (symplectic) Euler.
//!
//! Velocities are advanced with the accelerations at the start of the
//! substep, positions with the new velocities:
//! q̇⁺ = q̇ + h q̈(q, q̇, θ, θ̇), q⁺ = q + h q̇⁺ (and the same for θ).
//! For the spring–mass part this is symplectic: the energy error stays
//! bounded (it oscillates, O(h)) instead of drifting, and it is stable for
//! ω h < 2. The fastest Gen3 mode is checked at construction against
//! ω h ≤ [`crate::MAX_OMEGA_H`].
//!
//! Elastic mode: the link's velocity-product terms C(q, q̇) q̇ are evaluated at
//! the velocity predicted half a substep on, q̇ + ½ h q̈_prev. With the plain
//! lagged q̇ the configuration-dependent M(q) makes the scheme lose
//! symplecticity and the Gen3's energy drifts secularly (+5e-2 J in 10 s at
//! 10 kHz); with the prediction the error is a bounded ripple of ≈ 2e-2 J (drift −3e-3 J)
//! (see `tests/energy.rs`). Rigid mode keeps the plain scheme (it is the
//! MuJoCo-style Euler reference).

use crate::friction::karnopp;
use crate::plant::Plant;
use model::{ReferenceFrame, aba, crba, forward_kinematics, frame_jacobian, nonlinear_effects};

impl Plant {
    /// Advance by one substep h. `braked`: the brakes hold the motors.
    pub(crate) fn substep(&mut self, braked: bool) {
        let n = self.model.nq();
        let h = self.h;
        self.external_torque();
        if self.params.switches.rigid {
            self.substep_rigid(braked);
            return;
        }
        let s = &mut self.state;
        let ws = &mut self.ws;
        // Link side: M q̈ + C q̇ + g = τ_J + Jᵀ F_ext + τ_stop.
        for i in 0..n {
            let j = &self.params.joint[i];
            let tau_j =
                j.stiffness * (s.theta[i] - s.q[i]) + j.damping * (s.theta_dot[i] - s.qd[i]);
            s.tau_j[i] = tau_j;
            ws.tau_link[i] = tau_j
                + ws.jt_f[i]
                + stop_torque(s.q[i], s.qd[i], self.stops[i], &self.params.limits);
        }
        // Midpoint-predicted velocity for C(q, q̇) q̇ (module docs).
        for i in 0..n {
            ws.rhs[i] = s.qd[i] + 0.5 * h * ws.qdd[i];
        }
        let qdd = aba(&self.model, &mut self.data, &s.q, &ws.rhs, &ws.tau_link);
        ws.qdd.copy_from(qdd);
        // Motor side: B θ̈ + τ_J + τ_f(θ̇) = τ_m.
        for i in 0..n {
            if braked {
                s.theta_dot[i] = 0.0;
                ws.tau_f[i] = 0.0;
                continue;
            }
            let net = ws.tau_m[i] - s.tau_j[i];
            let v = s.theta_dot[i];
            let b = self.b[i];
            if self.params.switches.frictionless {
                ws.tau_f[i] = 0.0;
                s.theta_dot[i] = v + h * net / b;
                continue;
            }
            let f = karnopp(v, net, &self.friction[i]);
            ws.tau_f[i] = f.tau;
            s.theta_dot[i] = if f.stuck {
                0.0
            } else {
                settle(v, v + h * (net - f.tau) / b)
            };
        }
        for i in 0..n {
            s.qd[i] += h * ws.qdd[i];
            s.q[i] += h * s.qd[i];
            s.theta[i] += h * s.theta_dot[i];
        }
    }

    /// Rigid mode: θ = q, (M + B) q̈ + C q̇ + g + τ_f(q̇) = τ_m + Jᵀ F_ext + τ_stop.
    fn substep_rigid(&mut self, braked: bool) {
        let n = self.model.nq();
        let h = self.h;
        let s = &mut self.state;
        let ws = &mut self.ws;
        if braked {
            // The brakes hold motor and link, which are one body here.
            s.qd.fill(0.0);
            s.theta_dot.fill(0.0);
            ws.qdd.fill(0.0);
            ws.tau_f.fill(0.0);
            return;
        }
        let frictionless = self.params.switches.frictionless;
        ws.stuck.fill(false);
        if frictionless {
            ws.tau_f.fill(0.0);
        } else {
            // Stiction per joint against the net torque on that joint alone
            // (the inertial coupling to the other joints is ignored in the
            // stick test; rigid mode is a validation switch, the elastic
            // model has exact per-rotor stiction).
            let nle = nonlinear_effects(&self.model, &mut self.data, &s.q, &s.qd);
            for i in 0..n {
                let stop = stop_torque(s.q[i], s.qd[i], self.stops[i], &self.params.limits);
                let net = ws.tau_m[i] + ws.jt_f[i] + stop - nle[i];
                let f = karnopp(s.qd[i], net, &self.friction[i]);
                ws.tau_f[i] = f.tau;
                ws.stuck[i] = f.stuck;
            }
        }
        for i in 0..n {
            let stop = stop_torque(s.q[i], s.qd[i], self.stops[i], &self.params.limits);
            ws.tau_link[i] = ws.tau_m[i] - ws.tau_f[i] + ws.jt_f[i] + stop;
        }
        if self.params.switches.no_rotor_inertia {
            let qdd = aba(&self.model, &mut self.data, &s.q, &s.qd, &ws.tau_link);
            ws.qdd.copy_from(qdd);
        } else {
            // (M + B) q̈ = τ − (C q̇ + g): ABA cannot take the rotor inertia
            // (armature), so use CRBA, RNEA and an in-place Cholesky.
            let nle = nonlinear_effects(&self.model, &mut self.data, &s.q, &s.qd);
            for i in 0..n {
                ws.rhs[i] = ws.tau_link[i] - nle[i];
            }
            let m = crba(&self.model, &mut self.data, &s.q);
            ws.mass.copy_from(m);
            for i in 0..n {
                ws.mass[(i, i)] += self.b[i];
            }
            let ok = cholesky_solve_in_place(&mut ws.mass, &mut ws.rhs);
            debug_assert!(ok, "M + B is positive definite");
            ws.qdd.copy_from(&ws.rhs);
        }
        for i in 0..n {
            let v = s.qd[i];
            let vn = v + h * ws.qdd[i];
            s.qd[i] = if frictionless {
                vn
            } else if ws.stuck[i] {
                0.0
            } else {
                settle(v, vn)
            };
        }
        for i in 0..n {
            s.q[i] += h * s.qd[i];
            s.theta[i] = s.q[i];
            s.theta_dot[i] = s.qd[i];
        }
    }

    /// Jᵀ F_ext of the active wrench into `ws.jt_f` (zero without one), and
    /// count the wrench's remaining substeps down.
    fn external_torque(&mut self) {
        match &mut self.wrench {
            None => {}
            Some(w) => {
                forward_kinematics(&self.model, &mut self.data, &self.state.q);
                frame_jacobian(
                    &self.model,
                    &self.data,
                    w.frame,
                    ReferenceFrame::LocalWorldAligned,
                    &mut self.ws.jac,
                );
                self.ws.jt_f.gemv_tr(1.0, &self.ws.jac, &w.wrench, 0.0);
                w.substeps_left -= 1;
                if w.substeps_left == 0 {
                    self.wrench = None;
                }
                return;
            }
        }
        self.ws.jt_f.fill(0.0);
    }
}

/// New velocity after a friction-decelerated update: if `v_new` has crossed
/// zero from `v`, the motor came to rest inside the substep, so return 0
/// (friction cannot reverse a motion; the next substep's Karnopp test
/// decides whether it stays stuck).
#[inline]
fn settle(v: f64, v_new: f64) -> f64 {
    if v * v_new < 0.0 { 0.0 } else { v_new }
}

/// End-stop torque on a link at `q` (rad) moving at `qd` (rad/s) for stops
/// `(lower, upper)`: a spring from the stop, plus damping while pressing in;
/// never pulls the link into the stop.
#[inline]
pub(crate) fn stop_torque(
    q: f64,
    qd: f64,
    (lo, hi): (f64, f64),
    p: &crate::params::LimitParams,
) -> f64 {
    if q > hi {
        (-p.stiffness * (q - hi) - p.damping * qd).min(0.0)
    } else if q < lo {
        (p.stiffness * (lo - q) - p.damping * qd).max(0.0)
    } else {
        0.0
    }
}

/// Solve A x = b for symmetric positive-definite A in place: A becomes its
/// lower Cholesky factor, b becomes x. False if A is not positive definite.
/// No allocation (nalgebra's `Cholesky` takes the matrix by value).
pub(crate) fn cholesky_solve_in_place(
    a: &mut model::math::JointMatrix,
    b: &mut model::math::JointVector,
) -> bool {
    let n = b.len();
    for j in 0..n {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= a[(j, k)] * a[(j, k)];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[(j, j)] = d;
        for i in j + 1..n {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= a[(i, k)] * a[(j, k)];
            }
            a[(i, j)] = s / d;
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= a[(i, k)] * b[k];
        }
        b[i] = s / a[(i, i)];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= a[(k, i)] * b[k];
        }
        b[i] = s / a[(i, i)];
    }
    true
}
