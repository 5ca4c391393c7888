//! The `kortex` backend against the emulated Gen3 over loopback sockets,
//! driven as the HAL loop drives it (behind [`hal::Checked`]): hold under
//! gravity compensation, dropped/late/corrupt replies, a silent device, the
//! safe state, torque mode, start-up refusals, and the emulator as a
//! separate process. Rejected commands are the loop's (they never reach a
//! backend): tested once in `hal/src/runner/checked.rs`, and on this
//! backend by the conformance suite (`kortex-emulator/tests/conformance.rs`).

use std::net::{IpAddr, Ipv4Addr};
use std::time::Duration;

use hal::{Actuators, Checked, CommandError, DeviceError};
use kortex_emulator::{Emulator, EmulatorConfig, Faults};

/// The Gen3's home pose, where the emulator starts.
fn gen3_q0() -> Vec<f64> {
    robots::Package::gen3().robot.home
}
use hal_kortex::messages::{ControlMode, ServoingMode};
use hal_kortex::{EffortMode, KortexConfig, KortexHal, KortexStartError};
use wire::Sensors;

// The kortex tests' gravity-compensating answerer: one file, in kortex-emulator.
#[path = "../../kortex-emulator/tests/common/mod.rs"]
mod common;
use common::GravityComp;

const LOOPBACK: IpAddr = IpAddr::V4(Ipv4Addr::LOCALHOST);
/// Generous: these tests must not depend on the machine's load.
const READ_TIMEOUT: Duration = Duration::from_secs(2);

fn emulator(faults: Faults) -> Emulator {
    Emulator::start(EmulatorConfig {
        faults,
        ..EmulatorConfig::gen3_loopback()
    })
    .expect("emulator starts on loopback")
}

fn config(emu: &Emulator) -> KortexConfig {
    KortexConfig {
        tcp_port: emu.tcp_addr().port(),
        udp_port: emu.udp_addr().port(),
        reply_timeout: Duration::from_millis(20),
        device_timeout: Duration::from_secs(2),
        ..KortexConfig::new(LOOPBACK)
    }
}

/// Runs `cycles` periods of read → gravity-compensating command; returns
/// the last sample.
fn run(hal: &mut Checked<KortexHal>, ctl: &mut GravityComp, cycles: u64, wiggle: bool) -> Sensors {
    let mut s = Sensors::new(7, hal.identity().backend).unwrap();
    for k in 0..cycles {
        assert!(
            hal.read_sensors(READ_TIMEOUT, &mut s).unwrap(),
            "no measurement at cycle {k}"
        );
        let extra = if wiggle { 0.01 * (k % 5) as f64 } else { 0.0 };
        let cmd = *ctl.answer(&s, k + 1, extra);
        hal.write_command(&cmd, 0).unwrap();
    }
    assert!(hal.read_sensors(READ_TIMEOUT, &mut s).unwrap());
    s
}

fn assert_released(emu: &Emulator) {
    let st = emu.stats();
    assert_eq!(st.servoing_mode, Some(ServoingMode::SingleLevel));
    assert!(st.control_modes.iter().all(|m| *m == ControlMode::Position));
    assert_eq!(st.sessions_open, 0, "both sessions closed");
}

