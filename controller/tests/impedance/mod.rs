//! The baseline laws [`JointImpedanceLaw`] and [`CartesianImpedanceLaw`]
//! and the by-name [`AnyLaw`]: each holds the Gen3 under gravity on the
//! frictionless sim-plant (elastic joints, rotor inertia, quantised sensors),
//! reaches a joint step (joint impedance) or a 3 cm task move (cartesian),
//! refuses the other kind of setpoint without changing its target, bounds
//! the torque change per period, does the same on a 6-DOF UR5e (a rigid
//! loop), and allocates nothing per step or setpoint.

mod ur5e;

use crate::common;

use controller::{
    AnyLaw, AnyLawError, CartesianImpedanceLaw, ControllerConfig, DEFAULT_MAX_TORQUE_RATE,
    JointImpedanceLaw, LAW_NAMES, Law, Mode, Reading, Setpoint, SetpointError, StepError,
};
use model::math::{Isometry3, JointVector};
use model::{Data, Model, crba, forward_kinematics, frame_placement, nonlinear_effects};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use sim_plant::{Command, Plant, PlantParams};

fn home() -> Vec<f64> {
    robots::Package::gen3().robot.home.clone()
}

/// The Gen3 plant without motor friction (nothing but the law holds it).
fn frictionless_gen3() -> Plant {
    let params = PlantParams::gen3()
        .merged_with_toml("[switches]\nfrictionless = true\n")
        .unwrap();
    let mut plant = Plant::new(Model::gen3(), params).unwrap();
    plant.reset_at_rest(&home()).unwrap();
    plant
}

/// Gen3 defaults; the cartesian law gets a null-space posture spring so the
/// redundant arm's self-motion is held on the frictionless plant.
fn gen3_config() -> ControllerConfig {
    ControllerConfig::gen3_default()
        .merged_with_toml("[null_space]\nenabled = true\nstiffness = 5.0\ndamping = 1.0\n")
        .unwrap()
}

/// Run `steps` periods of `law` on `plant` (θ, θ̇, τ_s as the reading;
/// τ_c sent as current τ_c / k_t one period later, as the HAL does), calling
/// `each` with τ_c after every step.
fn run_on_plant<L: Law + ?Sized>(
    law: &mut L,
    plant: &mut Plant,
    steps: usize,
    mut each: impl FnMut(&L, &[f64]),
) {
    let n = plant.nq();
    let k_t: Vec<f64> = plant
        .params()
        .joint
        .iter()
        .map(|j| j.torque_constant)
        .collect();
    let mut tau_c = vec![0.0; n];
    let mut current = vec![0.0; n];
    for _ in 0..steps {
        let r = plant.readings();
        let reading = Reading {
            q_s: r.theta.as_slice(),
            qd_s: r.theta_dot.as_slice(),
            tau_s: r.tau_s.as_slice(),
        };
        law.step(&reading, &mut tau_c).unwrap();
        each(law, &tau_c);
        for i in 0..n {
            current[i] = tau_c[i] / k_t[i];
        }
        plant
            .step(Some(&Command {
                current: &current,
                brake: false,
            }))
            .unwrap();
    }
}

fn start_on_plant<L: Law + ?Sized>(law: &mut L, plant: &Plant) {
    let r = plant.readings();
    law.start(&Reading {
        q_s: r.theta.as_slice(),
        qd_s: r.theta_dot.as_slice(),
        tau_s: r.tau_s.as_slice(),
    })
    .unwrap();
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn fk(model: &Model, q: &[f64]) -> Isometry3 {
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &JointVector::from_column_slice(q));
    frame_placement(model, &data, model.end_frame())
}

fn task(x: &Isometry3) -> Setpoint<'static> {
    Setpoint::Task {
        position: x.translation.vector,
        orientation: *x.rotation.quaternion(),
    }
}

