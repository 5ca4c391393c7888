//! Bad-input campaign, wire samples (issue 12, deliverable 5): random bytes
//! and random field values in every sample type, fed to the receiver-side
//! checks (`WireSample::check`, `Setpoint::validate`, the text accessors),
//! through real iceoryx2 services, and as commands into the `sim` HAL.
//!
//! Property-based (proptest), seeded and bounded: every run tries the same
//! cases. Samples are mutated as bytes, so a field added to a sample later is
//! fuzzed too without changing this file.

use std::cell::{Cell, RefCell};

use hal::sim::SimHal;
use hal::{Actuators, Checked, CommandError, CommandRejected, HalStats};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use test_support::TestNamespace;
use wire::ipc::{self, Receiver, RecvError, Sender};
use wire::service::{self, Buffer};
use wire::*;

/// A runner that tries `cases` cases from a fixed seed, and writes no
/// regression files (a failure prints its minimal case instead).
fn runner(cases: u32, seed: u8) -> TestRunner {
    let config = Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    };
    TestRunner::new_with_rng(
        config,
        TestRng::from_seed(RngAlgorithm::ChaCha, &[seed; 32]),
    )
}

/// The bytes of a sample. Wire samples have no implicit padding (the
/// layout tests check it), so every byte is initialised.
fn bytes_of<T: WireSample>(s: &T) -> Vec<u8> {
    // SAFETY: `s` is a valid reference to `size_of::<T>()` initialised bytes.
    unsafe { std::slice::from_raw_parts((s as *const T).cast::<u8>(), size_of::<T>()) }.to_vec()
}

/// A sample from bytes. Sound for wire samples only: they are `repr(C)`
/// structs of integers, floats and byte arrays (enumerations travel as
/// `u32` codes, there is no `bool` and no pointer), so every bit pattern is
/// a valid value — exactly what a peer process can write.
fn from_bytes<T: WireSample>(b: &[u8]) -> T {
    assert_eq!(b.len(), size_of::<T>());
    // SAFETY: see above; read_unaligned copes with the Vec's alignment.
    unsafe { std::ptr::read_unaligned(b.as_ptr().cast::<T>()) }
}

/// One change a faulty or hostile peer can make to a sample.
#[derive(Debug, Clone)]
enum Mutation {
    /// Any byte anywhere.
    Byte(usize, u8),
    /// A 4-byte word (counts, codes, flags) at a 4-aligned offset.
    Word(usize, u32),
    /// An 8-byte float (joint values, poses, wrenches) at an 8-aligned offset.
    Float(usize, f64),
    /// An 8-byte integer (seq, stamps, ids) at an 8-aligned offset.
    Long(usize, u64),
}

fn special_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(-f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::MAX),
        Just(f64::MIN),
        Just(1e300),
        Just(-0.0),
        Just(f64::MIN_POSITIVE / 2.0), // subnormal
        -10.0..10.0,
        any::<f64>(),
    ]
}

fn special_u32() -> impl Strategy<Value = u32> {
    prop_oneof![
        0u32..=20, // around every joint count and enumeration code
        Just(u32::MAX),
        Just(MAX_JOINTS as u32 + 1),
        any::<u32>(),
    ]
}

fn special_u64() -> impl Strategy<Value = u64> {
    prop_oneof![Just(0u64), Just(u64::MAX), Just(1u64), any::<u64>()]
}

fn mutation(size: usize) -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (0..size, any::<u8>()).prop_map(|(i, b)| Mutation::Byte(i, b)),
        (0..size / 4, special_u32()).prop_map(|(i, v)| Mutation::Word(4 * i, v)),
        (0..size / 8, special_f64()).prop_map(|(i, v)| Mutation::Float(8 * i, v)),
        (0..size / 8, special_u64()).prop_map(|(i, v)| Mutation::Long(8 * i, v)),
    ]
}

fn apply(bytes: &mut [u8], m: &Mutation) {
    match *m {
        Mutation::Byte(i, b) => bytes[i] = b,
        Mutation::Word(i, v) => bytes[i..i + 4].copy_from_slice(&v.to_ne_bytes()),
        Mutation::Float(i, v) => bytes[i..i + 8].copy_from_slice(&v.to_ne_bytes()),
        Mutation::Long(i, v) => bytes[i..i + 8].copy_from_slice(&v.to_ne_bytes()),
    }
}

