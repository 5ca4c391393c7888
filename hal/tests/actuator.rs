//! Torque ↔ current conversion, limits and rejection counting.

use hal::actuator::*;
use hal::{CommandRejected, HalStats};

#[test]
fn gen3_constants_are_data() {
    let g = Actuators::gen3();
    assert_eq!(g.n_joints(), 7);
    assert_eq!(
        g.torque_constant(),
        &[11.0, 11.0, 11.0, 11.0, 7.6, 7.6, 7.6]
    );
    assert_eq!(g.current_limit(), &[8.0, 8.0, 8.0, 8.0, 4.0, 4.0, 4.0]);
    assert_eq!(g.torque_limit(0), 88.0);
    assert!((g.torque_limit(6) - 30.4).abs() < 1e-12);
}

#[test]
fn torque_to_current_divides_by_the_torque_constant() {
    let g = Actuators::gen3();
    let tau = [22.0, -11.0, 5.5, 0.0, 7.6, -15.2, 3.8];
    let mut i = [0.0; 7];
    torque_to_current(&g, &tau, &mut i).unwrap();
    assert_eq!(i, [2.0, -1.0, 0.5, 0.0, 1.0, -2.0, 0.5]);
    let mut back = [0.0; 7];
    current_to_torque(&g, &i, &mut back).unwrap();
    for (a, b) in back.iter().zip(tau) {
        assert!((a - b).abs() < 1e-12);
    }
}

#[test]
fn limits_are_enforced_exactly_and_nothing_is_clamped() {
    let g = Actuators::gen3();
    let mut i = [9.0; 7];
    // At the limit: accepted.
    torque_to_current(&g, &[88.0, -88.0, 0.0, 0.0, 30.4, 0.0, 0.0], &mut i).unwrap();
    assert_eq!(i[0], 8.0);
    // Just beyond: rejected, naming joint, value and limit; output untouched.
    let before = i;
    let err = torque_to_current(&g, &[0.0, 88.001, 0.0, 0.0, 0.0, 0.0, 0.0], &mut i).unwrap_err();
    assert_eq!(
        err,
        CommandRejected::OutOfLimit {
            joint: 1,
            value: 88.001,
            limit: 88.0
        }
    );
    assert!(
        err.to_string().contains("88.001") && err.to_string().contains("88"),
        "{err}"
    );
    assert_eq!(i, before, "a rejected command must not change the output");
    let err = torque_to_current(&g, &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -31.0], &mut i).unwrap_err();
    assert!(matches!(err, CommandRejected::OutOfLimit { joint: 6, .. }));
}

#[test]
fn non_finite_and_wrong_length_are_rejected() {
    let g = Actuators::gen3();
    let mut i = [0.0; 7];
    let err = torque_to_current(&g, &[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0], &mut i).unwrap_err();
    assert!(matches!(err, CommandRejected::NonFinite { joint: 2, value } if value.is_nan()));
    let err = torque_to_current(
        &g,
        &[f64::NEG_INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        &mut i,
    )
    .unwrap_err();
    assert!(matches!(err, CommandRejected::NonFinite { joint: 0, .. }));
    let err = torque_to_current(&g, &[0.0; 6], &mut i).unwrap_err();
    assert_eq!(
        err,
        CommandRejected::WrongLength {
            expected: 7,
            got: 6
        }
    );
    assert!(matches!(
        current_to_torque(&g, &[0.0; 8], &mut [0.0; 8]),
        Err(CommandRejected::WrongLength {
            expected: 7,
            got: 8
        })
    ));
}

#[test]
fn any_joint_count_works() {
    let arm = Actuators::new(&[2.0, 4.0, 0.5], &[1.0, 2.0, 10.0]).unwrap();
    let mut i = [0.0; 3];
    torque_to_current(&arm, &[2.0, -8.0, 5.0], &mut i).unwrap();
    assert_eq!(i, [1.0, -2.0, 10.0]);
    assert!(check_torque(&arm, &[2.1, 0.0, 0.0]).is_err());
}

#[test]
fn actuator_constants_are_checked() {
    assert_eq!(
        Actuators::new(&[1.0, 1.0], &[1.0]),
        Err(ActuatorError::LengthMismatch {
            torque_constants: 2,
            current_limits: 1
        })
    );
    assert_eq!(
        Actuators::new(&[], &[]),
        Err(ActuatorError::JointCount { value: 0 })
    );
    assert!(Actuators::new(&[1.0; 17], &[1.0; 17]).is_err());
    let err = Actuators::new(&[1.0, 0.0], &[1.0, 1.0]).unwrap_err();
    assert_eq!(
        err,
        ActuatorError::NotPositive {
            field: "torque_constant",
            joint: 1,
            value: 0.0
        }
    );
    assert!(matches!(
        Actuators::new(&[1.0], &[f64::NAN]),
        Err(ActuatorError::NotPositive {
            field: "current_limit",
            ..
        })
    ));
}

#[test]
fn rejections_are_counted_by_cause() {
    let g = Actuators::gen3();
    let mut stats = HalStats::default();
    let mut i = [0.0; 7];
    let commands: [&[f64]; 4] = [
        &[f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        &[100.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        &[0.0; 3],
        &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ];
    for c in commands {
        if let Err(why) = torque_to_current(&g, c, &mut i) {
            stats.count_rejection(&why);
        }
    }
    assert_eq!(stats.commands_rejected, 3);
    assert_eq!(
        (
            stats.rejected_non_finite,
            stats.rejected_out_of_limit,
            stats.rejected_wrong_length
        ),
        (1, 1, 1)
    );
}

#[test]
fn instance_ids_are_nonzero_and_differ() {
    let c = hal::new_instance_id();
    assert_ne!(c, 0);
    assert_ne!(c, hal::new_instance_id(), "two instance ids must differ");
}