#[test]
fn joint_impedance_holds_the_gen3_under_gravity() {
    let mut plant = frictionless_gen3();
    let theta_0 = plant.readings().theta.clone();
    let mut law = JointImpedanceLaw::new(&gen3_config(), Model::gen3()).unwrap();
    start_on_plant(&mut law, &plant);
    run_on_plant(&mut law, &mut plant, 3000, |_, _| {});
    let worst = max_abs_diff(plant.readings().theta.as_slice(), theta_0.as_slice());
    println!("joint impedance hold: max |θ - θ_0| after 3 s = {worst:.2e} rad");
    // The stiffness is soft (20 Nm/rad) but g(q_s) carries the arm: only
    // g(θ) − g(q) across the springs is left, a few mrad.
    assert!(worst < 5e-3, "drifted {worst} rad");
    // The control: without the law the arm falls far in the same time.
    let mut fall = frictionless_gen3();
    let zero = vec![0.0; 7];
    for _ in 0..3000 {
        fall.step(Some(&Command {
            current: &zero,
            brake: false,
        }))
        .unwrap();
    }
    let fell = max_abs_diff(fall.readings().theta.as_slice(), theta_0.as_slice());
    assert!(
        fell > 0.3,
        "gravity must matter: unheld arm moved {fell} rad"
    );
    let st = law.status();
    assert_eq!(st.mode, Mode::Joint);
    assert!(st.f.is_none(), "no friction observer");
    assert!(st.q_n.is_none() && st.qd_n.is_none(), "no nominal plant");
    assert!(st.tau_task.is_some());
}

#[test]
fn cartesian_impedance_holds_the_gen3_start_pose_under_gravity() {
    let mut plant = frictionless_gen3();
    let model = Model::gen3();
    let x_0 = fk(&model, plant.readings().theta.as_slice());
    let mut law = CartesianImpedanceLaw::new(&gen3_config(), model.clone()).unwrap();
    start_on_plant(&mut law, &plant);
    assert_eq!(law.x_target(), &x_0, "holds x_d = FK(q_s)");
    run_on_plant(&mut law, &mut plant, 3000, |_, _| {});
    let x = fk(&model, plant.readings().theta.as_slice());
    let dp = (x.translation.vector - x_0.translation.vector).norm();
    let dr = x.rotation.angle_to(&x_0.rotation);
    println!("cartesian impedance hold: |Δp| = {dp:.2e} m, Δθ = {dr:.2e} rad after 3 s");
    assert!(dp < 2e-3, "position drifted {dp} m");
    assert!(dr < 0.01, "orientation drifted {dr} rad");
    let st = law.status();
    assert_eq!(st.mode, Mode::Task);
    assert!(st.f.is_none(), "no friction observer");
    assert_eq!(st.x_n, Some(*law.x_s()), "x_n is FK(q_s)");
}

#[test]
fn joint_impedance_reaches_a_joint_step_on_the_frictionless_gen3() {
    let mut plant = frictionless_gen3();
    let mut law = JointImpedanceLaw::new(&gen3_config(), Model::gen3()).unwrap();
    start_on_plant(&mut law, &plant);
    let step = robots::Package::gen3().demo.joint_step.clone();
    let q_d: Vec<f64> = plant
        .readings()
        .theta
        .iter()
        .zip(&step)
        .map(|(q, s)| q + s)
        .collect();
    law.set_setpoint(&Setpoint::Joint {
        q_d: &q_d,
        qd_d: None,
    })
    .unwrap();
    let before = max_abs_diff(plant.readings().theta.as_slice(), &q_d);
    run_on_plant(&mut law, &mut plant, 10_000, |_, _| {});
    let err = max_abs_diff(plant.readings().theta.as_slice(), &q_d);
    let speed = plant.readings().theta_dot.amax();
    println!("joint impedance step: max |θ - q_d| {before:.3} -> {err:.2e} rad, |θ̇| {speed:.1e}");
    assert!(before >= 0.3);
    // The springs' g(θ) − g(q) mismatch leaves a few mrad at K_p = 20 Nm/rad.
    assert!(err < 5e-3, "max |θ - q_d| = {err} rad");
    assert!(speed < 0.01, "still moving at {speed} rad/s");
}

