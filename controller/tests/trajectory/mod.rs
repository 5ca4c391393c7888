//! The minimum-jerk setpoint trajectory (`[trajectory]`): the profile's
//! endpoints, peaks and synchronisation, its configuration, and the Gen3
//! controller following far setpoints on a rigid frictionless model arm
//! with a far smaller period-to-period τ_c step than without it.

mod closed_loop;

use controller::trajectory::{
    JointTrajectory, PEAK_ACCELERATION, PEAK_VELOCITY, TaskLimits, TaskTrajectory, duration,
};
use controller::{
    ConfigError, Controller, ControllerConfig, Reading, Setpoint, SetpointError, TrajectorySwitch,
    equations,
};
use model::math::{Isometry3, JointVector, UnitQuaternion, Vector3};
use model::{Data, Model, crba, nonlinear_effects};
use nalgebra::{DMatrix, DVector, Translation3};

const DT: f64 = 0.001;
/// A pose of the Gen3 away from its joint limits and singularities, rad.
const HOME: [f64; 7] = [0.0, 0.26, std::f64::consts::PI, -2.27, 0.0, 0.96, 1.57];

fn jv(x: &[f64]) -> JointVector {
    JointVector::from_column_slice(x)
}

/// Sample a joint trajectory every `DT` until done: (q, q̇) per sample.
fn run_joint(t: &mut JointTrajectory, n: usize) -> Vec<(JointVector, JointVector)> {
    let (mut q, mut qd) = (JointVector::zeros(n), JointVector::zeros(n));
    let mut out = Vec::new();
    loop {
        t.sample(&mut q, &mut qd);
        out.push((q.clone(), qd.clone()));
        if t.is_done() {
            return out;
        }
        t.advance(DT);
    }
}

#[test]
fn duration_is_the_smaller_of_the_two_bounds_and_the_peaks_are_the_quintics() {
    // Velocity-bound: 15/8 * 1.5 / 0.5 = 5.625 s > sqrt(10/√3 * 1.5 / 1) = 2.94 s.
    assert!((duration(1.5, 0.5, 1.0) - 5.625).abs() < 1e-12);
    // Acceleration-bound: sqrt(10/√3 * 0.1 / 0.1) = 2.40 s > 15/8 * 0.1 / 0.5.
    assert!((duration(-0.1, 0.5, 0.1) - PEAK_ACCELERATION.sqrt()).abs() < 1e-12);
    assert_eq!(duration(0.0, 0.5, 1.0), 0.0);
    assert_eq!(PEAK_VELOCITY, 1.875);
}

#[test]
fn joint_profile_starts_and_ends_at_rest_on_the_points() {
    let lim = JointVector::from_element(3, 0.5);
    let mut t = JointTrajectory::new(lim.clone(), JointVector::from_element(3, 1.0));
    let q0 = jv(&[0.1, -0.2, 0.3]);
    let goal = [0.6, -0.2, -0.4];
    t.hold(&q0);
    t.retarget(&goal, &[false; 3]);
    let samples = run_joint(&mut t, 3);
    let (first, first_v) = &samples[0];
    assert_eq!(first, &q0);
    assert_eq!(first_v, &JointVector::zeros(3));
    let (last, last_v) = samples.last().unwrap();
    assert_eq!(last.as_slice(), &goal, "the goal exactly");
    assert_eq!(last_v, &JointVector::zeros(3));
    // Zero acceleration at both ends: the velocity one period in is O(dt²).
    let v1 = samples[1].1.amax();
    let v_end = samples[samples.len() - 2].1.amax();
    assert!(v1 < 1e-4 && v_end < 1e-4, "{v1} {v_end}");
    // A zero move is done at once.
    t.retarget(&goal, &[false; 3]);
    assert!(t.is_done() && t.duration() == 0.0);
}

