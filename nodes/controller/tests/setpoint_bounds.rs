//! Setpoints a real arm could not follow are refused and the previous goal
//! stays: a position beyond the reach derived from the model, a non-unit or
//! non-finite pose, a joint goal beyond its limits, and (while no setpoint
//! filter is on) a step larger than `[setpoint_step]`. Each refusal names
//! the bound, the value and the accepted range; the node answers it on its
//! setpoint reply.

// The controller library's test robots (pendulum, planar arm): one file.
#[path = "../../../controller/tests/common/mod.rs"]
mod common;

use common::{PENDULUM_URDF, PLANAR2_URDF};
use controller::{
    ConfigError, Controller, ControllerConfig, Mode, Reach, Reading, Setpoint, SetpointError,
};
use controller_node::ControlNode;
use model::math::{Isometry3, JointVector, UnitQuaternion, Vector3};
use model::{Data, Model, forward_kinematics, frame_placement};
use nalgebra::Quaternion;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wire::{self, BackendKind, Sensors, SetpointReply};

/// The trajectory off: these tests check that a goal is the law's target
/// at once (and the step bound that then applies).
const STEPS: &str = "[trajectory]\nenabled = false\n";

/// A Gen3 posture away from the joint limits, rad.
const Q0: [f64; 7] = [0.0, 0.26, 3.0, -2.27, 0.0, 0.96, 1.57];

fn gen3(toml: &str) -> Controller {
    let cfg = ControllerConfig::gen3_default()
        .merged_with_toml(STEPS)
        .unwrap()
        .merged_with_toml(toml)
        .unwrap();
    let mut c = Controller::new(&cfg, Model::gen3()).unwrap();
    let z = [0.0; 7];
    c.start(&Reading {
        q_s: &Q0,
        qd_s: &z,
        tau_s: &z,
    })
    .unwrap();
    c
}

/// The end frame's pose at `q`.
fn pose(model: &Model, q: &[f64]) -> Isometry3 {
    let mut d = Data::new(model);
    forward_kinematics(model, &mut d, &JointVector::from_column_slice(q));
    frame_placement(model, &d, model.end_frame())
}

/// Refused with a message holding every piece of `texts`, and the law still
/// holds its previous target (q_d of the hold, joint mode). A copy takes the
/// step, so the nominal state the next check measures from stays Q0.
fn refused(c: &mut Controller, sp: &Setpoint, texts: &[&str]) -> SetpointError {
    let e = c.set_setpoint(sp).unwrap_err();
    let msg = e.to_string();
    for t in texts {
        assert!(msg.contains(t), "{msg:?} does not contain {t:?}");
    }
    let z = [0.0; 7];
    let mut probe = c.clone();
    let out = probe
        .step(&Reading {
            q_s: &Q0,
            qd_s: &z,
            tau_s: &z,
        })
        .unwrap();
    assert_eq!(out.mode, Mode::Joint, "mode kept after {msg}");
    let moved = out
        .q_d
        .iter()
        .zip(&Q0)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(moved < 1e-12, "previous goal kept after {msg}: {moved}");
    e
}

fn task(p: Vector3, r: &UnitQuaternion) -> Setpoint<'static> {
    Setpoint::Task {
        position: p,
        orientation: *r.quaternion(),
    }
}