#[test]
fn holds_position_under_gravity_compensation() {
    // Real time over loopback sockets: the machine alone.
    let _machine = test_support::exclusive();
    let emu = emulator(Faults::default());
    let mut hal = Checked::new(KortexHal::connect(config(&emu), Actuators::gen3()).unwrap());
    let st = emu.stats();
    assert_eq!(st.servoing_mode, Some(ServoingMode::LowLevel));
    assert!(st.control_modes.iter().all(|m| *m == ControlMode::Current));
    assert_eq!(st.sessions_open, 2, "a TCP and a UDP session");

    let mut ctl = GravityComp::new(hal.identity().instance_id);
    let mut s = Sensors::new(7, hal.identity().backend).unwrap();
    assert!(hal.read_sensors(READ_TIMEOUT, &mut s).unwrap());
    // Degrees → rad: the first measurement is the start pose (the motor
    // side sits a spring deflection, < 0.01 rad, from q0).
    for (j, (&q, &q0)) in s.q_s().iter().zip(&gen3_q0()).enumerate() {
        assert!((q - q0).abs() < 0.01, "q_s[{j}] = {q}, q0 = {q0}");
    }
    // 2 s simulated at 1 kHz.
    let s = run(&mut hal, &mut ctl, 2000, false);
    let stats = emu.stats();
    assert!(
        stats.active_periods >= 2000,
        "brakes must be released: {stats:?}"
    );
    assert!(!stats.faulted, "following-error safety must not trip");
    let q = emu.true_q();
    for (j, (&q, &q0)) in q.iter().zip(&gen3_q0()).enumerate() {
        assert!(
            (q - q0).abs() < 0.01,
            "joint {j} drifted: q = {q}, q0 = {q0}"
        );
    }
    // Sign: the emulator reverses the measured torque, the backend reverses
    // it back, so tau_s carries gravity with the command's sign.
    let g = ctl.g(s.q_s());
    for (j, (&tau, &g)) in s.tau_s().iter().zip(&g).enumerate().take(4).skip(1) {
        assert!(
            (tau - g).abs() < 0.1 * g.abs().max(1.0),
            "tau_s[{j}] = {tau}, g = {g}"
        );
    }
    assert_eq!(hal.backend().link_stats().replies_dropped, 0);
    hal.backend_mut().shutdown().unwrap();
    assert_released(&emu);
}

#[test]
fn dropped_and_late_replies_are_counted_and_the_command_held() {
    // Real time over loopback sockets: the machine alone.
    let _machine = test_support::exclusive();
    let emu = emulator(Faults {
        drop_every: Some(7),
        late_every: Some(11),
        ..Faults::default()
    });
    let mut hal = Checked::new(KortexHal::connect(config(&emu), Actuators::gen3()).unwrap());
    let mut ctl = GravityComp::new(hal.identity().instance_id);
    run(&mut hal, &mut ctl, 300, true);
    let st = emu.stats();
    let link = hal.backend().link_stats();
    assert!(st.dropped >= 30 && st.delayed >= 20, "{st:?}");
    assert!(
        link.replies_dropped >= st.dropped + st.delayed,
        "{link:?} vs {st:?}"
    );
    assert!(link.replies_late + 1 >= st.delayed, "{link:?} vs {st:?}");
    // The refresh after each spoiled one repeats its command (the commands
    // differ from one period to the next by the wiggle on joint 7).
    let log = emu.log();
    let mut checked = 0;
    for w in log.windows(2) {
        if w[0].spoiled {
            assert_eq!(w[1].frame_id, w[0].frame_id + 1);
            assert_eq!(w[1].torque_joint, w[0].torque_joint, "held: {w:?}");
            assert_eq!(w[1].current_motor, w[0].current_motor);
            checked += 1;
        }
    }
    assert!(checked >= 50, "{checked} holds checked");
    let distinct = log
        .windows(2)
        .filter(|w| w[1].torque_joint[6] != w[0].torque_joint[6])
        .count();
    assert!(distinct > 100, "the commands do change ({distinct})");
}

#[test]
fn corrupt_replies_are_counted_never_a_panic() {
    // Real time over loopback sockets: the machine alone.
    let _machine = test_support::exclusive();
    let emu = emulator(Faults {
        corrupt_every: Some(5),
        ..Faults::default()
    });
    let mut hal = Checked::new(KortexHal::connect(config(&emu), Actuators::gen3()).unwrap());
    let mut ctl = GravityComp::new(hal.identity().instance_id);
    run(&mut hal, &mut ctl, 200, false);
    let st = emu.stats();
    assert!(st.corrupted >= 40, "{st:?}");
    assert!(
        hal.backend().link_stats().malformed >= st.corrupted,
        "{:?}",
        hal.backend().link_stats()
    );
}

