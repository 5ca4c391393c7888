//! The online trajectory generator (`[trajectory]`, Ruckig): far goals from
//! rest within the limits and synchronised, goals that arrive while
//! moving (continuous state, bounded jerk), goals with a velocity and a
//! time to be reached in, a stream that stops, its configuration, and the
//! Gen3 controller following far goals on a rigid frictionless model arm
//! with a far smaller period-to-period τ_c step than without it.

mod closed_loop;

use controller::trajectory::{AxisLimits, JointTrajectory, TaskLimits, TaskTrajectory};
use controller::{
    ConfigError, Controller, ControllerConfig, Goal, Reading, Setpoint, SetpointError, equations,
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

fn limits(n: usize, v: f64, a: f64, j: f64) -> AxisLimits {
    AxisLimits {
        velocity: JointVector::from_element(n, v),
        acceleration: JointVector::from_element(n, a),
        jerk: JointVector::from_element(n, j),
    }
}

/// Step a joint trajectory `steps` periods: (q, q̇, q̈) per period.
fn run_joint(t: &mut JointTrajectory, n: usize, steps: usize) -> Vec<[JointVector; 3]> {
    let (mut q, mut qd) = (JointVector::zeros(n), JointVector::zeros(n));
    (0..steps)
        .map(|_| {
            t.step(DT, &mut q, &mut qd);
            let a = JointVector::from_fn(n, |i, _| t.acceleration(i));
            [q.clone(), qd.clone(), a]
        })
        .collect()
}

/// Largest |x_i| over the samples of component `k` (0 q, 1 q̇, 2 q̈).
fn peak(s: &[[JointVector; 3]], k: usize, i: usize) -> f64 {
    s.iter().map(|x| x[k][i].abs()).fold(0.0, f64::max)
}

/// Largest |Δq̈_i| / Δt over consecutive samples: the jerk, rad/s³.
fn peak_jerk(s: &[[JointVector; 3]], i: usize) -> f64 {
    s.windows(2)
        .map(|w| (w[1][2][i] - w[0][2][i]).abs() / DT)
        .fold(0.0, f64::max)
}

#[test]
fn a_far_goal_from_rest_ends_at_rest_on_it_within_the_limits_and_the_joints_arrive_together() {
    let (v, a, j) = (0.5, 1.0, 10.0);
    let mut t = JointTrajectory::new(&limits(3, v, a, j), DT, 0.2);
    let q0 = jv(&[0.1, -0.2, 0.3]);
    let goal = [0.9, -0.2, -0.1];
    t.hold(&q0, None);
    t.retarget(&goal, None, 0.0, &[false; 3]).unwrap();
    let s = run_joint(&mut t, 3, 4000);
    let end = s.last().unwrap();
    for i in 0..3 {
        assert!(
            (end[0][i] - goal[i]).abs() < 1e-9,
            "joint {i}: {}",
            end[0][i]
        );
        assert!(end[1][i].abs() < 1e-9 && end[2][i].abs() < 1e-9);
        assert!(peak(&s, 1, i) <= v * (1.0 + 1e-9), "v {}", peak(&s, 1, i));
        assert!(peak(&s, 2, i) <= a * (1.0 + 1e-9), "a {}", peak(&s, 2, i));
        assert!(
            peak_jerk(&s, i) <= j * (1.0 + 1e-6),
            "j {}",
            peak_jerk(&s, i)
        );
    }
    assert!(t.is_done());
    // Time-optimal for the longest joint (0.8 rad at 0.5 / 1 / 10):
    // t = v/a + a/j + d/v = 0.5 + 0.1 + 1.6 = 2.2 s.
    assert!((t.duration() - 2.2).abs() < 1e-6, "{}", t.duration());
    // Phase synchronised: the point stays on the straight line q0 → goal.
    for x in &s {
        let f = (x[0][0] - q0[0]) / (goal[0] - q0[0]);
        let on_line = q0[2] + f * (goal[2] - q0[2]);
        assert!((x[0][2] - on_line).abs() < 1e-9, "{} vs {on_line}", x[0][2]);
        assert_eq!(x[0][1], q0[1]);
    }
}

#[test]
fn continuous_joints_take_the_short_way_round() {
    let mut t = JointTrajectory::new(&limits(1, 1.0, 3.0, 30.0), DT, 0.2);
    t.hold(&jv(&[3.0]), None);
    // 3.0 → -3.0 is 0.28 rad across ±π, 6 rad the other way.
    t.retarget(&[-3.0], None, 0.0, &[true]).unwrap();
    let s = run_joint(&mut t, 1, 2000);
    let end = s.last().unwrap()[0][0];
    assert!((end - (-3.0 + std::f64::consts::TAU)).abs() < 1e-9, "{end}");
    assert!(s.iter().all(|x| x[0][0] >= 3.0 - 1e-12));
}

#[test]
fn a_new_goal_while_moving_continues_from_the_current_state_not_from_rest() {
    let (v, a, j) = (1.0, 3.0, 30.0);
    let mut t = JointTrajectory::new(&limits(2, v, a, j), DT, 0.2);
    t.hold(&jv(&[0.0, 0.0]), None);
    t.retarget(&[1.0, 0.5], None, 0.0, &[false; 2]).unwrap();
    let mut s = run_joint(&mut t, 2, 400);
    let moving = s.last().unwrap().clone();
    assert!(moving[1][0] > 0.5, "moving at {}", moving[1][0]);
    // Back the other way: the state goes on from where it is.
    t.retarget(&[-0.5, 0.2], None, 0.0, &[false; 2]).unwrap();
    s.extend(run_joint(&mut t, 2, 3000));
    for i in 0..2 {
        // Position, velocity and acceleration continuous: jerk bounded
        // across the new goal too.
        assert!(
            peak_jerk(&s, i) <= j * (1.0 + 1e-6),
            "j {}",
            peak_jerk(&s, i)
        );
        assert!(peak(&s, 1, i) <= v * (1.0 + 1e-9));
        assert!(peak(&s, 2, i) <= a * (1.0 + 1e-9));
    }
    let end = &s.last().unwrap()[0];
    assert!(
        (end[0] + 0.5).abs() < 1e-9 && (end[1] - 0.2).abs() < 1e-9,
        "{end}"
    );
}

#[test]
fn a_goal_with_a_velocity_is_passed_at_it_and_a_stopped_stream_comes_to_rest_at_the_last_goal() {
    let timeout = 1.0;
    let mut t = JointTrajectory::new(&limits(1, 1.0, 3.0, 30.0), DT, timeout);
    t.hold(&jv(&[0.0]), None);
    t.retarget(&[0.1], Some(&[0.3]), 0.0, &[false]).unwrap();
    let s = run_joint(&mut t, 1, 3000);
    // Reached well before the timeout, then on at 0.3 rad/s until it.
    let reached = s.iter().position(|x| x[0][0] >= 0.1).unwrap();
    assert!(reached < 500, "{reached}");
    let at = (timeout / DT) as usize - 2;
    assert!((s[at][1][0] - 0.3).abs() < 1e-9, "{}", s[at][1][0]);
    // After the timeout it turns back to the last goal and rests there.
    let end = s.last().unwrap();
    assert!(
        (end[0][0] - 0.1).abs() < 1e-9 && end[1][0].abs() < 1e-12,
        "{:?}",
        end
    );
    assert!(peak_jerk(&s, 0) <= 30.0 * (1.0 + 1e-6));
    assert!(t.is_done());
}

#[test]
fn a_time_to_be_reached_in_stretches_the_motion_and_the_limits_can_stretch_it_further() {
    let mut t = JointTrajectory::new(&limits(1, 1.0, 3.0, 30.0), DT, 0.2);
    t.hold(&jv(&[0.0]), None);
    t.retarget(&[0.05], None, 1.5, &[false]).unwrap();
    assert!((t.duration() - 1.5).abs() < 1e-9, "{}", t.duration());
    let s = run_joint(&mut t, 1, 1600);
    let reached = s
        .iter()
        .position(|x| (x[0][0] - 0.05).abs() < 1e-9)
        .unwrap();
    assert!((reached as f64 * DT - 1.5).abs() < 2.0 * DT, "{reached}");
    // 2 rad cannot be done in 0.1 s: the limits set the time.
    t.retarget(&[2.0], None, 0.1, &[false]).unwrap();
    assert!(t.duration() > 2.0, "{}", t.duration());
}

fn task_limits() -> TaskLimits {
    TaskLimits {
        linear_velocity: 0.25,
        linear_acceleration: 1.0,
        linear_jerk: 10.0,
        angular_velocity: 1.0,
        angular_acceleration: 3.0,
        angular_jerk: 30.0,
    }
}

#[test]
fn a_task_goal_is_a_straight_line_and_a_rotation_about_one_axis_within_the_limits() {
    let l = task_limits();
    let mut t = TaskTrajectory::new(l, DT, 0.2);
    let x0 = Isometry3::from_parts(
        Translation3::new(0.4, 0.1, 0.3),
        UnitQuaternion::from_euler_angles(0.2, -0.1, 0.5),
    );
    let mut goal = x0;
    goal.translation.vector += Vector3::new(0.2, -0.1, 0.05);
    let axis = Vector3::new(0.3, 0.5, -0.8).normalize();
    goal.rotation = UnitQuaternion::from_scaled_axis(axis * 0.6) * x0.rotation;
    t.hold(&x0);
    t.retarget(&goal, None, 0.0).unwrap();
    let dp = goal.translation.vector - x0.translation.vector;
    let (mut peak_v, mut peak_w) = (0.0f64, 0.0f64);
    for _ in 0..5000 {
        t.step(DT);
        let x = t.pose();
        let d = x.translation.vector - x0.translation.vector;
        // On the line: no component across Δp.
        assert!((d - dp * (d.dot(&dp) / dp.norm_squared())).norm() < 1e-9);
        // About one axis: the rotation from x0 is about `axis`.
        let r = (x.rotation * x0.rotation.inverse()).scaled_axis();
        assert!(r.cross(&axis).norm() < 1e-9, "{r}");
        let (v, w) = t.velocity();
        peak_v = v.amax().max(peak_v);
        peak_w = w.amax().max(peak_w);
    }
    assert!(peak_v <= l.linear_velocity * (1.0 + 1e-9), "{peak_v}");
    assert!(peak_w <= l.angular_velocity * (1.0 + 1e-6), "{peak_w}");
    let x = t.pose();
    assert!((x.translation.vector - goal.translation.vector).norm() < 1e-9);
    assert!(x.rotation.angle_to(&goal.rotation) < 1e-9);
    assert!(t.is_done());
}

#[test]
fn task_goals_while_turning_keep_the_orientation_and_the_angular_velocity_continuous() {
    let mut t = TaskTrajectory::new(task_limits(), DT, 0.2);
    t.hold(&Isometry3::identity());
    let turn = |a: f64| {
        Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.0),
            UnitQuaternion::from_euler_angles(a, 0.5 * a, 0.0),
        )
    };
    let (mut prev, mut prev_w) = (t.pose(), t.velocity().1);
    let (mut max_dr, mut max_dw) = (0.0f64, 0.0f64);
    for k in 1..3000 {
        if k % 33 == 0 {
            // A stream of goals along a turn, each re-anchoring φ.
            t.retarget(&turn(0.6 * (k as f64 * DT * 2.0).sin()), None, 0.0)
                .unwrap();
        }
        t.step(DT);
        let (x, w) = (t.pose(), t.velocity().1);
        max_dr = max_dr.max(x.rotation.angle_to(&prev.rotation));
        max_dw = max_dw.max((w - prev_w).amax());
        prev = x;
        prev_w = w;
    }
    // At most 1 rad/s (√3 on a diagonal) for 1 ms; the angular velocity
    // changes by at most √3 · 3 rad/s² per ms plus the dropped J̇ term.
    assert!(max_dr < 1.8e-3, "{max_dr}");
    assert!(max_dw < 6e-3, "{max_dw}");
}