/// Samples as a peer may write them: a valid `seed` with 1 to 12 field
/// mutations, or (one case in four) nothing but random bytes.
fn samples<T: WireSample>(seed: T) -> impl Strategy<Value = T> {
    let size = size_of::<T>();
    let base = bytes_of(&seed);
    prop_oneof![
        3 => prop::collection::vec(mutation(size), 1..12).prop_map(move |ms| {
            let mut b = base.clone();
            for m in &ms {
                apply(&mut b, m);
            }
            from_bytes::<T>(&b)
        }),
        1 => prop::collection::vec(any::<u8>(), size).prop_map(|b| from_bytes::<T>(&b)),
    ]
}

/// What a receiver does with a sample: `check`, then the accessors, which
/// must not panic even on a sample that failed the check. Returns whether
/// the sample was accepted; a refusal must start with the sample's type
/// name and name the field (and the accepted values for a code).
fn receive<T: WireSample>(s: &T, accessors: fn(&T, bool)) -> bool {
    let verdict = s.check();
    if let Err(e) = &verdict {
        let msg = e.to_string();
        assert!(msg.starts_with(T::TYPE_NAME), "{msg}");
        match e {
            WireError::TooManyJoints { value, .. } => {
                assert!(*value as usize > MAX_JOINTS, "{msg}");
                assert!(msg.contains(&format!("n_joints = {value}")), "{msg}");
                assert!(msg.contains(&format!("MAX_JOINTS = {MAX_JOINTS}")), "{msg}");
            }
            WireError::UnknownCode { field, value, .. } => {
                assert!(
                    msg.contains(field) && msg.contains(&value.to_string()),
                    "{msg}"
                );
                assert!(msg.contains("accepted: "), "{msg}");
            }
            WireError::InvalidText { field, .. } => assert!(msg.contains(field), "{msg}"),
        }
    }
    accessors(s, verdict.is_ok());
    verdict.is_ok()
}

/// Checks a joint-array accessor against the sample's raw `n_joints`.
fn joints(raw_n: u32, slice: &[f64], ok: bool) {
    assert!(slice.len() <= MAX_JOINTS);
    if ok {
        assert!(raw_n as usize <= MAX_JOINTS, "accepted n_joints = {raw_n}");
        assert_eq!(slice.len(), raw_n as usize);
    }
}

/// Runs `cases` mutated samples of `seed` through [`receive`]; both an
/// accepted and a refused sample must have been seen, so the campaign
/// reaches both sides of every check.
fn campaign<T: WireSample>(seed: T, cases: u32, rng: u8, accessors: fn(&T, bool)) -> (u32, u32) {
    assert!(seed.check().is_ok(), "{} seed must be valid", T::TYPE_NAME);
    let (ok, bad) = (Cell::new(0u32), Cell::new(0u32));
    runner(cases, rng)
        .run(&samples(seed), |s| {
            let c = if receive(&s, accessors) { &ok } else { &bad };
            c.set(c.get() + 1);
            Ok(())
        })
        .unwrap();
    let (ok, bad) = (ok.get(), bad.get());
    eprintln!("{}: {ok} accepted, {bad} refused", T::TYPE_NAME);
    assert!(
        ok > 0 && bad > 0,
        "{}: {ok} accepted, {bad} refused",
        T::TYPE_NAME
    );
    (ok, bad)
}

const CASES: u32 = 2000;

fn seq_stamp<T: WireSample>(mut s: T, set: fn(&mut T)) -> T {
    set(&mut s);
    s
}

