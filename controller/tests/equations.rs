//! Each equation against numbers computed by hand, on one- and two-joint robots.

use crate::common;

use common::{PENDULUM_URDF, PLANAR2_URDF, assert_close, plain_config};
use controller::equations;
use controller::{Controller, Reading, Setpoint};
use model::math::{
    Isometry3, Jacobian, JointMatrix, JointVector, Matrix6, UnitQuaternion, Vector3, Vector6,
};
use model::{Data, Model};
use nalgebra::{DMatrix, Translation3};
use std::f64::consts::FRAC_PI_2;

fn v(x: &[f64]) -> JointVector {
    JointVector::from_column_slice(x)
}
fn m2(a: [[f64; 2]; 2]) -> JointMatrix {
    DMatrix::from_row_slice(2, 2, &[a[0][0], a[0][1], a[1][0], a[1][1]])
}
fn m1(x: f64) -> JointMatrix {
    DMatrix::from_element(1, 1, x)
}

#[test]
fn eq1_filtered_torque() {
    // 0.8 * 1.0 + 0.2 * 2.0 = 1.2
    let mut tau_s_f = v(&[1.0, -1.0]);
    equations::tau_s_f(0.8, &v(&[2.0, 4.0]), &mut tau_s_f);
    assert_close("tau_s_f", tau_s_f.as_slice(), &[1.2, 0.0], 1e-15);
}

#[test]
fn eq2_joint_task_torque_one_joint() {
    // g = -9.81; e = 0.1 - 0.05 + 9.81/4000 = 0.0524525;
    // -20 e - 2 * 0.2 + g = -1.04905 - 0.4 - 9.81 = -11.25905
    let mut e = v(&[0.0]);
    let mut tau = v(&[0.0]);
    equations::tau_task_joint(
        &m1(20.0),
        &m1(2.0),
        &m1(1.0 / 4000.0),
        &v(&[0.1]),
        &v(&[0.2]),
        &v(&[0.05]),
        &v(&[0.0]),
        &v(&[-9.81]),
        &mut e,
        &mut tau,
    );
    assert!((tau[0] - -11.25905).abs() < 1e-12, "{tau}");
}

#[test]
fn eq2_joint_task_torque_full_matrices() {
    // e = q_n - q_d - Ks⁻¹ g = (0.1 - 0.1, 0.2 - 0.1) = (0, 0.1)
    // -Kp e = (-0.1, -0.3); -Kd qd_n = -(1 - 0.5, 0.5 - 1) = (-0.5, 0.5); + g (10, 5)
    let (kp, kd) = (m2([[2.0, 1.0], [1.0, 3.0]]), m2([[1.0, 0.5], [0.5, 1.0]]));
    let ks_inv = m2([[0.01, 0.0], [0.0, 0.02]]);
    let (mut e, mut tau) = (v(&[0.0, 0.0]), v(&[0.0, 0.0]));
    equations::tau_task_joint(
        &kp,
        &kd,
        &ks_inv,
        &v(&[0.1, 0.2]),
        &v(&[1.0, -1.0]),
        &v(&[0.0, 0.0]),
        &v(&[0.0, 0.0]),
        &v(&[10.0, 5.0]),
        &mut e,
        &mut tau,
    );
    assert_close("tau_task", tau.as_slice(), &[9.4, 5.2], 1e-12);
}

