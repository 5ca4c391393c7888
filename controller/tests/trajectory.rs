//! The minimum-jerk setpoint trajectory (`[trajectory]`): the profile's
//! endpoints, peaks and synchronisation, its configuration, and the Gen3
//! controller following far setpoints on a rigid frictionless model arm
//! with a far smaller period-to-period τ_c step than without it.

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

/// The Gen3 as a rigid arm with rotor inertia B = K_r and no friction:
/// (M + B) q̈ + C q̇ + g = τ_c, the torque sensor reading the torque the
/// motor side gives the link, τ_s = τ_c − B q̈ (semi-implicit Euler, 10
/// substeps a period).
struct RigidArm {
    model: Model,
    data: Data,
    b: DVector<f64>,
    q: JointVector,
    qd: JointVector,
    tau_s: JointVector,
}

impl RigidArm {
    fn new(model: &Model, kr: &DVector<f64>, q0: &[f64]) -> Self {
        let q = jv(q0);
        let mut data = Data::new(model);
        let tau_s = model::gravity(model, &mut data, &q).clone();
        Self {
            model: model.clone(),
            data,
            b: kr.clone(),
            qd: JointVector::zeros(q.len()),
            q,
            tau_s,
        }
    }

    fn step(&mut self, tau_c: &JointVector) {
        let h = DT / 10.0;
        for _ in 0..10 {
            let rhs = tau_c - nonlinear_effects(&self.model, &mut self.data, &self.q, &self.qd);
            let mut m: DMatrix<f64> = crba(&self.model, &mut self.data, &self.q).clone();
            for i in 0..m.nrows() {
                m[(i, i)] += self.b[i];
            }
            let qdd = m
                .cholesky()
                .expect("M + B is positive definite")
                .solve(&rhs);
            self.qd += h * &qdd;
            self.q += h * &self.qd;
            self.tau_s = tau_c - self.b.component_mul(&qdd);
        }
    }

    fn reading(&self) -> Reading<'_> {
        Reading {
            q_s: self.q.as_slice(),
            qd_s: self.qd.as_slice(),
            tau_s: self.tau_s.as_slice(),
        }
    }
}

/// What a run measured.
struct Run {
    /// Largest |τ_c,i(t+1) − τ_c,i(t)| over the run, Nm.
    max_torque_step: f64,
    /// Largest |q_s,i − q_d,i| (q_d the target the law tracked), rad.
    max_lag: f64,
    /// The arm's joints at the end, rad.
    q_end: JointVector,
    /// x_n at the end (task runs).
    x_end: Isometry3,
}

/// Start the Gen3 controller on the rigid arm at `HOME`, hold 0.2 s, give
/// `setpoint`, run `seconds`.
fn run(config: &ControllerConfig, setpoint: impl Fn(&Isometry3) -> Target, seconds: f64) -> Run {
    let model = Model::gen3();
    let mut ctl = Controller::new(config, model.clone()).unwrap();
    let kr = ctl.params().kr.diagonal();
    let mut arm = RigidArm::new(&model, &kr, &HOME);
    ctl.start(&arm.reading()).unwrap();
    let frame = ctl.params().frame;
    let mut data = Data::new(&model);
    let mut j = model::math::Jacobian::zeros(model.nq());
    let x0 = equations::x_n(&model, &mut data, frame, &arm.q, &mut j);
    let mut tau_prev = ctl.step(&arm.reading()).unwrap().tau_c.clone();
    let (mut max_torque_step, mut max_lag) = (0.0f64, 0.0f64);
    let steps = (seconds / DT) as usize;
    for k in 0..200 + steps {
        if k == 200 {
            match setpoint(&x0) {
                Target::Joint(q_d) => ctl.set_setpoint(&Setpoint::Joint {
                    q_d: &q_d,
                    qd_d: None,
                }),
                Target::Task(x) => ctl.set_setpoint(&Setpoint::Task {
                    position: x.translation.vector,
                    orientation: *x.rotation.quaternion(),
                }),
            }
            .unwrap();
        }
        let out = ctl.step(&arm.reading()).unwrap();
        let tau_c = out.tau_c.clone();
        if k >= 200 {
            max_torque_step = max_torque_step.max((&tau_c - &tau_prev).amax());
            if let Target::Joint(_) = setpoint(&x0) {
                max_lag = max_lag.max((&arm.q - &out.q_d).amax());
            }
        }
        tau_prev = tau_c;
        arm.step(&tau_prev);
    }
    let x_end = equations::x_n(&model, &mut data, frame, &arm.q, &mut j);
    Run {
        max_torque_step,
        max_lag,
        q_end: arm.q,
        x_end,
    }
}

