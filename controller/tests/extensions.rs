//! Each extension through the controller: its effect when on, and its default.

use crate::common;

use common::{PLANAR2_URDF, gen3_pure, plain_config};
use controller::{Controller, ControllerConfig, Reading, Setpoint};
use model::Model;
use nalgebra::Vector3;
use std::f64::consts::TAU;

fn start(cfg: &ControllerConfig, q_s: &[f64]) -> Controller {
    let mut c = Controller::new(cfg, Model::gen3()).unwrap();
    let z = vec![0.0; q_s.len()];
    c.start(&Reading {
        q_s,
        qd_s: &z,
        tau_s: &z,
    })
    .unwrap();
    c
}

#[test]
fn torque_limit_is_on_by_default_at_the_urdf_effort() {
    let cfg = common::gen3_steps();
    let q_s = [0.0; 7];
    let mut c = start(&cfg, &q_s);
    // A far target with stiff gains asks for far more than 39 / 9 Nm.
    // (The far target is the point: the step bound is off.)
    let cfg_stiff = cfg
        .merged_with_toml("[gains]\nkp = 2000.0\n[setpoint_step]\nenabled = false\n")
        .unwrap();
    let mut s = start(&cfg_stiff, &q_s);
    let q_d = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0];
    s.set_setpoint(&Setpoint::Joint {
        q_d: &q_d,
        qd_d: None,
    })
    .unwrap();
    let z = [0.0; 7];
    let out = s
        .step(&Reading {
            q_s: &q_s,
            qd_s: &z,
            tau_s: &z,
        })
        .unwrap();
    let effort = [39.0, 39.0, 39.0, 39.0, 9.0, 9.0, 9.0];
    assert_eq!(out.torque_limited, 7, "{}", out.tau_c);
    for (i, e) in effort.iter().enumerate() {
        assert_eq!(out.tau_c[i].abs(), *e, "joint {i}: {}", out.tau_c[i]);
    }
    // Within the limits nothing changes.
    let out = c
        .step(&Reading {
            q_s: &q_s,
            qd_s: &z,
            tau_s: &z,
        })
        .unwrap();
    assert_eq!(out.torque_limited, 0);
    assert_eq!(out.tau_c, &out.tau_task + &out.f);
}

#[test]
fn torque_rate_limit_bounds_the_change_per_cycle() {
    let cfg = gen3_pure()
        .merged_with_toml("[torque_rate_limit]\nenabled = true\nmax_rate = 500.0\n")
        .unwrap();
    let q_s = [0.0, 0.5, 0.0, 1.0, 0.0, 0.5, 0.0];
    let mut c = start(&cfg, &q_s);
    let g = {
        let m = Model::gen3();
        let mut d = model::Data::new(&m);
        model::gravity(&m, &mut d, &nalgebra::DVector::from_column_slice(&q_s)).clone()
    };
    let q_d = [0.5, 1.0, 0.5, 1.5, 0.5, 1.0, 0.5];
    c.set_setpoint(&Setpoint::Joint {
        q_d: &q_d,
        qd_d: None,
    })
    .unwrap();
    let z = [0.0; 7];
    let mut prev = g; // the first step starts from the gravity hold
    let mut limited = 0;
    for _ in 0..200 {
        let out = c
            .step(&Reading {
                q_s: &q_s,
                qd_s: &z,
                tau_s: &z,
            })
            .unwrap();
        assert!(
            (&out.tau_c - &prev).amax() <= 0.5 + 1e-12,
            "step {}",
            (&out.tau_c - &prev).amax()
        );
        limited += out.rate_limited;
        prev = out.tau_c.clone();
    }
    assert!(limited > 0, "the test must reach the limit");
}