#[test]
fn silent_device_is_reported_lost_and_the_arm_released() {
    // Real time over loopback sockets: the machine alone.
    let _machine = test_support::exclusive();
    let emu = emulator(Faults {
        stop_after: Some(50),
        ..Faults::default()
    });
    let cfg = KortexConfig {
        device_timeout: Duration::from_millis(200),
        reply_timeout: Duration::from_millis(10),
        ..config(&emu)
    };
    let mut hal = Checked::new(KortexHal::connect(cfg, Actuators::gen3()).unwrap());
    let mut ctl = GravityComp::new(hal.identity().instance_id);
    let mut s = Sensors::new(7, hal.identity().backend).unwrap();
    let mut cycles = 0u64;
    let err = loop {
        match hal.read_sensors(READ_TIMEOUT, &mut s) {
            Ok(true) => {}
            Ok(false) => panic!("a 2 s read must end in a reply or device lost"),
            Err(e) => break e,
        }
        let cmd = *ctl.answer(&s, cycles + 1, 0.0);
        hal.write_command(&cmd, 0).unwrap();
        cycles += 1;
        assert!(cycles < 10_000, "never reported lost");
    };
    assert!(
        matches!(
            err,
            DeviceError::Lost {
                timeout_ms: 200,
                ..
            }
        ),
        "{err}"
    );
    assert_eq!(cycles, 50, "answered exactly 50 refreshes");
    assert!(hal.backend().is_stopped());
    assert_released(&emu);
    assert!(matches!(
        hal.read_sensors(Duration::ZERO, &mut s),
        Err(DeviceError::Lost { .. })
    ));
    assert!(matches!(
        hal.write_command(ctl.answer(&s, 99, 0.0), 0),
        Err(CommandError::Device(DeviceError::Lost { .. }))
    ));
}

#[test]
fn safe_state_returns_to_position_mode_and_torque_mode_works() {
    // Real time over loopback sockets: the machine alone.
    let _machine = test_support::exclusive();
    let emu = emulator(Faults::default());
    let cfg = KortexConfig {
        effort_mode: EffortMode::Torque,
        ..config(&emu)
    };
    let mut hal = Checked::new(KortexHal::connect(cfg, Actuators::gen3()).unwrap());
    assert!(
        emu.stats()
            .control_modes
            .iter()
            .all(|m| *m == ControlMode::Torque)
    );
    let mut ctl = GravityComp::new(hal.identity().instance_id);
    run(&mut hal, &mut ctl, 100, false);
    let active = emu.stats().active_periods;
    assert!(active >= 100);

    hal.safe_state().unwrap();
    let mut s = Sensors::new(7, hal.identity().backend).unwrap();
    assert!(hal.read_sensors(READ_TIMEOUT, &mut s).unwrap());
    assert!(s.has(Sensors::SAFE_STATE));
    let st = emu.stats();
    assert!(st.control_modes.iter().all(|m| *m == ControlMode::Position));
    assert_eq!(st.active_periods, active, "braked in the safe state");
    for _ in 0..20 {
        hal.hold().unwrap();
        assert!(hal.read_sensors(READ_TIMEOUT, &mut s).unwrap());
    }
    assert_eq!(emu.stats().active_periods, active);
    assert_eq!(hal.stats().deadline_misses, 20);

    // A valid command leaves the safe state: torque mode again.
    let cmd = *ctl.answer(&s, 1, 0.0);
    hal.write_command(&cmd, 0).unwrap();
    assert!(hal.read_sensors(READ_TIMEOUT, &mut s).unwrap());
    assert!(!s.has(Sensors::SAFE_STATE));
    let st = emu.stats();
    assert!(st.control_modes.iter().all(|m| *m == ControlMode::Torque));
    assert_eq!(st.active_periods, active + 1);
    let q = emu.true_q();
    for (j, (&q, &q0)) in q.iter().zip(&gen3_q0()).enumerate() {
        assert!((q - q0).abs() < 0.01, "joint {j}: q = {q}, q0 = {q0}");
    }
    drop(hal); // drop shuts down
    assert_released(&emu);
}

