//! One full controller step on the Gen3 (`cargo bench -p controller`).
//! Goals on this machine kind: joint_step <= 1 µs, task_step <= 2 µs.
//! `*_goal_every_period`: the trajectory generator's worst case, a new goal
//! (with a velocity) planned in every period, then the step.

use controller::{Controller, ControllerConfig, Goal, Law, Reading, Setpoint};
use criterion::{Criterion, criterion_group, criterion_main};
use model::Model;
use nalgebra::{UnitQuaternion, Vector3};
use std::hint::black_box;

const Q_S: [f64; 7] = [0.1, 0.5, -0.3, 1.2, 0.4, -0.8, 0.9];
const QD_S: [f64; 7] = [0.02, -0.01, 0.03, 0.01, -0.04, 0.02, 0.05];
const TAU_S: [f64; 7] = [0.5, -12.0, 0.4, -5.0, 0.2, -0.6, 0.1];

fn started(config: &ControllerConfig) -> Controller {
    let mut c = Controller::new(config, Model::gen3()).unwrap();
    c.start(&Reading {
        q_s: &Q_S,
        qd_s: &QD_S,
        tau_s: &TAU_S,
    })
    .unwrap();
    c
}

fn task_setpoint(c: &mut Controller) {
    let orientation = *UnitQuaternion::from_euler_angles(3.0, 0.1, 0.2).quaternion();
    c.set_setpoint(&Setpoint::Task {
        position: Vector3::new(0.45, 0.05, 0.35),
        orientation,
    })
    .unwrap();
}

fn bench(cr: &mut Criterion) {
    // No setpoint step bound: the benches' targets are farther than it from
    // the reading; the bound is checked in set_setpoint, not in a step.
    let defaults = ControllerConfig::gen3_default()
        .merged_with_toml("[setpoint_step]\nenabled = false\n")
        .unwrap();
    let extended = defaults
        .merged_with_toml(
            "[torque_rate_limit]\nenabled = true\n[null_space]\nenabled = true\nstiffness = 5.0\n\
             [setpoint_filter]\nenabled = true\n[trajectory]\nenabled = false\n\
             [joint_limit_push]\nenabled = true\n",
        )
        .unwrap();
    let reading = Reading {
        q_s: &Q_S,
        qd_s: &QD_S,
        tau_s: &TAU_S,
    };
    let mut g = cr.benchmark_group("controller");

    let mut c = started(&defaults);
    let q_d = [0.2, 0.6, -0.2, 1.3, 0.5, -0.7, 1.0];
    c.set_setpoint(&Setpoint::Joint {
        q_d: &q_d,
        qd_d: None,
    })
    .unwrap();
    g.bench_function("joint_step", |b| {
        b.iter(|| c.step(black_box(&reading)).unwrap().tau_c[0])
    });

    let mut c = started(&defaults);
    task_setpoint(&mut c);
    g.bench_function("task_step", |b| {
        b.iter(|| c.step(black_box(&reading)).unwrap().tau_c[0])
    });

    // The same steps through the Law trait, as the controller process runs
    // them (τ_c copied into the caller's buffer).
    let mut tau_c = [0.0; 7];
    let mut c = started(&defaults);
    c.set_setpoint(&Setpoint::Joint {
        q_d: &q_d,
        qd_d: None,
    })
    .unwrap();
    g.bench_function("joint_step_law", |b| {
        b.iter(|| {
            Law::step(&mut c, black_box(&reading), &mut tau_c).unwrap();
            tau_c[0]
        })
    });

    let mut c = started(&defaults);
    task_setpoint(&mut c);
    g.bench_function("task_step_law", |b| {
        b.iter(|| {
            Law::step(&mut c, black_box(&reading), &mut tau_c).unwrap();
            tau_c[0]
        })
    });

    let mut c = started(&extended);
    c.set_setpoint(&Setpoint::Joint {
        q_d: &q_d,
        qd_d: None,
    })
    .unwrap();
    g.bench_function("joint_step_all_extensions", |b| {
        b.iter(|| c.step(black_box(&reading)).unwrap().tau_c[0])
    });

    let mut c = started(&extended);
    task_setpoint(&mut c);
    g.bench_function("task_step_all_extensions", |b| {
        b.iter(|| c.step(black_box(&reading)).unwrap().tau_c[0])
    });
    // A stream's worst case: a new goal in every period, each planned from
    // the moving target's state (two goals alternating, with velocities).
    let mut c = started(&defaults);
    let q_b = [0.25, 0.55, -0.25, 1.25, 0.45, -0.75, 0.95];
    let (v_a, v_b) = ([0.1; 7], [-0.1; 7]);
    let mut flip = false;
    g.bench_function("joint_goal_every_period", |b| {
        b.iter(|| {
            flip = !flip;
            let (q, v) = if flip { (&q_d, &v_a) } else { (&q_b, &v_b) };
            c.set_goal(&Goal {
                reach_in: 0.01,
                ..Goal::now(Setpoint::Joint {
                    q_d: q,
                    qd_d: Some(v),
                })
            })
            .unwrap();
            c.step(black_box(&reading)).unwrap().tau_c[0]
        })
    });

    let mut c = started(&defaults);
    task_setpoint(&mut c);
    let orientation = *UnitQuaternion::from_euler_angles(3.0, 0.1, 0.2).quaternion();
    g.bench_function("task_goal_every_period", |b| {
        b.iter(|| {
            flip = !flip;
            let (y, v) = if flip { (0.05, 0.05) } else { (0.06, -0.05) };
            c.set_goal(&Goal {
                task_velocity: Some((Vector3::new(0.0, v, 0.0), Vector3::zeros())),
                reach_in: 0.01,
                ..Goal::now(Setpoint::Task {
                    position: Vector3::new(0.45, y, 0.35),
                    orientation,
                })
            })
            .unwrap();
            c.step(black_box(&reading)).unwrap().tau_c[0]
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