#[test]
fn goals_with_a_velocity_over_the_limit_or_a_bad_time_are_refused_and_change_nothing() {
    let model = Model::gen3();
    let mut c = Controller::new(&ControllerConfig::gen3_default(), model).unwrap();
    let (q_s, zero) = (HOME.to_vec(), vec![0.0; 7]);
    c.start(&Reading {
        q_s: &q_s,
        qd_s: &zero,
        tau_s: &zero,
    })
    .unwrap();
    let mut qd = vec![0.0; 7];
    qd[3] = 1.2;
    let e = c
        .set_setpoint(&Setpoint::Joint {
            q_d: &q_s,
            qd_d: Some(&qd),
        })
        .unwrap_err();
    assert!(
        matches!(
            e,
            SetpointError::OverTrajectoryLimit {
                field: "qd_d",
                index: 3,
                ..
            }
        ),
        "{e:?}"
    );
    let msg = e.to_string();
    assert!(
        msg.contains("1.2") && msg.contains("trajectory.max_joint_velocity"),
        "{msg}"
    );
    for bad in [-0.1, f64::NAN, 1e9] {
        let g = Goal {
            reach_in: bad,
            ..Goal::now(Setpoint::Joint {
                q_d: &q_s,
                qd_d: None,
            })
        };
        let e = c.set_goal(&g).unwrap_err();
        assert!(matches!(e, SetpointError::ReachIn { .. }), "{e:?}");
        assert!(e.to_string().contains("reach_in"), "{e}");
    }
    let x = c.output().x_n;
    let g = Goal {
        task_velocity: Some((Vector3::new(0.0, 0.3, 0.0), Vector3::zeros())),
        ..Goal::now(Setpoint::Task {
            position: Vector3::new(0.3, 0.0, 0.5),
            orientation: *x.rotation.quaternion(),
        })
    };
    let e = c.set_goal(&g).unwrap_err();
    assert!(
        matches!(
            e,
            SetpointError::OverTrajectoryLimit {
                field: "linear_velocity",
                index: 1,
                ..
            }
        ),
        "{e:?}"
    );
    // Nothing changed: still holding in joint space at the start.
    assert_eq!(c.mode(), controller::Mode::Joint);
}

