//! Stiction, the rigid switch, sensors, brakes, end stops, wrenches,
//! determinism.

use crate::common;
use common::{POSE, gen3, gen3_no_gravity, step};
use model::math::{JointVector, Vector6};
use model::{Data, Model, crba, nonlinear_effects};
use sim_plant::{Command, Plant, PlantParams};

#[test]
fn stiction_holds_below_breakaway_and_slips_above() {
    // Joint 1: breakaway 2.6 Nm, 11 Nm/A. No gravity, so nothing else loads it.
    let hold = 2.4 / 11.0;
    let slip = 2.8 / 11.0;
    for (current, should_move) in [(hold, false), (slip, true)] {
        let mut plant = gen3_no_gravity(|_| {});
        plant.reset_at_rest(&[0.0; 7]).unwrap();
        let theta0 = plant.true_state().theta[0];
        let mut cmd = [0.0; 7];
        cmd[0] = current;
        for _ in 0..500 {
            step(&mut plant, &cmd);
        }
        let s = plant.true_state();
        if should_move {
            assert!(
                s.theta[0] - theta0 > 1e-3,
                "motor 1 did not slip at {current} A: {}",
                s.theta[0]
            );
            assert!(s.q[0] > 1e-3, "link 1 did not follow: {}", s.q[0]);
        } else {
            // Truly stuck: not creeping, exactly at rest.
            assert_eq!(s.theta[0], theta0, "motor 1 moved at {current} A");
            assert_eq!(s.theta_dot[0], 0.0);
        }
    }
}

#[test]
fn stuck_motor_releases_when_the_net_torque_exceeds_breakaway() {
    let mut plant = gen3_no_gravity(|_| {});
    let mut cmd = [0.0; 7];
    cmd[4] = 1.2 / 7.6; // joint 5: breakaway 1.3 Nm
    for _ in 0..100 {
        step(&mut plant, &cmd);
    }
    assert_eq!(plant.true_state().theta_dot[4], 0.0);
    cmd[4] = 1.5 / 7.6;
    for _ in 0..100 {
        step(&mut plant, &cmd);
    }
    assert!(
        plant.true_state().theta[4] > 1e-3,
        "joint 5 stayed stuck above breakaway"
    );
}

/// Semi-implicit Euler of (M + B) q̈ = −(C q̇ + g) with nalgebra's own
/// Cholesky, step `h`, `steps` steps.
fn direct(q0: &[f64], b: &[f64], h: f64, steps: usize) -> JointVector {
    let m = Model::gen3();
    let mut d = Data::new(&m);
    let mut q = JointVector::from_column_slice(q0);
    let mut qd = JointVector::zeros(7);
    for _ in 0..steps {
        let rhs = -nonlinear_effects(&m, &mut d, &q, &qd).clone();
        let mut mm = crba(&m, &mut d, &q).clone();
        for i in 0..7 {
            mm[(i, i)] += b[i];
        }
        let qdd = mm.cholesky().unwrap().solve(&rhs);
        qd += h * qdd;
        q += h * &qd;
    }
    q
}

#[test]
fn rigid_switch_matches_direct_integration() {
    let b: Vec<f64> = PlantParams::gen3()
        .joint
        .iter()
        .map(|j| j.rotor_inertia)
        .collect();
    for (no_rotor, b) in [(true, vec![0.0; 7]), (false, b)] {
        let mut plant = gen3(|p| {
            p.switches.rigid = true;
            p.switches.frictionless = true;
            p.switches.no_limits = true;
            p.switches.no_rotor_inertia = no_rotor;
        });
        plant.reset_at_rest(&POSE).unwrap();
        for _ in 0..300 {
            step(&mut plant, &[0.0; 7]);
        }
        let reference = direct(&POSE, &b, 1e-4, 3_000);
        let s = plant.true_state();
        let err = (&s.q - &reference).amax();
        println!(
            "rigid, no_rotor_inertia = {no_rotor}: |q - q_direct| after 0.3 s = {err:.2e} rad"
        );
        assert!(
            err < 1e-9,
            "no_rotor_inertia = {no_rotor}: |q - q_direct| = {err}"
        );
        assert!(
            (&s.q - JointVector::from_column_slice(&POSE)).amax() > 0.1,
            "the arm did not fall"
        );
        assert_eq!(s.theta, s.q, "rigid: theta = q");
    }
}