#[test]
fn shortest_path_for_continuous_joints_is_on_by_default() {
    // joint_1 is continuous: from 3.0 to -3.0 the short way is +0.283 rad.
    let q_s = [3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let q_d = [-3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let z = [0.0; 7];
    let on = common::gen3_steps();
    let off = on
        // The long way round is a 6 rad step, which the step bound refuses.
        .merged_with_toml("[shortest_path]\nenabled = false\n[setpoint_step]\nenabled = false\n")
        .unwrap();
    let mut c = start(&on, &q_s);
    c.set_setpoint(&Setpoint::Joint {
        q_d: &q_d,
        qd_d: None,
    })
    .unwrap();
    let out = c
        .step(&Reading {
            q_s: &q_s,
            qd_s: &z,
            tau_s: &z,
        })
        .unwrap();
    assert!((out.q_d[0] - (-3.0 + TAU)).abs() < 1e-12, "{}", out.q_d[0]);
    assert!(out.tau_task[0] > 0.0, "pushes the short way (+)");
    let mut c = start(&off, &q_s);
    c.set_setpoint(&Setpoint::Joint {
        q_d: &q_d,
        qd_d: None,
    })
    .unwrap();
    let out = c
        .step(&Reading {
            q_s: &q_s,
            qd_s: &z,
            tau_s: &z,
        })
        .unwrap();
    assert_eq!(out.q_d[0], -3.0);
    assert!(out.tau_task[0] < 0.0, "the pure law goes the long way");
}

#[test]
fn setpoint_filter_moves_the_target_first_order() {
    let cfg = gen3_pure()
        .merged_with_toml("[setpoint_filter]\nenabled = true\ntime_constant = 0.1\n")
        .unwrap();
    let beta = 1.0 - (-0.001f64 / 0.1).exp();
    let q_s = [0.0; 7];
    let z = [0.0; 7];
    let mut c = start(&cfg, &q_s);
    let q_d = [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    c.set_setpoint(&Setpoint::Joint {
        q_d: &q_d,
        qd_d: None,
    })
    .unwrap();
    let out = c
        .step(&Reading {
            q_s: &q_s,
            qd_s: &z,
            tau_s: &z,
        })
        .unwrap();
    assert!((out.q_d[1] - beta).abs() < 1e-15, "{}", out.q_d[1]);
    for _ in 1..100 {
        c.step(&Reading {
            q_s: &q_s,
            qd_s: &z,
            tau_s: &z,
        })
        .unwrap();
    }
    // After 100 steps: 1 - (1 - β)^100 = 1 - e^-1.
    let q = c.output().q_d[1];
    assert!((q - (1.0 - (-1.0f64).exp())).abs() < 1e-12, "{q}");

    // Task space: position and rotation angle move β of the way each step.
    let mut c = start(&cfg, &q_s);
    let x0 = {
        c.set_setpoint(&Setpoint::Task {
            position: Vector3::new(0.0, 0.0, 1.0),
            orientation: nalgebra::Quaternion::identity(),
        })
        .unwrap();
        // The filter starts from FK(q_n) when the mode changes; read it from a first step's x_n.
        c.step(&Reading {
            q_s: &q_s,
            qd_s: &z,
            tau_s: &z,
        })
        .unwrap()
        .x_n
    };
    let x1 = c.output().x_d;
    let moved = (x1.translation.vector - x0.translation.vector).norm();
    let full = (Vector3::new(0.0, 0.0, 1.0) - x0.translation.vector).norm();
    assert!((moved / full - beta).abs() < 1e-9, "{moved} / {full}");
    let turned = x1.rotation.angle_to(&x0.rotation);
    assert!(
        (turned / x0.rotation.angle() - beta).abs() < 1e-9,
        "{turned}"
    );
}

#[test]
fn joint_limit_push_acts_within_the_margin() {
    let cfg = gen3_pure()
        .merged_with_toml("[joint_limit_push]\nenabled = true\nmargin = 0.1\nstiffness = 50.0\n")
        .unwrap();
    // joint_2 upper limit 2.24 rad: q = 2.2 is 0.04 inside, so -50 * 0.06 = -3 Nm.
    let q_s = [0.0, 2.2, 0.0, 0.0, 0.0, 0.0, 0.0];
    let z = [0.0; 7];
    let mut c = start(&cfg, &q_s);
    let out = c
        .step(&Reading {
            q_s: &q_s,
            qd_s: &z,
            tau_s: &z,
        })
        .unwrap();
    assert!((out.tau_ext[1] - -3.0).abs() < 1e-9, "{}", out.tau_ext);
    assert!(
        out.tau_ext
            .iter()
            .enumerate()
            .all(|(i, &t)| i == 1 || t == 0.0)
    );
    // Off by default.
    let mut c = start(&common::gen3_steps(), &q_s);
    assert!(
        c.step(&Reading {
            q_s: &q_s,
            qd_s: &z,
            tau_s: &z
        })
        .unwrap()
        .tau_ext
        .iter()
        .all(|&t| t == 0.0)
    );
}

#[test]
fn null_space_term_makes_no_task_wrench() {
    let cfg = gen3_pure()
        .merged_with_toml("hold = \"task\"\n[null_space]\nenabled = true\nstiffness = 10.0\ndamping = 0.0\nposture = [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5]\n")
        .unwrap();
    let q_s = [0.1, 0.6, -0.2, 1.4, 0.3, 0.8, 0.0];
    let z = [0.0; 7];
    let mut c = start(&cfg, &q_s);
    let out = c
        .step(&Reading {
            q_s: &q_s,
            qd_s: &z,
            tau_s: &z,
        })
        .unwrap()
        .clone();
    assert!(out.tau_ext.norm() > 0.1, "{}", out.tau_ext);
    // J_n at q_n(t) = q_s: recompute it.
    let m = Model::gen3();
    let mut d = model::Data::new(&m);
    let mut j = model::math::Jacobian::zeros(7);
    controller::equations::x_n(
        &m,
        &mut d,
        m.end_frame(),
        &nalgebra::DVector::from_column_slice(&q_s),
        &mut j,
    );
    let wrench_motion = &j * &out.tau_ext;
    assert!(
        wrench_motion.norm() < 1e-3 * out.tau_ext.norm(),
        "J tau_ext = {wrench_motion}"
    );
    // Joint mode: no null-space term.
    let mut c = start(&cfg, &q_s);
    c.set_setpoint(&Setpoint::Joint {
        q_d: &q_s,
        qd_d: None,
    })
    .unwrap();
    assert!(
        c.step(&Reading {
            q_s: &q_s,
            qd_s: &z,
            tau_s: &z
        })
        .unwrap()
        .tau_ext
        .iter()
        .all(|&t| t == 0.0)
    );
}

#[test]
fn task_frame_is_configurable_by_name() {
    let model = Model::from_urdf_str(PLANAR2_URDF).unwrap();
    let cfg = plain_config(2, "end_frame = \"l2\"\nhold = \"task\"\n");
    let mut c = Controller::new(&cfg, model).unwrap();
    let r = Reading {
        q_s: &[0.0, 0.0],
        qd_s: &[0.0, 0.0],
        tau_s: &[0.0, 0.0],
    };
    c.start(&r).unwrap();
    let x = c.step(&r).unwrap().x_n;
    // l2's frame sits at the second joint, (1, 0, 0); the end frame `tip` is at (2, 0, 0).
    assert!(
        (x.translation.vector - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12,
        "{x}"
    );
}
