//! Random protobuf payloads, the Refresh builder and the TCP framer.

use super::*;

fn f32_special() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(f32::NEG_INFINITY),
        Just(f32::MAX),
        Just(-0.0f32),
        0.0f32..360.0,
        any::<f32>(),
    ]
}

fn actuator_feedback() -> impl Strategy<Value = ActuatorFeedback> {
    // Positions mostly as a robot reports them (the builder follows them).
    let position = prop_oneof![8 => 0.0f32..360.0, 1 => f32_special()];
    (
        any::<u32>(),
        any::<u32>(),
        position,
        f32_special(),
        f32_special(),
        f32_special(),
    )
        .prop_map(
            |(command_id, status_flags, position, velocity, torque, current_motor)| {
                ActuatorFeedback {
                    command_id,
                    status_flags,
                    position,
                    velocity,
                    torque,
                    current_motor,
                    ..ActuatorFeedback::default()
                }
            },
        )
}

fn feedback() -> impl Strategy<Value = Feedback> {
    (
        any::<u32>(),
        prop_oneof![
            3 => prop::collection::vec(actuator_feedback(), 7),
            1 => prop::collection::vec(actuator_feedback(), 0..20),
        ],
    )
        .prop_map(|(frame_id, actuators)| Feedback {
            frame_id,
            base: None,
            actuators,
        })
}

/// Random protobuf messages survive a frame round trip bit for bit (NaN
/// payload bits included); a truncated payload decodes to a prefix of the
/// message or is refused by type name.
#[test]
fn random_protobuf_payloads_round_trip_or_are_refused() {
    let tally = Tally::default();
    runner(1500, 65)
        .run(
            &(feedback(), any::<u16>(), 0.0..1.0f64),
            |(fb, message_id, cut)| {
                let mut frame = Vec::new();
                let info = HeaderInfo::request(rpc::REFRESH, 1, message_id, 0).response();
                encode_frame(&info, &fb, &mut frame).unwrap();
                let (back_info, payload) = decode_frame(&frame).unwrap();
                assert_eq!(back_info, info);
                let mut back = Feedback::default();
                decode_payload(payload, "BaseCyclic.Feedback", &mut back).unwrap();
                assert_eq!(back.encode_to_vec(), fb.encode_to_vec());
                assert_eq!(back.actuators.len(), fb.actuators.len());
                for (a, b) in back.actuators.iter().zip(&fb.actuators) {
                    // proto3 leaves out a value equal to the default, and -0.0
                    // == 0.0: a -0.0 degree comes back as 0.0 (harmless); every
                    // other value, NaN payloads included, bit for bit.
                    let sent = if b.position == 0.0 {
                        0.0f32
                    } else {
                        b.position
                    };
                    assert_eq!(a.position.to_bits(), sent.to_bits());
                }
                let at = (payload.len() as f64 * cut) as usize;
                match decode_payload(&payload[..at], "BaseCyclic.Feedback", &mut back) {
                    Ok(()) => {
                        assert!(back.actuators.len() <= fb.actuators.len());
                        count(&tally, "prefix decodes");
                    }
                    Err(e) => count(&tally, explain(&e)),
                }
                Ok(())
            },
        )
        .unwrap();
    let t = tally.into_inner();
    assert!(t["protobuf"] > 100 && t["prefix decodes"] > 10, "{t:?}");
}

