//! The `franka` backend driving the emulated Panda as the HAL loop does
//! (behind the loop's checks, [`hal::Checked`]), both protocol versions:
//! τ_c = g(q) + damping holds the arm, a torque on one joint moves it
//! (the plant's truth shows it), a fixed version the robot does not speak
//! is refused naming both, and a late command trips the reflex, which
//! comes back as a named device fault and is cleared by recovery.

use std::time::{Duration, Instant};

use franka_emulator::{Emulator, EmulatorConfig};
use hal::gravity::{Gravity, GravitySource};
use hal::{Checked, CommandError, DeviceError, new_instance_id};
use hal_franka::protocol::services::Load;
use hal_franka::{FrankaConfig, FrankaHal, FrankaStartError, Version};
use hal_node::gravity::PackageGravity;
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

/// The built-in Panda carrying `mass` kg 5 cm beyond its TCP and 1 cm
/// aside (in the TCP's axes): the package, its model (the plant's and
/// the law's, payload included) and its g(q) source.
fn loaded_panda(mass: f64) -> (robots::Package, model::Model, PackageGravity) {
    let mut pkg = robots::Package::builtin("panda").unwrap();
    pkg.robot.payload = Some(robots::Payload {
        mass,
        com: [0.01, 0.0, 0.05],
    });
    let model = model::Model::from_package(&pkg).unwrap();
    let source = PackageGravity::new(model.clone(), &pkg, "panda");
    (pkg, model, source)
}

/// Holds for `cycles` periods a Panda whose plant carries 1 kg, the
/// backend sending `load` (SetLoad) and the law's g(q) including the
/// payload: the largest drift of a joint, rad, and the load the robot
/// took.
fn hold_loaded(load: Load, cycles: usize) -> (f64, Load) {
    let (pkg, model, source) = loaded_panda(1.0);
    let mut bare = pkg.clone();
    bare.robot.payload = None;
    let mut config = EmulatorConfig::panda_loopback(Version::V10).unwrap();
    config.robot_model = model::Model::from_package(&bare).unwrap();
    config.model = model;
    config.params = sim_plant::PlantParams::for_package(&pkg).unwrap();
    let emu = Emulator::start(config).unwrap();
    let q0 = emu.true_q();
    let backend = FrankaHal::open(
        FrankaConfig {
            load,
            ..common::config(&emu)
        },
        common::panda_actuators(),
        new_instance_id(),
        source.make(),
    )
    .unwrap();
    let mut hal = Checked::new(backend);
    hal.start().unwrap();
    let mut g = source.make();
    drive(&mut hal, &mut g, cycles, [0.0; 7]);
    let drift = q0
        .iter()
        .zip(&emu.true_q())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    hal.stop().unwrap();
    (drift, emu.load())
}

/// A payload reaches the robot by SetLoad in the flange's frame, and the
/// robot's own compensation then carries it: the arm holds. The same
/// arm told of no load sags under the payload (what the first half would
/// miss if the load went nowhere or to the wrong place).
#[test]
fn a_payload_is_told_to_the_robot_in_the_flange_frame_and_the_arm_holds() {
    let (_, _, source) = loaded_panda(1.0);
    let load = hal_franka::robot_load(&source).unwrap();
    // panda_hand_tcp is 0.1034 m along the flange's z, turned -pi/4 about
    // it (franka_description): (0.01, 0, 0.05) there is
    // (0.01 cos 45°, -0.01 sin 45°, 0.1534) at the flange.
    let h = 0.01 * std::f64::consts::FRAC_1_SQRT_2;
    let expected = [h, -h, 0.1534];
    assert_eq!(load.mass, 1.0);
    for (a, b) in load.com.iter().zip(expected) {
        assert!((a - b).abs() < 1e-9, "{:?} against {expected:?}", load.com);
    }
    let (drift, taken) = hold_loaded(load, 1000);
    assert_eq!(taken, load, "the robot's load");
    assert!(
        drift < 2e-3,
        "held a 1 kg payload for 1 s: drifted {drift} rad"
    );
    let none = Load {
        mass: 0.0,
        com: [0.0; 3],
        inertia: [0.0; 9],
    };
    // Not long: the falling arm soon looks like a collision to the robot.
    let (sag, _) = hold_loaded(none, 200);
    assert!(
        sag > 5e-3,
        "told of no load, the arm sagged only {sag} rad in 0.2 s"
    );
}

/// A payload with no `robot.flange` to give it in is refused before the
/// backend reaches a robot, naming both keys.
#[test]
fn a_payload_without_a_flange_is_refused() {
    let (mut pkg, _, _) = loaded_panda(0.5);
    pkg.robot.flange = None;
    let model = model::Model::from_package(&pkg).unwrap();
    let source = PackageGravity::new(model, &pkg, "panda");
    let e = hal_franka::robot_load(&source).unwrap_err().to_string();
    assert!(e.contains("robot.payload.mass = 0.5 kg"), "{e}");
    assert!(e.contains("robot.flange"), "{e}");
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