enum Target {
    Joint(Vec<f64>),
    Task(Isometry3),
}

/// 1.5 rad on the first joint, and more on four others.
fn far_joint_goal() -> Vec<f64> {
    let d = [1.5, 0.3, 0.0, 0.8, 0.0, -0.5, 0.5];
    HOME.iter().zip(d).map(|(q, d)| q + d).collect()
}

#[test]
fn a_far_joint_setpoint_is_refused_without_the_trajectory_and_taken_with_it() {
    let q_d = far_joint_goal();
    let model = Model::gen3();
    let (q_s, zero) = (HOME.to_vec(), vec![0.0; 7]);
    let reading = Reading {
        q_s: &q_s,
        qd_s: &zero,
        tau_s: &zero,
    };
    let sp = Setpoint::Joint {
        q_d: &q_d,
        qd_d: None,
    };
    let mut off = Controller::new(&ControllerConfig::gen3_default(), model.clone()).unwrap();
    off.start(&reading).unwrap();
    let e = off.set_setpoint(&sp).unwrap_err();
    assert!(
        matches!(e, SetpointError::JointStep { index: 0, max, .. } if max == 0.5),
        "{e:?}"
    );
    let mut on = Controller::new(&gen3(ON), model).unwrap();
    on.start(&reading).unwrap();
    on.set_setpoint(&sp).unwrap();
    // The joint limits still hold with the trajectory on.
    let mut beyond = q_d.clone();
    beyond[1] = 2.5;
    let e = on
        .set_setpoint(&Setpoint::Joint {
            q_d: &beyond,
            qd_d: None,
        })
        .unwrap_err();
    assert!(
        matches!(e, SetpointError::OutsideLimits { index: 1, .. }),
        "{e:?}"
    );
}

#[test]
fn the_gen3_follows_a_far_joint_setpoint_smoothly() {
    let goal = far_joint_goal();
    // 1.5 rad at 0.5 rad/s: T = 5.625 s; then 2 s to settle.
    let target = |_: &Isometry3| Target::Joint(far_joint_goal());
    let smooth = run(&gen3(ON), target, 7.6);
    let step = run(&gen3("[setpoint_step]\nenabled = false\n"), target, 7.6);
    eprintln!(
        "joint: max |Δτ_c| per period {:.4} Nm with the trajectory, {:.4} Nm without; lag {:.4} rad",
        smooth.max_torque_step, step.max_torque_step, smooth.max_lag
    );
    // Without: K_p Δq = 20 Nm/rad * 1.5 rad in one period.
    assert!(step.max_torque_step > 20.0, "{}", step.max_torque_step);
    assert!(
        smooth.max_torque_step < 1e-3 * step.max_torque_step,
        "{} vs {}",
        smooth.max_torque_step,
        step.max_torque_step
    );
    for (i, (q, g)) in smooth.q_end.iter().zip(&goal).enumerate() {
        assert!((q - g).abs() < 0.02, "joint {i}: {q} vs {g}");
    }
    assert!(smooth.max_lag < 0.05, "{}", smooth.max_lag);
}

