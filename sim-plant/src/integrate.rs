//! Integration of one control period: `substeps` semi-implicit (symplectic)
//! Euler substeps of h = control_period / substeps.
//!
//! Velocities are advanced with the accelerations at the start of the
//! substep, positions with the new velocities:
//! q̇⁺ = q̇ + h q̈(q, q̇, θ, θ̇), q⁺ = q + h q̇⁺ (and the same for θ).
//! For the spring–mass part this is symplectic: the energy error stays
//! bounded (it oscillates, O(h)) instead of drifting, and it is stable for
//! ω h < 2. The fastest Gen3 mode is checked at construction against
//! ω h ≤ [`crate::MAX_OMEGA_H`].
//!
//! # Elastic plant, two schemes ([`Integrator`])
//!
//! The joint springs are stiff (ω up to ≈ 3.6e3 rad/s on the Gen3), so they
//! need the 0.1 ms substeps; the link's rigid-body dynamics
//! M(q) q̈ + C(q, q̇) q̇ + g(q) change on the time scale of the arm's motion
//! (q moves by at most q̇_max · 1 ms ≈ 1.4e-3 rad in a period), so they do not.
//!
//! - [`Integrator::MultiRate`] (default): the period's L substeps form one
//!   chunk (or several, below), and once per chunk the link side is
//!   evaluated at the state the chunk's substeps see on average: M(q_m) by
//!   CRBA, inverted once through its Cholesky factor, and the bias
//!   b = C(q_m, q̇_m) q̇_m + g(q_m) by RNEA (one call,
//!   [`model::crba_and_nonlinear_effects`]; and Jᵀ F_ext at q_m while a
//!   wrench acts). Each substep then takes q̈ = M(q_m)⁻¹ (τ_J + Jᵀ F_ext +
//!   τ_stop(q, q̇) − b) while the springs, the dampers, the end stops, the
//!   motors and their friction are evaluated at the substep's own state
//!   exactly as in the reference. Cost: one CRBA + one RNEA + one 7×7
//!   inverse per chunk plus an n² product per substep, instead of one ABA
//!   per substep.
//!
//!   Where: semi-implicit Euler evaluates substep j's forces at q_j and at
//!   the velocity half a substep before it plus h/2 of acceleration (the
//!   stored q̇ lags half a substep). Averaged over a chunk of duration τ that
//!   is q_m = q + ½(τ − h) q̇ + ½(½(τ − h))² a and q̇_m = q̇ + ½ τ a, with a
//!   the mean link acceleration of the previous chunk. (Centring q at
//!   q + ½ τ q̇ instead, half a substep late, made the free-fall energy
//!   drift −6e-2 J in 10 s even with one evaluation per substep.)
//!
//!   How many chunks: as many as it takes for the fastest joint, at its
//!   speed at the start of the period, to move at most
//!   `multi_rate_max_motion` (1 mrad) per chunk, at most one per substep;
//!   one chunk below 1 rad/s, two at the Gen3's 1.2–1.4 rad/s limits.
//!   [`crate::Plant::link_evaluations`] counts them.
//!
//!   Error: freezing M and b over a chunk is the midpoint rule for the link
//!   side, O(τ³) per chunk in the link force; what it misses is how the
//!   velocity-product terms vary with the springs' own ringing within the
//!   chunk, small on these joints. The stability limit is the reference's:
//!   the springs see the same M, evaluated up to half a period away.
//!   Measured against the reference with the Gen3 under the demo's
//!   compliant controller, joint step and push (`tests/tests/plant_accuracy.rs`):
//!   8.0e-7 rad of link position over 2 s (1.09 evaluations per period);
//!   the 10 s free-fall energy test of
//!   `tests/energy.rs` (joints at 6–16 rad/s) gives a drift of −3.1e-3 J and
//!   a ripple of 1.8e-2 J on 36.5 J, the reference −3.4e-3 J and 1.7e-2 J.
//! - [`Integrator::AbaPerSubstep`]: the articulated-body algorithm at every
//!   substep's own state. The link's velocity-product terms C(q, q̇) q̇ are
//!   evaluated at the velocity predicted half a substep on, q̇ + ½ h q̈_prev:
//!   with the plain lagged q̇ the configuration-dependent M(q) makes the
//!   scheme lose symplecticity and the Gen3's energy drifts secularly
//!   (+5e-2 J in 10 s at 10 kHz); with the prediction the error is a bounded
//!   ripple of ≈ 2e-2 J (drift −3e-3 J) (see `tests/energy.rs`).
//!
//! Rigid mode keeps the plain scheme with (M + B) q̈ = … by CRBA every
//! substep (it is the MuJoCo-style Euler reference).