#[test]
// Long because it is one table: an arm per sample type, each with the
// same random bytes and field values.
fn every_sample_type_survives_random_bytes_and_field_values() {
    let mut readings = Readings::new(7).unwrap();
    readings.seq = 3;
    readings.position_mut().fill(0.5);
    campaign(readings, CASES, 1, |s, ok| {
        for a in [s.position(), s.velocity(), s.torque(), s.current()] {
            joints(s.n_joints, a, ok);
        }
        assert!(s.n_joints() <= MAX_JOINTS);
        let _ = s.has(Readings::FAULT);
    });

    campaign(
        seq_stamp(Currents::new(7).unwrap(), |c| c.seq = 9),
        CASES,
        2,
        |s, ok| {
            joints(s.n_joints, s.current(), ok);
            let _ = s.has(Currents::BRAKE);
        },
    );

    campaign(
        Sensors::new(7, BackendKind::Sim).unwrap(),
        CASES,
        3,
        |s, ok| {
            for a in [s.q_s(), s.qd_s(), s.tau_s()] {
                joints(s.n_joints, a, ok);
            }
            assert_eq!(
                s.backend().is_ok(),
                s.backend_kind == 1 || s.backend_kind == 2
            );
            if ok {
                s.backend().unwrap();
            }
        },
    );

    campaign(
        Torques::new(7, ControlMode::Task).unwrap(),
        CASES,
        4,
        |s, ok| {
            joints(s.n_joints, s.tau_c(), ok);
            if ok {
                s.control_mode().unwrap();
            }
        },
    );

    campaign(
        Status::new(7, ControllerState::Running, ControlMode::Joint).unwrap(),
        CASES,
        5,
        |s, ok| {
            for a in [s.q_n(), s.qd_n(), s.f(), s.tau_task(), s.tau_c()] {
                joints(s.n_joints, a, ok);
            }
            if ok {
                s.controller_state().unwrap();
                s.control_mode().unwrap();
            }
        },
    );

    campaign(Truth::new(7).unwrap(), CASES, 6, |s, ok| {
        for a in [
            s.q(),
            s.qd(),
            s.theta(),
            s.thetad(),
            s.tau_j(),
            s.tau_f(),
            s.tau_ext(),
        ] {
            joints(s.n_joints, a, ok);
        }
    });

    campaign(
        Wrench::new("end_effector_link", [1.0, 2.0, 3.0], [0.0; 3], 5).unwrap(),
        CASES,
        7,
        |s, ok| {
            assert_eq!(s.link().is_ok(), ok);
            if let Ok(name) = s.link() {
                assert!(name.len() <= LINK_NAME_CAPACITY && !name.contains('\0'));
            }
        },
    );

    campaign(HalControl::release(42), CASES, 8, |s, ok| {
        assert_eq!(ok, s.request == HalControl::RELEASE);
    });

    campaign(
        HalOwner {
            seq: 1,
            instance_id: 42,
            pid: 7,
            backend_kind: BackendKind::Real.code(),
            ..HalOwner::default()
        },
        CASES,
        9,
        |s, ok| assert_eq!(ok, BackendKind::from_code("x", s.backend_kind).is_ok()),
    );

    let args = ["--watchdog".to_string(), "5".to_string()];
    campaign(
        SupervisorRequest::swap_hal("kortex", &args, 3).unwrap(),
        CASES,
        10,
        |s, ok| {
            // Each accessor refuses on its own what `check` refuses.
            let parts = s.backend_name().is_ok() && s.arg_list().is_ok();
            assert_eq!(ok, parts && s.request == SupervisorRequest::SWAP_HAL);
            if let Ok(list) = s.arg_list() {
                let used: usize = list.iter().map(|a| a.len() + 1).sum();
                assert_eq!(used, s.args_len as usize);
            }
        },
    );

    let mut reply = SetpointReply::default();
    reply.fill(3, Some(&"kp[0] = -1: accepted: >= 0 Nm/rad"));
    campaign(reply, CASES, 11, |s, ok| {
        // The verdict code and the message text are what `check` refuses on.
        let known = s.verdict == SetpointReply::ACCEPTED || s.verdict == SetpointReply::REFUSED;
        assert_eq!(ok, known && s.text().is_ok());
        if let Ok(text) = s.text() {
            assert_eq!(text.len(), s.message_len as usize);
        }
    });
}

/// `Setpoint` has a second, stricter check (`validate`) for a robot of a
/// given joint count: every accepted setpoint is usable as it is (finite,
/// right count, unit quaternion), every refusal names the field.
#[test]
fn setpoints_with_random_fields_are_validated_or_refused_by_field() {
    fn probe(s: &Setpoint, _ok: bool) {
        for robot in [0, 1, 6, 7, MAX_JOINTS, MAX_JOINTS + 1] {
            match s.validate(robot) {
                Ok(ControlMode::Joint) => {
                    assert_eq!(s.n_joints as usize, robot);
                    assert!(s.q_d().iter().chain(s.qd_d()).all(|v| v.is_finite()));
                    assert_eq!(s.q_d().len(), robot);
                }
                Ok(ControlMode::Task) => {
                    let p = s.x_d_position.iter().chain(&s.x_d_orientation);
                    assert!(p.clone().all(|v| v.is_finite()));
                    let v = s.x_d_linear_velocity.iter().chain(&s.x_d_angular_velocity);
                    assert!(v.chain([&s.reach_in]).all(|v| v.is_finite()));
                    let norm = s.x_d_orientation.iter().map(|v| v * v).sum::<f64>().sqrt();
                    // The tolerance of `Setpoint::validate` (1e-6, not re-exported).
                    assert!((norm - 1.0).abs() <= 1e-6);
                }
                Err(e) => {
                    let msg = e.to_string();
                    let named = [
                        "mode",
                        "n_joints",
                        "q_d",
                        "qd_d",
                        "x_d_position",
                        "x_d_orientation",
                        "x_d_linear_velocity",
                        "x_d_angular_velocity",
                        "reach_in",
                    ];
                    assert!(named.iter().any(|f| msg.contains(f)), "{msg}");
                    if let SetpointError::NonFinite { value, .. } = e {
                        assert!(!value.is_finite() && msg.contains("not finite"), "{msg}");
                    }
                }
            }
        }
    }
    let joint = Setpoint::joint(&[0.1, -0.2, 0.3, 1.0, 0.0, 0.5, -1.5], None).unwrap();
    let pose = Setpoint::pose([0.5, 0.0, 0.4], [0.0, 1.0, 0.0, 0.0]).unwrap();
    campaign(joint, CASES, 11, probe);
    campaign(pose, CASES, 12, probe);
}

