//! Extension: the online trajectory generator behind every goal
//! (`[trajectory]`, on by default).
//!
//! A goal given to the law as it is makes eq. (2) or (2.1') jump its target,
//! which steps τ_c by K_p Δq (or K_tp Δx) in one period; a stream of goals
//! at 10–100 Hz (teleoperation, a learned policy, a ROS 2 planner) is then a
//! train of torque steps. With the trajectory on, the law tracks the output
//! of an online trajectory generator instead: Ruckig (the `rsruckig` crate,
//! a Rust port of Berscheid and Kröger's Ruckig), which plans, whenever a
//! goal arrives, the time-optimal motion **from the target's current
//! position, velocity and acceleration** to the goal's position and
//! velocity within per-axis velocity, acceleration and jerk limits. A new
//! goal while moving bends the motion, it does not restart it: position,
//! velocity and acceleration of the target stay continuous and its jerk
//! bounded, so τ_c changes by about the link inertia × the jerk limit × Δt
//! per period at most.
//!
//! What a goal may say ([`crate::Goal`]):
//! - the position (q_d, or the pose x_d);
//! - a target velocity (q̇_d, or the frame's linear and angular velocity):
//!   the stream's feed-forward. The target arrives with it and, if no next
//!   goal comes, goes on at it (Ruckig extrapolates at constant velocity
//!   after the planned motion) until the stream timeout;
//! - a time to be reached in, s: the motion takes at least this long (a
//!   goal of a stream sent at f Hz reaches its point in 1/f, not at once);
//!   the limits may make it longer, never shorter.
//!
//! A stream that stops: once no goal came for `trajectory.stream_timeout`
//! seconds while the target moves at a goal's velocity, the generator
//! re-plans to the last goal's position at rest, so the arm comes back to
//! rest there smoothly (a goal without velocity ends at rest anyway).
//!
//! - [`JointTrajectory`]: one degree of freedom per joint, phase
//!   synchronised (a far goal from rest is the straight line in joint
//!   space, the joints arriving together). Continuous joints with
//!   `[shortest_path]` on take the shorter way round.
//! - [`TaskTrajectory`]: the task frame's origin (3 axes, world) and its
//!   orientation as a rotation vector φ about a reference R_ref
//!   (R = exp(φ) R_ref, world axes, 3 axes). Each goal re-anchors R_ref at
//!   the current orientation, so φ starts at zero, where φ̇ is the angular
//!   velocity ω exactly (ω = J_l(φ) φ̇ with J_l the left Jacobian of SO(3),
//!   the identity at zero): the orientation and ω stay continuous across a
//!   goal; the angular acceleration takes J_l φ̈, dropping the J̇_l φ̇ term
//!   (of order |φ| |φ̇|², zero at φ = 0). The limits are per world axis: the
//!   speed of the origin can reach √3 × `max_linear_velocity` on a
//!   diagonal.
//!
//! Cost: planning (Ruckig's time-optimal profile per degree of freedom and
//! their synchronisation) runs once when a goal arrives, into a scratch
//! plan that becomes the followed one when it succeeds; every other period
//! samples the plan (nothing while holding). The worst case, a goal in
//! every period, is in the controller bench (`cargo bench -p controller
//! --bench step`).
//!
//! Construction allocates; planning and sampling allocate nothing (a
//! counting-allocator test covers streams of goals). One exception: when
//! Ruckig fails to plan it formats its message before our handler drops
//! it; such a goal is refused and the previous motion goes on.

use crate::equations::rotation_vector;
use crate::extensions::wrap_to_pi;
use model::math::{Isometry3, JointVector, Matrix3, Real, UnitQuaternion, Vector3};
use rsruckig::prelude::{
    InputParameter, Ruckig, RuckigError, RuckigErrorHandler, RuckigResult, Synchronization,
    Trajectory,
};

/// Ruckig's failures as errors whose message is dropped: the goal is
/// refused ([`PlanError`]) and the running motion continues. (Ruckig's own
/// `IgnoreErrorHandler` would let an invalid input through; its
/// `ThrowErrorHandler` copies the message, an allocation.)
#[derive(Debug, Default, Clone, Copy)]
struct Refuse;

