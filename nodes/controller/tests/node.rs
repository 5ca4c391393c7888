//! The controller process's state machine and wire conversion, in-process
//! with a deterministic clock ([`ControlNode`], no IPC).

use controller::{Controller, ControllerConfig, SetpointError};
use controller_node::{ControlNode, Cycle, Ignored, NodeError, SetpointRejected, goal_from_wire};
use model::math::JointVector;
use model::{Data, Model, forward_kinematics, frame_placement};
use wire::{BackendKind, ControlMode, ControllerState, Sensors, Setpoint};

/// The trajectory off: these tests check that a goal is the law's target
/// at once (and the step bound that then applies).
const STEPS: &str = "[trajectory]\nenabled = false\n";

const Q0: [f64; 7] = [0.0, 0.26, 3.0, -2.27, 0.0, 0.96, 1.57];
const MS: u64 = 1_000_000;

fn node(timeout_periods: u32) -> ControlNode {
    let ctl = Controller::new(
        &ControllerConfig::gen3_default()
            .merged_with_toml(STEPS)
            .unwrap(),
        Model::gen3(),
    )
    .unwrap();
    ControlNode::new(ctl, timeout_periods).unwrap()
}

fn sample(id: u64, seq: u64) -> Sensors {
    let mut s = Sensors::new(7, BackendKind::Sim).unwrap();
    s.hal_instance_id = id;
    s.seq = seq;
    s.q_s_mut().copy_from_slice(&Q0);
    s
}

fn joint_setpoint(seq: u64, q_d: &[f64]) -> Setpoint {
    let mut sp = Setpoint::joint(q_d, None).unwrap();
    sp.seq = seq;
    sp
}

#[test]
fn sensor_timeout_must_be_at_least_one_period() {
    let ctl = Controller::new(
        &ControllerConfig::gen3_default()
            .merged_with_toml(STEPS)
            .unwrap(),
        Model::gen3(),
    )
    .unwrap();
    let err = ControlNode::new(ctl, 0).unwrap_err();
    assert_eq!(err, NodeError::SensorTimeout { value: 0 });
    assert!(err.to_string().contains("accepted 1..="), "{err}");
    assert_eq!(node(50).sensor_timeout_ns(), 50 * MS);
}

#[test]
fn answers_new_samples_once_and_ignores_stale_and_invalid_ones() {
    let mut n = node(50);
    // Invalid samples before the start change nothing.
    let mut nan = sample(9, 1);
    nan.q_s[2] = f64::NAN;
    assert_eq!(
        n.on_sensors(&nan, MS).unwrap(),
        Cycle::Ignored(Ignored::Invalid)
    );
    let mut wrong = Sensors::new(6, BackendKind::Sim).unwrap();
    wrong.hal_instance_id = 9;
    wrong.seq = 1;
    assert_eq!(
        n.on_sensors(&wrong, MS).unwrap(),
        Cycle::Ignored(Ignored::Invalid)
    );
    assert_eq!(n.state(), ControllerState::WaitingForSensors);
    assert_eq!(n.stats().invalid_sensors, 2);

    assert_eq!(n.on_sensors(&sample(9, 1), MS).unwrap(), Cycle::Command);
    assert_eq!(n.state(), ControllerState::Running);
    let t = *n.torques();
    assert_eq!((t.seq, t.sensor_seq, t.hal_instance_id), (1, 1, 9));
    assert_eq!(t.control_mode().unwrap(), ControlMode::Joint);
    assert_eq!(
        n.on_sensors(&sample(9, 1), 2 * MS).unwrap(),
        Cycle::Ignored(Ignored::Stale)
    );
    assert_eq!(n.on_sensors(&sample(9, 3), 2 * MS).unwrap(), Cycle::Command);
    assert_eq!(n.torques().sensor_seq, 3);
    let st = n.status();
    assert_eq!((st.seq, st.commands, st.sensor_seq), (2, 2, 3));
    assert_eq!(st.controller_state().unwrap(), ControllerState::Running);
    assert_eq!(st.tau_c(), n.torques().tau_c());
    assert!(st.compute_ns > 0, "one step takes some ns");
    assert_eq!(n.stats().starts, 1);
}