#[test]
fn eq3_to_eq5_nominal_motor_plant() {
    // Kr⁻¹ = (1/3) [[2, -1], [-1, 2]]; τ_task - τ_s^f = (9, 5) -> q̈_n = (13/3, 1/3)
    let kr_inv = m2([[2.0 / 3.0, -1.0 / 3.0], [-1.0 / 3.0, 2.0 / 3.0]]);
    let (mut e, mut qdd) = (v(&[0.0, 0.0]), v(&[0.0, 0.0]));
    equations::qdd_n(&kr_inv, &v(&[9.4, 5.2]), &v(&[0.4, 0.2]), &mut e, &mut qdd);
    assert_close("qdd_n", qdd.as_slice(), &[13.0 / 3.0, 1.0 / 3.0], 1e-12);
    // (4): 1 + 13/3 * 0.01 ; -1 + 1/3 * 0.01
    let mut qd = v(&[1.0, -1.0]);
    equations::qd_n(0.01, &qdd, &mut qd);
    assert_close(
        "qd_n",
        qd.as_slice(),
        &[1.0 + 0.13 / 3.0, -1.0 + 0.01 / 3.0],
        1e-12,
    );
    // (5) uses the new velocity: 0.1 + qd * 0.01
    let mut q = v(&[0.1, 0.2]);
    equations::q_n(0.01, &qd, &mut q);
    assert_close(
        "q_n",
        q.as_slice(),
        &[
            0.1 + 0.01 * (1.0 + 0.13 / 3.0),
            0.2 + 0.01 * (-1.0 + 0.01 / 3.0),
        ],
        1e-14,
    );
}

#[test]
fn eq6_friction_full_matrices() {
    // Klp (q_n - q_s) = [[0,1],[1,0]] (0.1, 0.2) = (0.2, 0.1); e2 = (0.5, -1) + that = (0.7, -0.9)
    // Kl e2 = (0.7, -1.8); Kr (.) = (1.4 - 1.8, 0.7 - 3.6) = (-0.4, -2.9)
    let (kr, kl, klp) = (
        m2([[2.0, 1.0], [1.0, 2.0]]),
        m2([[1.0, 0.0], [0.0, 2.0]]),
        m2([[0.0, 1.0], [1.0, 0.0]]),
    );
    let (mut e1, mut e2, mut f) = (v(&[0.0; 2]), v(&[0.0; 2]), v(&[0.0; 2]));
    equations::f(
        &kr,
        &kl,
        &klp,
        &v(&[1.0, -1.0]),
        &v(&[0.5, 0.0]),
        &v(&[0.1, 0.2]),
        &v(&[0.0, 0.0]),
        &mut e1,
        &mut e2,
        &mut f,
    );
    assert_close("f", f.as_slice(), &[-0.4, -2.9], 1e-12);
}

#[test]
fn eq7_command() {
    let mut tau_c = v(&[0.0, 0.0]);
    equations::tau_c(&v(&[1.5, -2.0]), &v(&[0.25, 0.5]), &mut tau_c);
    assert_eq!(tau_c.as_slice(), &[1.75, -1.5]);
}

#[test]
fn pendulum_gravity_is_the_hand_formula() {
    let model = Model::from_urdf_str(PENDULUM_URDF).unwrap();
    let mut data = Data::new(&model);
    for q in [0.0, 0.3, -1.2] {
        let g = model::gravity(&model, &mut data, &v(&[q]))[0];
        assert!((g - -9.81 * q.cos()).abs() < 1e-9, "g({q}) = {g}");
    }
}