impl RuckigErrorHandler for Refuse {
    fn handle_validation_error(_message: &str) -> Result<(), RuckigError> {
        Err(RuckigError::ValidationError(String::new()))
    }

    fn handle_calculator_error(_message: &str) -> Result<(), RuckigError> {
        Err(RuckigError::CalculatorError(String::new()))
    }
}

/// The generator found no motion to a goal (a numerical corner Ruckig
/// reports rather than violating a limit); the goal is refused and the
/// motion under way continues.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error(
    "the trajectory generator (Ruckig) found no motion to this goal within the [trajectory] limits ({result}); the previous motion goes on"
)]
pub struct PlanError {
    /// What Ruckig returned.
    pub result: &'static str,
}

fn plan_error(r: Result<RuckigResult, RuckigError>) -> Result<(), PlanError> {
    let result = match r {
        Ok(RuckigResult::Working | RuckigResult::Finished) => return Ok(()),
        Ok(RuckigResult::ErrorInvalidInput) | Err(RuckigError::ValidationError(_)) => {
            "invalid input"
        }
        Ok(RuckigResult::ErrorTrajectoryDuration) => "duration beyond its numerical range",
        Ok(RuckigResult::ErrorPositionalLimits) => "position limits",
        Ok(_) | Err(RuckigError::CalculatorError(_)) => "calculation failed",
    };
    Err(PlanError { result })
}

/// Per-axis limits of one generator, each > 0 (validated by the caller).
#[derive(Debug, Clone, PartialEq)]
pub struct AxisLimits {
    /// Peak velocity per axis (rad/s or m/s).
    pub velocity: JointVector,
    /// Peak acceleration per axis (rad/s² or m/s²).
    pub acceleration: JointVector,
    /// Peak jerk per axis (rad/s³ or m/s³).
    pub jerk: JointVector,
}

/// Limits of a task-space trajectory of the task frame, per world axis,
/// each > 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskLimits {
    /// Peak speed of the frame's origin along each world axis, m/s.
    pub linear_velocity: Real,
    /// Peak acceleration of the origin along each world axis, m/s².
    pub linear_acceleration: Real,
    /// Peak jerk of the origin along each world axis, m/s³.
    pub linear_jerk: Real,
    /// Peak angular speed of the frame about each world axis, rad/s.
    pub angular_velocity: Real,
    /// Peak angular acceleration about each world axis, rad/s².
    pub angular_acceleration: Real,
    /// Peak angular jerk about each world axis, rad/s³.
    pub angular_jerk: Real,
}

/// The generator of one space: Ruckig's calculator, its input (current
/// state, target, limits), the plan being followed and its clock, a
/// scratch plan to check a goal with, and the stream's clock.
#[derive(Debug, Clone)]
struct Otg<const DOF: usize> {
    otg: Ruckig<DOF, Refuse>,
    input: InputParameter<DOF>,
    /// The plan followed, sampled at `time` s since it was made.
    plan: Trajectory<DOF>,
    time: Real,
    /// A goal is planned here first; taken, it becomes `plan` (a swap, so
    /// a goal is planned once and a refused one leaves `plan` as it was).
    check: Trajectory<DOF>,
    n: usize,
    /// The target before the goal being checked ([`Otg::save`]).
    saved_p: Vec<Real>,
    saved_v: Vec<Real>,
    saved_d: Option<Real>,
    /// Held ([`Otg::hold`]) and no goal since: the state stays as it is.
    resting: bool,
    /// Seconds since the last goal.
    since_goal: Real,
    /// After this long without a goal a moving target re-plans to rest, s.
    stream_timeout: Real,
}

