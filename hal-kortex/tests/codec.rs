//! Kortex messages, header and frames against golden bytes written by hand
//! from the documented field numbers and wire types.
//!
//! Protobuf keys are `(field << 3) | wire_type`, wire types 0 (varint),
//! 2 (length-delimited) and 5 (fixed32, little-endian); proto3 omits fields
//! holding their default (0, 0.0, "", empty). Floats are IEEE-754 binary32,
//! little-endian. Every golden below is spelled out byte by byte.

use hal_kortex::messages::*;
use hal_kortex::prost::Message;
use hal_kortex::{
    DecodeError, EncodeError, FrameType, HeaderInfo, Rpc, decode_frame, decode_payload,
    encode_frame, encode_tcp_frame, rpc,
};

fn enc<M: Message>(m: &M) -> Vec<u8> {
    m.encode_to_vec()
}

// ---------------------------------------------------------------- header

#[test]
fn header_packing_matches_the_bit_field_layout() {
    // Refresh request, session 0x0102, message 0x0304, base (device 0).
    let h = HeaderInfo::request(rpc::REFRESH, 0x0102, 0x0304, 0)
        .pack(0x31)
        .unwrap();
    // headerVersion 1 at bit 28, frameType 1 at bit 24.
    assert_eq!(h.frame_info, 0x1100_0000);
    // sessionId in the high half, messageId in the low half.
    assert_eq!(h.message_info, 0x0102_0304);
    // serviceVersion 1 at bit 28, serviceId 3 at bit 16, functionId 1.
    assert_eq!(h.service_info, 0x1003_0001);
    assert_eq!(h.payload_info, 0x0000_0031);

    // SetControlMode routed to actuator 5.
    let h = HeaderInfo::request(rpc::SET_CONTROL_MODE, 7, 9, 5)
        .pack(2)
        .unwrap();
    assert_eq!(h.frame_info, 0x1105_0000);
    assert_eq!(h.service_info, 0x100A_0007);
    assert_eq!(rpc::SET_CONTROL_MODE.uid(), 0xA_0007);
    assert_eq!(rpc::SET_SERVOING_MODE.uid(), 0x2_0098);
    assert_eq!(rpc::REFRESH.uid(), 0x3_0001);
    assert_eq!(rpc::CREATE_SESSION.uid(), 0x1_0001);

    // An error response: errorCode 2 (protocol client) at bit 12,
    // errorSubCode 12 (INVALID_SESSION) in the low 12 bits.
    let mut r = HeaderInfo::request(rpc::REFRESH, 1, 1, 0).response();
    r.error_code = 2;
    r.error_sub_code = 12;
    assert_eq!(r.pack(0).unwrap().frame_info, 0x1300_200C);
    assert_eq!(r.error(), Some((2, 12)));

    // Every field at its maximum.
    let max = HeaderInfo {
        header_version: 1,
        frame_type: FrameType::Pong,
        device_id: 255,
        error_code: 15,
        error_sub_code: 4095,
        session_id: 0xFFFF,
        message_id: 0xFFFF,
        rpc: Rpc {
            service_id: 4095,
            function_id: 0xFFFF,
            service_version: 15,
        },
    };
    let h = max.pack((1 << 24) - 1).unwrap();
    assert_eq!(h.frame_info, 0x18FF_FFFF);
    assert_eq!(h.message_info, 0xFFFF_FFFF);
    assert_eq!(h.service_info, 0xFFFF_FFFF);
    assert_eq!(h.payload_info, 0x00FF_FFFF);
    assert_eq!(HeaderInfo::unpack(&h).unwrap(), (max, 0x00FF_FFFF));
}

#[test]
fn header_fields_out_of_range_are_refused_by_name() {
    let base = HeaderInfo::request(rpc::REFRESH, 0, 0, 0);
    let cases: [(HeaderInfo, &str, u32, u32); 5] = [
        (
            HeaderInfo {
                error_sub_code: 4096,
                ..base
            },
            "errorSubCode",
            4096,
            4095,
        ),
        (
            HeaderInfo {
                error_code: 16,
                ..base
            },
            "errorCode",
            16,
            15,
        ),
        (
            HeaderInfo {
                header_version: 16,
                ..base
            },
            "headerVersion",
            16,
            15,
        ),
        (
            HeaderInfo {
                rpc: Rpc {
                    service_id: 4096,
                    ..base.rpc
                },
                ..base
            },
            "serviceId",
            4096,
            4095,
        ),
        (
            HeaderInfo {
                rpc: Rpc {
                    service_version: 16,
                    ..base.rpc
                },
                ..base
            },
            "serviceVersion",
            16,
            15,
        ),
    ];
    for (h, field, value, max) in cases {
        assert_eq!(
            h.pack(0),
            Err(EncodeError::FieldOutOfRange { field, value, max })
        );
    }
    assert_eq!(
        base.pack(1 << 24),
        Err(EncodeError::FieldOutOfRange {
            field: "payloadLength",
            value: 1 << 24,
            max: (1 << 24) - 1
        })
    );
}