#[test]
fn whole_step_on_the_pendulum_matches_hand_numbers() {
    // start: q_s = 0.1, qd_s = 0, τ_s = 1 -> q_n = 0.1, q̇_n = 0, τ_s^f = 1.
    // step: q_s = 0, q̇_s = 0.1, τ_s = 2, q_d = 0.05, α = 0.8:
    //  (1) τ_s^f = 1.2; g(0) = -9.81
    //  (2) e = 0.1 - 0.05 + 0.0024525 = 0.0524525; τ_task = -1.04905 - 0 - 9.81 = -10.85905
    //  (3) q̈_n = (-10.85905 - 1.2) / 0.3 = -40.19683333...
    //  (4) q̇_n = -0.04019683333; (5) q_n = 0.1 - 0.00004019683333 = 0.09995980316667
    //  (6) f = 22.5 ((-0.04019683333 - 0.1) + 5 * 0.09995980316667) = 22.5 * 0.35960218250 = 8.091049106
    //  (7) τ_c = -10.85905 + 8.091049106 = -2.768000894
    let model = Model::from_urdf_str(PENDULUM_URDF).unwrap();
    let cfg = plain_config(1, "");
    let mut ctl = Controller::new(&cfg, model).unwrap();
    ctl.start(&Reading {
        q_s: &[0.1],
        qd_s: &[0.0],
        tau_s: &[1.0],
    })
    .unwrap();
    ctl.set_setpoint(&Setpoint::Joint {
        q_d: &[0.05],
        qd_d: None,
    })
    .unwrap();
    let out = ctl
        .step(&Reading {
            q_s: &[0.0],
            qd_s: &[0.1],
            tau_s: &[2.0],
        })
        .unwrap();
    assert!((out.tau_s_f[0] - 1.2).abs() < 1e-12);
    assert!((out.g[0] - -9.81).abs() < 1e-9);
    assert!(
        (out.tau_task[0] - -10.85905).abs() < 1e-9,
        "{}",
        out.tau_task
    );
    assert!((out.qdd_n[0] - -12.05905 / 0.3).abs() < 1e-8);
    assert!((out.qd_n[0] - -0.0401968333333).abs() < 1e-11);
    assert!((out.q_n[0] - 0.0999598031666667).abs() < 1e-12);
    assert!((out.f[0] - 8.0910491062).abs() < 1e-8, "{}", out.f);
    assert!((out.tau_c[0] - -2.7680008938).abs() < 1e-8, "{}", out.tau_c);
}

fn planar() -> Model {
    Model::from_urdf_str(PLANAR2_URDF).unwrap()
}

