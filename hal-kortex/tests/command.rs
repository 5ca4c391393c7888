//! Refresh command building (position follows the measurement, ids
//! increment and wrap, limits refused) and the unit conversions.

use std::f64::consts::PI;

use hal::{Actuators, CommandRejected};
use hal_kortex::messages::{ActuatorFeedback, Feedback};
use hal_kortex::units::*;
use hal_kortex::{FRAME_ID_MAX, RefreshBuildError, RefreshBuilder};

fn feedback(positions: &[f32]) -> Feedback {
    Feedback {
        frame_id: 0,
        base: None,
        actuators: positions
            .iter()
            .map(|&p| ActuatorFeedback {
                position: p,
                velocity: 3.0,
                ..Default::default()
            })
            .collect(),
    }
}

const Q7: [f32; 7] = [350.0, 10.5, 180.0, 0.0, 359.99, 45.25, 271.0];

#[test]
fn torque_command_follows_measured_position_and_fills_both_efforts() {
    let mut b = RefreshBuilder::new(Actuators::gen3());
    assert_eq!(b.frame_id(), 0);
    let tau = [22.0, -11.0, 5.5, 0.0, 7.6, -15.2, 3.8];
    let cmd = b.torque(&feedback(&Q7), &tau).unwrap();
    assert_eq!(cmd.frame_id, 1);
    assert_eq!(cmd.actuators.len(), 7);
    let current = [2.0, -1.0, 0.5, 0.0, 1.0, -2.0, 0.5];
    for (j, a) in cmd.actuators.iter().enumerate() {
        assert_eq!(a.position.to_bits(), Q7[j].to_bits(), "joint {j}");
        assert_eq!(a.command_id, 1);
        assert_eq!(a.flags, 0);
        assert_eq!(a.velocity, 0.0);
        assert_eq!(a.torque_joint, tau[j] as f32);
        assert_eq!(a.current_motor, current[j] as f32, "joint {j}");
    }
}

#[test]
fn current_command_converts_back_to_torque() {
    let mut b = RefreshBuilder::new(Actuators::gen3());
    let i = [1.0, -2.0, 0.0, 8.0, -4.0, 0.5, 1.0];
    let cmd = b.current(&feedback(&Q7), &i).unwrap();
    let tau = [11.0, -22.0, 0.0, 88.0, -30.4, 3.8, 7.6];
    for (j, a) in cmd.actuators.iter().enumerate() {
        assert_eq!(a.current_motor, i[j] as f32);
        assert!(
            (f64::from(a.torque_joint) - tau[j]).abs() < 1e-5,
            "joint {j}"
        );
        assert_eq!(a.position, Q7[j]);
    }
    let hold = b.hold_position(&feedback(&Q7)).unwrap();
    assert_eq!(hold.frame_id, 2);
    assert!(
        hold.actuators
            .iter()
            .all(|a| a.torque_joint == 0.0 && a.current_motor == 0.0)
    );
    assert_eq!(hold.actuators[4].position, 359.99);
}

#[test]
fn frame_id_wraps_at_65535_and_command_ids_follow() {
    let mut b = RefreshBuilder::new(Actuators::gen3());
    b.set_frame_id(65_533);
    let fb = feedback(&Q7);
    let mut ids = Vec::new();
    for _ in 0..4 {
        let cmd = b.hold_position(&fb).unwrap();
        assert!(cmd.actuators.iter().all(|a| a.command_id == cmd.frame_id));
        ids.push(cmd.frame_id);
    }
    assert_eq!(ids, [65_534, 65_535, 0, 1]);
    assert_eq!(FRAME_ID_MAX, 65_535);
    b.set_frame_id(65_536);
    assert_eq!(b.frame_id(), 0);
}

#[test]
fn refused_commands_leave_the_previous_command_and_ids() {
    let mut b = RefreshBuilder::new(Actuators::gen3());
    let fb = feedback(&Q7);
    let good = b.torque(&fb, &[1.0; 7]).unwrap().clone();

    let err = b
        .torque(&fb, &[89.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        .unwrap_err();
    assert!(matches!(
        err,
        RefreshBuildError::Rejected(CommandRejected::OutOfLimit {
            joint: 0,
            limit: 88.0,
            ..
        })
    ));
    let err = b.torque(&fb, &[0.0; 6]).unwrap_err();
    assert!(matches!(
        err,
        RefreshBuildError::Rejected(CommandRejected::WrongLength {
            expected: 7,
            got: 6
        })
    ));
    let err = b
        .current(&fb, &[0.0, 0.0, 0.0, 0.0, 4.01, 0.0, 0.0])
        .unwrap_err();
    assert_eq!(
        err,
        RefreshBuildError::CurrentOutOfLimit {
            joint: 4,
            value: 4.01,
            limit: 4.0
        }
    );
    assert!(err.to_string().contains("current[4] = 4.01 A"));
    let err = b.current(&fb, &[f64::NAN; 7]).unwrap_err();
    assert!(matches!(
        err,
        RefreshBuildError::CurrentNonFinite { joint: 0, .. }
    ));
    let err = b.hold_position(&feedback(&Q7[..6])).unwrap_err();
    assert_eq!(
        err,
        RefreshBuildError::FeedbackLength {
            expected: 7,
            got: 6
        }
    );
    let mut nan = Q7;
    nan[2] = f32::NAN;
    let err = b.torque(&feedback(&nan), &[0.0; 7]).unwrap_err();
    assert!(matches!(
        err,
        RefreshBuildError::FeedbackNonFinite { joint: 2, .. }
    ));

    assert_eq!(b.command(), &good);
    assert_eq!(b.frame_id(), 1);
}

#[test]
fn builder_takes_any_joint_count() {
    let act = Actuators::new(&[11.0, 7.6], &[8.0, 4.0]).unwrap();
    let mut b = RefreshBuilder::new(act);
    assert_eq!(b.n_joints(), 2);
    let cmd = b.torque(&feedback(&[350.0, 90.0]), &[11.0, -7.6]).unwrap();
    assert_eq!(cmd.actuators.len(), 2);
    assert_eq!(cmd.actuators[1].current_motor, -1.0);
}

#[test]
fn unit_conversions() {
    assert_eq!(deg_to_rad(180.0), PI);
    assert_eq!(rad_to_deg(PI), 180.0);
    assert_eq!(deg_s_to_rad_s(-90.0), -PI / 2.0);
    assert_eq!(rad_s_to_deg_s(PI / 4.0), 45.0);
    assert!((position_deg_to_rad_wrapped(350.0) - (-10.0f64).to_radians()).abs() < 1e-12);
    assert!((position_deg_to_rad_wrapped(10.0) - 10.0f64.to_radians()).abs() < 1e-12);
    assert_eq!(position_deg_to_rad_wrapped(180.0), PI);
    assert_eq!(wrap_to_pi(-PI), PI);
    assert!((wrap_to_pi(3.0 * PI + 0.5) - (-PI + 0.5)).abs() < 1e-12);
    // Crossing the seam keeps a continuous joint continuous.
    let prev = 179.0f64.to_radians() + 2.0 * PI;
    let next = unwrap_near(prev, position_deg_to_rad_wrapped(181.0));
    assert!((next - (181.0f64.to_radians() + 2.0 * PI)).abs() < 1e-9);
    // The measured torque is reversed; the command is not.
    assert_eq!(measured_torque_to_joint(2.5), -2.5);
    assert_eq!(measured_torque_to_joint(-0.75), 0.75);
    assert_eq!(joint_torque_to_command(2.5), 2.5);
}