#[test]
fn cartesian_impedance_reaches_a_3cm_move_on_the_frictionless_gen3() {
    let mut plant = frictionless_gen3();
    let model = Model::gen3();
    let mut law = CartesianImpedanceLaw::new(&gen3_config(), model.clone()).unwrap();
    start_on_plant(&mut law, &plant);
    let mut x_d = *law.x_s();
    x_d.translation.vector.x += 0.03;
    law.set_setpoint(&task(&x_d)).unwrap();
    run_on_plant(&mut law, &mut plant, 6000, |_, _| {});
    let x = fk(&model, plant.readings().theta.as_slice());
    let dp = (x.translation.vector - x_d.translation.vector).norm();
    let dr = x.rotation.angle_to(&x_d.rotation);
    // The link side (what the tool does) is within the springs' deflection.
    let x_link = fk(&model, plant.true_state().q.as_slice());
    let dp_link = (x_link.translation.vector - x_d.translation.vector).norm();
    println!(
        "cartesian impedance 3 cm move: |p - p_d| = {dp:.2e} m (link side {dp_link:.2e} m), rotation {dr:.2e} rad"
    );
    assert!(dp < 2e-3, "|p - p_d| = {dp} m");
    assert!(dr < 0.01, "rotation error {dr} rad");
    assert!(dp_link < 5e-3, "link side |p - p_d| = {dp_link} m");
}

#[test]
fn each_law_refuses_the_other_kind_and_keeps_its_target() {
    let plant = frictionless_gen3();
    let model = Model::gen3();
    let theta = plant.readings().theta.clone();
    let x = fk(&model, theta.as_slice());

    let mut joint = JointImpedanceLaw::new(&gen3_config(), model.clone()).unwrap();
    assert_eq!(
        joint.set_setpoint(&Setpoint::Joint {
            q_d: theta.as_slice(),
            qd_d: None
        }),
        Err(SetpointError::NotRunning)
    );
    start_on_plant(&mut joint, &plant);
    let q_d: Vec<f64> = theta.iter().map(|q| q + 0.1).collect();
    joint
        .set_setpoint(&Setpoint::Joint {
            q_d: &q_d,
            qd_d: None,
        })
        .unwrap();
    let reference = joint.clone();
    assert_eq!(
        joint.set_setpoint(&task(&x)),
        Err(SetpointError::NotSupported {
            kind: "task",
            law: "joint-impedance",
            accepted: "joint"
        })
    );
    same_next_step(joint, reference, &plant);

    let mut cart = CartesianImpedanceLaw::new(&gen3_config(), model).unwrap();
    start_on_plant(&mut cart, &plant);
    let mut x_d = x;
    x_d.translation.vector.z -= 0.03;
    cart.set_setpoint(&task(&x_d)).unwrap();
    let reference = cart.clone();
    assert_eq!(
        cart.set_setpoint(&Setpoint::Joint {
            q_d: &q_d,
            qd_d: None
        }),
        Err(SetpointError::NotSupported {
            kind: "joint",
            law: "cartesian-impedance",
            accepted: "task"
        })
    );
    same_next_step(cart, reference, &plant);
}

/// `a` and `b` give the same τ_c on the plant's reading.
fn same_next_step<L: Law>(mut a: L, mut b: L, plant: &Plant) {
    let r = plant.readings();
    let reading = Reading {
        q_s: r.theta.as_slice(),
        qd_s: r.theta_dot.as_slice(),
        tau_s: r.tau_s.as_slice(),
    };
    let (mut ta, mut tb) = (vec![0.0; 7], vec![0.0; 7]);
    a.step(&reading, &mut ta).unwrap();
    b.step(&reading, &mut tb).unwrap();
    assert_eq!(ta, tb, "a refused setpoint changed the target");
}

