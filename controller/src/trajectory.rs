//! Extension: minimum-jerk setpoint trajectories (`[trajectory]`, off by
//! default).
//!
//! A far setpoint given to the law as it is makes eq. (2) or (2.1') jump its
//! target, which steps τ_c by K_p Δq (or K_tp Δx) in one period. With the
//! trajectory on, a new goal is instead reached along the minimum-jerk
//! (quintic) profile from the current target,
//!
//! s(τ) = 10 τ³ − 15 τ⁴ + 6 τ⁵, τ = t / T ∈ [0, 1],
//!
//! which starts and ends with zero velocity and acceleration. Its peaks
//! are ṡ = 15/8 at τ = ½ ([`PEAK_VELOCITY`]) and |s̈| = 10/√3 at
//! τ = ½ ∓ √3/6 ([`PEAK_ACCELERATION`]), so a move of Δ over T has peak
//! velocity 15/8 · Δ/T and peak acceleration 10/√3 · Δ/T². The duration
//! is the smallest T that keeps both within the limits ([`duration`]).
//!
//! - [`JointTrajectory`]: every joint on the profile with one T, the
//!   slowest joint's, so the joints start and arrive together (the path is
//!   the straight line in joint space). Continuous joints with
//!   `[shortest_path]` on take the shorter way round.
//! - [`TaskTrajectory`]: the task frame's origin on the straight line from
//!   start to goal, its orientation on the slerp from start to goal
//!   (R(s) = exp(s r) R_0 with r = log(R_goal R_0ᵀ), the rotation vector of
//!   [`crate::equations::rotation_vector`], angle ≤ π), one T for both.
//!
//! # A new goal while moving
//!
//! A new goal starts a new profile from the current interpolated point, at
//! rest: the position of the target is continuous, its velocity steps from
//! the old profile's (at most the velocity limit) to zero and its
//! acceleration likewise. In joint space the law uses the velocity as q̇_d,
//! so the step shows as at most K_d · max_joint_velocity in τ_task (the
//! Gen3 defaults: 2 Nm·s/rad · 0.5 rad/s = 1 Nm), once; the task law
//! (2.1') uses no ẋ_d, so there only the target's derivative is
//! discontinuous, never the target. Chosen over a blend (a quintic from the
//! current velocity and acceleration) because a blend bends the task path
//! off the straight line and the slerp, and its peaks have no closed form,
//! so its duration needs a search; restarting keeps the duration exact and
//! within the limits for every segment.
//!
//! # Where it acts
//!
//! [`crate::Controller`] samples the trajectory each step, before eq. (2)
//! or (2.1'): the point is the q_d (with its velocity as q̇_d) or the x_d
//! the law tracks. A setpoint's own q̇_d is checked but not used while the
//! trajectory is on (the trajectory arrives at rest). With it on,
//! `[setpoint_step]` refuses no far setpoint (the reach and joint-limit
//! checks stay), and `[setpoint_filter]` must be off (both shape a far
//! setpoint; configuring both is refused).
//!
//! Off by default in the library; the controller node turns it on for real
//! hardware backends, where a target step would jerk the arm.
//!
//! Construction allocates; planning and sampling allocate nothing.

use crate::equations::rotation_vector;
use crate::extensions::wrap_to_pi;
use model::math::{Isometry3, JointVector, Real, UnitQuaternion, Vector3};

/// Peak of ṡ over τ ∈ [0, 1] (at τ = ½), dimensionless: a move of Δ in T
/// peaks at `PEAK_VELOCITY * Δ / T`.
pub const PEAK_VELOCITY: Real = 15.0 / 8.0;

/// Peak of |s̈| over τ ∈ [0, 1] (at τ = ½ ∓ √3/6), 10/√3, dimensionless:
/// a move of Δ in T peaks at `PEAK_ACCELERATION * Δ / T²`.
pub const PEAK_ACCELERATION: Real = 5.773_502_691_896_258;

/// The normalised minimum-jerk profile at τ (clamped to [0, 1]):
/// (s, ds/dτ, d²s/dτ²).
#[inline]
pub fn profile(tau: Real) -> (Real, Real, Real) {
    let t = tau.clamp(0.0, 1.0);
    let t2 = t * t;
    let t3 = t2 * t;
    let s = t3 * (10.0 + t * (-15.0 + 6.0 * t));
    let ds = 30.0 * t2 * (1.0 - t) * (1.0 - t);
    let dds = 60.0 * t * (1.0 + t * (-3.0 + 2.0 * t));
    (s, ds, dds)
}