#[test]
fn start_up_refusals() {
    // Real time over loopback sockets: the machine alone.
    let _machine = test_support::exclusive();
    let emu = emulator(Faults::default());
    // A 6-joint HAL against the 7-actuator arm.
    let six = Actuators::new(&[11.0; 6], &[8.0; 6]).unwrap();
    match KortexHal::connect(config(&emu), six) {
        Err(KortexStartError::ActuatorCount {
            expected: 6,
            got: 7,
        }) => {}
        other => panic!("expected ActuatorCount, got {other:?}"),
    }
    assert_released(&emu);
    // Nothing listening.
    let port = {
        let l = std::net::TcpListener::bind((LOOPBACK, 0)).unwrap();
        l.local_addr().unwrap().port()
    };
    let cfg = KortexConfig {
        tcp_port: port,
        ..config(&emu)
    };
    assert!(matches!(
        KortexHal::connect(cfg, Actuators::gen3()),
        Err(KortexStartError::Step {
            step: "connect",
            ..
        })
    ));
    // Timeouts checked.
    let cfg = KortexConfig {
        reply_timeout: Duration::from_secs(3),
        ..config(&emu)
    };
    assert!(matches!(
        KortexHal::connect(cfg, Actuators::gen3()),
        Err(KortexStartError::Timeouts { .. })
    ));
}