#[test]
fn setpoints_get_the_formulations_checks_measured_from_q_s() {
    let plant = frictionless_gen3();
    let model = Model::gen3();
    let theta = plant.readings().theta.clone();
    let mut joint = JointImpedanceLaw::new(&gen3_config(), model.clone()).unwrap();
    start_on_plant(&mut joint, &plant);
    // [setpoint_step] max_joint = 0.5 rad, from q_s.
    let mut q_d = theta.as_slice().to_vec();
    q_d[0] += 0.6;
    match joint.set_setpoint(&Setpoint::Joint {
        q_d: &q_d,
        qd_d: None,
    }) {
        Err(SetpointError::JointStep {
            index: 0,
            from,
            max,
            ..
        }) => {
            assert_eq!(from, theta[0]);
            assert_eq!(max, 0.5);
        }
        other => panic!("expected JointStep, got {other:?}"),
    }
    // Joint 2 (index 1) has limits ±2.41 rad.
    let mut q_d = theta.as_slice().to_vec();
    q_d[1] = 3.0;
    assert!(matches!(
        joint.set_setpoint(&Setpoint::Joint { q_d: &q_d, qd_d: None }),
        Err(SetpointError::OutsideLimits { index: 1, ref joint, .. }) if joint == "joint_2"
    ));
    assert!(matches!(
        joint.set_setpoint(&Setpoint::Joint {
            q_d: &q_d[..6],
            qd_d: None
        }),
        Err(SetpointError::WrongLength {
            field: "q_d",
            got: 6,
            expected: 7
        })
    ));

    let mut cart = CartesianImpedanceLaw::new(&gen3_config(), model).unwrap();
    start_on_plant(&mut cart, &plant);
    let x = *cart.x_s();
    let mut far = x;
    far.translation.vector.x += 0.25;
    assert!(matches!(
        cart.set_setpoint(&task(&far)),
        Err(SetpointError::PositionStep { max: 0.2, .. })
    ));
    let mut away = x;
    away.translation.vector = Vector3::new(5.0, 0.0, 0.0);
    assert!(matches!(
        cart.set_setpoint(&task(&away)),
        Err(SetpointError::OutOfReach { .. })
    ));
    assert!(matches!(
        cart.set_setpoint(&Setpoint::Task {
            position: x.translation.vector,
            orientation: Quaternion::new(1.1, 0.0, 0.0, 0.0),
        }),
        Err(SetpointError::NonUnitQuaternion { .. })
    ));
    let turned = UnitQuaternion::from_euler_angles(0.6, 0.0, 0.0) * x.rotation;
    assert!(matches!(
        cart.set_setpoint(&Setpoint::Task {
            position: x.translation.vector,
            orientation: *turned.quaternion(),
        }),
        Err(SetpointError::RotationStep { max: 0.5, .. })
    ));
}