#[test]
fn header_unpack_refuses_unknown_types_and_versions() {
    for bad in [0u32, 4, 6, 9, 15] {
        let h = Header {
            frame_info: 0x1000_0000 | bad << 24,
            ..Default::default()
        };
        assert!(matches!(
            HeaderInfo::unpack(&h),
            Err(DecodeError::UnknownFrameType { value }) if u32::from(value) == bad
        ));
    }
    let h = Header {
        frame_info: 0x2100_0000,
        ..Default::default()
    };
    assert!(matches!(
        HeaderInfo::unpack(&h),
        Err(DecodeError::UnsupportedHeaderVersion {
            value: 2,
            expected: 1
        })
    ));
    // The reserved top byte of payload_info is ignored.
    let h = Header {
        frame_info: 0x1100_0000,
        payload_info: 0xAB00_0010,
        ..Default::default()
    };
    assert_eq!(HeaderInfo::unpack(&h).unwrap().1, 0x10);
}

// -------------------------------------------------------------- messages

#[test]
fn session_messages_match_golden_bytes() {
    let info = CreateSessionInfo {
        username: "admin".into(),
        session_inactivity_timeout: 60_000,
        password: "admin".into(),
        connection_inactivity_timeout: 2_000,
    };
    #[rustfmt::skip]
    let golden = [
        0x0A, 0x05, b'a', b'd', b'm', b'i', b'n', // 1: string, len 5
        0x10, 0xE0, 0xD4, 0x03,                   // 2: varint 60000
        0x1A, 0x05, b'a', b'd', b'm', b'i', b'n', // 3: string, len 5
        0x20, 0xD0, 0x0F,                         // 4: varint 2000
    ];
    assert_eq!(enc(&info), golden);
    assert_eq!(CreateSessionInfo::decode(&golden[..]).unwrap(), info);
    assert!(enc(&Empty {}).is_empty());
}

#[test]
fn mode_messages_match_golden_bytes() {
    let low = ServoingModeInformation {
        servoing_mode: ServoingMode::LowLevel as i32,
    };
    assert_eq!(enc(&low), [0x08, 0x03]); // 1: varint 3
    let single = ServoingModeInformation {
        servoing_mode: ServoingMode::SingleLevel as i32,
    };
    assert_eq!(enc(&single), [0x08, 0x02]);
    let current = ControlModeInformation {
        control_mode: ControlMode::Current as i32,
    };
    assert_eq!(enc(&current), [0x08, 0x04]);
    let torque = ControlModeInformation {
        control_mode: ControlMode::Torque as i32,
    };
    assert_eq!(enc(&torque), [0x08, 0x03]);
    let position = ControlModeInformation {
        control_mode: ControlMode::Position as i32,
    };
    assert_eq!(enc(&position), [0x08, 0x01]);
    assert_eq!(enc(&ActuatorInformation { count: 7 }), [0x08, 0x07]);
    let err = ApiError {
        error_code: 3,
        error_sub_code: 22,
        error_sub_string: "x".into(),
    };
    assert_eq!(enc(&err), [0x08, 0x03, 0x10, 0x16, 0x1A, 0x01, b'x']);
}

/// A 2-actuator refresh command, as [`golden_command`] spells it out.
pub fn command_value() -> Command {
    Command {
        frame_id: 1,
        actuators: vec![
            ActuatorCommand {
                command_id: 1,
                flags: 0,
                position: 350.0,
                velocity: 0.0,
                torque_joint: 11.0,
                current_motor: 1.0,
            },
            ActuatorCommand {
                command_id: 1,
                flags: 0,
                position: 90.0,
                velocity: 0.0,
                torque_joint: -7.6,
                current_motor: -1.0,
            },
        ],
    }
}