impl<const DOF: usize> Otg<DOF> {
    /// `DOF` 0: `n` axes on the heap (allocated here, reused after).
    fn new(n: usize, limits: &AxisLimits, dt: Real, stream_timeout: Real) -> Self {
        let dofs = (DOF == 0).then_some(n);
        let mut input = InputParameter::new(dofs);
        // Phase synchronisation: a rest-to-rest move is a straight line
        // (Ruckig falls back to time synchronisation where it cannot be).
        input.synchronization = Synchronization::Phase;
        for i in 0..n {
            input.max_velocity[i] = limits.velocity[i];
            input.max_acceleration[i] = limits.acceleration[i];
            input.max_jerk[i] = limits.jerk[i];
        }
        Self {
            otg: Ruckig::new(dofs, dt),
            input,
            plan: Trajectory::new(dofs),
            time: 0.0,
            check: Trajectory::new(dofs),
            n,
            saved_p: vec![0.0; n],
            saved_v: vec![0.0; n],
            saved_d: None,
            resting: true,
            since_goal: 0.0,
            stream_timeout,
        }
    }

    /// At rest at `x` (target too), or, with `v`, moving at `v` with zero
    /// acceleration and coming to rest at `x` (planned here).
    fn hold(&mut self, x: &[Real], v: Option<&[Real]>) {
        for i in 0..self.n {
            self.input.current_position[i] = x[i];
            self.input.current_velocity[i] = v.map_or(0.0, |v| v[i]);
            self.input.current_acceleration[i] = 0.0;
            self.input.target_position[i] = x[i];
            self.input.target_velocity[i] = 0.0;
            self.input.target_acceleration[i] = 0.0;
        }
        self.input.minimum_duration = None;
        self.since_goal = 0.0;
        self.resting = true;
        if v.is_some_and(|v| v.iter().any(|&x| x != 0.0)) && self.take().is_ok() {
            self.resting = false;
        }
    }

    /// Keep the target as now set (position, velocity, minimum duration)
    /// to restore it if a new one is refused.
    fn save(&mut self) {
        for i in 0..self.n {
            self.saved_p[i] = self.input.target_position[i];
            self.saved_v[i] = self.input.target_velocity[i];
        }
        self.saved_d = self.input.minimum_duration;
    }

    fn restore(&mut self) {
        for i in 0..self.n {
            self.input.target_position[i] = self.saved_p[i];
            self.input.target_velocity[i] = self.saved_v[i];
        }
        self.input.minimum_duration = self.saved_d;
    }

    /// Plan the target now in `input` from the current state; taken, it is
    /// the plan followed from now on (its clock at zero).
    fn take(&mut self) -> Result<(), PlanError> {
        plan_error(self.otg.calculate(&self.input, &mut self.check))?;
        core::mem::swap(&mut self.plan, &mut self.check);
        self.time = 0.0;
        Ok(())
    }

    /// Plan the goal now in `input` (`reach_in` s at least, 0: as fast as
    /// the limits allow); refused, the caller restores the target.
    fn goal(&mut self, reach_in: Real) -> Result<(), PlanError> {
        for i in 0..self.n {
            self.input.target_acceleration[i] = 0.0;
        }
        self.input.minimum_duration = (reach_in > 0.0).then_some(reach_in);
        self.take()?;
        self.since_goal = 0.0;
        self.resting = false;
        Ok(())
    }

    /// One period: the plan sampled Δt on becomes the current state. A
    /// moving target without a goal for the stream timeout is sent to rest
    /// at the last goal first.
    fn step(&mut self, dt: Real) {
        self.since_goal += dt;
        if self.since_goal >= self.stream_timeout
            && (0..self.n).any(|i| self.input.target_velocity[i] != 0.0)
        {
            self.save();
            for i in 0..self.n {
                self.input.target_velocity[i] = 0.0;
            }
            self.input.minimum_duration = None;
            if self.take().is_err() {
                self.restore();
            }
        }
        if self.resting {
            return;
        }
        self.time += dt;
        let inp = &mut self.input;
        self.plan.at_time(
            self.time,
            &mut Some(&mut inp.current_position),
            &mut Some(&mut inp.current_velocity),
            &mut Some(&mut inp.current_acceleration),
            &mut None,
            &mut Some(0),
        );
        // The plan of a goal at rest run out: the state is the goal from
        // now on (sampling it again would give the same numbers).
        if self.time >= self.plan.get_duration()
            && (0..self.n).all(|i| self.input.target_velocity[i] == 0.0)
        {
            self.resting = true;
        }
    }

