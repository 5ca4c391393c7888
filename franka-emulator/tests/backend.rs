//! The `franka` backend driving the emulated Panda as the HAL loop does
//! (behind the loop's checks, [`hal::Checked`]), both protocol versions:
//! τ_c = g(q) + damping holds the arm, a torque on one joint moves it
//! (the plant's truth shows it), a fixed version the robot does not speak
//! is refused naming both, and a late command trips the reflex, which
//! comes back as a named device fault and is cleared by recovery.

use std::time::{Duration, Instant};

use franka_emulator::Emulator;
use hal::gravity::Gravity;
use hal::{Checked, CommandError, DeviceError, new_instance_id};
use hal_franka::{FrankaHal, FrankaStartError, Version};
use wire::Sensors;

use crate::common;

/// Reads the next state (a hang guard bounds the wait).
fn read(hal: &mut Checked<FrankaHal>, s: &mut Sensors) {
    let give_up = Instant::now() + Duration::from_secs(10);
    while !hal.read_sensors(Duration::from_millis(20), s).unwrap() {
        assert!(Instant::now() < give_up, "no state in 10 s");
    }
}

/// `cycles` periods of τ_c = g(q_s) − d q̇_s + `extra` on each joint.
fn drive(
    hal: &mut Checked<FrankaHal>,
    g: &mut Box<dyn Gravity>,
    cycles: usize,
    extra: [f64; 7],
) -> Sensors {
    let id = hal.identity().instance_id;
    let mut s = Sensors::default();
    let mut tau_g = [0.0; 7];
    for _ in 0..cycles {
        read(hal, &mut s);
        g.gravity(s.q_s(), &mut tau_g);
        let mut tau = [0.0; 7];
        for j in 0..7 {
            tau[j] = tau_g[j] - 2.0 * s.qd_s()[j] + extra[j];
        }
        let cmd = hal::conformance::command(id, s.seq, &tau);
        hal.write_command(&cmd, wire::monotonic_ns()).unwrap();
    }
    s
}

fn held_and_moved(v: Version) {
    let emu = common::emulator(v);
    let q0 = emu.true_q();
    let mut hal = Checked::new(common::open(&emu, new_instance_id()).unwrap());
    assert_eq!(hal.backend().version(), v);
    hal.start().unwrap();
    let mut g = common::gravity();
    let s = drive(&mut hal, &mut g, 1000, [0.0; 7]);
    let held = emu.true_q();
    let drift = q0
        .iter()
        .zip(&held)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        drift < 2e-3,
        "protocol {v}: held for 1 s, drifted {drift} rad"
    );
    assert!(!s.has(Sensors::DEVICE_FAULT), "flags {:#x}", s.flags);
    // 1.5 Nm on joint 4 for 0.3 s, then held again.
    let mut push = [0.0; 7];
    push[3] = 1.5;
    drive(&mut hal, &mut g, 300, push);
    drive(&mut hal, &mut g, 300, [0.0; 7]);
    let moved = emu.true_q();
    assert!(
        (moved[3] - held[3]).abs() > 0.05,
        "protocol {v}: joint 4 moved {} rad",
        moved[3] - held[3]
    );
    for j in [0, 1, 2, 4, 5, 6] {
        assert!(
            (moved[j] - held[j]).abs() < 0.05,
            "protocol {v}: joint {} moved {} rad",
            j + 1,
            moved[j] - held[j]
        );
    }
    // The sensors are the robot's: q_s is θ (motor side, within the
    // spring's twist of the link).
    let last = drive(&mut hal, &mut g, 1, [0.0; 7]);
    assert!((last.q_s()[3] - moved[3]).abs() < 1e-2, "{:?}", last.q_s());
    let link = hal.backend().link_stats();
    hal.stop().unwrap();
    let st = emu.stats();
    assert_eq!(st.reflexes, 0, "{st:?}");
    assert!(st.commands_in_time >= 1500, "{st:?} {link:?}");
    assert_eq!(link.motions, 1, "{link:?}");
}

#[test]
fn the_backend_holds_the_arm_and_moves_a_joint_on_protocol_5() {
    held_and_moved(Version::V5);
}

#[test]
fn the_backend_holds_the_arm_and_moves_a_joint_on_protocol_10() {
    held_and_moved(Version::V10);
}

#[test]
fn a_version_the_robot_does_not_speak_is_refused_naming_both() {
    let emu = common::emulator(Version::V5);
    let mut config = common::config(&emu);
    config.version = Some(Version::V10);
    let e = FrankaHal::open(
        config,
        common::panda_actuators(),
        new_instance_id(),
        common::gravity(),
    )
    .unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("speaks protocol 5") && text.contains("asked for 10"),
        "{text}"
    );
    assert!(matches!(e, FrankaStartError::Step { .. }), "{e:?}");
    assert_eq!(emu.stats().refused_versions, 1);
}

#[test]
fn a_late_command_is_a_named_fault_and_recovery_clears_it() {
    for v in Version::ALL {
        late_command(v);
    }
}

fn late_command(v: Version) {
    let emu: Emulator = common::emulator(v);
    let mut hal = Checked::new(common::open(&emu, new_instance_id()).unwrap());
    hal.start().unwrap();
    let mut g = common::gravity();
    drive(&mut hal, &mut g, 200, [0.0; 7]);
    // 50 states unanswered (the reflex comes after 20).
    std::thread::sleep(Duration::from_millis(50));
    let mut s = Sensors::default();
    read(&mut hal, &mut s);
    assert!(s.has(Sensors::DEVICE_FAULT), "flags {:#x}", s.flags);
    let id = hal.identity().instance_id;
    let cmd = hal::conformance::command(id, s.seq, &[0.0; 7]);
    let e = hal.write_command(&cmd, 1).unwrap_err();
    match &e {
        CommandError::Device(DeviceError::Fault { name, .. }) => assert!(
            name.contains("communication_constraints_violation"),
            "protocol {v}: {e}"
        ),
        other => panic!("protocol {v}: expected a device fault, got {other}"),
    }
    assert!(emu.in_reflex());
    hal.stop().unwrap();
    drop(hal);
    // A new HAL refuses to start in the reflex unless told to recover.
    let mut refused = Checked::new(common::open(&emu, new_instance_id()).unwrap());
    let e = refused.start().unwrap_err().to_string();
    assert!(
        e.contains("communication_constraints_violation") && e.contains("--franka-recover"),
        "{e}"
    );
    drop(refused);
    let mut config = common::config(&emu);
    config.recover = true;
    let mut hal = Checked::new(
        FrankaHal::open(
            config,
            common::panda_actuators(),
            new_instance_id(),
            common::gravity(),
        )
        .unwrap(),
    );
    hal.start().unwrap();
    assert!(!emu.in_reflex());
    let s = drive(&mut hal, &mut g, 200, [0.0; 7]);
    assert!(!s.has(Sensors::DEVICE_FAULT), "flags {:#x}", s.flags);
    hal.stop().unwrap();
    let st = emu.stats();
    assert_eq!(
        (st.reflexes, st.recoveries, st.motions),
        (1, 1, 2),
        "{st:?}"
    );
}
