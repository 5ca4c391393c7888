//! Bad-input campaign, Kortex frames (issue 12, deliverable 5): random
//! bytes, random header words and field values, oversized and lying
//! lengths, random protobuf payloads, and garbage in the TCP stream. Zero
//! panics; each refusal names what is wrong; the TCP framer recovers as it
//! documents (an error discards its buffer, after which it behaves as a new
//! framer) and a refused refresh command leaves the builder unchanged.
//!
//! Property-based (proptest), seeded and bounded; the hand-rolled fuzz in
//! `kortex_stream.rs` covers bit flips of golden frames.

mod payloads;

use std::cell::RefCell;
use std::collections::BTreeMap;

use hal::Actuators;
use hal_kortex::messages::*;
use hal_kortex::prost::Message;
use hal_kortex::{
    DecodeError, EncodeError, FRAME_ID_MAX, FrameType, HEADER_VERSION, HeaderInfo, RefreshBuilder,
    Rpc, TCP_MAGIC, TCP_PREFIX_LEN, TcpFramer, decode_frame, decode_payload, encode_frame,
    encode_tcp_frame, parse_tcp_prefix, rpc,
};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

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

type Tally = RefCell<BTreeMap<&'static str, u32>>;

fn count(t: &Tally, what: &'static str) {
    *t.borrow_mut().entry(what).or_default() += 1;
}

/// A decode error is one line naming the structure or field, and says what
/// was expected where there is an expectation.
fn explain(e: &DecodeError) -> &'static str {
    let msg = e.to_string();
    assert!(!msg.is_empty() && !msg.contains('\n'), "{msg}");
    match e {
        DecodeError::Truncated { what, needed, have } => {
            assert!(needed > have && msg.contains(what), "{msg}");
            "truncated"
        }
        DecodeError::BadMagic { .. } => {
            assert!(msg.contains("magic"), "{msg}");
            "bad magic"
        }
        DecodeError::LengthMismatch {
            field,
            declared,
            actual,
        } => {
            assert!(
                *declared as usize != *actual && msg.contains(field),
                "{msg}"
            );
            "length mismatch"
        }
        DecodeError::FrameTooLarge { length, max } => {
            assert!(*length as usize > *max, "{msg}");
            "frame too large"
        }
        DecodeError::UnknownFrameType { value } => {
            assert!(
                FrameType::from_bits(*value).is_none() && msg.contains("accepted"),
                "{msg}"
            );
            "frame type"
        }
        DecodeError::UnsupportedHeaderVersion { value, expected } => {
            assert!(value != expected && msg.contains("expected"), "{msg}");
            "header version"
        }
        DecodeError::UnexpectedWireType { field, .. } => {
            assert!(msg.contains(field) && msg.contains("expected"), "{msg}");
            "wire type"
        }
        DecodeError::MissingHeader => "missing header",
        DecodeError::Protobuf { message, .. } => {
            assert!(msg.contains(message), "{msg}");
            "protobuf"
        }
    }
}

/// Decodes a payload as every message the backend reads or the emulator
/// answers; each either decodes or names its type.
fn decode_all(payload: &[u8]) {
    fn one<M: Message + Default>(payload: &[u8], name: &'static str) {
        let mut m = M::default();
        if let Err(e) = decode_payload(payload, name, &mut m) {
            assert!(e.to_string().contains(name), "{e}");
        }
    }
    one::<Feedback>(payload, "BaseCyclic.Feedback");
    one::<Command>(payload, "BaseCyclic.Command");
    one::<CreateSessionInfo>(payload, "Session.CreateSessionInfo");
    one::<ServoingModeInformation>(payload, "Base.ServoingModeInformation");
    one::<ActuatorInformation>(payload, "Base.ActuatorInformation");
    one::<ControlModeInformation>(payload, "ActuatorConfig.ControlModeInformation");
    one::<ApiError>(payload, "Kinova.Api.Error");
    one::<Header>(payload, "Kinova.Api.Header");
}

#[test]
fn random_bytes_decode_or_are_refused_by_name() {
    let tally = Tally::default();
    let bytes = prop_oneof![
        prop::collection::vec(any::<u8>(), 0..300),
        // Starting like a frame, so the fuzz gets past the first key.
        prop::collection::vec(any::<u8>(), 0..300).prop_map(|mut b| {
            b.splice(0..0, [0x0A, 0x14]);
            b
        }),
    ];
    runner(4000, 61)
        .run(&bytes, |b| {
            match decode_frame(&b) {
                Ok((_, payload)) => {
                    decode_all(payload);
                    count(&tally, "ok");
                }
                Err(e) => count(&tally, explain(&e)),
            }
            decode_all(&b);
            let _ = parse_tcp_prefix(&b).map_err(|e| explain(&e));
            Ok(())
        })
        .unwrap();
    let t = tally.into_inner();
    eprintln!("random bytes: {t:?}");
    assert!(t["protobuf"] > 100 && t["truncated"] > 10, "{t:?}");
}