    /// Whether the target is at rest on the goal: held, or the plan of the
    /// last goal (one without velocity) run out.
    fn is_done(&self) -> bool {
        (0..self.n).all(|i| self.input.target_velocity[i] == 0.0)
            && (self.resting || self.time >= self.plan.get_duration())
    }
}

/// The online trajectory generator of the joint targets: q, q̇, q̈ per
/// joint, rad (m for prismatic joints), continuous across goals.
#[derive(Debug, Clone)]
pub struct JointTrajectory {
    g: Otg<0>,
}

impl JointTrajectory {
    /// At rest at zero, with per-joint limits (one entry per joint, each
    /// positive, validated by the caller), for periods of `dt` s,
    /// re-planning to rest after `stream_timeout` s without a goal.
    /// Allocates.
    pub fn new(limits: &AxisLimits, dt: Real, stream_timeout: Real) -> Self {
        let n = limits.velocity.len();
        assert!(
            limits.acceleration.len() == n && limits.jerk.len() == n,
            "one limit per joint"
        );
        Self {
            g: Otg::new(n, limits, dt, stream_timeout),
        }
    }

    /// Stop at `q` (rad), at rest, or from `q` at `qd` (rad/s) coming to
    /// rest at `q` within the limits (a law switching to joint space keeps
    /// the arm's nominal velocity).
    pub fn hold(&mut self, q: &JointVector, qd: Option<&JointVector>) {
        self.g.hold(q.as_slice(), qd.map(|v| v.as_slice()));
    }

    /// Plan from the current point, with its velocity and acceleration, to
    /// `goal` (rad) reached with velocity `velocity` (rad/s; `None`: at
    /// rest) in at least `reach_in` s (0: as fast as the limits allow). The
    /// joints in `shortest` take the way within π. Refused (nothing
    /// changes) when Ruckig finds no motion. Allocates nothing.
    pub fn retarget(
        &mut self,
        goal: &[Real],
        velocity: Option<&[Real]>,
        reach_in: Real,
        shortest: &[bool],
    ) -> Result<(), PlanError> {
        self.g.save();
        for i in 0..self.g.n {
            let from = self.g.input.current_position[i];
            self.g.input.target_position[i] = if shortest[i] {
                from + wrap_to_pi(goal[i] - from)
            } else {
                goal[i]
            };
            self.g.input.target_velocity[i] = velocity.map_or(0.0, |v| v[i]);
        }
        let r = self.g.goal(reach_in);
        if r.is_err() {
            self.g.restore();
        }
        r
    }

    /// One period on: the next point, q (rad) and q̇ (rad/s), into `q`,
    /// `qd`.
    pub fn step(&mut self, dt: Real, q: &mut JointVector, qd: &mut JointVector) {
        self.g.step(dt);
        for i in 0..self.g.n {
            q[i] = self.g.input.current_position[i];
            qd[i] = self.g.input.current_velocity[i];
        }
    }

    /// The current point's acceleration, rad/s², joint `i`.
    pub fn acceleration(&self, i: usize) -> Real {
        self.g.input.current_acceleration[i]
    }

    /// Duration of the plan of the last goal, s, from when it was taken.
    pub fn duration(&self) -> Real {
        self.g.plan.get_duration()
    }

    /// Whether the goal is reached at rest.
    pub fn is_done(&self) -> bool {
        self.g.is_done()
    }
}

/// The online trajectory generator of the task frame's pose (world from
/// frame), continuous across goals in position, orientation and their
/// velocities.
#[derive(Debug, Clone)]
pub struct TaskTrajectory {
    g: Otg<6>,
    /// R_ref: the current orientation is exp(φ) R_ref, φ the generator's
    /// axes 3..6 (world axes).
    r_ref: UnitQuaternion,
    /// The pose of the current state (kept: a held target costs nothing).
    x: Isometry3,
}