#[test]
fn torque_sensor_without_noise_reads_the_spring_torque() {
    let mut plant = gen3(|p| {
        for j in &mut p.joint {
            j.torque_noise = 0.0;
        }
    });
    plant.reset_at_rest(&POSE).unwrap();
    let cmd = [0.5, -0.3, 0.2, 0.4, -0.1, 0.1, 0.05];
    for _ in 0..200 {
        let r = plant
            .step(Some(&Command {
                current: &cmd,
                brake: false,
            }))
            .unwrap()
            .clone();
        let s = plant.true_state();
        for (i, j) in plant.params().joint.iter().enumerate() {
            let expect =
                j.stiffness * (s.theta[i] - s.q[i]) + j.damping * (s.theta_dot[i] - s.qd[i]);
            assert_eq!(r.tau_s[i], expect, "joint {i}");
            assert_eq!(s.tau_j[i], expect);
        }
    }
    assert!(plant.true_state().tau_j.amax() > 1.0, "springs carry load");
}

#[test]
fn torque_sensor_sign_bias_and_noise() {
    let mut plant = gen3(|p| {
        p.sensor.torque_sign = -1.0;
        p.joint[1].torque_bias = 0.7;
    });
    plant.reset_at_rest(&POSE).unwrap();
    let (mut sum, mut sum2, n) = (0.0, 0.0, 2000);
    for _ in 0..n {
        step(&mut plant, &[0.0; 7]);
        let e = plant.readings().tau_s[1] + (plant.true_state().tau_j[1] + 0.7);
        sum += e;
        sum2 += e * e;
    }
    let mean = sum / n as f64;
    let sd = (sum2 / n as f64 - mean * mean).sqrt();
    assert!(mean.abs() < 0.005, "noise mean {mean}");
    assert!((sd - 0.05).abs() < 0.005, "noise sd {sd}, configured 0.05");
}

#[test]
fn encoder_readings_are_quantised() {
    let mut plant = gen3(|_| {});
    plant.reset_at_rest(&POSE).unwrap();
    for _ in 0..50 {
        step(&mut plant, &[0.3; 7]);
    }
    let r = plant.readings();
    let s = plant.true_state();
    for i in 0..7 {
        let counts = r.theta[i] / 2.4e-5;
        assert!(
            (counts - counts.round()).abs() < 1e-6,
            "theta {i} is not a whole count"
        );
        assert!((r.theta[i] - s.theta[i]).abs() <= 1.2e-5 + 1e-12);
        assert!((r.theta_dot[i] - s.theta_dot[i]).abs() <= 0.5e-4 + 1e-12);
    }
}

#[test]
fn brakes_engage_after_the_timeout_and_release_on_command() {
    let mut plant = gen3(|_| {});
    plant.reset_at_rest(&POSE).unwrap();
    let cmd = [0.2; 7];
    for _ in 0..5 {
        step(&mut plant, &cmd);
        assert!(!plant.brakes_engaged());
    }
    // 10 ms default timeout at 1 ms periods: periods 1..9 without a command
    // hold the last current, the 10th engages the brakes.
    for k in 1..=9 {
        let r = plant.step(None).unwrap();
        assert!(!r.brake_engaged, "engaged after {k} ms");
        assert_eq!(r.current[0], 0.2);
    }
    assert!(plant.step(None).unwrap().brake_engaged);
    let theta = plant.true_state().theta.clone();
    for _ in 0..100 {
        let r = plant.step(None).unwrap();
        assert!(r.brake_engaged);
        assert_eq!(r.current.amax(), 0.0);
    }
    let s = plant.true_state();
    assert_eq!(s.theta, theta, "braked motors hold");
    assert_eq!(s.theta_dot.amax(), 0.0);
    // The link settles on its spring (Ds damps it).
    assert!(s.qd.amax() < 0.05, "link still moving {}", s.qd.amax());
    // A command releases them.
    let r = plant
        .step(Some(&Command {
            current: &cmd,
            brake: false,
        }))
        .unwrap();
    assert!(!r.brake_engaged);
    for _ in 0..20 {
        step(&mut plant, &cmd);
    }
    assert_ne!(plant.true_state().theta, theta, "motors move again");
    // And a request engages them at once.
    let r = plant
        .step(Some(&Command {
            current: &cmd,
            brake: true,
        }))
        .unwrap();
    assert!(r.brake_engaged);
}