#[test]
fn wire_quaternion_is_read_as_w_x_y_z() {
    let (c, s) = (0.3f64.cos(), 0.3f64.sin());
    let sp = Setpoint::pose([0.1, 0.2, 0.3], [c, s, 0.0, 0.0]).unwrap();
    match goal_from_wire(&sp, 7).unwrap().setpoint {
        controller::Setpoint::Task {
            position,
            orientation,
        } => {
            assert_eq!([position.x, position.y, position.z], [0.1, 0.2, 0.3]);
            assert_eq!(
                [orientation.w, orientation.i, orientation.j, orientation.k],
                [c, s, 0.0, 0.0]
            );
        }
        other => panic!("a pose became {other:?}"),
    }
    let j = joint_setpoint(1, &Q0);
    assert!(matches!(
        goal_from_wire(&j, 7).unwrap().setpoint,
        controller::Setpoint::Joint { q_d, qd_d: Some(qd) } if q_d == Q0 && qd == [0.0; 7]
    ));
    assert!(
        goal_from_wire(&j, 6).is_err(),
        "joint count must match the robot"
    );
}

#[test]
fn a_pose_at_the_measured_pose_round_trips_through_the_status() {
    let model = Model::gen3();
    let mut data = Data::new(&model);
    forward_kinematics(&model, &mut data, &JointVector::from_column_slice(&Q0));
    let x = frame_placement(&model, &data, model.end_frame());
    let q = x.rotation.quaternion();
    let p = x.translation.vector;
    let mut sp = Setpoint::pose([p.x, p.y, p.z], [q.w, q.i, q.j, q.k]).unwrap();
    sp.seq = 4;

    let mut n = node(50);
    n.on_setpoint(&sp); // before sensors: kept for the start
    assert_eq!(n.on_sensors(&sample(1, 1), MS).unwrap(), Cycle::Command);
    let st = n.status();
    assert_eq!(st.setpoint_seq, 4, "applied at the start");
    assert_eq!(st.control_mode().unwrap(), ControlMode::Task);
    assert_eq!(n.torques().control_mode().unwrap(), ControlMode::Task);
    // Task mode reports x_n = FK(q_n(t)) = FK(q_s) on the first step.
    for i in 0..3 {
        assert!((st.x_n_position[i] - sp.x_d_position[i]).abs() < 1e-12);
    }
    for i in 0..4 {
        assert!((st.x_n_orientation[i] - sp.x_d_orientation[i]).abs() < 1e-12);
    }
}

#[test]
fn joint_mode_status_reports_the_pose_at_q_n() {
    let mut n = node(50);
    n.on_sensors(&sample(1, 1), MS).unwrap();
    n.on_setpoint(&joint_setpoint(1, &[0.1, 0.5, 3.0, -2.0, 0.1, 0.8, 1.5]));
    for k in 2..50 {
        n.on_sensors(&sample(1, k), k * MS).unwrap();
    }
    let st = n.status();
    let model = Model::gen3();
    let mut data = Data::new(&model);
    forward_kinematics(&model, &mut data, &JointVector::from_column_slice(st.q_n()));
    let x = frame_placement(&model, &data, model.end_frame());
    let p = x.translation.vector;
    assert_eq!(st.x_n_position, [p.x, p.y, p.z]);
    let q = x.rotation.quaternion();
    assert_eq!(st.x_n_orientation, [q.w, q.i, q.j, q.k]);
}