impl TaskTrajectory {
    /// At rest at the identity pose, for periods of `dt` s, re-planning to
    /// rest after `stream_timeout` s without a goal. Allocates.
    pub fn new(limits: TaskLimits, dt: Real, stream_timeout: Real) -> Self {
        let l = &limits;
        let axes =
            |lin: Real, ang: Real| JointVector::from_fn(6, |i, _| if i < 3 { lin } else { ang });
        let axis_limits = AxisLimits {
            velocity: axes(l.linear_velocity, l.angular_velocity),
            acceleration: axes(l.linear_acceleration, l.angular_acceleration),
            jerk: axes(l.linear_jerk, l.angular_jerk),
        };
        Self {
            g: Otg::new(6, &axis_limits, dt, stream_timeout),
            r_ref: UnitQuaternion::identity(),
            x: Isometry3::identity(),
        }
    }

    /// Stop at `x`, at rest.
    pub fn hold(&mut self, x: &Isometry3) {
        self.r_ref = x.rotation;
        let p = x.translation.vector;
        self.g.hold(&[p.x, p.y, p.z, 0.0, 0.0, 0.0], None);
        self.x = *x;
    }

    /// Plan from the current pose, with its velocity and acceleration, to
    /// `goal` reached with `velocity` (linear m/s, angular rad/s, world
    /// axes; `None`: at rest) in at least `reach_in` s (0: as fast as the
    /// limits allow). Refused (nothing changes) when Ruckig finds no
    /// motion. Allocates nothing.
    pub fn retarget(
        &mut self,
        goal: &Isometry3,
        velocity: Option<(Vector3, Vector3)>,
        reach_in: Real,
    ) -> Result<(), PlanError> {
        self.g.save();
        let before = (self.g.input.clone_state(), self.r_ref);
        // Re-anchor at the current orientation: φ = 0, φ̇ = ω, φ̈ ≈ ω̇.
        let phi = self.axes(3);
        let jl = left_jacobian(&phi);
        let w = jl * self.rates(3, Rate::Velocity);
        let wd = jl * self.rates(3, Rate::Acceleration);
        self.r_ref = UnitQuaternion::from_scaled_axis(phi) * self.r_ref;
        let inp = &mut self.g.input;
        for k in 0..3 {
            inp.current_position[3 + k] = 0.0;
            inp.current_velocity[3 + k] = w[k];
            inp.current_acceleration[3 + k] = wd[k];
        }
        let phi_goal = rotation_vector(&(goal.rotation * self.r_ref.inverse()));
        let (v, w_goal) = velocity.unwrap_or((Vector3::zeros(), Vector3::zeros()));
        let phid_goal = left_jacobian_inverse(&phi_goal) * w_goal;
        let p = goal.translation.vector;
        for k in 0..3 {
            inp.target_position[k] = p[k];
            inp.target_velocity[k] = v[k];
            inp.target_position[3 + k] = phi_goal[k];
            inp.target_velocity[3 + k] = phid_goal[k];
        }
        let r = self.g.goal(reach_in);
        if r.is_err() {
            self.g.input.restore_state(&before.0);
            self.r_ref = before.1;
            self.g.restore();
        }
        r
    }

    /// One period on.
    pub fn step(&mut self, dt: Real) {
        let moving = !self.g.resting;
        self.g.step(dt);
        if moving || !self.g.resting {
            let p = self.axes(0);
            let r = UnitQuaternion::from_scaled_axis(self.axes(3)) * self.r_ref;
            self.x = Isometry3::from_parts(p.into(), r);
        }
    }

    /// The pose now (world from task frame).
    pub fn pose(&self) -> Isometry3 {
        self.x
    }

    /// The frame's velocity now: (linear m/s, angular rad/s), world axes.
    pub fn velocity(&self) -> (Vector3, Vector3) {
        let w = left_jacobian(&self.axes(3)) * self.rates(3, Rate::Velocity);
        (self.rates(0, Rate::Velocity), w)
    }

    /// Duration of the plan of the last goal, s, from when it was taken.
    pub fn duration(&self) -> Real {
        self.g.plan.get_duration()
    }

    /// Whether the goal is reached at rest.
    pub fn is_done(&self) -> bool {
        self.g.is_done()
    }

    fn axes(&self, from: usize) -> Vector3 {
        let c = &self.g.input.current_position;
        Vector3::new(c[from], c[from + 1], c[from + 2])
    }