/// The emulator as its own process (`pliant kortex-emulator`, ephemeral
/// ports), the backend driving it, SIGTERM → clean exit with a summary.
#[test]
fn emulator_process_serves_the_backend() {
    // Real time over loopback sockets: the machine alone.
    let _machine = test_support::exclusive();
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_pliant"))
        .args(["kortex-emulator", "--tcp-port", "0", "--udp-port", "0"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    stderr.read_line(&mut line).unwrap();
    // "kortex-emulator: tcp 127.0.0.1:P udp 127.0.0.1:Q (…)"
    let words: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(&words[..2], ["kortex-emulator:", "tcp"], "{line}");
    let tcp: std::net::SocketAddr = words[2].parse().unwrap();
    let udp: std::net::SocketAddr = words[4].parse().unwrap();
    assert!(tcp.ip().is_loopback() && udp.ip().is_loopback());
    let cfg = KortexConfig {
        tcp_port: tcp.port(),
        udp_port: udp.port(),
        reply_timeout: Duration::from_millis(20),
        device_timeout: Duration::from_secs(2),
        ..KortexConfig::new(LOOPBACK)
    };
    let mut hal = Checked::new(KortexHal::connect(cfg, Actuators::gen3()).unwrap());
    let mut ctl = GravityComp::new(hal.identity().instance_id);
    let s = run(&mut hal, &mut ctl, 500, false);
    for (j, (&q, &q0)) in s.q_s().iter().zip(&gen3_q0()).enumerate() {
        assert!((q - q0).abs() < 0.01, "joint {j}: q_s = {q}, q0 = {q0}");
    }
    assert!(!s.has(Sensors::DEVICE_FAULT));
    hal.backend_mut().shutdown().unwrap();
    // SAFETY: plain kill(2) of our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let status = child.wait().unwrap();
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut stderr, &mut rest).unwrap();
    assert!(status.success(), "{status:?}: {rest}");
    assert!(rest.contains("501 refreshes"), "{rest}");
}

#[test]
fn emulator_refuses_non_loopback_by_default() {
    // Real time over loopback sockets: the machine alone.
    let _machine = test_support::exclusive();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pliant"))
        .args(["kortex-emulator", "--address", "192.0.2.1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("not a loopback address"), "{err}");
}

#[test]
fn an_opened_backend_leaves_the_arm_alone_until_it_starts_servoing() {
    // Real time over loopback sockets: the machine alone.
    let _machine = test_support::exclusive();
    // Hot swap kortex → kortex: the new HAL opens its sessions while the old
    // one still servos; closing them (or failing) must not touch the modes.
    let emu = emulator(Faults::default());
    let mut old = Checked::new(KortexHal::connect(config(&emu), Actuators::gen3()).unwrap());
    let mut ctl = GravityComp::new(old.identity().instance_id);
    run(&mut old, &mut ctl, 50, false);
    let new = KortexHal::open(config(&emu), Actuators::gen3()).unwrap();
    assert_eq!(
        emu.stats().sessions_open,
        4,
        "two clients, two sessions each"
    );
    drop(new);
    let st = emu.stats();
    assert_eq!(st.sessions_open, 2, "the opened-only client closed its own");
    assert_eq!(st.servoing_mode, Some(ServoingMode::LowLevel));
    assert!(st.control_modes.iter().all(|m| *m == ControlMode::Current));
    // The old client keeps driving the arm.
    let before = emu.stats().active_periods;
    run(&mut old, &mut ctl, 50, false);
    assert!(emu.stats().active_periods >= before + 50);
    // Handover: the old one lets go, then the new one takes the arm.
    let mut new = Checked::new(KortexHal::open(config(&emu), Actuators::gen3()).unwrap());
    old.backend_mut().shutdown().unwrap();
    assert_eq!(emu.stats().servoing_mode, Some(ServoingMode::SingleLevel));
    new.backend_mut().start_servoing().unwrap();
    let st = emu.stats();
    assert_eq!(st.servoing_mode, Some(ServoingMode::LowLevel));
    assert!(st.control_modes.iter().all(|m| *m == ControlMode::Current));
    let mut ctl = GravityComp::new(new.identity().instance_id);
    let before = emu.stats().active_periods;
    run(&mut new, &mut ctl, 50, false);
    assert!(emu.stats().active_periods >= before + 50);
    drop(old);
    new.backend_mut().shutdown().unwrap();
    assert_released(&emu);
}

#[test]
fn keep_alives_go_out_on_tcp_while_servoing_and_are_answered() {
    // Real time over loopback sockets: the machine alone.
    let _machine = test_support::exclusive();
    let emu = emulator(Faults::default());
    let mut cfg = config(&emu);
    // A 20 ms connection timeout: a keep-alive every 5 ms.
    cfg.session.connection_inactivity_timeout_ms = 20;
    let mut hal = Checked::new(KortexHal::connect(cfg, Actuators::gen3()).unwrap());
    assert_eq!(
        hal.backend().keep_alive_interval(),
        Duration::from_millis(5)
    );
    let mut ctl = GravityComp::new(hal.identity().instance_id);
    let mut s = Sensors::new(7, hal.identity().backend).unwrap();
    // At least 200 ms of servoing (each period sleeps 1 ms).
    for k in 0..200 {
        assert!(hal.read_sensors(READ_TIMEOUT, &mut s).unwrap());
        let cmd = *ctl.answer(&s, k + 1, 0.0);
        hal.write_command(&cmd, 0).unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    let link = hal.backend().link_stats();
    assert!(link.keep_alives_sent >= 2, "{link:?}");
    assert!(link.keep_alive_replies >= 1, "{link:?}");
    assert!(link.keep_alive_replies <= link.keep_alives_sent, "{link:?}");
    hal.backend_mut().shutdown().unwrap();
    assert_released(&emu);
}

#[test]
fn a_stall_of_the_hal_itself_is_not_a_lost_device() {
    // Real time over loopback sockets: the machine alone.
    let _machine = test_support::exclusive();
    // The HAL process is descheduled (or blocked in a slow call) past the
    // device timeout while the robot's reply waits in the socket: the
    // reply is taken, the device is not declared lost.
    let emu = emulator(Faults::default());
    let cfg = KortexConfig {
        device_timeout: Duration::from_millis(100),
        reply_timeout: Duration::from_millis(20),
        ..config(&emu)
    };
    let mut hal = Checked::new(KortexHal::connect(cfg, Actuators::gen3()).unwrap());
    let mut ctl = GravityComp::new(hal.identity().instance_id);
    run(&mut hal, &mut ctl, 20, false);
    let mut s = Sensors::new(7, hal.identity().backend).unwrap();
    let cmd = *ctl.answer(&hal_sample(&mut hal, &mut s), 100, 0.0);
    hal.write_command(&cmd, 0).unwrap();
    // At least 150 ms without looking (sleep never returns early).
    std::thread::sleep(Duration::from_millis(150));
    assert!(
        hal.read_sensors(READ_TIMEOUT, &mut s).unwrap(),
        "the queued reply is the measurement"
    );
    assert!(!hal.backend().is_stopped());
    hal.backend_mut().shutdown().unwrap();
    assert_released(&emu);
}

/// The latest measurement (after the previous command's reply).
fn hal_sample(hal: &mut Checked<KortexHal>, s: &mut Sensors) -> Sensors {
    assert!(hal.read_sensors(READ_TIMEOUT, s).unwrap());
    *s
}