/// A frame with random header words and a random payload decodes exactly
/// when the version, the frame type and the declared length are right,
/// and then gives back the header's fields and the payload.
#[test]
fn random_header_words_are_checked_field_by_field() {
    let tally = Tally::default();
    // Mostly the right version and a known type, so that every check is
    // reached; the other words at random.
    let version = prop_oneof![3 => Just(u32::from(HEADER_VERSION)), 1 => 0u32..16];
    let kind = prop_oneof![3 => prop::sample::select(vec![1u32, 2, 3, 5, 7, 8]), 1 => 0u32..16];
    let frames = (
        prop_oneof![
            1 => any::<u32>(),
            3 => (version, kind, any::<u32>())
                .prop_map(|(v, t, rest)| v << 28 | t << 24 | (rest & 0x00FF_FFFF)),
        ],
        any::<u32>(),
        any::<u32>(),
        (any::<u32>(), any::<bool>()),
        prop::collection::vec(any::<u8>(), 0..64),
    );
    runner(4000, 62)
        .run(
            &frames,
            |(frame_info, message_info, service_info, (payload_info, right), payload)| {
                let mut payload_info = payload_info;
                if right {
                    // Declare the right length, random reserved bits kept.
                    payload_info = (payload_info & 0xFF00_0000) | payload.len() as u32;
                }
                let header = Header {
                    frame_info,
                    message_info,
                    service_info,
                    payload_info,
                };
                let bytes = Frame {
                    header: Some(header),
                    payload: payload.clone(),
                }
                .encode_to_vec();
                let version = (frame_info >> 28) as u8;
                let kind = FrameType::from_bits(((frame_info >> 24) & 0xF) as u8);
                let declared = (payload_info & 0x00FF_FFFF) as usize;
                match decode_frame(&bytes) {
                    Ok((info, p)) => {
                        assert!(
                            version == HEADER_VERSION
                                && kind.is_some()
                                && declared == payload.len()
                        );
                        assert_eq!(p, &payload[..]);
                        // Re-packing gives the same words (reserved bits aside).
                        let again = info.pack(p.len()).unwrap();
                        assert_eq!(
                            again,
                            Header {
                                payload_info: payload_info & 0x00FF_FFFF,
                                ..header
                            }
                        );
                        count(&tally, "ok");
                    }
                    Err(e) => {
                        let what = explain(&e);
                        match what {
                            "header version" => assert_ne!(version, HEADER_VERSION),
                            "frame type" => assert!(version == HEADER_VERSION && kind.is_none()),
                            "length mismatch" => assert_ne!(declared, payload.len()),
                            _ => panic!("{e}"),
                        }
                        count(&tally, what);
                    }
                }
                Ok(())
            },
        )
        .unwrap();
    let t = tally.into_inner();
    eprintln!("random header words: {t:?}");
    for k in ["ok", "header version", "frame type", "length mismatch"] {
        assert!(t.get(k).is_some_and(|&n| n > 5), "{k}: {t:?}");
    }
}