/// The smallest duration T, s, of a minimum-jerk move of `distance` (rad
/// or m, sign ignored) whose peak velocity is at most `max_velocity` and
/// peak acceleration at most `max_acceleration` (units per s and s², > 0):
/// max(15/8 · Δ/v, √(10/√3 · Δ/a)).
#[inline]
pub fn duration(distance: Real, max_velocity: Real, max_acceleration: Real) -> Real {
    let d = distance.abs();
    let t_v = PEAK_VELOCITY * d / max_velocity;
    let t_a = (PEAK_ACCELERATION * d / max_acceleration).sqrt();
    t_v.max(t_a)
}

/// Where a profile of duration `duration` is after `elapsed` seconds:
/// (s, ṡ in 1/s). A zero duration is finished.
#[inline]
fn scale(elapsed: Real, duration: Real) -> (Real, Real) {
    if elapsed >= duration {
        return (1.0, 0.0);
    }
    let (s, ds, _) = profile(elapsed / duration);
    (s, ds / duration)
}

/// A synchronised minimum-jerk joint trajectory: q(t) = q_0 + Δ s(t/T),
/// q̇(t) = Δ ṡ(t/T) / T, per joint rad (m for prismatic joints).
#[derive(Debug, Clone)]
pub struct JointTrajectory {
    max_velocity: JointVector,
    max_acceleration: JointVector,
    start: JointVector,
    delta: JointVector,
    /// The goal as reached: the goal itself, or for a shortest-path joint
    /// `start + delta` (an equivalent of it).
    end: JointVector,
    duration: Real,
    elapsed: Real,
}

impl JointTrajectory {
    /// At rest at zero, with per-joint limits: rad/s (m/s) and rad/s²
    /// (m/s²), every entry > 0 (validated by the caller). Allocates.
    pub fn new(max_velocity: JointVector, max_acceleration: JointVector) -> Self {
        let n = max_velocity.len();
        assert_eq!(
            max_acceleration.len(),
            n,
            "one acceleration limit per joint"
        );
        Self {
            max_velocity,
            max_acceleration,
            start: JointVector::zeros(n),
            delta: JointVector::zeros(n),
            end: JointVector::zeros(n),
            duration: 0.0,
            elapsed: 0.0,
        }
    }

    /// Stop at `q` (rad), at rest: the next sample is `q`, velocity zero.
    pub fn hold(&mut self, q: &JointVector) {
        self.start.copy_from(q);
        self.end.copy_from(q);
        self.delta.fill(0.0);
        self.duration = 0.0;
        self.elapsed = 0.0;
    }

    /// Plan from the current point (at rest) to `goal` (rad): the joints in
    /// `shortest` take the way within π. Allocates nothing.
    pub fn retarget(&mut self, goal: &[Real], shortest: &[bool]) {
        let (s, _) = scale(self.elapsed, self.duration);
        let mut t = 0.0;
        for i in 0..goal.len() {
            // The current point becomes the start.
            let from = if s >= 1.0 {
                self.end[i]
            } else {
                self.start[i] + self.delta[i] * s
            };
            self.start[i] = from;
            let d = if shortest[i] {
                wrap_to_pi(goal[i] - from)
            } else {
                goal[i] - from
            };
            self.delta[i] = d;
            self.end[i] = if shortest[i] { from + d } else { goal[i] };
            t = duration(d, self.max_velocity[i], self.max_acceleration[i]).max(t);
        }
        self.duration = t;
        self.elapsed = 0.0;
    }

    /// The point at the current time: q (rad) and q̇ (rad/s) into `q`, `qd`.
    pub fn sample(&self, q: &mut JointVector, qd: &mut JointVector) {
        let (s, sd) = scale(self.elapsed, self.duration);
        if s >= 1.0 {
            q.copy_from(&self.end);
            qd.fill(0.0);
            return;
        }
        for i in 0..q.len() {
            q[i] = self.start[i] + self.delta[i] * s;
            qd[i] = self.delta[i] * sd;
        }
    }

    /// Move time on by `dt`, s.
    pub fn advance(&mut self, dt: Real) {
        self.elapsed = (self.elapsed + dt).min(self.duration);
    }