#[test]
fn cartesian_rate_limit_bounds_every_step_default_1000_nm_per_s() {
    let model = Model::gen3();
    let law = CartesianImpedanceLaw::new(&gen3_config(), model.clone()).unwrap();
    assert_eq!(DEFAULT_MAX_TORQUE_RATE, 1000.0);
    assert!(
        law.max_torque_step().iter().all(|&s| s == 1.0),
        "1 Nm per 1 ms period while [torque_rate_limit] is off"
    );
    let cfg = gen3_config()
        .merged_with_toml("[torque_rate_limit]\nenabled = true\nmax_rate = 300.0\n")
        .unwrap();
    let law = CartesianImpedanceLaw::new(&cfg, model).unwrap();
    assert!(
        law.max_torque_step()
            .iter()
            .all(|&s| (s - 0.3).abs() < 1e-12),
        "max_rate * dt when on: {}",
        law.max_torque_step()
    );

    for (cfg, max_step) in [(gen3_config(), 1.0), (cfg, 0.3)] {
        let mut plant = frictionless_gen3();
        let mut law = CartesianImpedanceLaw::new(&cfg, Model::gen3()).unwrap();
        start_on_plant(&mut law, &plant);
        let mut x_d = *law.x_s();
        x_d.translation.vector += Vector3::new(0.15, 0.0, -0.1);
        law.set_setpoint(&task(&x_d)).unwrap();
        // The start's τ_c is g(q_s): the first step is bounded from it too.
        let mut prev = law.status().tau_task.unwrap().to_vec();
        let (mut limited_steps, mut worst) = (0, 0.0_f64);
        run_on_plant(&mut law, &mut plant, 300, |law, tau_c| {
            worst = worst.max(max_abs_diff(tau_c, &prev));
            prev.copy_from_slice(tau_c);
            limited_steps += usize::from(law.rate_limited() > 0);
        });
        println!(
            "rate limit {max_step} Nm/step: worst |Δτ_c| = {worst:.4}, {limited_steps} steps limited"
        );
        assert!(worst <= max_step + 1e-12, "|Δτ_c| = {worst} > {max_step}");
        assert!(limited_steps > 0, "the move must need the limit");
    }
}

#[test]
fn joint_rate_limit_applies_as_the_formulation_when_enabled() {
    let step_of = |cfg: &ControllerConfig| {
        let plant = frictionless_gen3();
        let mut law = JointImpedanceLaw::new(cfg, Model::gen3()).unwrap();
        start_on_plant(&mut law, &plant);
        let g = law.status().tau_task.unwrap().to_vec();
        let mut q_d = plant.readings().theta.as_slice().to_vec();
        q_d[0] += 0.4; // K_p 20 Nm/rad: an 8 Nm jump
        law.set_setpoint(&Setpoint::Joint {
            q_d: &q_d,
            qd_d: None,
        })
        .unwrap();
        let r = plant.readings();
        let mut tau_c = vec![0.0; 7];
        law.step(
            &Reading {
                q_s: r.theta.as_slice(),
                qd_s: r.theta_dot.as_slice(),
                tau_s: r.tau_s.as_slice(),
            },
            &mut tau_c,
        )
        .unwrap();
        (max_abs_diff(&tau_c, &g), law.rate_limited())
    };
    let (jump, limited) = step_of(&gen3_config());
    assert!(jump > 7.0 && limited == 0, "off by default: {jump} Nm");
    let on = gen3_config()
        .merged_with_toml("[torque_rate_limit]\nenabled = true\nmax_rate = 1000.0\n")
        .unwrap();
    let (jump, limited) = step_of(&on);
    assert!(jump <= 1.0 + 1e-12 && limited == 1, "{jump} Nm, {limited}");
}

#[test]
fn torque_limit_applies_last() {
    let cfg = gen3_config()
        .merged_with_toml("[torque_limit]\nmax = 2.0\n")
        .unwrap();
    let plant = frictionless_gen3();
    let mut law = JointImpedanceLaw::new(&cfg, Model::gen3()).unwrap();
    start_on_plant(&mut law, &plant);
    let mut tau_c = vec![0.0; 7];
    run_on_plant(&mut law, &mut plant.clone(), 1, |_, t| {
        tau_c.copy_from_slice(t)
    });
    assert!(tau_c.iter().all(|t| t.abs() <= 2.0), "{tau_c:?}");
    assert!(law.torque_limited() > 0, "the Gen3's gravity exceeds 2 Nm");
    assert!(law.status().tau_task.unwrap().iter().any(|t| t.abs() > 2.0));
}

