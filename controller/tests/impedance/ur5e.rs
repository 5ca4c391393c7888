//! A six-joint arm (the UR5e) on a rigid-body plant: what the Gen3's tests show holds for another joint count.

use super::*;

/// A rigid 6-DOF arm (UR5e URDF) with a reflected rotor inertia of
/// 0.1 kg·m² per joint (a real drive's is of that order; without it the
/// wrist's ~1e-3 kg·m² makes any 1 kHz damping gain a discrete-time
/// instability, which would test the integrator, not the law):
/// (M(q) + B) q̈ = τ − C q̇ − g, semi-implicit Euler at 0.1 ms, τ held per 1 ms.
struct RigidArm {
    model: Model,
    data: Data,
    q: JointVector,
    qd: JointVector,
}

impl RigidArm {
    fn step(&mut self, tau: &[f64]) {
        let tau = JointVector::from_column_slice(tau);
        let h = 1e-4;
        for _ in 0..10 {
            let mut m = crba(&self.model, &mut self.data, &self.q).clone();
            for i in 0..m.nrows() {
                m[(i, i)] += 0.1;
            }
            let rhs = &tau - nonlinear_effects(&self.model, &mut self.data, &self.q, &self.qd);
            let qdd = m.cholesky().unwrap().solve(&rhs);
            self.qd += qdd * h;
            self.q += &self.qd * h;
        }
    }

    fn run<L: Law>(&mut self, law: &mut L, steps: usize) {
        let n = self.model.nq();
        let zero = vec![0.0; n];
        let mut tau_c = vec![0.0; n];
        for _ in 0..steps {
            let q = self.q.as_slice().to_vec();
            let qd = self.qd.as_slice().to_vec();
            law.step(
                &Reading {
                    q_s: &q,
                    qd_s: &qd,
                    tau_s: &zero,
                },
                &mut tau_c,
            )
            .unwrap();
            self.step(&tau_c);
        }
    }
}

fn ur5e() -> (Model, RigidArm, ControllerConfig) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/fixtures/urdf/ur5e.urdf"
    );
    let model = Model::from_urdf_file(path).unwrap();
    let q0 = [0.3, -1.2, 1.5, -1.9, -1.57, 0.2];
    let arm = RigidArm {
        data: Data::new(&model),
        q: JointVector::from_column_slice(&q0),
        qd: JointVector::zeros(6),
        model: model.clone(),
    };
    let cfg = common::plain_config(6, "[gains]\nkp = 100.0\nkd = 20.0\n");
    (model, arm, cfg)
}

#[test]
fn six_dof_ur5e_joint_step_and_task_move() {
    let (model, mut arm, cfg) = ur5e();
    let start = |law: &mut dyn Law, arm: &RigidArm| {
        let zero = vec![0.0; 6];
        law.start(&Reading {
            q_s: arm.q.as_slice(),
            qd_s: arm.qd.as_slice(),
            tau_s: &zero,
        })
        .unwrap();
    };

    let mut joint = JointImpedanceLaw::new(&cfg, model.clone()).unwrap();
    start(&mut joint, &arm);
    let q_d: Vec<f64> = arm.q.iter().map(|q| q + 0.2).collect();
    joint
        .set_setpoint(&Setpoint::Joint {
            q_d: &q_d,
            qd_d: None,
        })
        .unwrap();
    arm.run(&mut joint, 4000);
    let err = max_abs_diff(arm.q.as_slice(), &q_d);
    println!("UR5e joint step 0.2 rad: max |q - q_d| = {err:.2e} rad");
    // Exact gravity (the loop's own model): the PD settles on q_d.
    assert!(err < 1e-3, "{err}");

    let (_, mut arm, cfg) = ur5e();
    let mut cart = CartesianImpedanceLaw::new(&cfg, model.clone()).unwrap();
    start(&mut cart, &arm);
    let mut x_d = *cart.x_s();
    x_d.translation.vector += Vector3::new(0.0, 0.03, 0.0);
    cart.set_setpoint(&task(&x_d)).unwrap();
    assert!(matches!(
        cart.set_setpoint(&Setpoint::Joint {
            q_d: &q_d,
            qd_d: None
        }),
        Err(SetpointError::NotSupported { .. })
    ));
    arm.run(&mut cart, 4000);
    let x = fk(&model, arm.q.as_slice());
    let dp = (x.translation.vector - x_d.translation.vector).norm();
    let dr = x.rotation.angle_to(&x_d.rotation);
    println!("UR5e 3 cm task move: |p - p_d| = {dp:.2e} m, rotation {dr:.2e} rad");
    assert!(dp < 5e-4 && dr < 5e-3, "|p - p_d| = {dp} m, {dr} rad");
}

/// Allocations made by 10 000 steps with a setpoint every 1000 (and a
/// refused one of the other kind), fed back a little so the numbers change.
fn allocations<L: Law>(law: &mut L, joint: bool) -> usize {
    let n = 7;
    let mut q_s = home();
    let mut qd_s = vec![0.0; n];
    let tau_s = vec![0.0; n];
    let mut q_d = q_s.clone();
    let mut tau_c = vec![0.0; n];
    law.start(&Reading {
        q_s: &q_s,
        qd_s: &qd_s,
        tau_s: &tau_s,
    })
    .unwrap();
    let x_0 = fk(law.model(), &q_s);
    let (count, ()) = alloc_count::count(|| {
        for k in 0..10_000 {
            if k % 1000 == 0 {
                let s = 0.005 * (k / 1000) as f64;
                q_d[1] = q_s[1] + s;
                let joint_sp = Setpoint::Joint {
                    q_d: &q_d,
                    qd_d: None,
                };
                let mut x = x_0;
                x.translation.vector.y += s;
                let task_sp = task(&x);
                let (take, refuse) = if joint {
                    (joint_sp, task_sp)
                } else {
                    (task_sp, joint_sp)
                };
                law.set_setpoint(&take).unwrap();
                assert!(law.set_setpoint(&refuse).is_err());
            }
            law.step(
                &Reading {
                    q_s: &q_s,
                    qd_s: &qd_s,
                    tau_s: &tau_s,
                },
                &mut tau_c,
            )
            .unwrap();
            let _ = law.status();
            for i in 0..n {
                qd_s[i] = 1e-4 * tau_c[i];
                q_s[i] += 1e-3 * qd_s[i];
            }
        }
    });
    count
}

#[test]
fn steps_and_setpoints_allocate_nothing() {
    let (seen, v) = alloc_count::count(|| std::hint::black_box(Vec::<u8>::with_capacity(64)));
    assert!(seen > 0 && v.capacity() >= 64, "the counter must count");
    let all = gen3_config()
        .merged_with_toml(
            "[torque_rate_limit]\nenabled = true\n[setpoint_filter]\nenabled = true\n[trajectory]\nenabled = false\n",
        )
        .unwrap();
    for cfg in [gen3_config(), all] {
        let mut j = JointImpedanceLaw::new(&cfg, Model::gen3()).unwrap();
        assert_eq!(allocations(&mut j, true), 0, "joint impedance");
        let mut c = CartesianImpedanceLaw::new(&cfg, Model::gen3()).unwrap();
        assert_eq!(allocations(&mut c, false), 0, "cartesian impedance");
        let mut a = AnyLaw::new("cartesian-impedance", &cfg, Model::gen3()).unwrap();
        assert_eq!(allocations(&mut a, false), 0, "AnyLaw");
    }
}
