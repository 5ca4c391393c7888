//! The 1 kHz path allocates nothing: a counting global allocator (global in
//! this test binary only) over 10 000 steps in joint and task space, with the
//! pure law, with every extension on, and with the trajectory on (in place
//! of the setpoint filter, which it excludes), setpoints changed while
//! running (mid-move for the trajectory).

use controller::{Controller, ControllerConfig, Reading, Setpoint};
use model::Model;
use nalgebra::{UnitQuaternion, Vector3};

const ALL_EXTENSIONS: &str = "[torque_rate_limit]\nenabled = true\n[null_space]\nenabled = true\nstiffness = 5.0\n\
    [setpoint_filter]\nenabled = true\n[joint_limit_push]\nenabled = true\n";

/// Allocations made by 10 000 steps (and a setpoint change every 1000).
fn allocations(config: &ControllerConfig, task: bool) -> usize {
    let mut ctl = Controller::new(config, Model::gen3()).unwrap();
    let n = ctl.model().nq();
    let mut q_s = vec![0.1; n];
    let mut qd_s = vec![0.0; n];
    let mut tau_s = vec![0.5; n];
    let mut q_d = vec![0.2; n];
    ctl.start(&Reading {
        q_s: &q_s,
        qd_s: &qd_s,
        tau_s: &tau_s,
    })
    .unwrap();
    let (allocations, ()) = alloc_count::count(|| {
        for k in 0..10_000 {
            if k % 1000 == 0 {
                let s = 0.01 * (k / 1000) as f64;
                if task {
                    let orientation = *UnitQuaternion::from_euler_angles(3.0, s, 0.0).quaternion();
                    ctl.set_setpoint(&Setpoint::Task {
                        position: Vector3::new(0.5, s, 0.4),
                        orientation,
                    })
                    .unwrap();
                } else {
                    q_d[1] = s;
                    ctl.set_setpoint(&Setpoint::Joint {
                        q_d: &q_d,
                        qd_d: None,
                    })
                    .unwrap();
                }
            }
            let out = ctl
                .step(&Reading {
                    q_s: &q_s,
                    qd_s: &qd_s,
                    tau_s: &tau_s,
                })
                .unwrap();
            // Feed a little of the command back so the numbers change each step.
            for i in 0..n {
                tau_s[i] = out.tau_c[i] * 0.9;
                qd_s[i] = out.qd_n[i];
                q_s[i] = out.q_n[i];
            }
        }
    });
    allocations
}

#[test]
fn ten_thousand_steps_allocate_nothing() {
    // The setpoints below jump far from the start pose, which the default
    // step bound refuses (its own allocation-free refusals are counted in
    // node_no_alloc); here they must be taken, so the bound is off.
    let pure = ControllerConfig::gen3_default()
        .merged_with_toml("[setpoint_step]\nenabled = false\n[trajectory]\nenabled = false\n")
        .unwrap();
    let all = pure.merged_with_toml(ALL_EXTENSIONS).unwrap();
    let trajectory = all
        .merged_with_toml("[setpoint_filter]\nenabled = false\n[trajectory]\nenabled = true\n")
        .unwrap();
    // The counter must see allocations at all, or the test proves nothing.
    let (seen, v) = alloc_count::count(|| std::hint::black_box(Vec::<u8>::with_capacity(64)));
    assert!(seen > 0 && v.capacity() >= 64);
    assert_eq!(allocations(&pure, false), 0, "joint space, defaults");
    assert_eq!(allocations(&pure, true), 0, "task space, defaults");
    assert_eq!(allocations(&all, false), 0, "joint space, all extensions");
    assert_eq!(allocations(&all, true), 0, "task space, all extensions");
    assert_eq!(
        allocations(&trajectory, false),
        0,
        "joint space, trajectory"
    );
    assert_eq!(allocations(&trajectory, true), 0, "task space, trajectory");
}
