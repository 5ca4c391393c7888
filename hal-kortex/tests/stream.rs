//! The TCP framer over split and merged chunks, and a deterministic fuzz of
//! the decoders: random bytes, truncations and bit flips of valid frames
//! give an error or a consistent frame, never a panic.

use hal_kortex::messages::*;
use hal_kortex::{
    DecodeError, FrameType, HeaderInfo, TCP_MAGIC, TcpFramer, decode_frame, decode_payload,
    encode_frame, encode_tcp_frame, parse_tcp_prefix, rpc,
};

/// xorshift64*: a small deterministic generator (no dev-dependency needed).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next() as u8).collect()
    }
}

fn feedback(n: usize, frame_id: u32) -> Feedback {
    Feedback {
        frame_id,
        base: Some(BaseFeedback {
            active_state: ArmState::ServoingLowLevel as i32,
            arm_voltage: 24.0,
            ..Default::default()
        }),
        actuators: (0..n)
            .map(|j| ActuatorFeedback {
                command_id: frame_id,
                position: 10.0 * j as f32 + 0.5,
                velocity: -1.0,
                torque: 0.25 * j as f32,
                current_motor: 0.1,
                voltage: 24.0,
                ..Default::default()
            })
            .collect(),
    }
}

/// Three different frames, each wrapped for TCP, and their bare frames.
fn three_tcp_frames() -> (Vec<u8>, Vec<Vec<u8>>) {
    let mut stream = Vec::new();
    let mut bare = Vec::new();
    let parts: [(HeaderInfo, Vec<u8>); 3] = [
        (HeaderInfo::request(rpc::KEEP_ALIVE, 3, 1, 0), Vec::new()),
        (
            HeaderInfo::request(rpc::SET_CONTROL_MODE, 3, 2, 4),
            vec![0x08, 0x04],
        ),
        (HeaderInfo::request(rpc::REFRESH, 3, 3, 0).response(), {
            use prost::Message;
            feedback(7, 9).encode_to_vec()
        }),
    ];
    for (info, payload) in parts {
        let mut f = Vec::new();
        encode_frame(&info, &RawPayload(payload.clone()), &mut f).unwrap();
        encode_tcp_frame(&info, &RawPayload(payload), &mut stream).unwrap();
        bare.push(f);
    }
    (stream, bare)
}

/// A payload given as already-encoded bytes (a protobuf message whose
/// fields are the bytes themselves).
#[derive(Debug)]
struct RawPayload(Vec<u8>);
impl prost::Message for RawPayload {
    fn encode_raw(&self, buf: &mut impl prost::bytes::BufMut) {
        buf.put_slice(&self.0);
    }
    fn merge_field(
        &mut self,
        _: u32,
        _: prost::encoding::WireType,
        _: &mut impl prost::bytes::Buf,
        _: prost::encoding::DecodeContext,
    ) -> Result<(), prost::DecodeError> {
        unreachable!("only encoded in these tests")
    }
    fn encoded_len(&self) -> usize {
        self.0.len()
    }
    fn clear(&mut self) {
        self.0.clear();
    }
}

fn drain(framer: &mut TcpFramer, out: &mut Vec<Vec<u8>>) {
    while let Some(f) = framer.next_frame().unwrap() {
        out.push(f.to_vec());
    }
}

#[test]
fn framer_yields_frames_from_merged_and_split_chunks() {
    let (stream, bare) = three_tcp_frames();
    // Merged: the whole stream in one read.
    let mut framer = TcpFramer::new(1024);
    framer.push(&stream);
    let mut got = Vec::new();
    drain(&mut framer, &mut got);
    assert_eq!(got, bare);
    assert_eq!(framer.buffered(), 0);

    // Split in two at every byte boundary.
    for cut in 0..=stream.len() {
        let mut framer = TcpFramer::new(1024);
        let mut got = Vec::new();
        framer.push(&stream[..cut]);
        drain(&mut framer, &mut got);
        framer.push(&stream[cut..]);
        drain(&mut framer, &mut got);
        assert_eq!(got, bare, "cut at {cut}");
    }

    // Random chunk sizes, one byte to a frame and a half.
    let mut rng = Rng(0x5EED);
    for _ in 0..200 {
        let mut framer = TcpFramer::new(1024);
        let mut got = Vec::new();
        let mut at = 0;
        while at < stream.len() {
            let n = (1 + rng.below(150)).min(stream.len() - at);
            framer.push(&stream[at..at + n]);
            drain(&mut framer, &mut got);
            at += n;
        }
        assert_eq!(got, bare);
    }
}