#[test]
fn joint_peaks_stay_within_the_limits_the_slowest_joint_reaches_one_and_all_are_synchronised() {
    let v_max = jv(&[0.5, 0.5, 1.0, 0.2]);
    let a_max = jv(&[1.0, 0.1, 1.0, 1.0]);
    let mut t = JointTrajectory::new(v_max.clone(), a_max.clone());
    let q0 = jv(&[0.0, 0.5, -1.0, 0.2]);
    let goal = [1.5, 0.3, 0.0, 0.1];
    t.hold(&q0);
    t.retarget(&goal, &[false; 4]);
    let per_joint: Vec<f64> = (0..4)
        .map(|i| duration(goal[i] - q0[i], v_max[i], a_max[i]))
        .collect();
    let slowest = per_joint.iter().cloned().fold(0.0, f64::max);
    assert_eq!(t.duration(), slowest, "T is the slowest joint's");
    let samples = run_joint(&mut t, 4);
    // Every joint: peak |q̇| and |q̈| (finite differences of q̇) within limits.
    let mut peak_v = [0.0f64; 4];
    let mut peak_a = [0.0f64; 4];
    for w in samples.windows(2) {
        for i in 0..4 {
            peak_v[i] = peak_v[i].max(w[1].1[i].abs());
            peak_a[i] = peak_a[i].max(((w[1].1[i] - w[0].1[i]) / DT).abs());
        }
    }
    for i in 0..4 {
        assert!(
            peak_v[i] <= v_max[i] * (1.0 + 1e-9),
            "joint {i}: {}",
            peak_v[i]
        );
        assert!(
            peak_a[i] <= a_max[i] * (1.0 + 1e-3),
            "joint {i}: {}",
            peak_a[i]
        );
    }
    // Joint 0 (1.5 rad at 0.5 rad/s) sets T, and reaches its velocity limit.
    assert!(peak_v[0] > 0.5 * (1.0 - 1e-4), "{}", peak_v[0]);
    // Synchronised: every joint is the same fraction of its way at every sample.
    for (q, _) in &samples {
        let s0 = (q[0] - q0[0]) / (goal[0] - q0[0]);
        for i in 1..4 {
            let si = (q[i] - q0[i]) / (goal[i] - q0[i]);
            assert!((si - s0).abs() < 1e-12, "joint {i}: {si} vs {s0}");
        }
    }
}

#[test]
fn continuous_joints_take_the_short_way_round() {
    let one = JointVector::from_element(2, 1.0);
    let mut t = JointTrajectory::new(one.clone(), one);
    t.hold(&jv(&[3.0, 3.0]));
    t.retarget(&[-3.0, -3.0], &[true, false]);
    let samples = run_joint(&mut t, 2);
    let (q, _) = samples.last().unwrap();
    // Joint 0 goes up through π to -3 + 2π; joint 1 the whole 6 rad down.
    assert!((q[0] - (-3.0 + std::f64::consts::TAU)).abs() < 1e-12, "{q}");
    assert_eq!(q[1], -3.0);
    assert!(samples.iter().all(|(q, _)| q[0] >= 3.0 - 1e-12));
}

#[test]
fn a_new_goal_while_moving_starts_from_the_current_point() {
    let (v, a) = (
        JointVector::from_element(1, 0.5),
        JointVector::from_element(1, 1.0),
    );
    let mut t = JointTrajectory::new(v, a);
    t.hold(&jv(&[0.0]));
    t.retarget(&[1.0], &[false]);
    let (mut q, mut qd) = (JointVector::zeros(1), JointVector::zeros(1));
    let half = (t.duration() / 2.0 / DT) as usize;
    for _ in 0..half {
        t.advance(DT);
    }
    t.sample(&mut q, &mut qd);
    let (q_mid, qd_mid) = (q[0], qd[0]);
    assert!(qd_mid > 0.4, "moving: {qd_mid}");
    t.retarget(&[0.0], &[false]);
    t.sample(&mut q, &mut qd);
    // Position continuous, velocity steps to zero (the documented choice).
    assert_eq!(q[0], q_mid);
    assert_eq!(qd[0], 0.0);
    assert!((t.duration() - duration(q_mid, 0.5, 1.0)).abs() < 1e-12);
}

fn task_limits() -> TaskLimits {
    TaskLimits {
        linear_velocity: 0.1,
        linear_acceleration: 0.5,
        angular_velocity: 0.5,
        angular_acceleration: 1.0,
    }
}

