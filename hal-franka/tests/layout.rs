//! The layouts against the figures libfranka's own binaries accepted
//! (0.9.2 for protocol 5, 0.21.3 for protocol 10): lengths and the
//! offsets of the fields libfranka was seen to decode; round trips.

use hal_franka::protocol::command::{RobotCommand, command_len};
use hal_franka::protocol::services::{
    Command, ConnectRequest, ConnectResponse, ConnectStatus, MoveRequest, MoveStatus,
    RecoveryStatus, StopMoveStatus,
};
use hal_franka::protocol::state::{RobotState, StateLayout, robot_mode, state_len};
use hal_franka::protocol::{Header, Version};

#[test]
fn state_layouts_match_what_libfranka_accepted() {
    let v5 = StateLayout::of(Version::V5);
    assert_eq!(
        (
            v5.len,
            v5.tau_j,
            v5.tau_j_d,
            v5.q,
            v5.theta,
            v5.motion_generator_mode
        ),
        (2373, 1016, 1072, 1184, 2168, 2280)
    );
    assert_eq!(v5.o_ddp_o, 1872);
    let v10 = StateLayout::of(Version::V10);
    assert_eq!(
        (
            v10.len,
            v10.tau_j,
            v10.tau_j_d,
            v10.q,
            v10.theta,
            v10.motion_generator_mode
        ),
        (1377, 512, 540, 596, 1088, 1288)
    );
    assert_eq!(v10.o_ddp_o, 940);
    assert_eq!(
        (command_len(Version::V5), command_len(Version::V10)),
        (370, 371)
    );
    assert_eq!(MoveRequest::len(Version::V5), 68);
    assert_eq!(MoveRequest::len(Version::V10), 125);
}

#[test]
fn a_state_round_trips_in_both_versions_and_the_other_length_is_refused() {
    for v in Version::ALL {
        let mut s = RobotState {
            message_id: 42,
            robot_mode: robot_mode::MOVE,
            motion_generator_mode: 5,
            controller_mode: 2,
            control_command_success_rate: 0.75,
            ..RobotState::default()
        };
        for i in 0..7 {
            s.q[i] = 0.1 * (i + 1) as f64;
            s.tau_j[i] = -1.5 * i as f64;
            s.theta[i] = 0.25 * i as f64;
        }
        s.reflex_reason[25] = true;
        let mut buf = [0u8; 4096];
        let n = s.encode(v, &mut buf).unwrap();
        assert_eq!(n, state_len(v));
        let mut back = RobotState::default();
        RobotState::decode(v, &buf[..n], &mut back).unwrap();
        // Protocol 10 carries f32: compare at its precision.
        let tol = if v == Version::V5 { 0.0 } else { 1e-6 };
        for i in 0..7 {
            assert!((back.q[i] - s.q[i]).abs() <= tol, "{v}: q[{i}]");
            assert!((back.theta[i] - s.theta[i]).abs() <= tol, "{v}: theta[{i}]");
        }
        assert_eq!(back.message_id, 42);
        assert_eq!(back.robot_mode, robot_mode::MOVE);
        assert!(back.reflex_reason[25] && !back.errors[25]);
        assert_eq!(back.o_ddp_o[2] as f32, -9.81f32);
        let other = if v == Version::V5 {
            Version::V10
        } else {
            Version::V5
        };
        assert!(RobotState::decode(v, &buf[..state_len(other)], &mut back).is_err());
    }
}

#[test]
fn commands_round_trip_and_the_finish_flag_follows_the_version() {
    for v in Version::ALL {
        let c = RobotCommand {
            message_id: 7,
            tau_j_d: [1.0, -2.0, 3.0, 0.5, 0.0, 0.25, -0.125],
            torque_command_finished: v == Version::V10,
            motion_generation_finished: v == Version::V5,
            ..RobotCommand::default()
        };
        let mut buf = [0u8; 512];
        let n = c.encode(v, &mut buf).unwrap();
        let mut back = RobotCommand::default();
        RobotCommand::decode(v, &buf[..n], &mut back).unwrap();
        assert_eq!(back, c);
        assert!(back.finishes(v));
    }
}

#[test]
fn command_and_status_codes_differ_between_versions_as_the_headers_say() {
    assert_eq!(Command::SetCollisionBehavior.code(Version::V5), Some(4));
    assert_eq!(Command::SetCollisionBehavior.code(Version::V10), Some(3));
    assert_eq!(Command::AutomaticErrorRecovery.code(Version::V5), Some(12));
    assert_eq!(Command::AutomaticErrorRecovery.code(Version::V10), Some(10));
    assert_eq!(Command::GetRobotModel.code(Version::V5), None);
    assert_eq!(
        Command::from_code(11, Version::V10).unwrap(),
        Command::GetRobotModel
    );
    assert_eq!(
        Command::from_code(11, Version::V5).unwrap(),
        Command::SetFilters
    );
    assert!(Command::from_code(12, Version::V10).is_err());
    assert_eq!(MoveStatus::ReflexAborted.code(Version::V5), Some(6));
    assert_eq!(MoveStatus::ReflexAborted.code(Version::V10), Some(8));
    assert_eq!(StopMoveStatus::ReflexAborted.code(Version::V10), Some(4));
    assert_eq!(
        RecoveryStatus::ManualErrorRecoveryRequiredRejected.code(Version::V5),
        Some(2)
    );
    assert_eq!(
        MoveStatus::from_code(3, Version::V10).unwrap(),
        MoveStatus::PreemptedDueToActivatedSafetyFunctions
    );
}

#[test]
fn connect_is_the_bytes_libfranka_sends() {
    // pylibfranka 0.21.3's first request, captured: Connect, id 0, 16
    // bytes, version 10, UDP port 36957.
    let seen = [0, 0, 0, 0, 0, 0, 0, 0, 0x10, 0, 0, 0, 0x0a, 0, 0x5d, 0x90];
    let r = ConnectRequest::decode(&seen).unwrap();
    assert_eq!((r.version, r.udp_port), (10, 36957));
    assert_eq!(r.encode(0), seen);
    let h = Header::read(&seen).unwrap();
    assert_eq!((h.command, h.command_id, h.size), (0, 0, 16));
    let resp = ConnectResponse {
        status: ConnectStatus::IncompatibleLibraryVersion,
        version: 5,
    };
    let b = resp.encode(0);
    assert_eq!(b.len(), 15);
    assert_eq!(ConnectResponse::decode(&b).unwrap(), resp);
}