// ---- configuration ----

fn gen3(toml: &str) -> ControllerConfig {
    ControllerConfig::gen3_default()
        .merged_with_toml(toml)
        .unwrap()
}

const ON: &str = "[trajectory]\nenabled = true\n";
const OFF: &str = "[trajectory]\nenabled = false\n";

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
        ("max_joint_jerk = -3.0", "trajectory.max_joint_jerk", "-3"),
        ("max_linear_jerk = 0.0", "trajectory.max_linear_jerk", "0"),
        (
            "max_angular_jerk = -1.0",
            "trajectory.max_angular_jerk",
            "-1",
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
    // Off: the limits are not checked (like every other extension); on
    // (the default), they are.
    let c = gen3("[trajectory]\nenabled = false\nmax_joint_velocity = 0.0\n");
    assert!(Controller::new(&c, Model::gen3()).is_ok());
    let c = gen3("[trajectory]\nmax_joint_velocity = 0.0\n");
    assert!(Controller::new(&c, Model::gen3()).is_err());
    // The timeout: at least one period.
    let c = gen3("[trajectory]\nstream_timeout = 0.0005\n");
    let e = Controller::new(&c, Model::gen3()).unwrap_err().to_string();
    assert!(
        e.contains("trajectory.stream_timeout") && e.contains("0.0005"),
        "{e}"
    );
    // "auto" is gone: real hardware and simulation follow goals alike.
    let e = ControllerConfig::gen3_default()
        .merged_with_toml("[trajectory]\nenabled = \"auto\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("enabled"), "{e}");
}

// ---- the Gen3 controller on a rigid frictionless arm ----