use crate::friction::karnopp;
use crate::params::Integrator;
use crate::plant::Plant;
use model::math::JointMatrix;
use model::{
    ReferenceFrame, aba, crba, crba_and_nonlinear_effects, forward_kinematics, frame_jacobian,
    nonlinear_effects,
};

impl Plant {
    /// Advance the state by one control period with the motor torque in
    /// `ws.tau_m`. `braked`: the brakes hold the motors.
    pub(crate) fn integrate_period(&mut self, braked: bool) {
        let substeps = self.params.substeps;
        if self.params.switches.rigid {
            for _ in 0..substeps {
                self.external_torque();
                self.contact_torque_exact();
                self.substep_rigid(braked);
            }
        } else {
            match self.params.integrator {
                Integrator::AbaPerSubstep => {
                    for _ in 0..substeps {
                        self.external_torque();
                        self.contact_torque_exact();
                        self.substep_aba(braked);
                    }
                }
                Integrator::MultiRate => self.period_multi_rate(braked),
            }
        }
    }

    /// Multi-rate period: the substeps in chunks, each with the link side
    /// evaluated once at its predicted middle (module docs).
    fn period_multi_rate(&mut self, braked: bool) {
        let substeps = self.params.substeps;
        let dt = self.params.control_period;
        // How far the fastest joint moves in this period decides how many
        // evaluations it takes: one while it moves less than the tolerance.
        let v_max = self.state.qd.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let tol = self.params.multi_rate_max_motion;
        let chunks = ((v_max * dt / tol).ceil() as u32).clamp(1, substeps);
        let mut done = 0;
        for c in 1..=chunks {
            // Spread the substeps evenly over the chunks.
            let until = (u64::from(substeps) * u64::from(c) / u64::from(chunks)) as u32;
            let len = until - done;
            let tau = f64::from(len) * self.h;
            self.predict_mid(tau);
            self.evaluate_link_multi_rate();
            for i in 0..self.model.nq() {
                self.ws.qd_chunk[i] = self.state.qd[i];
            }
            if let Some(c) = &mut self.contacts {
                // The link-side call left the placements at q_m in `data`.
                c.prepare(&self.data, &self.ws.q_mid, &self.ws.qd_mid, tau);
            }
            for _ in 0..len {
                self.external_torque_multi_rate();
                if let Some(c) = &mut self.contacts {
                    c.torque(&self.state.q, &self.state.qd, &mut self.ws.tau_contact);
                }
                self.substep_multi_rate(braked);
            }
            for i in 0..self.model.nq() {
                self.ws.qdd_mean[i] = (self.state.qd[i] - self.ws.qd_chunk[i]) / tau;
            }
            done = until;
        }
    }

    /// The link state predicted `tau`/2 s on from now, from the current q, q̇
    /// and the mean acceleration of the last chunk, into `ws.q_mid`, `ws.qd_mid`.
    fn predict_mid(&mut self, tau: f64) {
        let half = 0.5 * tau;
        let hq = 0.5 * (tau - self.h);
        let s = &self.state;
        let ws = &mut self.ws;
        for i in 0..s.q.len() {
            let a = ws.qdd_mean[i];
            ws.q_mid[i] = s.q[i] + hq * s.qd[i] + 0.5 * hq * hq * a;
            ws.qd_mid[i] = s.qd[i] + half * a;
        }
    }