#[test]
fn reach_is_the_sum_of_the_link_offsets() {
    // Planar arm: two 1 m links from the first joint at the origin.
    let planar = Model::from_urdf_str(PLANAR2_URDF).unwrap();
    let r = Reach::of(&planar, planar.end_frame());
    assert_eq!(r.center, Vector3::zeros());
    assert!((r.radius - 2.0).abs() < 1e-12, "{r:?}");
    let pendulum = Model::from_urdf_str(PENDULUM_URDF).unwrap();
    let r = Reach::of(&pendulum, pendulum.end_frame());
    assert!((r.radius - 1.0).abs() < 1e-12, "{r:?}");

    // Gen3: the bound holds for every posture, and is not loose by much.
    let m = Model::gen3();
    let r = Reach::of(&m, m.end_frame());
    assert!(r.radius > 1.0 && r.radius < 1.4, "{r:?}");
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for _ in 0..2000 {
        let q: Vec<f64> = m
            .joints()
            .iter()
            .map(|j| rng.random_range(j.lower.max(-3.2)..j.upper.min(3.2)))
            .collect();
        let d = (pose(&m, &q).translation.vector - r.center).norm();
        assert!(d <= r.radius + 1e-12, "{d} > {}", r.radius);
    }
    // Stretched out (q = 0, straight up) the chain comes close to the bound.
    let up = (pose(&m, &[0.0; 7]).translation.vector - r.center).norm();
    assert!(up <= r.radius && up >= 0.9 * r.radius, "{up} vs {r:?}");
}

#[test]
fn a_position_beyond_the_reach_is_refused() {
    let mut c = gen3("[setpoint_step]\nenabled = false\n");
    let reach = c.params().reach;
    let e = refused(
        &mut c,
        &task(Vector3::new(5.0, 0.0, 0.4), &UnitQuaternion::identity()),
        &[
            "(5, 0, 0.4) m",
            "from the first joint's origin",
            &format!("accepted: <= {} m", reach.radius),
            "reach",
        ],
    );
    assert!(matches!(e, SetpointError::OutOfReach { distance, .. } if distance > 4.9));
    // Just inside the ball is not refused for reach.
    let dir = Vector3::new(1.0, 0.0, 0.0);
    let inside = reach.center + dir * (reach.radius - 1e-6);
    c.set_setpoint(&task(inside, &UnitQuaternion::identity()))
        .unwrap();
}

#[test]
fn a_non_unit_or_non_finite_pose_is_refused() {
    let mut c = gen3("");
    let p = pose(c.model(), &Q0).translation.vector;
    let cases = [
        (
            Setpoint::Task {
                position: p,
                orientation: Quaternion::new(1.1, 0.0, 0.0, 0.0),
            },
            "norm 1.1",
        ),
        (
            Setpoint::Task {
                position: Vector3::new(p.x, f64::NAN, p.z),
                orientation: Quaternion::new(1.0, 0.0, 0.0, 0.0),
            },
            "position[1] = NaN",
        ),
        (
            Setpoint::Task {
                position: p,
                orientation: Quaternion::new(1.0, f64::INFINITY, 0.0, 0.0),
            },
            "orientation[1] = inf",
        ),
    ];
    for (sp, text) in &cases {
        refused(&mut c, sp, &[text, "accepted"]);
    }
}

#[test]
fn a_joint_goal_beyond_its_limits_is_refused() {
    let mut c = gen3("[setpoint_step]\nenabled = false\n");
    let mut q = Q0;
    q[1] = 2.5; // joint_2: ±2.24 rad
    let e = refused(
        &mut c,
        &Setpoint::Joint {
            q_d: &q,
            qd_d: None,
        },
        &["q_d[1] = 2.5", "joint_2", "accepted: -2.2"],
    );
    assert!(matches!(e, SetpointError::OutsideLimits { index: 1, .. }));
}