#[test]
fn end_stops_hold_the_link_just_beyond_the_urdf_limit() {
    // Joint 2 (limit 2.24 rad) thrown at its upper stop, no gravity.
    let run = |no_limits: bool| {
        let mut plant = gen3_no_gravity(|p| {
            p.switches.no_limits = no_limits;
            p.switches.frictionless = true;
        });
        let mut q = [0.0; 7];
        q[1] = 2.0;
        let mut qd = [0.0; 7];
        qd[1] = 1.0;
        plant.set_state(&q, &qd, &q, &qd).unwrap();
        let mut max_q: f64 = 0.0;
        for _ in 0..1000 {
            step(&mut plant, &[0.0; 7]);
            max_q = max_q.max(plant.true_state().q[1]);
        }
        (max_q, plant.true_state().qd[1])
    };
    let (max_q, qd_end) = run(false);
    assert!(
        max_q > 2.24 + 0.01 && max_q < 2.24 + 0.05,
        "penetration: max q2 = {max_q}"
    );
    assert!(qd_end < 0.0, "bounced back: qd2 = {qd_end}");
    let (max_q, _) = run(true);
    assert!(max_q > 2.5, "no_limits: passes the limit, max q2 = {max_q}");
}

#[test]
fn external_wrench_pushes_for_its_duration() {
    let mut plant = gen3_no_gravity(|p| {
        p.switches.rigid = true;
        p.switches.frictionless = true;
    });
    plant.reset_at_rest(&POSE).unwrap();
    plant
        .apply_wrench(
            "end_effector_link",
            Vector6::new(0.0, 0.0, 20.0, 0.0, 0.0, 0.0),
            0.05,
        )
        .unwrap();
    for _ in 0..49 {
        step(&mut plant, &[0.0; 7]);
        assert!(plant.wrench_active());
    }
    step(&mut plant, &[0.0; 7]);
    assert!(!plant.wrench_active(), "the wrench lasts 50 ms");
    let moved = (&plant.true_state().q - JointVector::from_column_slice(&POSE)).amax();
    assert!(moved > 1e-3, "the push moved the arm by {moved} rad");
}