/// The same samples through real iceoryx2 services: a receiver hands out
/// only samples that pass the check, refuses the others with the service
/// name and the reason, and keeps receiving afterwards.
#[test]
fn receivers_refuse_malformed_samples_and_keep_receiving() {
    let env = TestNamespace::new("fuzzwire");
    {
        let node = ipc::open_node("fuzz-wire", &env.config).unwrap();
        fn through<T: WireSample + PartialEq>(
            node: &ipc::IpcNode,
            spec: &service::ServiceSpec<T>,
            seed: T,
            rng: u8,
        ) {
            let tx = Sender::create(node, spec).unwrap();
            let rx = Receiver::create(node, spec, Buffer::All).unwrap();
            let good = seed;
            let (ok, bad) = (Cell::new(0u32), Cell::new(0u32));
            runner(200, rng)
                .run(&samples(seed), |s| {
                    tx.send(&s).unwrap();
                    match rx.take_next() {
                        Ok(Some(got)) => {
                            assert!(s.check().is_ok());
                            assert_eq!(bytes_of(&got), bytes_of(&s));
                            ok.set(ok.get() + 1);
                        }
                        Err(RecvError::Malformed { service, source }) => {
                            assert_eq!(service, spec.name);
                            assert_eq!(Err(source), s.check());
                            let msg = RecvError::Malformed { service, source }.to_string();
                            assert!(msg.contains(&spec.name) && msg.contains(T::TYPE_NAME));
                            bad.set(bad.get() + 1);
                        }
                        other => panic!("{}: {other:?}", T::TYPE_NAME),
                    }
                    // A refusal consumed only the bad sample: the next good
                    // one comes through, unchanged.
                    tx.send(&good).unwrap();
                    assert!(rx.take_next().unwrap() == Some(good));
                    assert!(rx.take_next().unwrap().is_none());
                    Ok(())
                })
                .unwrap();
            eprintln!(
                "{} via iceoryx2: {} handed out, {} refused",
                T::TYPE_NAME,
                ok.get(),
                bad.get()
            );
            assert!(ok.get() > 0 && bad.get() > 0, "{}", T::TYPE_NAME);
        }
        let r = &env.namespace();
        through(
            &node,
            &service::sensors(r),
            Sensors::new(7, BackendKind::Sim).unwrap(),
            21,
        );
        through(
            &node,
            &service::torques(r),
            Torques::new(7, ControlMode::Joint).unwrap(),
            22,
        );
        let sp = Setpoint::pose([0.5, 0.0, 0.4], [1.0, 0.0, 0.0, 0.0]).unwrap();
        through(&node, &service::setpoint(r), sp, 23);
        through(&node, &service::readings(r), Readings::new(7).unwrap(), 24);
        through(&node, &service::currents(r), Currents::new(7).unwrap(), 25);
        let w = Wrench::new("base_link", [0.0; 3], [0.0; 3], 0).unwrap();
        through(&node, &service::wrench(r), w, 26);
    }
    env.assert_used_and_clean();
}

/// The rejection counters are the only part of the HAL's statistics a
/// refused command may change.
fn without_rejections(mut s: HalStats) -> HalStats {
    s.commands_rejected = 0;
    s.rejected_non_finite = 0;
    s.rejected_out_of_limit = 0;
    s.rejected_wrong_length = 0;
    s.rejected_other = 0;
    s
}