#[test]
fn a_joint_step_beyond_max_joint_is_refused() {
    let mut c = gen3("[setpoint_step]\nmax_joint = 0.5\n");
    let mut q = Q0;
    q[3] += 0.6;
    let e = refused(
        &mut c,
        &Setpoint::Joint {
            q_d: &q,
            qd_d: None,
        },
        &[
            "q_d[3]",
            "step of 0.6",
            "setpoint_step.max_joint = 0.5 rad",
            "setpoint_filter is off",
        ],
    );
    assert!(matches!(e, SetpointError::JointStep { index: 3, max, .. } if max == 0.5));
    // Within the bound: taken.
    q[3] = Q0[3] + 0.4;
    c.set_setpoint(&Setpoint::Joint {
        q_d: &q,
        qd_d: None,
    })
    .unwrap();
    // A continuous joint (joint_1) goes the shortest way: a full turn more
    // is a small step.
    let mut c = gen3("");
    let mut q = Q0;
    q[0] += std::f64::consts::TAU + 0.1;
    c.set_setpoint(&Setpoint::Joint {
        q_d: &q,
        qd_d: None,
    })
    .unwrap();
    // Without shortest_path the full turn is a step of 2π + 0.1.
    let mut c = gen3("[shortest_path]\nenabled = false\n");
    refused(
        &mut c,
        &Setpoint::Joint {
            q_d: &q,
            qd_d: None,
        },
        &["q_d[0]", "max_joint = 0.5"],
    );
}

#[test]
fn a_task_step_beyond_max_position_or_max_rotation_is_refused() {
    let mut c = gen3("[setpoint_step]\nmax_position = 0.2\nmax_rotation = 0.5\n");
    let x_n = pose(c.model(), &Q0);
    let p_n = x_n.translation.vector;
    let far = p_n + Vector3::new(0.0, 0.25, 0.0);
    let e = refused(
        &mut c,
        &task(far, &x_n.rotation),
        &["0.25", "setpoint_step.max_position = 0.2 m"],
    );
    assert!(matches!(e, SetpointError::PositionStep { step, .. } if (step - 0.25).abs() < 1e-9));
    let turned = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.6) * x_n.rotation;
    let e = refused(
        &mut c,
        &task(p_n, &turned),
        &["0.6", "setpoint_step.max_rotation = 0.5 rad"],
    );
    assert!(matches!(e, SetpointError::RotationStep { step, .. } if (step - 0.6).abs() < 1e-9));
    // Within both bounds: taken, and the law is in task mode.
    let near = p_n + Vector3::new(0.0, 0.15, 0.0);
    let turned = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.4) * x_n.rotation;
    c.set_setpoint(&task(near, &turned)).unwrap();
    assert_eq!(c.mode(), Mode::Task);
}

#[test]
fn no_step_bound_with_the_filter_on_or_the_bound_off() {
    let mut q = Q0;
    q[3] += 1.0;
    for toml in [
        "[setpoint_filter]\nenabled = true\ntime_constant = 0.2\n",
        "[setpoint_step]\nenabled = false\n",
    ] {
        let mut c = gen3(toml);
        assert!(c.params().setpoint_step.is_none(), "{toml}");
        c.set_setpoint(&Setpoint::Joint {
            q_d: &q,
            qd_d: None,
        })
        .unwrap_or_else(|e| panic!("{toml}: {e}"));
    }
    // The reach is a bound of the arm, not of the target's speed: it stays.
    let mut c = gen3("[setpoint_filter]\nenabled = true\ntime_constant = 0.2\n");
    refused(
        &mut c,
        &task(Vector3::new(5.0, 0.0, 0.4), &UnitQuaternion::identity()),
        &["reach"],
    );
}