#[rustfmt::skip]
fn golden_command() -> Vec<u8> {
    vec![
        0x0D, 0x01, 0x00, 0x00, 0x00,       // 1 frame_id: fixed32 1
        0x12, 0x14,                         // 2 actuators: len 20
          0x0D, 0x01, 0x00, 0x00, 0x00,     //   1 command_id: fixed32 1
                                            //   2 flags = 0: omitted
          0x1D, 0x00, 0x00, 0xAF, 0x43,     //   3 position: 350.0 (0x43AF0000)
                                            //   4 velocity = 0: omitted
          0x2D, 0x00, 0x00, 0x30, 0x41,     //   5 torque_joint: 11.0 (0x41300000)
          0x35, 0x00, 0x00, 0x80, 0x3F,     //   6 current_motor: 1.0 (0x3F800000)
        0x12, 0x14,                         // 2 actuators: len 20
          0x0D, 0x01, 0x00, 0x00, 0x00,
          0x1D, 0x00, 0x00, 0xB4, 0x42,     //   position: 90.0 (0x42B40000)
          0x2D, 0x33, 0x33, 0xF3, 0xC0,     //   torque_joint: -7.6 (0xC0F33333)
          0x35, 0x00, 0x00, 0x80, 0xBF,     //   current_motor: -1.0 (0xBF800000)
    ]
}

#[test]
fn refresh_command_matches_golden_bytes() {
    let golden = golden_command();
    assert_eq!(golden.len(), 49);
    assert_eq!(enc(&command_value()), golden);
    assert_eq!(Command::decode(&golden[..]).unwrap(), command_value());
}

#[test]
fn feedback_decodes_from_golden_bytes_skipping_unused_fields() {
    #[rustfmt::skip]
    let golden = [
        0x0D, 0x2A, 0x00, 0x00, 0x00,       // 1 frame_id: 42
        0x12, 0x12,                         // 2 base: len 18
          0x10, 0x06,                       //   2 active_state: SERVOING_LOW_LEVEL
          0x1D, 0x00, 0x00, 0xC0, 0x41,     //   3 arm_voltage: 24.0
          0x3D, 0x00, 0x00, 0x80, 0x3F,     //   7 imu_acceleration_x (skipped)
          0xFD, 0x01, 0x01, 0x00, 0x00, 0x00, // 31 fault_bank_a: 1 (two-byte key 253)
        0x1A, 0x23,                         // 3 actuators: len 35
          0x0D, 0x05, 0x00, 0x00, 0x00,     //   1 command_id: 5
          0x25, 0x00, 0xC0, 0xB3, 0x43,     //   4 position: 359.5 (0x43B3C000)
          0x2D, 0x00, 0x00, 0xC0, 0xBF,     //   5 velocity: -1.5
          0x35, 0x00, 0x00, 0x00, 0x40,     //   6 torque: 2.0
          0x3D, 0x00, 0x00, 0x80, 0x3E,     //   7 current_motor: 0.25
          0x5D, 0x02, 0x00, 0x00, 0x00,     //   11 fault_bank_a: 2
          0x75, 0x04, 0x00, 0x00, 0x00,     //   14 warning_bank_b: 4
        0x22, 0x02, 0x08, 0x01,             // 4 interconnect (skipped)
    ];
    let mut fb = Feedback::default();
    decode_payload(&golden, "BaseCyclic.Feedback", &mut fb).unwrap();
    assert_eq!(fb.frame_id, 42);
    let base = fb.base.unwrap();
    assert_eq!(base.active_state, ArmState::ServoingLowLevel as i32);
    assert_eq!(base.arm_voltage, 24.0);
    assert_eq!(base.fault_bank_a, 1);
    assert_eq!(fb.actuators.len(), 1);
    let a = fb.actuators[0];
    assert_eq!(
        a,
        ActuatorFeedback {
            command_id: 5,
            position: 359.5,
            velocity: -1.5,
            torque: 2.0,
            current_motor: 0.25,
            fault_bank_a: 2,
            warning_bank_b: 4,
            ..Default::default()
        }
    );
}

#[test]
fn feedback_encodes_to_golden_bytes() {
    let fb = Feedback {
        frame_id: 1,
        base: Some(BaseFeedback {
            active_state: ArmState::ServoingLowLevel as i32,
            ..Default::default()
        }),
        actuators: vec![ActuatorFeedback {
            position: 1.0,
            ..Default::default()
        }],
    };
    #[rustfmt::skip]
    let golden = [
        0x0D, 0x01, 0x00, 0x00, 0x00,       // 1 frame_id: 1
        0x12, 0x02, 0x10, 0x06,             // 2 base: active_state 6
        0x1A, 0x05, 0x25, 0x00, 0x00, 0x80, 0x3F, // 3 actuators: position 1.0
    ];
    assert_eq!(enc(&fb), golden);
}