/// Random feedback and torques into the refresh builder: a refusal names
/// the joint and value and leaves the last command and its frame id as
/// they were; an accepted command follows the measured positions bit for
/// bit and advances the frame id by one (wrapping).
#[test]
fn refresh_builder_refuses_bad_feedback_and_torques_without_changing_state() {
    let tally = Tally::default();
    let builder = RefCell::new(RefreshBuilder::new(Actuators::gen3()));
    let inputs = (
        feedback(),
        prop_oneof![
            // Within every joint's torque and current limit (4 A, 30.4 Nm).
            3 => prop::collection::vec(-3.0..3.0f64, 7),
            1 => prop::collection::vec(prop_oneof![Just(f64::NAN), Just(1e9), -100.0..100.0], 0..9),
        ],
        prop_oneof![
            Just(None),
            Just(Some(FRAME_ID_MAX)),
            (0u32..70_000).prop_map(Some)
        ],
        any::<bool>(),
    );
    runner(2000, 66)
        .run(&inputs, |(fb, effort, frame_id, as_current)| {
            let mut b = builder.borrow_mut();
            if let Some(id) = frame_id {
                b.set_frame_id(id);
            }
            let (before, id) = (b.command().clone(), b.frame_id());
            let result = if as_current {
                b.current(&fb, &effort).cloned()
            } else {
                b.torque(&fb, &effort).cloned()
            };
            match result {
                Ok(cmd) => {
                    assert_eq!(cmd.frame_id, if id >= FRAME_ID_MAX { 0 } else { id + 1 });
                    for (c, f) in cmd.actuators.iter().zip(&fb.actuators) {
                        assert_eq!(c.position.to_bits(), f.position.to_bits());
                        assert_eq!(c.command_id, cmd.frame_id);
                    }
                    count(&tally, "built");
                }
                Err(e) => {
                    assert_eq!(b.command(), &before, "{e}");
                    assert_eq!(b.frame_id(), id, "{e}");
                    let msg = e.to_string();
                    assert!(
                        ["tau_c[", "current[", "feedback", "joints"]
                            .iter()
                            .any(|k| msg.contains(k)),
                        "{msg}"
                    );
                    count(&tally, "refused");
                }
            }
            Ok(())
        })
        .unwrap();
    let t = tally.into_inner();
    eprintln!("refresh builder: {t:?}");
    assert!(t["built"] > 50 && t["refused"] > 50, "{t:?}");
}

/// Valid frames interleaved with garbage, in random chunks: the framer
/// yields the valid frames before the garbage; an error discards its
/// buffer (as documented: the stream is out of step and is reconnected),
/// after which it yields exactly what a new framer yields.
#[test]
fn tcp_framer_recovers_after_garbage_like_a_new_framer() {
    fn frames(n: usize) -> Vec<u8> {
        let mut s = Vec::new();
        for i in 0..n {
            let info = HeaderInfo::request(rpc::KEEP_ALIVE, 1, i as u16, 0);
            encode_tcp_frame(&info, &Empty {}, &mut s).unwrap();
        }
        s
    }
    fn drain(f: &mut TcpFramer, out: &mut Vec<Vec<u8>>) -> Option<&'static str> {
        loop {
            match f.next_frame() {
                Ok(Some(frame)) => out.push(frame.to_vec()),
                Ok(None) => return None,
                Err(e) => return Some(explain(&e)),
            }
        }
    }
    let tally = Tally::default();
    let good = frames(3);
    let cases = (
        prop::collection::vec(any::<u8>(), 1..40),
        prop::collection::vec(1usize..50, 1..20),
        0usize..3,
    );
    runner(1500, 67)
        .run(&cases, |(garbage, chunks, before)| {
            let mut stream = frames(before);
            stream.extend(&garbage);
            let mut framer = TcpFramer::new(256);
            let mut out = Vec::new();
            let mut error = None;
            let mut at = 0;
            for n in chunks.iter().cycle() {
                if at >= stream.len() || error.is_some() {
                    break;
                }
                let n = (*n).min(stream.len() - at);
                framer.push(&stream[at..at + n]);
                at += n;
                error = drain(&mut framer, &mut out);
            }
            // Everything before the garbage came through, in order.
            assert!(out.len() >= before, "{} of {before} frames", out.len());
            for (i, f) in out.iter().take(before).enumerate() {
                assert_eq!(decode_frame(f).unwrap().0.message_id, i as u16);
            }
            match error {
                Some(what) => {
                    assert_eq!(framer.buffered(), 0, "an error discards the buffer");
                    count(&tally, what);
                }
                None => {
                    // Garbage that looks like the start of a prefix: waits.
                    assert!(framer.buffered() < TCP_PREFIX_LEN + 256);
                    count(&tally, "waiting");
                    framer.reset();
                }
            }
            // After the reconnect the framer is as good as new.
            let mut fresh = TcpFramer::new(256);
            let (mut a, mut b) = (Vec::new(), Vec::new());
            framer.push(&good);
            fresh.push(&good);
            assert_eq!(drain(&mut framer, &mut a), drain(&mut fresh, &mut b));
            assert_eq!(a, b);
            assert_eq!(a.len(), 3);
            Ok(())
        })
        .unwrap();
    let t = tally.into_inner();
    eprintln!("tcp framer: {t:?}");
    assert!(t["bad magic"] > 100, "{t:?}");
}