    fn rates(&self, from: usize, rate: Rate) -> Vector3 {
        let c = match rate {
            Rate::Velocity => &self.g.input.current_velocity,
            Rate::Acceleration => &self.g.input.current_acceleration,
        };
        Vector3::new(c[from], c[from + 1], c[from + 2])
    }
}

#[derive(Clone, Copy)]
enum Rate {
    Velocity,
    Acceleration,
}

/// The current state of a 6-axis input, to undo a refused re-anchoring.
trait SaveState {
    fn clone_state(&self) -> [[Real; 6]; 3];
    fn restore_state(&mut self, s: &[[Real; 6]; 3]);
}

impl SaveState for InputParameter<6> {
    fn clone_state(&self) -> [[Real; 6]; 3] {
        [
            core::array::from_fn(|i| self.current_position[i]),
            core::array::from_fn(|i| self.current_velocity[i]),
            core::array::from_fn(|i| self.current_acceleration[i]),
        ]
    }

    fn restore_state(&mut self, s: &[[Real; 6]; 3]) {
        self.current_position.copy_from_slice(&s[0]);
        self.current_velocity.copy_from_slice(&s[1]);
        self.current_acceleration.copy_from_slice(&s[2]);
    }
}

/// φ×, the cross-product matrix of φ.
fn hat(phi: &Vector3) -> Matrix3 {
    Matrix3::new(
        0.0, -phi.z, phi.y, //
        phi.z, 0.0, -phi.x, //
        -phi.y, phi.x, 0.0,
    )
}

/// J_l(φ), the left Jacobian of SO(3): ω = J_l(φ) φ̇ for R = exp(φ) R_ref,
/// I + (1 − cos θ)/θ² φ× + (θ − sin θ)/θ³ φ×² with φ× the cross-product
/// matrix of φ (series below 1e-4 rad).
pub fn left_jacobian(phi: &Vector3) -> Matrix3 {
    let t = phi.norm();
    let k = hat(phi);
    let (a, b) = if t < 1e-4 {
        (0.5 - t * t / 24.0, 1.0 / 6.0 - t * t / 120.0)
    } else {
        ((1.0 - t.cos()) / (t * t), (t - t.sin()) / (t * t * t))
    };
    Matrix3::identity() + k * a + k * k * b
}

/// J_l(φ)⁻¹: I − ½ φ× + (1/θ² − (1 + cos θ)/(2 θ sin θ)) φ×² (series
/// below 1e-4 rad; θ < π, as a rotation vector's angle is at most π).
pub fn left_jacobian_inverse(phi: &Vector3) -> Matrix3 {
    let t = phi.norm();
    let k = hat(phi);
    let c = if t < 1e-4 {
        1.0 / 12.0 + t * t / 720.0
    } else if (std::f64::consts::PI - t).abs() < 1e-9 {
        1.0 / (t * t)
    } else {
        1.0 / (t * t) - (1.0 + t.cos()) / (2.0 * t * t.sin())
    };
    Matrix3::identity() - k * 0.5 + k * k * c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_left_jacobian_and_its_inverse_are_inverse_and_match_the_derivative() {
        for phi in [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1e-6, -2e-6, 3e-7),
            Vector3::new(0.3, -0.2, 0.9),
            Vector3::new(2.0, 1.0, -0.5),
        ] {
            let prod = left_jacobian(&phi) * left_jacobian_inverse(&phi);
            assert!((prod - Matrix3::identity()).norm() < 1e-12, "{phi}: {prod}");
            // ω from a finite difference of exp(φ + h φ̇) against J_l φ̇.
            let phid = Vector3::new(0.2, 0.5, -0.1);
            let h = 1e-6;
            let r0 = UnitQuaternion::from_scaled_axis(phi);
            let r1 = UnitQuaternion::from_scaled_axis(phi + phid * h);
            let w_fd = rotation_vector(&(r1 * r0.inverse())) / h;
            let w = left_jacobian(&phi) * phid;
            assert!((w - w_fd).norm() < 1e-5, "{phi}: {w} vs {w_fd}");
        }
    }
}