#[test]
fn refused_setpoints_are_counted_and_the_goal_stays() {
    let mut n = node(50);
    n.on_sensors(&sample(1, 1), MS).unwrap();
    let mut goal = Q0;
    goal[1] = 0.5;
    n.on_setpoint(&joint_setpoint(1, &goal));
    n.on_sensors(&sample(1, 2), 2 * MS).unwrap();
    assert_eq!(n.status().setpoint_seq, 1);

    let mut bad = goal;
    bad[1] = 3.0; // beyond joint_2's limit
    n.on_setpoint(&joint_setpoint(2, &bad));
    n.on_sensors(&sample(1, 3), 3 * MS).unwrap();
    assert_eq!(n.status().setpoint_seq, 1);
    assert_eq!(n.status().setpoints_rejected, 1);
    match n.last_rejection().unwrap() {
        SetpointRejected::Law {
            seq: 2,
            source:
                SetpointError::OutsideLimits {
                    field: "q_d",
                    index: 1,
                    value,
                    ..
                },
        } => assert_eq!(*value, 3.0),
        other => panic!("unexpected rejection {other:?}"),
    }
    let msg = n.last_rejection().unwrap().to_string();
    assert!(
        msg.contains("q_d[1] = 3") && msg.contains("accepted"),
        "{msg}"
    );
    assert_eq!(n.goal().unwrap().q_d(), &goal);
    assert_eq!(n.controller().output().q_d.as_slice(), &goal);

    // Wrong joint count: refused by the wire check.
    let mut short = Setpoint::joint(&[0.0; 6], None).unwrap();
    short.seq = 3;
    n.on_setpoint(&short);
    assert!(matches!(
        n.last_rejection(),
        Some(SetpointRejected::Wire { seq: 3, .. })
    ));
    n.on_sensors(&sample(1, 4), 4 * MS).unwrap();
    assert_eq!(n.status().setpoints_rejected, 2);
    assert_eq!(n.controller().output().q_d.as_slice(), &goal);
}

#[test]
fn lost_sensors_stop_commanding_and_the_goal_survives_the_restart() {
    let mut n = node(20);
    n.on_sensors(&sample(1, 1), MS).unwrap();
    let mut goal = Q0;
    goal[3] = -2.0;
    n.on_setpoint(&joint_setpoint(5, &goal));
    n.on_sensors(&sample(1, 2), 2 * MS).unwrap();
    assert_eq!(n.sensor_deadline_ns(), Some(22 * MS));
    // Within the timeout nothing changes.
    assert!(!n.on_idle(22 * MS));
    assert_eq!(n.state(), ControllerState::Running);
    // Past it: lost, a status is due, the law is stopped.
    assert!(n.on_idle(22 * MS + 1));
    assert_eq!(n.state(), ControllerState::SensorsLost);
    assert_eq!(
        n.status().controller_state().unwrap(),
        ControllerState::SensorsLost
    );
    assert_eq!(n.status().sensor_losses, 1);
    assert!(!n.controller().is_running());
    assert_eq!(n.sensor_deadline_ns(), None);
    // Idle statuses are rate limited.
    assert!(!n.on_idle(30 * MS));
    assert!(n.on_idle(22 * MS + 1 + 100 * MS));

    // The same HAL comes back: start from its measurement, goal re-applied.
    assert_eq!(
        n.on_sensors(&sample(1, 3), 200 * MS).unwrap(),
        Cycle::Command
    );
    assert_eq!(n.state(), ControllerState::Running);
    assert_eq!(n.status().setpoint_seq, 5);
    assert_eq!(n.controller().output().q_d.as_slice(), &goal);
    assert_eq!(n.controller().state().q_n.len(), 7);
    assert_eq!(n.stats().starts, 2);
    assert_eq!(
        n.stats().setpoints_accepted,
        1,
        "a re-applied goal is not a new setpoint"
    );
}