#[test]
fn framer_refuses_bad_magic_and_oversized_frames() {
    let mut framer = TcpFramer::new(64);
    // Garbage is reported as soon as its first byte arrives.
    framer.push(&[0x00]);
    assert!(matches!(
        framer.next_frame(),
        Err(DecodeError::BadMagic {
            found: [0, 0, 0, 0, 0, 0, 0, 0]
        })
    ));
    assert_eq!(framer.buffered(), 0);

    let mut big = TCP_MAGIC.to_vec();
    big.extend(65u32.to_be_bytes());
    framer.push(&big);
    assert!(matches!(
        framer.next_frame(),
        Err(DecodeError::FrameTooLarge {
            length: 65,
            max: 64
        })
    ));
    // After the reset, a good frame passes.
    let mut ok = Vec::new();
    encode_tcp_frame(
        &HeaderInfo::request(rpc::KEEP_ALIVE, 1, 1, 0),
        &Empty {},
        &mut ok,
    )
    .unwrap();
    framer.push(&ok);
    assert_eq!(framer.next_frame().unwrap().unwrap(), &ok[12..]);

    assert!(matches!(
        parse_tcp_prefix(&TCP_MAGIC[..3]),
        Err(DecodeError::Truncated {
            needed: 12,
            have: 3,
            ..
        })
    ));
    let mut wrong = ok.clone();
    wrong[3] ^= 0x01;
    assert!(matches!(
        parse_tcp_prefix(&wrong),
        Err(DecodeError::BadMagic { .. })
    ));
}

/// Decodes `bytes` as a frame and, if that succeeds, its payload as every
/// message type the backend reads; checks a decoded frame re-encodes to a
/// frame that decodes to the same header. Returns the frame's outcome.
fn decode_everything(bytes: &[u8], fb: &mut Feedback) -> Result<(), DecodeError> {
    let (info, payload) = decode_frame(bytes)?;
    let _ = decode_payload(payload, "BaseCyclic.Feedback", fb);
    let mut cmd = Command::default();
    let _ = decode_payload(payload, "BaseCyclic.Command", &mut cmd);
    let mut s = CreateSessionInfo::default();
    let _ = decode_payload(payload, "Session.CreateSessionInfo", &mut s);
    let mut e = ApiError::default();
    let _ = decode_payload(payload, "Kinova.Api.Error", &mut e);

    let mut again = Vec::new();
    encode_frame(&info, &RawPayload(payload.to_vec()), &mut again).unwrap();
    assert_eq!(decode_frame(&again).unwrap(), (info, payload));
    Ok(())
}

#[derive(Default, Debug)]
struct Outcomes {
    ok: usize,
    protobuf: usize,
    length: usize,
    frame_type: usize,
    version: usize,
    missing: usize,
    truncated: usize,
    wire_type: usize,
}

impl Outcomes {
    fn count(&mut self, r: Result<(), DecodeError>) {
        match r {
            Ok(()) => self.ok += 1,
            Err(DecodeError::Protobuf { .. }) => self.protobuf += 1,
            Err(DecodeError::LengthMismatch { .. }) => self.length += 1,
            Err(DecodeError::UnknownFrameType { .. }) => self.frame_type += 1,
            Err(DecodeError::UnsupportedHeaderVersion { .. }) => self.version += 1,
            Err(DecodeError::MissingHeader) => self.missing += 1,
            Err(DecodeError::Truncated { .. }) => self.truncated += 1,
            Err(DecodeError::UnexpectedWireType { .. }) => self.wire_type += 1,
            Err(e) => panic!("decode_frame cannot give {e}"),
        }
    }
}