#[test]
fn eq2prime_pose_and_jacobian_of_the_planar_arm() {
    // q = (0, π/2): tip at (1, 1, 0), R = Rz(π/2); J columns: z × p = (-1, 1, 0),
    // z × (p - (1, 0, 0)) = (-1, 0, 0); angular (0, 0, 1) each.
    let model = planar();
    let mut data = Data::new(&model);
    let mut j = Jacobian::zeros(2);
    let x = equations::x_n(
        &model,
        &mut data,
        model.end_frame(),
        &v(&[0.0, FRAC_PI_2]),
        &mut j,
    );
    assert_close(
        "p_n",
        x.translation.vector.as_slice(),
        &[1.0, 1.0, 0.0],
        1e-12,
    );
    assert!(
        x.rotation
            .angle_to(&UnitQuaternion::from_euler_angles(0.0, 0.0, FRAC_PI_2))
            < 1e-12
    );
    assert_close(
        "J col 0",
        j.column(0).as_slice(),
        &[-1.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        1e-12,
    );
    assert_close(
        "J col 1",
        j.column(1).as_slice(),
        &[-1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        1e-12,
    );
}

#[test]
fn task_error_and_eq2_1prime_hand_numbers() {
    // x_d: p_d = (1.1, 1, 0), R_d = Rz(π/2 - 0.1): x_e = (-0.1, 0, 0, 0, 0, 0.1).
    // q̇_n = (0.1, -0.2): J q̇_n = (0.1, 0.1, 0, 0, 0, -0.1)
    // w = K_tp x_e + K_td J q̇_n = (-20 + 4, 4, 0, 0, 0, 10 - 2) = (-16, 4, 0, 0, 0, 8)
    // τ_task = -Jᵀ w = (-(16 + 4 + 8), -(16 + 8)) = (-28, -24)
    let model = planar();
    let mut data = Data::new(&model);
    let mut j = Jacobian::zeros(2);
    let x_n = equations::x_n(
        &model,
        &mut data,
        model.end_frame(),
        &v(&[0.0, FRAC_PI_2]),
        &mut j,
    );
    let x_d = Isometry3::from_parts(
        Translation3::new(1.1, 1.0, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, FRAC_PI_2 - 0.1),
    );
    let x_e = equations::x_e(&x_n, &x_d);
    assert_close(
        "x_e",
        x_e.as_slice(),
        &[-0.1, 0.0, 0.0, 0.0, 0.0, 0.1],
        1e-12,
    );
    let ktp = Matrix6::from_diagonal(&Vector6::new(200.0, 200.0, 200.0, 100.0, 100.0, 100.0));
    let ktd = Matrix6::from_diagonal(&Vector6::new(40.0, 40.0, 40.0, 20.0, 20.0, 20.0));
    let mut tau = v(&[0.0, 0.0]);
    equations::tau_task_task(
        &j,
        &ktp,
        &ktd,
        &x_e,
        &v(&[0.1, -0.2]),
        &v(&[0.0, 0.0]),
        &mut tau,
    );
    assert_close("tau_task", tau.as_slice(), &[-28.0, -24.0], 1e-10);
}

#[test]
fn task_step_on_the_planar_arm_matches_hand_numbers() {
    // Start at q_s = (0, π/2) with τ_s = 0; task setpoint as above; the first
    // step has q̇_n = 0, so τ_task = -Jᵀ K_tp x_e = -(20 + 10, 20 + 10) = (-30, -30).
    let mut ctl = Controller::new(&plain_config(2, ""), planar()).unwrap();
    let r = Reading {
        q_s: &[0.0, FRAC_PI_2],
        qd_s: &[0.0, 0.0],
        tau_s: &[0.0, 0.0],
    };
    ctl.start(&r).unwrap();
    let q = UnitQuaternion::from_euler_angles(0.0, 0.0, FRAC_PI_2 - 0.1);
    ctl.set_setpoint(&Setpoint::Task {
        position: Vector3::new(1.1, 1.0, 0.0),
        orientation: *q.quaternion(),
    })
    .unwrap();
    let out = ctl.step(&r).unwrap();
    assert_close("tau_task", out.tau_task.as_slice(), &[-30.0, -30.0], 1e-9);
    // (3): Kr = 0.3 -> q̈_n = -100 each; (4) q̇_n = -0.1; (5) q_n = q_s - 1e-4
    assert_close("qdd_n", out.qdd_n.as_slice(), &[-100.0, -100.0], 1e-7);
    assert_close("q_n", out.q_n.as_slice(), &[-1e-4, FRAC_PI_2 - 1e-4], 1e-12);
    // (6): 22.5 (-0.1 + 5 * -1e-4) = -2.26125 each; (7) -32.26125
    assert_close("f", out.f.as_slice(), &[-2.26125, -2.26125], 1e-8);
    assert_close("tau_c", out.tau_c.as_slice(), &[-32.26125, -32.26125], 1e-8);
}

#[test]
fn rotation_vector_is_the_log_map_and_twice_the_quaternion_vector_at_small_angles() {
    let axis = Vector3::new(1.0, -2.0, 0.5).normalize();
    for theta in [1e-9, 1e-3, 0.5, 2.0, 3.1] {
        let q = UnitQuaternion::from_scaled_axis(axis * theta);
        let r = equations::rotation_vector(&q);
        assert!(
            (r - axis * theta).norm() <= 1e-12 * theta.max(1.0),
            "θ = {theta}: {r}"
        );
        // The same rotation as -q gives the same vector.
        let r2 = equations::rotation_vector(&UnitQuaternion::new_unchecked(-q.into_inner()));
        assert!((r2 - r).norm() < 1e-12);
    }
    // franka_ros-style quaternion-vector error: sin(θ/2) axis, half the rotation vector.
    let theta = 1e-3;
    let q = UnitQuaternion::from_scaled_axis(axis * theta);
    let ratio = equations::rotation_vector(&q).norm() / q.imag().norm();
    assert!((ratio - 2.0).abs() < 1e-6, "{ratio}");
}