#[test]
fn a_setpoint_that_arrives_while_lost_replaces_the_goal_at_restart() {
    let mut n = node(20);
    n.on_sensors(&sample(1, 1), MS).unwrap();
    n.on_setpoint(&joint_setpoint(1, &Q0));
    assert!(n.on_idle(100 * MS));
    let mut goal = Q0;
    goal[0] = 0.4; // within setpoint_step.max_joint of the measurement
    n.on_setpoint(&joint_setpoint(2, &goal));
    assert_eq!(n.status().setpoint_seq, 1, "not applied before the restart");
    n.on_sensors(&sample(2, 1), 200 * MS).unwrap();
    assert_eq!(n.status().setpoint_seq, 2);
    assert_eq!(n.controller().output().q_d.as_slice(), &goal);
    // A refused one while lost leaves the previous goal in force.
    assert!(n.on_idle(300 * MS));
    let mut bad = goal;
    bad[5] = 9.0;
    n.on_setpoint(&joint_setpoint(3, &bad));
    n.on_sensors(&sample(2, 2), 400 * MS).unwrap();
    assert_eq!(n.status().setpoint_seq, 2);
    assert_eq!(n.status().setpoints_rejected, 1);
    assert_eq!(n.controller().output().q_d.as_slice(), &goal);
}

#[test]
fn a_new_hal_instance_is_followed_without_restart_and_the_old_one_is_ignored_until_loss() {
    let mut n = node(20);
    for k in 1..=10 {
        n.on_sensors(&sample(1, k), k * MS).unwrap();
    }
    assert_eq!(
        n.on_sensors(&sample(2, 1), 11 * MS).unwrap(),
        Cycle::Command
    );
    assert_eq!(n.hal_instance_id(), 2);
    assert_eq!(n.torques().hal_instance_id, 2);
    assert_eq!(n.stats().hal_switches, 1);
    // A swap without a gap keeps the nominal state: no second start.
    assert_eq!(n.stats().starts, 1);
    // Overlap during a hot swap: the old HAL's samples are not followed.
    assert_eq!(
        n.on_sensors(&sample(1, 11), 12 * MS).unwrap(),
        Cycle::Ignored(Ignored::Retired)
    );
    assert_eq!(
        n.on_sensors(&sample(2, 2), 12 * MS).unwrap(),
        Cycle::Command
    );
    // Retired samples do not keep the stream alive.
    assert!(n.on_idle(40 * MS));
    assert_eq!(n.state(), ControllerState::SensorsLost);
    // Once lost, any instance is accepted again, the old one included.
    assert_eq!(
        n.on_sensors(&sample(1, 12), 50 * MS).unwrap(),
        Cycle::Command
    );
    assert_eq!(n.hal_instance_id(), 1);
    assert_eq!(
        n.stats().hal_switches,
        1,
        "a restart after a loss is not a switch"
    );
    assert_eq!(n.stats().sensor_losses, 1);
    assert_eq!(n.stats().starts, 2, "after a loss the law starts again");
}

#[test]
fn a_late_sample_after_the_timeout_counts_as_a_loss_and_restarts() {
    let mut n = node(20);
    n.on_sensors(&sample(1, 1), MS).unwrap();
    // No idle check ran (busy loop), but 30 ms passed.
    assert_eq!(
        n.on_sensors(&sample(1, 2), 31 * MS).unwrap(),
        Cycle::Command
    );
    assert_eq!(n.stats().sensor_losses, 1);
    assert_eq!(n.stats().starts, 2);
    assert_eq!(n.state(), ControllerState::Running);
}

#[test]
fn samples_flagged_device_lost_are_not_answered_and_do_not_keep_the_stream() {
    let mut n = node(20);
    n.on_sensors(&sample(1, 1), MS).unwrap();
    let mut stale = sample(1, 2);
    stale.flags = Sensors::DEVICE_LOST;
    assert_eq!(
        n.on_sensors(&stale, 10 * MS).unwrap(),
        Cycle::Ignored(Ignored::DeviceLost)
    );
    assert_eq!(n.stats().device_lost_sensors, 1);
    assert_eq!(n.sensor_deadline_ns(), Some(21 * MS), "deadline not moved");
    assert!(n.on_idle(22 * MS));
    assert_eq!(n.state(), ControllerState::SensorsLost);
    // Fresh readings again: restart.
    assert_eq!(
        n.on_sensors(&sample(1, 3), 30 * MS).unwrap(),
        Cycle::Command
    );
}