/// Header fields out of their bit widths are refused by name on encode,
/// nothing truncated; fields in range survive a round trip.
#[test]
fn random_header_fields_pack_or_are_refused_by_name() {
    let tally = Tally::default();
    let fields = (
        0u8..32,
        0u8..16,
        any::<u8>(),
        0u8..32,
        0u16..8192,
        any::<u16>(),
        any::<u16>(),
        (0u16..8192, any::<u16>(), 0u8..32),
        0usize..(1 << 25),
    );
    runner(3000, 63)
        .run(
            &fields,
            |(hv, ft, dev, ec, esc, sid, mid, (svc, fun, sv), len)| {
                let Some(frame_type) = FrameType::from_bits(ft) else {
                    return Ok(());
                };
                let info = HeaderInfo {
                    header_version: hv,
                    frame_type,
                    device_id: dev,
                    error_code: ec,
                    error_sub_code: esc,
                    session_id: sid,
                    message_id: mid,
                    rpc: Rpc {
                        service_id: svc,
                        function_id: fun,
                        service_version: sv,
                    },
                };
                let widths = [
                    ("errorSubCode", u32::from(esc), 12),
                    ("errorCode", u32::from(ec), 4),
                    ("headerVersion", u32::from(hv), 4),
                    ("serviceId", u32::from(svc), 12),
                    ("serviceVersion", u32::from(sv), 4),
                    ("payloadLength", len as u32, 24),
                ];
                let first_bad = widths.iter().find(|(_, v, bits)| *v >= 1 << bits);
                match (info.pack(len), first_bad) {
                    (Ok(h), None) => {
                        if hv == HEADER_VERSION {
                            assert_eq!(HeaderInfo::unpack(&h).unwrap(), (info, len as u32));
                        }
                        count(&tally, "packed");
                    }
                    (
                        Err(e @ EncodeError::FieldOutOfRange { field, value, max }),
                        Some((f, v, bits)),
                    ) => {
                        assert_eq!((field, value, max), (*f, *v, (1 << bits) - 1));
                        let msg = e.to_string();
                        assert!(msg.contains(f) && msg.contains(&v.to_string()), "{msg}");
                        count(&tally, "refused");
                    }
                    (r, bad) => panic!("{info:?} len {len}: {r:?}, expected {bad:?}"),
                }
                Ok(())
            },
        )
        .unwrap();
    let t = tally.into_inner();
    assert!(t["packed"] > 20 && t["refused"] > 100, "{t:?}");
}

/// Lengths that lie: a `Frame` field declaring up to 2^64 - 1 bytes, a
/// `payloadLength` other than the payload's, a TCP prefix declaring more
/// than the framer accepts. Each is refused without reading past the
/// buffer or reserving the declared size.
#[test]
fn oversized_and_lying_lengths_are_refused() {
    let tally = Tally::default();
    let mut valid = Vec::new();
    let info = HeaderInfo::request(rpc::REFRESH, 3, 4, 0);
    encode_frame(
        &info,
        &Command {
            frame_id: 9,
            actuators: vec![ActuatorCommand::default(); 7],
        },
        &mut valid,
    )
    .unwrap();
    let lengths = (
        prop_oneof![
            Just(u64::MAX),
            Just(u64::from(u32::MAX)),
            Just(1u64 << 24),
            any::<u64>(),
            0u64..400
        ],
        any::<bool>(),
        prop_oneof![any::<u32>(), 0u32..600],
    );
    runner(2000, 64)
        .run(&lengths, |(len, header_field, prefix_len)| {
            // Frame field 1 or 2 with a varint length `len` and 32 bytes.
            let mut b = vec![if header_field { 0x0A } else { 0x12 }];
            let mut v = len;
            loop {
                let byte = (v & 0x7F) as u8;
                v >>= 7;
                if v == 0 {
                    b.push(byte);
                    break;
                }
                b.push(byte | 0x80);
            }
            b.extend([0u8; 32]);
            match decode_frame(&b) {
                Ok(_) => panic!("a frame without a valid header decoded"),
                Err(e) => {
                    let what = explain(&e);
                    if len > 32 {
                        assert_eq!(what, "truncated", "{e}");
                        let DecodeError::Truncated { needed, have, .. } = e else {
                            unreachable!()
                        };
                        assert_eq!((needed as u64, have), (len, 32));
                    }
                    count(&tally, what);
                }
            }
            // The same lie in the TCP prefix: refused before any payload.
            let mut framer = TcpFramer::new(512);
            let mut stream = TCP_MAGIC.to_vec();
            stream.extend(prefix_len.to_be_bytes());
            stream.extend(&valid);
            framer.push(&stream);
            match framer.next_frame() {
                Ok(Some(f)) => {
                    assert_eq!(f.len(), prefix_len as usize);
                    assert!(f.len() <= valid.len());
                    count(&tally, "tcp frame");
                }
                Ok(None) => {
                    assert!(prefix_len as usize > valid.len() && prefix_len <= 512);
                    count(&tally, "tcp waiting");
                }
                Err(e) => {
                    assert_eq!(explain(&e), "frame too large");
                    assert!(prefix_len > 512);
                    assert_eq!(framer.buffered(), 0, "the buffer is discarded");
                    count(&tally, "tcp too large");
                }
            }
            Ok(())
        })
        .unwrap();
    let t = tally.into_inner();
    eprintln!("lying lengths: {t:?}");
    assert!(t["truncated"] > 100 && t["tcp too large"] > 100, "{t:?}");
    assert!(t["tcp frame"] > 10 && t["tcp waiting"] > 10, "{t:?}");
}