#[test]
fn same_seed_gives_bit_identical_runs_and_another_seed_does_not() {
    let run = |seed: u64| {
        let mut plant = gen3(|p| p.seed = seed);
        plant.reset_at_rest(&POSE).unwrap();
        plant
            .apply_wrench(
                "bracelet_link",
                Vector6::new(5.0, -3.0, 2.0, 0.1, 0.0, 0.2),
                0.2,
            )
            .unwrap();
        let mut trace = Vec::new();
        for k in 0..400 {
            let c = 0.3 * (k as f64 * 0.01).sin();
            step(&mut plant, &[c, -c, c, 0.5 * c, c, -c, c]);
            let r = plant.readings();
            trace.extend(
                r.theta
                    .iter()
                    .chain(r.theta_dot.iter())
                    .chain(r.tau_s.iter())
                    .map(|v| v.to_bits()),
            );
            trace.extend(plant.true_state().q.iter().map(|v| v.to_bits()));
        }
        trace
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
}

#[test]
fn bad_commands_and_frames_are_refused_with_names() {
    let mut plant = gen3(|_| {});
    let mut cmd = [0.0; 7];
    cmd[3] = f64::NAN;
    let e = plant
        .step(Some(&Command {
            current: &cmd,
            brake: false,
        }))
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "current command joint 3 = NaN A: accepted finite"
    );
    assert_eq!(
        plant.true_state().t,
        0.0,
        "a refused command does not advance the plant"
    );
    let e = plant
        .step(Some(&Command {
            current: &[0.0; 6],
            brake: false,
        }))
        .unwrap_err();
    assert!(e.to_string().contains("6 entries"), "{e}");
    let e = plant
        .apply_wrench("gripper", Vector6::zeros(), 1.0)
        .unwrap_err();
    assert!(e.to_string().contains("unknown frame 'gripper'"), "{e}");
    assert!(
        e.to_string().contains("end_effector_link"),
        "lists the frames: {e}"
    );
    let e = plant
        .apply_wrench("end_effector_link", Vector6::zeros(), -1.0)
        .unwrap_err();
    assert!(e.to_string().contains("duration = -1"), "{e}");
}

#[test]
fn construction_errors_name_the_problem() {
    let mut p = PlantParams::gen3();
    p.joint[0].stiffness = -1.0;
    let e = Plant::new(Model::gen3(), p).unwrap_err();
    assert!(e.to_string().contains("joint[0].stiffness = -1"), "{e}");
    let mut p = PlantParams::gen3();
    p.joint[6].rotor_inertia = 0.0;
    let e = Plant::new(Model::gen3(), p).unwrap_err();
    assert!(
        e.to_string()
            .contains("joint[6].rotor_inertia = 0 on an elastic joint"),
        "{e}"
    );
    let mut p = PlantParams::gen3();
    p.substeps = 1;
    let e = Plant::new(Model::gen3(), p).unwrap_err();
    assert!(
        matches!(e, sim_plant::PlantError::SubstepTooLong { min_substeps, .. } if (8..=10).contains(&min_substeps)),
        "{e}"
    );
}

#[test]
fn the_multi_rate_scheme_splits_a_period_only_when_the_arm_moves_fast() {
    use sim_plant::Integrator;
    // Held by its gravity current: one evaluation per period.
    let mut plant = gen3(|_| {});
    plant.reset_at_rest(&POSE).unwrap();
    let mut data = model::Data::new(plant.model());
    let g = model::gravity(
        plant.model(),
        &mut data,
        &model::math::JointVector::from_column_slice(&POSE),
    )
    .clone();
    let hold: Vec<f64> = (0..7)
        .map(|i| g[i] / plant.params().joint[i].torque_constant)
        .collect();
    for _ in 0..100 {
        step(&mut plant, &hold);
    }
    assert_eq!(plant.link_evaluations(), 100);
    // Joint 1 at 3.5 rad/s moves 3.5 mrad in the period: with the default
    // 1 mrad bound that takes four evaluations.
    let before = plant.link_evaluations();
    let s = plant.true_state().clone();
    let mut qd = s.qd.clone();
    qd[0] = 3.5;
    let mut theta_dot = s.theta_dot.clone();
    theta_dot[0] = 3.5;
    plant
        .set_state(
            s.q.as_slice(),
            qd.as_slice(),
            s.theta.as_slice(),
            theta_dot.as_slice(),
        )
        .unwrap();
    step(&mut plant, &hold);
    assert_eq!(plant.params().multi_rate_max_motion, 1e-3);
    assert_eq!(plant.link_evaluations() - before, 4);
    // The reference scheme never evaluates that way.
    let mut reference = gen3(|p| p.integrator = Integrator::AbaPerSubstep);
    reference.reset_at_rest(&POSE).unwrap();
    step(&mut reference, &hold);
    assert_eq!(reference.link_evaluations(), 0);
}