#[test]
fn fuzz_random_bytes_never_panic() {
    let mut rng = Rng(0xDEC0DE);
    let mut fb = Feedback::default();
    let mut seen = Outcomes::default();
    for _ in 0..3000 {
        let n = rng.below(160);
        let mut bytes = rng.bytes(n);
        // Half the time, a well-formed frame around random words, so the
        // fuzz reaches the header checks, not only the protobuf parser.
        if rng.below(2) == 0 {
            let m = rng.below(100);
            let mut frame_info = rng.next() as u32;
            if rng.below(2) == 0 {
                frame_info = (frame_info & 0x0FFF_FFFF) | 0x1000_0000; // version 1
            }
            let payload_info = if rng.below(2) == 0 {
                m as u32
            } else {
                rng.next() as u32
            };
            bytes = vec![0x0A, 0x0A, 0x0D];
            bytes.extend(frame_info.to_le_bytes());
            bytes.push(0x25);
            bytes.extend(payload_info.to_le_bytes());
            bytes.extend([0x12, m as u8]);
            bytes.extend(rng.bytes(m));
        }
        seen.count(decode_everything(&bytes, &mut fb));
    }
    assert!(
        seen.ok > 50
            && seen.protobuf > 100
            && seen.length > 50
            && seen.frame_type + seen.version > 50,
        "{seen:?}"
    );
}

#[test]
fn fuzz_truncations_and_bit_flips_of_valid_frames() {
    let mut rng = Rng(0xF1A5);
    let mut fb = Feedback::default();
    let mut valid = Vec::new();
    let info = HeaderInfo::request(rpc::REFRESH, 0x1234, 7, 0).response();
    assert_eq!(info.frame_type, FrameType::Response);
    encode_frame(&info, &feedback(7, 77), &mut valid).unwrap();

    // Every strict prefix is an error: the header's length runs out, or
    // the payload is shorter than payload_info says.
    for cut in 0..valid.len() {
        assert!(
            decode_frame(&valid[..cut]).is_err(),
            "prefix {cut} accepted"
        );
    }
    assert_eq!(decode_frame(&valid).unwrap().0, info);

    let mut seen = Outcomes::default();
    for _ in 0..4000 {
        let mut bytes = valid.clone();
        for _ in 0..1 + rng.below(3) {
            let bit = rng.below(bytes.len() * 8);
            bytes[bit / 8] ^= 1 << (bit % 8);
        }
        if rng.below(4) == 0 {
            bytes.truncate(rng.below(bytes.len()));
        }
        seen.count(decode_everything(&bytes, &mut fb));
    }
    // Flips land in floats (still valid), ids, lengths and keys.
    assert!(seen.ok > 100, "{seen:?}");
    assert!(seen.protobuf > 100, "{seen:?}");
    assert!(
        seen.length > 10 && seen.frame_type + seen.version > 10,
        "{seen:?}"
    );
}

#[test]
fn fuzz_framer_with_garbage_never_panics() {
    let mut rng = Rng(0xBAD);
    let (stream, bare) = three_tcp_frames();
    let mut errors = 0;
    for _ in 0..1000 {
        let mut framer = TcpFramer::new(512);
        let mut bytes = stream.clone();
        let bit = rng.below(bytes.len() * 8);
        bytes[bit / 8] ^= 1 << (bit % 8);
        let mut at = 0;
        let mut frames = 0;
        while at < bytes.len() {
            let n = (1 + rng.below(64)).min(bytes.len() - at);
            framer.push(&bytes[at..at + n]);
            at += n;
            loop {
                match framer.next_frame() {
                    Ok(Some(f)) => {
                        frames += 1;
                        assert!(f.len() <= 512);
                    }
                    Ok(None) => break,
                    Err(_) => {
                        errors += 1;
                        break;
                    }
                }
            }
        }
        assert!(frames <= bare.len() + 1);
    }
    // A flip in a magic or a length byte desynchronises the stream.
    assert!(errors > 10, "{errors}");
}
