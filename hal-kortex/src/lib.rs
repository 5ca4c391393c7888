//! The Kinova Kortex protocol, written in Rust from public facts: the
//! protobuf messages of the low-level servoing flow, the frame header's bit
//! fields, the frame codec and the TCP stream framing, unit conversions and
//! the `Refresh` command builder; the socket clients ([`client`]) and the
//! `kortex` [`hal::Hal`] backend ([`backend::KortexHal`]) and its
//! registration ([`registry::KortexBackend`]). The production backend links
//! no physics: the emulated Gen3 that serves this protocol without hardware
//! is the `kortex-emulator` crate, which links this one's protocol code.
//!
//! ```
//! use hal::Actuators;
//! use hal_kortex::{RefreshBuilder, HeaderInfo, rpc, encode_frame, decode_frame, decode_payload};
//! use hal_kortex::messages::{ActuatorFeedback, Command, Feedback};
//!
//! // Feedback as the robot reports it: degrees, 0..360.
//! let mut feedback = Feedback { frame_id: 0, base: None,
//!     actuators: vec![ActuatorFeedback { position: 350.0, ..Default::default() }; 7] };
//! let mut builder = RefreshBuilder::new(Actuators::gen3());
//! let cmd = builder.torque(&feedback, &[11.0, 0.0, 0.0, 0.0, 7.6, 0.0, 0.0])?;
//! assert_eq!(cmd.frame_id, 1);
//! assert_eq!(cmd.actuators[0].position, 350.0);      // follows the measurement
//! assert_eq!(cmd.actuators[4].current_motor, 1.0);   // 7.6 Nm / 7.6 Nm/A
//!
//! // One UDP datagram: a Refresh request frame.
//! let mut datagram = Vec::new();
//! encode_frame(&HeaderInfo::request(rpc::REFRESH, 1, 1, 0), cmd, &mut datagram)?;
//! let (info, payload) = decode_frame(&datagram)?;
//! assert_eq!(info.rpc, rpc::REFRESH);
//! let mut back = Command::default();
//! decode_payload(payload, "BaseCyclic.Command", &mut back)?;
//! assert_eq!(&back, builder.command());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # API version followed
//!
//! Messages follow the `.proto` files of **Kortex API 2.6.0** as vendored in
//! Kinovarobotics/ros_kortex (branch noetic-devel, commit `6cd75d4`, 2024-03;
//! protos last changed in `5f66bbd` "update API with KortexAPI2.6.0 for
//! release 2.5.2"; its `conanfile.py` pins `kortex_api_cpp/2.6.0-r.3`).
//! Robot firmware 2.5.x pairs with that API. `Frame.proto` is not among
//! those files; the frame, header and frame types come from the generated
//! `Frame.pb.h` and `HeaderInfo.h` of the C++ API (`KortexApiCpp` 2.3.0) once
//! vendored in Kinovarobotics/ros2_kortex (`kortex_api/include/`, commit
//! `470d825`). Nothing in them changed between the versions as far as the
//! fields used here are concerned, but that is not verified against 2.6.0.
//!
//! # Where each fact comes from
//!
//! - `BaseCyclic` (`@PROXY_ID=3`; `Refresh` 1, `RefreshCommand` 2,
//!   `RefreshFeedback` 3), `Command`, `ActuatorCommand`, `Feedback`,
//!   `ActuatorFeedback`, `BaseFeedback` field numbers and types:
//!   ros_kortex `kortex_driver/protos/BaseCyclic.proto`.
//! - `Session` (`@PROXY_ID=1`; `CreateSession` 1, `CloseSession` 2,
//!   `KeepAlive` 3), `CreateSessionInfo` (username 1, session timeout 2,
//!   password 3, connection timeout 4): `protos/Session.proto`.
//! - `Base` (`@PROXY_ID=2`; `SetServoingMode` 152, `GetServoingMode` 153,
//!   `GetActuatorCount` 171), `ServoingMode` (0, 2, 3, 4),
//!   `ServoingModeInformation`, `ActuatorInformation`: `protos/Base.proto`.
//! - `ActuatorConfig` (`@PROXY_ID=10`; `GetControlMode` 6, `SetControlMode`
//!   7), `ControlMode` (0..6), `ControlModeInformation`:
//!   `protos/ActuatorConfig.proto`.
//! - `Empty`, `ArmState`: `protos/Common.proto`; error codes:
//!   `protos/Errors.proto`.
//! - `Frame` (header 1, payload 2), `Header` (four `fixed32`, 1..4),
//!   `Error` (error_code 1, error_sub_code 2, error_sub_string 3),
//!   `FrameTypes` (1, 2, 3, 5, 7, 8), `HeaderVersion.CURRENT_VERSION = 1`:
//!   ros2_kortex `kortex_api/include/messages/Frame.pb.h`.
//! - Bit-field declarations (`errorSubCode:12, errorCode:4, deviceId:8,
//!   frameType:4, headerVersion:4`; `messageId:16, sessionId:16`;
//!   `functionId:16, serviceId:12, serviceVersion:4`; `payloadLength:24,
//!   reserved:8`): ros2_kortex `kortex_api/include/common/HeaderInfo.h`.
//!   Function UIDs `serviceId << 16 | functionId` (e.g. `eUidRefresh =
//!   0x30001`, `eUidSetServoingMode = 0x20098`, `eUidSetControlMode =
//!   0xa0007`): `include/client_stubs/*ClientRpc.h`; service ids:
//!   `include/common/Frame.h`.
//! - TCP framing: the magic `"\x07xEtRoK\x07"` and a 12-byte prefix
//!   (magic + `sizeof(uint32_t)`): `include/common/KinovaTcpUtilities.h`.
//!   The length's byte order (big-endian) and that it counts the frame
//!   only: Kinova's Python `kortex_api` `TCPTransport.py`
//!   (`KinovaTCPSplitter`: `len(payload).to_bytes(4, byteorder="big")`, the
//!   reader then reads exactly that many bytes after the prefix).
//! - `frame_id` wrap at 65535 and `command_id = frame_id`; positions copied
//!   from the feedback; actuators addressed as devices 1..=n by
//!   `SetControlMode`: Kinova's low-level examples and drivers built on the
//!   C++ API (e.g. the `108-Gen3_torque_control` example).
//!
//! # Assumptions, unverified without hardware
//!
//! - Bit order: C bit fields are allocated from the least significant bit
//!   (GCC on the little-endian x86-64 client and the ARM base). No capture
//!   of the official client has been compared.
//! - `payloadLength` equals the payload's byte length, and the decoder
//!   refuses a frame where it does not.
//! - UDP carries one bare frame per datagram (no TCP prefix).
//! - The session id the robot assigns is carried in the `CreateSession`
//!   response's `sessionId` and must be repeated in later frames.
//! - The measured torque's sign is reversed relative to `torque_joint`
//!   (Kinova issue threads); only the feedback is flipped
//!   ([`units::measured_torque_to_joint`]).
//! - Feedback positions are in [0, 360) degrees and are wrapped to
//!   (-π, π] ([`units::position_deg_to_rad_wrapped`]).
//! - `velocity` is left at 0 in torque/current mode, as the examples do.

pub mod backend;
pub mod client;
pub mod codec;
pub mod command;
pub mod header;
pub mod messages;
pub mod registry;
pub mod units;

/// The protobuf crate the messages derive from, so that users of these
/// messages (the `kortex-emulator` crate, tests) encode with exactly the same
/// version.
pub use prost;

pub use backend::{
    DEFAULT_ADDRESS, DEFAULT_TCP_PORT, DEFAULT_UDP_PORT, EffortMode, KortexConfig, KortexHal,
    KortexStartError, LinkStats,
};
pub use client::{ClientError, SessionSettings, TcpClient, UdpLink};
pub use codec::{
    DEFAULT_MAX_FRAME_LEN, DecodeError, EncodeError, TCP_MAGIC, TCP_PREFIX_LEN, TcpFramer,
    decode_frame, decode_payload, encode_frame, encode_tcp_frame, parse_tcp_prefix,
};
pub use command::{FRAME_ID_MAX, RefreshBuildError, RefreshBuilder};
pub use header::{FrameType, HEADER_VERSION, HeaderInfo, MAX_PAYLOAD_LEN, Rpc, rpc};
pub use registry::{KortexBackend, KortexMode, KortexOptions};
