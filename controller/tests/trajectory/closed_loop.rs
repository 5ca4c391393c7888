//! The trajectory in the loop: a law following it on a rigid-body Gen3.

use super::*;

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
    let mut off = Controller::new(&gen3(OFF), model.clone()).unwrap();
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
    // 1.5 rad at 1 rad/s, 3 rad/s², 30 rad/s³: T = 1.93 s; then 2 s to settle.
    let target = |_: &Isometry3| Target::Joint(far_joint_goal());
    let smooth = run(&gen3(ON), target, 7.6);
    let step = run(
        &gen3(&format!("{OFF}[setpoint_step]\nenabled = false\n")),
        target,
        7.6,
    );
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
    // The compliant law lags its target by about I a / K_p: up to 0.15 rad
    // at 3 rad/s² for I = 1 kg m², K_p = 20 Nm/rad.
    assert!(smooth.max_lag < 0.15, "{}", smooth.max_lag);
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
        let mut off = Controller::new(&gen3(OFF), model.clone()).unwrap();
        off.start(&reading).unwrap();
        let e = off.set_setpoint(&sp).unwrap_err();
        assert!(matches!(e, SetpointError::PositionStep { .. }), "{e:?}");
        let mut on = Controller::new(&gen3(ON), model.clone()).unwrap();
        on.start(&reading).unwrap();
        on.set_setpoint(&sp).unwrap();
    }
    // 0.25 m at 0.25 m/s per axis: T ≈ 1.3 s; then 2 s to settle. Held in task
    // space from the start: the switch from the joint hold to the task law
    // is a step of its own (K_p K_s⁻¹ g, 0.34 Nm here) that no setpoint
    // shaping removes.
    let task = "hold = \"task\"\n";
    let smooth = run(&gen3(&format!("{task}{ON}")), far, 6.8);
    let step = run(
        &gen3(&format!("{task}{OFF}[setpoint_step]\nenabled = false\n")),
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

/// The trajectory is on by default, the same on real hardware and in
/// simulation: the node's word on the backend changes nothing.
#[test]
fn the_trajectory_is_on_by_default_on_real_hardware_and_in_simulation_alike() {
    use controller::Law;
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
    for real in [false, true] {
        let mut c = Controller::new(&ControllerConfig::gen3_default(), Model::gen3()).unwrap();
        c.start(&reading).unwrap();
        Law::set_real_hardware(&mut c, real);
        assert!(c.interpolates());
        c.set_setpoint(&sp).unwrap();
        // The target leaves HOME at rest: after one period it has hardly moved.
        let out = c.step(&reading).unwrap();
        assert!(
            (out.q_d[0] - HOME[0]).abs() < 1e-6,
            "q_d[0] = {}",
            out.q_d[0]
        );
    }
    let mut off = Controller::new(&gen3(OFF), Model::gen3()).unwrap();
    off.start(&reading).unwrap();
    assert!(!off.interpolates());
    assert!(off.set_setpoint(&sp).is_err());
}