// ---------------------------------------------------------------- frames

#[rustfmt::skip]
fn golden_refresh_frame() -> Vec<u8> {
    let mut f = vec![
        0x0A, 0x14,                         // 1 header: len 20
          0x0D, 0x00, 0x00, 0x00, 0x11,     //   1 frame_info 0x11000000
          0x15, 0x04, 0x03, 0x02, 0x01,     //   2 message_info 0x01020304
          0x1D, 0x01, 0x00, 0x03, 0x10,     //   3 service_info 0x10030001
          0x25, 0x31, 0x00, 0x00, 0x00,     //   4 payload_info 49
        0x12, 0x31,                         // 2 payload: len 49
    ];
    f.extend(golden_command());
    f
}

#[test]
fn refresh_frame_matches_golden_bytes() {
    let info = HeaderInfo::request(rpc::REFRESH, 0x0102, 0x0304, 0);
    let mut out = vec![0xEE]; // encoders append: the sentinel must survive
    let n = encode_frame(&info, &command_value(), &mut out).unwrap();
    assert_eq!(n, 73);
    assert_eq!(out[0], 0xEE);
    assert_eq!(&out[1..], golden_refresh_frame());

    let golden = golden_refresh_frame();
    let (back, payload) = decode_frame(&golden).unwrap();
    assert_eq!(back, info);
    assert_eq!(payload, golden_command());
    let mut cmd = Command::default();
    decode_payload(payload, "BaseCyclic.Command", &mut cmd).unwrap();
    assert_eq!(cmd, command_value());
}

#[test]
fn tcp_frame_is_magic_big_endian_length_then_frame() {
    let info = HeaderInfo::request(rpc::REFRESH, 0x0102, 0x0304, 0);
    let mut out = Vec::new();
    let n = encode_tcp_frame(&info, &command_value(), &mut out).unwrap();
    let mut golden = vec![
        0x07, 0x78, 0x45, 0x74, 0x52, 0x6F, 0x4B, 0x07, 0x00, 0x00, 0x00, 0x49,
    ];
    golden.extend(golden_refresh_frame());
    assert_eq!(n, golden.len());
    assert_eq!(out, golden);
}

#[test]
fn session_and_mode_frames_match_golden_bytes() {
    let info = CreateSessionInfo {
        username: "admin".into(),
        session_inactivity_timeout: 60_000,
        password: "admin".into(),
        connection_inactivity_timeout: 2_000,
    };
    let mut out = Vec::new();
    encode_frame(
        &HeaderInfo::request(rpc::CREATE_SESSION, 0, 1, 0),
        &info,
        &mut out,
    )
    .unwrap();
    #[rustfmt::skip]
    let mut golden = vec![
        0x0A, 0x14,
          0x0D, 0x00, 0x00, 0x00, 0x11,     // request, version 1
          0x15, 0x01, 0x00, 0x00, 0x00,     // message 1, session 0
          0x1D, 0x01, 0x00, 0x01, 0x10,     // Session (1) . CreateSession (1), v1
          0x25, 0x15, 0x00, 0x00, 0x00,     // payload 21 bytes
        0x12, 0x15,
    ];
    golden.extend(enc(&info));
    assert_eq!(out, golden);

    // CloseSession: Empty payload, so payload_info = 0 and the payload
    // field are both omitted.
    out.clear();
    encode_frame(
        &HeaderInfo::request(rpc::CLOSE_SESSION, 0x22, 2, 0),
        &Empty {},
        &mut out,
    )
    .unwrap();
    #[rustfmt::skip]
    let golden = [
        0x0A, 0x0F,
          0x0D, 0x00, 0x00, 0x00, 0x11,
          0x15, 0x02, 0x00, 0x22, 0x00,     // message 2, session 0x22
          0x1D, 0x02, 0x00, 0x01, 0x10,     // Session . CloseSession (2)
    ];
    assert_eq!(out, golden);
    let (back, payload) = decode_frame(&golden).unwrap();
    assert_eq!(back.rpc, rpc::CLOSE_SESSION);
    assert_eq!(back.session_id, 0x22);
    assert!(payload.is_empty());

    // SetControlMode(CURRENT) to actuator 3.
    out.clear();
    let mode = ControlModeInformation {
        control_mode: ControlMode::Current as i32,
    };
    encode_frame(
        &HeaderInfo::request(rpc::SET_CONTROL_MODE, 0x22, 3, 3),
        &mode,
        &mut out,
    )
    .unwrap();
    #[rustfmt::skip]
    let golden = [
        0x0A, 0x14,
          0x0D, 0x00, 0x00, 0x03, 0x11,     // request, device 3
          0x15, 0x03, 0x00, 0x22, 0x00,
          0x1D, 0x07, 0x00, 0x0A, 0x10,     // ActuatorConfig (10) . SetControlMode (7)
          0x25, 0x02, 0x00, 0x00, 0x00,
        0x12, 0x02, 0x08, 0x04,             // control_mode: CURRENT
    ];
    assert_eq!(out, golden);

    // SetServoingMode(LOW_LEVEL_SERVOING).
    out.clear();
    let mode = ServoingModeInformation {
        servoing_mode: ServoingMode::LowLevel as i32,
    };
    encode_frame(
        &HeaderInfo::request(rpc::SET_SERVOING_MODE, 0x22, 4, 0),
        &mode,
        &mut out,
    )
    .unwrap();
    #[rustfmt::skip]
    let golden = [
        0x0A, 0x14,
          0x0D, 0x00, 0x00, 0x00, 0x11,
          0x15, 0x04, 0x00, 0x22, 0x00,
          0x1D, 0x98, 0x00, 0x02, 0x10,     // Base (2) . SetServoingMode (152 = 0x98)
          0x25, 0x02, 0x00, 0x00, 0x00,
        0x12, 0x02, 0x08, 0x03,             // servoing_mode: LOW_LEVEL_SERVOING
    ];
    assert_eq!(out, golden);
}