#[test]
fn task_profile_is_a_straight_line_and_a_slerp_within_the_limits() {
    let l = task_limits();
    let mut t = TaskTrajectory::new(l);
    let x0 = Isometry3::from_parts(
        Translation3::new(0.5, 0.0, 0.4),
        UnitQuaternion::from_euler_angles(3.0, 0.1, 0.0),
    );
    let goal = Isometry3::from_parts(
        Translation3::new(0.4, 0.25, 0.3),
        UnitQuaternion::from_euler_angles(2.5, -0.3, 0.4),
    );
    t.hold(&x0);
    t.retarget(&goal);
    let dp = goal.translation.vector - x0.translation.vector;
    let angle = x0.rotation.angle_to(&goal.rotation);
    let expected = duration(dp.norm(), l.linear_velocity, l.linear_acceleration).max(duration(
        angle,
        l.angular_velocity,
        l.angular_acceleration,
    ));
    assert_eq!(t.duration(), expected);
    assert_eq!(t.pose(), x0);
    let (mut peak_v, mut peak_w, mut peak_a) = (0.0f64, 0.0f64, 0.0f64);
    let mut prev_v = Vector3::zeros();
    loop {
        let x = t.pose();
        let (v, w) = t.velocity();
        // On the line from x0 to the goal.
        let off = x.translation.vector - x0.translation.vector;
        assert!(off.cross(&dp).norm() < 1e-12, "off the line: {off}");
        // On the geodesic: R R0ᵀ turns about the same axis, angle s·θ.
        let s = off.norm() / dp.norm();
        let partial = x0.rotation.angle_to(&x.rotation);
        assert!(
            (partial - s * angle).abs() < 1e-9,
            "{partial} vs {}",
            s * angle
        );
        assert!(x.rotation.angle_to(&goal.rotation) <= (1.0 - s) * angle + 1e-9);
        peak_v = peak_v.max(v.norm());
        peak_w = peak_w.max(w.norm());
        peak_a = peak_a.max((v - prev_v).norm() / DT);
        prev_v = v;
        if t.is_done() {
            break;
        }
        t.advance(DT);
    }
    assert_eq!(t.pose(), goal);
    assert!(peak_v <= l.linear_velocity * (1.0 + 1e-9), "{peak_v}");
    assert!(peak_w <= l.angular_velocity * (1.0 + 1e-9), "{peak_w}");
    assert!(peak_a <= l.linear_acceleration * (1.0 + 1e-3), "{peak_a}");
    // The binding limit here is the linear speed: reached.
    assert!(peak_v > l.linear_velocity * (1.0 - 1e-4), "{peak_v}");
}

// ---- configuration ----

fn gen3(toml: &str) -> ControllerConfig {
    ControllerConfig::gen3_default()
        .merged_with_toml(toml)
        .unwrap()
}

const ON: &str = "[trajectory]\nenabled = true\n";

#[test]
fn filter_and_trajectory_together_are_refused() {
    let c = gen3("[trajectory]\nenabled = true\n[setpoint_filter]\nenabled = true\n");
    let e = Controller::new(&c, Model::gen3()).unwrap_err();
    assert!(matches!(e, ConfigError::Exclusive { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("trajectory.enabled") && msg.contains("setpoint_filter.enabled"),
        "{msg}"
    );
}

#[test]
fn bad_limits_name_the_key_the_value_and_the_range() {
    for (toml, field, value) in [
        (
            "max_joint_velocity = 0.0",
            "trajectory.max_joint_velocity",
            "0",
        ),
        (
            "max_joint_acceleration = [1, 1, 1, -2, 1, 1, 1]",
            "trajectory.max_joint_acceleration[3]",
            "-2",
        ),
        (
            "max_linear_velocity = -0.1",
            "trajectory.max_linear_velocity",
            "-0.1",
        ),
        (
            "max_linear_acceleration = 0.0",
            "trajectory.max_linear_acceleration",
            "0",
        ),
        (
            "max_angular_velocity = -1.0",
            "trajectory.max_angular_velocity",
            "-1",
        ),
        (
            "max_angular_acceleration = 0.0",
            "trajectory.max_angular_acceleration",
            "0",
        ),
    ] {
        let c = gen3(&format!("{ON}{toml}\n"));
        let e = Controller::new(&c, Model::gen3()).unwrap_err();
        let msg = e.to_string();
        assert!(
            matches!(e, ConfigError::OutOfRange { field: ref f, .. } if f == field),
            "{toml}: {e:?}"
        );
        assert!(msg.contains(value) && msg.contains("> 0"), "{msg}");
    }
    let c = gen3(&format!("{ON}max_joint_velocity = [1.0, 2.0]\n"));
    let e = Controller::new(&c, Model::gen3()).unwrap_err();
    assert!(
        matches!(e, ConfigError::WrongSize { ref field, .. } if field == "trajectory.max_joint_velocity"),
        "{e:?}"
    );
    // Off: the limits are not checked (like every other extension);
    // "auto" (the default) may turn it on, so they are.
    let c = gen3("[trajectory]\nenabled = false\nmax_joint_velocity = 0.0\n");
    assert!(Controller::new(&c, Model::gen3()).is_ok());
    let c = gen3("[trajectory]\nmax_joint_velocity = 0.0\n");
    assert!(Controller::new(&c, Model::gen3()).is_err());
}

// ---- the Gen3 controller on a rigid frictionless arm ----