    /// M(q_m) factored into `ws.mass`, the bias into `ws.bias` and, while a
    /// wrench acts, Jᵀ F_ext into `ws.jt_f_period`, at `ws.q_mid`, `ws.qd_mid`.
    fn evaluate_link_multi_rate(&mut self) {
        self.link_evaluations += 1;
        let ws = &mut self.ws;
        let (m, b) = crba_and_nonlinear_effects(&self.model, &mut self.data, &ws.q_mid, &ws.qd_mid);
        ws.bias.copy_from(b);
        ws.mass.copy_from(m);
        let ok = spd_inverse(&mut ws.mass, &mut ws.l_inv, &mut ws.m_inv);
        debug_assert!(ok, "M(q) is positive definite");
        if let Some(w) = &self.wrench {
            // The combined call left the placements at q_m in `data`.
            frame_jacobian(
                &self.model,
                &self.data,
                w.frame,
                ReferenceFrame::LocalWorldAligned,
                &mut ws.jac,
            );
            ws.jt_f_period.gemv_tr(1.0, &ws.jac, &w.wrench, 0.0);
        }
    }

    /// Multi-rate: this substep's Jᵀ F_ext (the period's, while the wrench
    /// lasts; zero once it has ended) into `ws.jt_f`, counting it down.
    fn external_torque_multi_rate(&mut self) {
        match &mut self.wrench {
            None => self.ws.jt_f.fill(0.0),
            Some(w) => {
                self.ws.jt_f.copy_from(&self.ws.jt_f_period);
                w.substeps_left -= 1;
                if w.substeps_left == 0 {
                    self.wrench = None;
                }
            }
        }
    }

    /// Multi-rate elastic substep: link acceleration from the period's
    /// factored M(q_m) and bias, everything else at the substep's state.
    fn substep_multi_rate(&mut self, braked: bool) {
        let n = self.model.nq();
        let s = &mut self.state;
        let ws = &mut self.ws;
        // Equal-length slices: the loop runs without bounds checks.
        let (ks, ds) = (&self.ks[..n], &self.ds[..n]);
        let (q, qd) = (&s.q.as_slice()[..n], &s.qd.as_slice()[..n]);
        let (th, thd) = (&s.theta.as_slice()[..n], &s.theta_dot.as_slice()[..n]);
        let (jt_f, bias) = (&ws.jt_f.as_slice()[..n], &ws.bias.as_slice()[..n]);
        let tau_c = &ws.tau_contact.as_slice()[..n];
        let stops = &self.stops[..n];
        let tau_j_out = &mut s.tau_j.as_mut_slice()[..n];
        let rhs = &mut ws.rhs.as_mut_slice()[..n];
        let limits = &self.params.limits;
        for i in 0..n {
            let tau_j = ks[i] * (th[i] - q[i]) + ds[i] * (thd[i] - qd[i]);
            tau_j_out[i] = tau_j;
            rhs[i] =
                tau_j + jt_f[i] + tau_c[i] + stop_torque(q[i], qd[i], stops[i], limits) - bias[i];
        }
        // q̈ = M⁻¹ rhs: M⁻¹ is symmetric, so row i is column i, contiguous
        // in the column-major storage; one dot product per joint keeps each
        // sum in a register.
        let m_inv = ws.m_inv.as_slice();
        let qdd = &mut ws.qdd.as_mut_slice()[..n];
        for (a, col) in qdd.iter_mut().zip(m_inv.chunks_exact(n)) {
            *a = col.iter().zip(rhs.iter()).map(|(m, r)| m * r).sum();
        }
        self.motor_substep(braked);
        self.advance_positions();
    }