#[test]
fn the_gen3_follows_a_far_task_setpoint_smoothly() {
    // 0.25 m (beyond setpoint_step.max_position = 0.2 m) and 0.3 rad about z.
    let far = |x0: &Isometry3| {
        let mut x = *x0;
        x.translation.vector += Vector3::new(0.0, 0.25, -0.05);
        x.rotation = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3) * x.rotation;
        Target::Task(x)
    };
    let model = Model::gen3();
    let frame = model.end_frame();
    let mut j = model::math::Jacobian::zeros(7);
    let x0 = equations::x_n(&model, &mut Data::new(&model), frame, &jv(&HOME), &mut j);
    let Target::Task(goal) = far(&x0) else {
        unreachable!()
    };
    {
        let (q_s, zero) = (HOME.to_vec(), vec![0.0; 7]);
        let reading = Reading {
            q_s: &q_s,
            qd_s: &zero,
            tau_s: &zero,
        };
        let sp = Setpoint::Task {
            position: goal.translation.vector,
            orientation: *goal.rotation.quaternion(),
        };
        let mut off = Controller::new(&ControllerConfig::gen3_default(), model.clone()).unwrap();
        off.start(&reading).unwrap();
        let e = off.set_setpoint(&sp).unwrap_err();
        assert!(matches!(e, SetpointError::PositionStep { .. }), "{e:?}");
        let mut on = Controller::new(&gen3(ON), model.clone()).unwrap();
        on.start(&reading).unwrap();
        on.set_setpoint(&sp).unwrap();
    }
    // 0.255 m at 0.1 m/s: T = 4.8 s; then 2 s to settle. Held in task
    // space from the start: the switch from the joint hold to the task law
    // is a step of its own (K_p K_s⁻¹ g, 0.34 Nm here) that no setpoint
    // shaping removes.
    let task = "hold = \"task\"\n";
    let smooth = run(&gen3(&format!("{task}{ON}")), far, 6.8);
    let step = run(
        &gen3(&format!("{task}[setpoint_step]\nenabled = false\n")),
        far,
        6.8,
    );
    eprintln!(
        "task: max |Δτ_c| per period {:.4} Nm with the trajectory, {:.4} Nm without",
        smooth.max_torque_step, step.max_torque_step
    );
    assert!(step.max_torque_step > 10.0, "{}", step.max_torque_step);
    assert!(
        smooth.max_torque_step < 1e-3 * step.max_torque_step,
        "{} vs {}",
        smooth.max_torque_step,
        step.max_torque_step
    );
    let p_err = (smooth.x_end.translation.vector - goal.translation.vector).norm();
    let r_err = smooth.x_end.rotation.angle_to(&goal.rotation);
    assert!(p_err < 0.01 && r_err < 0.02, "{p_err} m, {r_err} rad");
}

/// `trajectory.enabled = "auto"` (the default): a far setpoint is refused
/// by the step bound in simulation and interpolated on real hardware; the
/// node tells the law which it is (`Law::set_real_hardware`). `false`
/// stays off on real hardware, `true` is on in simulation too.
#[test]
fn auto_interpolates_on_real_hardware_only() {
    let q_d = far_joint_goal();
    let (q_s, zero) = (HOME.to_vec(), vec![0.0; 7]);
    let reading = Reading {
        q_s: &q_s,
        qd_s: &zero,
        tau_s: &zero,
    };
    let sp = Setpoint::Joint {
        q_d: &q_d,
        qd_d: None,
    };
    let defaults = ControllerConfig::gen3_default();
    assert_eq!(defaults.trajectory.enabled, TrajectorySwitch::AUTO);
    let mut auto = Controller::new(&defaults, Model::gen3()).unwrap();
    auto.start(&reading).unwrap();
    assert!(!auto.interpolates(), "simulation: off");
    let e = auto.set_setpoint(&sp).unwrap_err();
    assert!(matches!(e, SetpointError::JointStep { .. }), "{e:?}");
    auto.set_real_hardware(true);
    assert!(auto.interpolates());
    auto.set_setpoint(&sp).unwrap();
    // The target leaves HOME at rest: after one period it has hardly moved.
    let out = auto.step(&reading).unwrap();
    assert!(
        (out.q_d[0] - HOME[0]).abs() < 1e-6,
        "q_d[0] = {}",
        out.q_d[0]
    );

    let mut off = Controller::new(&gen3("[trajectory]\nenabled = false\n"), Model::gen3()).unwrap();
    off.start(&reading).unwrap();
    off.set_real_hardware(true);
    assert!(!off.interpolates());
    assert!(off.set_setpoint(&sp).is_err());
    let mut on = Controller::new(&gen3(ON), Model::gen3()).unwrap();
    on.start(&reading).unwrap();
    on.set_real_hardware(false);
    assert!(on.interpolates());
    on.set_setpoint(&sp).unwrap();
    // "auto" and the filter: the filter shapes setpoints, no trajectory.
    let filtered = gen3("[setpoint_filter]\nenabled = true\n");
    let mut f = Controller::new(&filtered, Model::gen3()).unwrap();
    f.start(&reading).unwrap();
    f.set_real_hardware(true);
    assert!(!f.interpolates());
    // A typo is refused with the accepted words.
    let e = ControllerConfig::gen3_default()
        .merged_with_toml("[trajectory]\nenabled = \"on\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("enabled"), "{e}");
}