    /// T of the current move, s (0 when holding).
    pub fn duration(&self) -> Real {
        self.duration
    }

    /// Time since the move began, s (at most T).
    pub fn elapsed(&self) -> Real {
        self.elapsed
    }

    /// Whether the goal is reached (the point is the goal, at rest).
    pub fn is_done(&self) -> bool {
        self.elapsed >= self.duration
    }
}

/// Limits of a task-space trajectory of the task frame, each > 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskLimits {
    /// Peak speed of the frame's origin, m/s.
    pub linear_velocity: Real,
    /// Peak acceleration of the frame's origin, m/s².
    pub linear_acceleration: Real,
    /// Peak angular speed of the frame, rad/s.
    pub angular_velocity: Real,
    /// Peak angular acceleration of the frame, rad/s².
    pub angular_acceleration: Real,
}

/// A minimum-jerk pose trajectory of the task frame (world from frame):
/// p(t) = p_0 + Δp s, R(t) = exp(s r) R_0, one T for both.
#[derive(Debug, Clone)]
pub struct TaskTrajectory {
    limits: TaskLimits,
    start: Isometry3,
    end: Isometry3,
    /// Δp, m, world axes.
    dp: Vector3,
    /// r = log(R_end R_startᵀ), rad, world axes.
    r: Vector3,
    duration: Real,
    elapsed: Real,
}

impl TaskTrajectory {
    /// At rest at the identity pose.
    pub fn new(limits: TaskLimits) -> Self {
        Self {
            limits,
            start: Isometry3::identity(),
            end: Isometry3::identity(),
            dp: Vector3::zeros(),
            r: Vector3::zeros(),
            duration: 0.0,
            elapsed: 0.0,
        }
    }

    /// Stop at `x`, at rest.
    pub fn hold(&mut self, x: &Isometry3) {
        self.start = *x;
        self.end = *x;
        self.dp = Vector3::zeros();
        self.r = Vector3::zeros();
        self.duration = 0.0;
        self.elapsed = 0.0;
    }

    /// Plan from the current pose (at rest) to `goal`.
    pub fn retarget(&mut self, goal: &Isometry3) {
        let from = self.pose();
        self.start = from;
        self.end = *goal;
        self.dp = goal.translation.vector - from.translation.vector;
        self.r = rotation_vector(&(goal.rotation * from.rotation.inverse()));
        let l = &self.limits;
        self.duration = duration(self.dp.norm(), l.linear_velocity, l.linear_acceleration).max(
            duration(self.r.norm(), l.angular_velocity, l.angular_acceleration),
        );
        self.elapsed = 0.0;
    }

    /// The pose at the current time (world from task frame).
    pub fn pose(&self) -> Isometry3 {
        let (s, _) = scale(self.elapsed, self.duration);
        if s >= 1.0 {
            return self.end;
        }
        let mut x = self.start;
        x.translation.vector += self.dp * s;
        x.rotation = UnitQuaternion::from_scaled_axis(self.r * s) * self.start.rotation;
        x
    }

    /// The frame's velocity at the current time: (linear m/s, angular
    /// rad/s), world axes.
    pub fn velocity(&self) -> (Vector3, Vector3) {
        let (_, sd) = scale(self.elapsed, self.duration);
        (self.dp * sd, self.r * sd)
    }

    /// Move time on by `dt`, s.
    pub fn advance(&mut self, dt: Real) {
        self.elapsed = (self.elapsed + dt).min(self.duration);
    }

    /// T of the current move, s (0 when holding).
    pub fn duration(&self) -> Real {
        self.duration
    }

    /// Whether the goal is reached.
    pub fn is_done(&self) -> bool {
        self.elapsed >= self.duration
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_peaks_are_the_constants() {
        let (_, v, _) = profile(0.5);
        assert!((v - PEAK_VELOCITY).abs() < 1e-12);
        let (_, _, a) = profile(0.5 - 3f64.sqrt() / 6.0);
        assert!((a - PEAK_ACCELERATION).abs() < 1e-12, "{a}");
        assert!((PEAK_ACCELERATION - 10.0 / 3f64.sqrt()).abs() < 1e-15);
        assert_eq!(profile(0.0), (0.0, 0.0, 0.0));
        assert_eq!(profile(1.0), (1.0, 0.0, 0.0));
    }
}