#[test]
fn malformed_frames_give_named_errors() {
    // No header at all: empty input, or a payload only.
    assert!(matches!(decode_frame(&[]), Err(DecodeError::MissingHeader)));
    assert!(matches!(
        decode_frame(&[0x12, 0x00]),
        Err(DecodeError::MissingHeader)
    ));
    // payload_info says 5, the payload has 2 bytes.
    #[rustfmt::skip]
    let lying = [
        0x0A, 0x0A, 0x0D, 0x00, 0x00, 0x00, 0x13, 0x25, 0x05, 0x00, 0x00, 0x00,
        0x12, 0x02, 0x08, 0x01,
    ];
    assert!(matches!(
        decode_frame(&lying),
        Err(DecodeError::LengthMismatch {
            declared: 5,
            actual: 2,
            ..
        })
    ));
    // Frame type 4 is not defined.
    let bad_type = [0x0A, 0x05, 0x0D, 0x00, 0x00, 0x00, 0x14];
    assert!(matches!(
        decode_frame(&bad_type),
        Err(DecodeError::UnknownFrameType { value: 4 })
    ));
    // The header's length prefix runs past the end.
    let cut = &golden_refresh_frame()[..10];
    let err = decode_frame(cut).unwrap_err();
    assert!(matches!(
        err,
        DecodeError::Truncated {
            what: "Frame.header",
            needed: 20,
            have: 8
        }
    ));
    assert!(err.to_string().contains("Frame.header"));
    // A bad varint key (ten continuation bytes) is a protobuf error.
    assert!(matches!(
        decode_frame(&[0xFF; 11]),
        Err(DecodeError::Protobuf {
            message: "Kinova.Api.Frame",
            ..
        })
    ));
    // The header given as a fixed32 instead of a message.
    assert!(matches!(
        decode_frame(&[0x0D, 0, 0, 0, 0x11]),
        Err(DecodeError::UnexpectedWireType {
            field: "Frame.header",
            wire_type: 5
        })
    ));
    // Unknown fields are skipped, and the last payload wins.
    let mut twice = golden_refresh_frame();
    twice.extend([0x18, 0x07, 0x12, 0x02, 0x08, 0x01]);
    assert!(matches!(
        decode_frame(&twice),
        Err(DecodeError::LengthMismatch {
            declared: 49,
            actual: 2,
            ..
        })
    ));
    // A payload that is not a Feedback (field 3 with wire type 7).
    let mut fb = Feedback::default();
    assert!(matches!(
        decode_payload(&[0x1F, 0x00], "BaseCyclic.Feedback", &mut fb),
        Err(DecodeError::Protobuf {
            message: "BaseCyclic.Feedback",
            ..
        })
    ));
}