    /// Reference elastic substep: ABA at the substep's own state.
    fn substep_aba(&mut self, braked: bool) {
        let n = self.model.nq();
        let h = self.h;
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
                + ws.tau_contact[i]
                + stop_torque(s.q[i], s.qd[i], self.stops[i], &self.params.limits);
        }
        // Midpoint-predicted velocity for C(q, q̇) q̇ (module docs).
        for i in 0..n {
            ws.rhs[i] = s.qd[i] + 0.5 * h * ws.qdd[i];
        }
        let qdd = aba(&self.model, &mut self.data, &s.q, &ws.rhs, &ws.tau_link);
        ws.qdd.copy_from(qdd);
        self.motor_substep(braked);
        self.advance_positions();
    }

    /// Elastic motor side over one substep, with τ_J in `state.tau_j`:
    /// B θ̈ + τ_J + τ_f(θ̇) = τ_m, Karnopp stiction per rotor.
    fn motor_substep(&mut self, braked: bool) {
        let n = self.model.nq();
        let h = self.h;
        let s = &mut self.state;
        let ws = &mut self.ws;
        let tau_f = &mut ws.tau_f.as_mut_slice()[..n];
        let thd = &mut s.theta_dot.as_mut_slice()[..n];
        if braked {
            thd.fill(0.0);
            tau_f.fill(0.0);
            return;
        }
        let tau_m = &ws.tau_m.as_slice()[..n];
        let tau_j = &s.tau_j.as_slice()[..n];
        let b = &self.b.as_slice()[..n];
        if self.params.switches.frictionless {
            tau_f.fill(0.0);
            for i in 0..n {
                thd[i] += h * (tau_m[i] - tau_j[i]) / b[i];
            }
            return;
        }
        let friction = &self.friction[..n];
        for i in 0..n {
            let net = tau_m[i] - tau_j[i];
            let v = thd[i];
            let f = karnopp(v, net, &friction[i]);
            tau_f[i] = f.tau;
            thd[i] = if f.stuck {
                0.0
            } else {
                settle(v, v + h * (net - f.tau) / b[i])
            };
        }
    }

    /// Elastic: q̇ += h q̈, then q, θ with the new velocities.
    fn advance_positions(&mut self) {
        let h = self.h;
        let s = &mut self.state;
        let n = s.q.len();
        let qdd = &self.ws.qdd.as_slice()[..n];
        let thd = &s.theta_dot.as_slice()[..n];
        let qd = &mut s.qd.as_mut_slice()[..n];
        let q = &mut s.q.as_mut_slice()[..n];
        let th = &mut s.theta.as_mut_slice()[..n];
        for i in 0..n {
            qd[i] += h * qdd[i];
            q[i] += h * qd[i];
            th[i] += h * thd[i];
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
                let net = ws.tau_m[i] + ws.jt_f[i] + ws.tau_contact[i] + stop - nle[i];
                let f = karnopp(s.qd[i], net, &self.friction[i]);
                ws.tau_f[i] = f.tau;
                ws.stuck[i] = f.stuck;
            }
        }
        for i in 0..n {
            let stop = stop_torque(s.q[i], s.qd[i], self.stops[i], &self.params.limits);
            ws.tau_link[i] = ws.tau_m[i] - ws.tau_f[i] + ws.jt_f[i] + ws.tau_contact[i] + stop;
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

    /// The exact schemes' contact torque: the spheres at the substep's own
    /// state (kinematics, Jacobians, pairs) into `ws.tau_contact`.
    fn contact_torque_exact(&mut self) {
        if let Some(c) = &mut self.contacts {
            forward_kinematics(&self.model, &mut self.data, &self.state.q);
            c.prepare(&self.data, &self.state.q, &self.state.qd, self.h);
            c.torque(&self.state.q, &self.state.qd, &mut self.ws.tau_contact);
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
    a: &mut JointMatrix,
    b: &mut model::math::JointVector,
) -> bool {
    if !cholesky_factor_in_place(a) {
        return false;
    }
    let n = b.len();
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

/// Factor symmetric positive-definite A = L Lᵀ in place (L in the lower
/// triangle; the strict upper triangle is left as it was). False if A is not
/// positive definite.
pub(crate) fn cholesky_factor_in_place(a: &mut JointMatrix) -> bool {
    let n = a.nrows();
    // Column-major: (i, k) at i + k n. Slices let the loops run without
    // per-element bounds checks.
    let a = a.as_mut_slice();
    for j in 0..n {
        let mut d = a[j + j * n];
        for k in 0..j {
            d -= a[j + k * n] * a[j + k * n];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j + j * n] = d;
        for i in j + 1..n {
            let mut s = a[i + j * n];
            for k in 0..j {
                s -= a[i + k * n] * a[j + k * n];
            }
            a[i + j * n] = s / d;
        }
    }
    true
}

/// The inverse of symmetric positive-definite `a` into `inv`, through its
/// Cholesky factor: A = L Lᵀ ⇒ A⁻¹ = L⁻ᵀ L⁻¹. `a` is overwritten by L,
/// `l_inv` (scratch, n×n) by L⁻¹. False if `a` is not positive definite.
/// No allocation.
pub(crate) fn spd_inverse(
    a: &mut JointMatrix,
    l_inv: &mut JointMatrix,
    inv: &mut JointMatrix,
) -> bool {
    if !cholesky_factor_in_place(a) {
        return false;
    }
    let n = a.nrows();
    {
        let l = a.as_slice();
        let li = l_inv.as_mut_slice();
        li.fill(0.0);
        // Column j of L⁻¹ by forward substitution on e_j.
        for j in 0..n {
            li[j + j * n] = 1.0 / l[j + j * n];
            for i in j + 1..n {
                let mut s = 0.0;
                for k in j..i {
                    s += l[i + k * n] * li[k + j * n];
                }
                li[i + j * n] = -s / l[i + i * n];
            }
        }
    }
    // A⁻¹ = L⁻ᵀ L⁻¹: (i, j) = Σ_{k ≥ max(i, j)} L⁻¹(k, i) L⁻¹(k, j), lower
    // triangle computed, upper mirrored.
    let li = l_inv.as_slice();
    let out = inv.as_mut_slice();
    for j in 0..n {
        for i in j..n {
            let mut s = 0.0;
            for k in i..n {
                s += li[k + i * n] * li[k + j * n];
            }
            out[i + j * n] = s;
            out[j + i * n] = s;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::math::JointVector;

    #[test]
    fn the_spd_inverse_inverts_and_the_solve_solves() {
        // A random-ish SPD matrix: Bᵀ B + n I.
        let n = 7;
        let b = JointMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f64 * 0.1 - 0.5);
        let a = b.transpose() * &b + JointMatrix::identity(n, n) * n as f64;
        let (mut f, mut l_inv, mut inv) = (
            a.clone(),
            JointMatrix::zeros(n, n),
            JointMatrix::zeros(n, n),
        );
        assert!(spd_inverse(&mut f, &mut l_inv, &mut inv));
        let err = (&a * &inv - JointMatrix::identity(n, n)).abs().max();
        assert!(err < 1e-14, "A A^-1 - I = {err}");
        assert_eq!(inv, inv.transpose());
        let x = JointVector::from_fn(n, |i, _| i as f64 - 3.0);
        let mut rhs = &a * &x;
        let mut f = a.clone();
        assert!(cholesky_solve_in_place(&mut f, &mut rhs));
        assert!((rhs - x).abs().max() < 1e-13);
        // Not positive definite: refused.
        let mut bad = -a;
        assert!(!spd_inverse(&mut bad, &mut l_inv, &mut inv));
    }
}