/// Random torque commands into the `sim` HAL behind the loop's checks: a
/// refused command changes nothing (no currents sent, previous current
/// kept, one rejection counted by cause) and says which joint, value and
/// limit; an accepted one drives exactly tau / k_t.
#[test]
fn sim_hal_refuses_bad_commands_without_changing_state() {
    const ID: u64 = 0x5EED;
    let env = TestNamespace::new("fuzzhal");
    {
        let node = ipc::open_node("fuzz-hal", &env.config).unwrap();
        let plant = ipc::open_node("fuzz-plant", &env.config).unwrap();
        let act = Actuators::gen3();
        let hal = RefCell::new(Checked::new(
            SimHal::with_instance_id(&node, &env.namespace(), act.clone(), ID).unwrap(),
        ));
        let currents_rx =
            Receiver::<Currents>::create(&plant, &service::currents(&env.namespace()), Buffer::All)
                .unwrap();
        let mut seed = Torques::new(7, ControlMode::Joint).unwrap();
        seed.hal_instance_id = ID;
        seed.sensor_seq = 1;
        seed.tau_c_mut()
            .copy_from_slice(&[10.0, -20.0, 5.0, 0.0, 7.6, -3.0, 1.0]);
        // Mutations of the torques and of the identity fields; values well
        // inside the limits are accepted, so both sides are reached.
        let commands = prop_oneof![
            samples(seed),
            prop::collection::vec(special_f64(), 7).prop_map(move |tau| {
                let mut t = seed;
                t.tau_c_mut().copy_from_slice(&tau);
                t
            }),
            prop::collection::vec(-25.0..25.0f64, 7).prop_map(move |tau| {
                let mut t = seed;
                t.tau_c_mut().copy_from_slice(&tau);
                t
            }),
        ];
        let (ok, bad) = (Cell::new(0u32), Cell::new(0u32));
        runner(CASES / 4, 31)
            .run(&commands, |t| {
                let mut hal = hal.borrow_mut();
                let (before, stats) = (*hal.backend().last_currents(), hal.stats());
                match hal.write_command(&t, 1) {
                    Ok(()) => {
                        let sent = currents_rx.take_next().unwrap().expect("currents sent");
                        assert_eq!(&sent, hal.backend().last_currents());
                        for (j, (i, tau)) in sent.current().iter().zip(t.tau_c()).enumerate() {
                            assert_eq!(*i, tau / act.torque_constant()[j]);
                        }
                        ok.set(ok.get() + 1);
                    }
                    Err(CommandError::Rejected(why)) => {
                        assert_eq!(hal.backend().last_currents(), &before, "{why}");
                        assert!(currents_rx.take_next().unwrap().is_none(), "{why}");
                        let after = hal.stats();
                        assert_eq!(without_rejections(after), without_rejections(stats));
                        assert_eq!(after.commands_rejected, stats.commands_rejected + 1);
                        explain(&why, &t);
                        bad.set(bad.get() + 1);
                    }
                    Err(e) => panic!("{e}"),
                }
                Ok(())
            })
            .unwrap();
        eprintln!(
            "sim HAL commands: {} accepted, {} refused",
            ok.get(),
            bad.get()
        );
        assert!(
            ok.get() > 0 && bad.get() > 0,
            "{} accepted, {} refused",
            ok.get(),
            bad.get()
        );
    }
    env.assert_used_and_clean();
}

/// A command refusal names what is wrong with the values it quotes.
fn explain(why: &CommandRejected, t: &Torques) {
    let msg = why.to_string();
    match *why {
        CommandRejected::NonFinite { joint, value } => {
            assert!(!value.is_finite() && t.tau_c()[joint].to_bits() == value.to_bits());
            assert!(msg.contains(&format!("tau_c[{joint}]")), "{msg}");
        }
        CommandRejected::OutOfLimit {
            joint,
            value,
            limit,
        } => {
            assert!(value.abs() > limit && t.tau_c()[joint] == value, "{msg}");
            assert!(
                msg.contains(&format!("tau_c[{joint}]")) && msg.contains("limit"),
                "{msg}"
            );
        }
        CommandRejected::WrongLength { expected, got } => {
            assert_eq!((expected, got), (7, t.n_joints()), "{msg}");
        }
        CommandRejected::OtherInstance { got, .. } => assert_eq!(got, t.hal_instance_id),
        CommandRejected::Malformed(e) => assert!(msg.contains(&e.to_string())),
    }
}