#[test]
fn step_bounds_in_the_configuration_are_checked() {
    for (toml, field, value, accepted) in [
        ("max_joint = 0.0", "setpoint_step.max_joint", "0", "> 0 rad"),
        (
            "max_joint = -1.0",
            "setpoint_step.max_joint",
            "-1",
            "> 0 rad",
        ),
        (
            "max_position = nan",
            "setpoint_step.max_position",
            "NaN",
            "finite",
        ),
        (
            "max_rotation = inf",
            "setpoint_step.max_rotation",
            "inf",
            "finite",
        ),
        (
            "max_position = 0.0",
            "setpoint_step.max_position",
            "0",
            "> 0 m",
        ),
    ] {
        let cfg = ControllerConfig::gen3_default()
            .merged_with_toml(STEPS)
            .unwrap()
            .merged_with_toml(&format!("[setpoint_step]\n{toml}\n"))
            .unwrap();
        let e = Controller::new(&cfg, Model::gen3())
            .map(|_| ())
            .unwrap_err();
        assert!(
            matches!(
                e,
                ConfigError::OutOfRange { .. } | ConfigError::NonFinite { .. }
            ),
            "{e:?}"
        );
        let msg = e.to_string();
        for t in [field, value, accepted] {
            assert!(msg.contains(t), "{toml}: {msg:?} lacks {t:?}");
        }
    }
    // An unknown key is refused by name.
    let e = ControllerConfig::gen3_default()
        .merged_with_toml(STEPS)
        .unwrap()
        .merged_with_toml("[setpoint_step]\nmax_jointt = 0.1\n")
        .unwrap_err();
    assert!(e.to_string().contains("max_jointt"), "{e}");
    // Omitted: the documented defaults.
    let d = ControllerConfig::gen3_default()
        .merged_with_toml(STEPS)
        .unwrap()
        .setpoint_step;
    assert!(d.enabled);
    assert_eq!(
        (d.max_joint, d.max_position, d.max_rotation),
        (0.5, 0.2, 0.5)
    );
}

#[test]
fn the_node_answers_each_setpoint_and_keeps_the_goal_on_refusal() {
    let ctl = Controller::new(
        &ControllerConfig::gen3_default()
            .merged_with_toml(STEPS)
            .unwrap(),
        Model::gen3(),
    )
    .unwrap();
    let mut node = ControlNode::new(ctl, 50).unwrap();
    let mut s = Sensors::new(7, BackendKind::Sim).unwrap();
    s.hal_instance_id = 1;
    s.seq = 1;
    s.q_s_mut().copy_from_slice(&Q0);
    node.on_sensors(&s, 1_000_000).unwrap();
    assert!(node.take_reply().is_none(), "no setpoint, no reply");

    let mut goal = Q0;
    goal[1] += 0.2;
    let mut ok = wire::Setpoint::joint(&goal, None).unwrap();
    ok.seq = 7;
    node.on_setpoint(&ok);
    let r = *node.take_reply().expect("a reply");
    assert_eq!((r.setpoint_seq, r.verdict), (7, SetpointReply::ACCEPTED));
    assert_eq!(r.text().unwrap(), "");
    assert!(node.take_reply().is_none(), "one reply per setpoint");

    let mut far = wire::Setpoint::pose([5.0, 0.0, 0.4], [1.0, 0.0, 0.0, 0.0]).unwrap();
    far.seq = 8;
    node.on_setpoint(&far);
    let r2 = *node.take_reply().expect("a reply");
    assert_eq!((r2.setpoint_seq, r2.verdict), (8, SetpointReply::REFUSED));
    assert!(r2.seq > r.seq);
    let text = r2.text().unwrap();
    assert!(
        text.contains("setpoint seq 8") && text.contains("reach") && text.contains("accepted"),
        "{text}"
    );
    assert_eq!(node.goal().map(|g| g.seq), Some(7), "previous goal kept");
    assert_eq!(node.stats().setpoints_rejected, 1);
    s.seq = 2;
    node.on_sensors(&s, 2_000_000).unwrap();
    assert_eq!(node.status().setpoint_seq, 7);
    assert_eq!(node.status().setpoints_rejected, 1);
}

#[test]
fn a_long_refusal_fits_the_reply_cut_at_a_character() {
    struct Long;
    impl std::fmt::Display for Long {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            for _ in 0..300 {
                f.write_str("é")?; // 2 bytes each
            }
            Ok(())
        }
    }
    let mut r = SetpointReply::default();
    r.fill(3, Some(&Long));
    let text = r.text().unwrap();
    assert_eq!(text.len(), wire::SETPOINT_REPLY_MESSAGE_CAPACITY);
    assert!(text.chars().all(|c| c == 'é'));
    r.fill(4, None);
    assert!(r.accepted() && r.text().unwrap().is_empty());
}