#[test]
fn step_before_start_and_bad_readings_are_refused() {
    let mut law = CartesianImpedanceLaw::new(&gen3_config(), Model::gen3()).unwrap();
    let (q, qd, tau) = (home(), vec![0.0; 7], vec![0.0; 7]);
    let mut tau_c = vec![0.0; 7];
    let r = Reading {
        q_s: &q,
        qd_s: &qd,
        tau_s: &tau,
    };
    assert_eq!(law.step(&r, &mut tau_c), Err(StepError::NotRunning));
    law.start(&r).unwrap();
    let bad = [f64::NAN; 7];
    assert!(matches!(
        law.step(
            &Reading {
                q_s: &q,
                qd_s: &bad,
                tau_s: &tau
            },
            &mut tau_c
        ),
        Err(StepError::NonFinite {
            field: "qd_s",
            index: 0,
            ..
        })
    ));
    assert!(matches!(
        law.step(
            &Reading {
                q_s: &q[..6],
                qd_s: &qd,
                tau_s: &tau
            },
            &mut tau_c
        ),
        Err(StepError::WrongLength { field: "q_s", .. })
    ));
    law.step(&r, &mut tau_c).unwrap();
    law.stop();
    assert_eq!(law.step(&r, &mut tau_c), Err(StepError::NotRunning));
}

#[test]
fn any_law_builds_by_name_and_delegates() {
    assert_eq!(
        LAW_NAMES,
        &["compliant", "joint-impedance", "cartesian-impedance"]
    );
    let cfg = gen3_config();
    let err = AnyLaw::new("pd", &cfg, Model::gen3()).unwrap_err();
    assert_eq!(
        err,
        AnyLawError::UnknownLaw {
            name: "pd".to_string()
        }
    );
    let msg = err.to_string();
    assert!(
        msg.contains("'pd'") && LAW_NAMES.iter().all(|n| msg.contains(n)),
        "{msg}"
    );
    let bad = cfg.merged_with_toml("[gains]\nkp = [1.0, 2.0]\n").unwrap();
    assert!(matches!(
        AnyLaw::new("joint-impedance", &bad, Model::gen3()),
        Err(AnyLawError::Config(_))
    ));

    let plant = frictionless_gen3();
    let theta = plant.readings().theta.clone();
    let q_d: Vec<f64> = theta.iter().map(|q| q + 0.05).collect();
    let mut x_d = fk(&Model::gen3(), theta.as_slice());
    x_d.translation.vector.z += 0.02;
    for name in LAW_NAMES {
        let mut any = AnyLaw::new(name, &cfg, Model::gen3()).unwrap();
        assert_eq!(any.law_name(), *name);
        let (mut direct, setpoint): (Box<dyn Law>, Setpoint<'_>) = match *name {
            "compliant" => (
                Box::new(controller::Controller::new(&cfg, Model::gen3()).unwrap()),
                Setpoint::Joint {
                    q_d: &q_d,
                    qd_d: None,
                },
            ),
            "joint-impedance" => (
                Box::new(JointImpedanceLaw::new(&cfg, Model::gen3()).unwrap()),
                Setpoint::Joint {
                    q_d: &q_d,
                    qd_d: None,
                },
            ),
            _ => (
                Box::new(CartesianImpedanceLaw::new(&cfg, Model::gen3()).unwrap()),
                task(&x_d),
            ),
        };
        assert_eq!(any.name(), direct.name());
        assert_eq!(any.dt(), 0.001);
        assert_eq!(any.task_frame(), direct.task_frame());
        start_on_plant(&mut any, &plant);
        start_on_plant(&mut *direct, &plant);
        any.set_setpoint(&setpoint).unwrap();
        direct.set_setpoint(&setpoint).unwrap();
        let (mut a, mut d) = (vec![0.0; 7], vec![0.0; 7]);
        let mut p1 = plant.clone();
        let mut p2 = plant.clone();
        run_on_plant(&mut any, &mut p1, 50, |_, t| a.copy_from_slice(t));
        run_on_plant(&mut *direct, &mut p2, 50, |_, t| d.copy_from_slice(t));
        assert_eq!(a, d, "{name}: AnyLaw is the law itself");
        assert_eq!(any.status().tau_task, direct.status().tau_task, "{name}");
        assert_eq!(any.status().mode, direct.status().mode, "{name}");
    }
}
