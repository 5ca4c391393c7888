//! The Kortex frame header: four `fixed32` words whose bits are C bit fields.
//!
//! Layout (from the least significant bit, as GCC allocates the bit fields
//! declared in the API's `HeaderInfo.h` on a little-endian target):
//!
//! | word           | bits 0..           | next              | next            | next              | top              |
//! |----------------|--------------------|-------------------|-----------------|-------------------|------------------|
//! | `frame_info`   | `errorSubCode` :12 | `errorCode` :4    | `deviceId` :8   | `frameType` :4    | `headerVersion` :4 |
//! | `message_info` | `messageId` :16    | `sessionId` :16   |                 |                   |                  |
//! | `service_info` | `functionId` :16   | `serviceId` :12   | `serviceVersion` :4 |               |                  |
//! | `payload_info` | `payloadLength` :24 | `reserved` :8    |                 |                   |                  |
//!
//! The low 28 bits of `service_info` (`serviceId << 16 | functionId`) are the
//! API's "function UID", e.g. `0x30001` for `BaseCyclic.Refresh`.

use super::codec::{DecodeError, EncodeError};
use super::messages::Header;

/// The only header version this module speaks (`Kinova.Api.HeaderVersion.CURRENT_VERSION`).
pub const HEADER_VERSION: u8 = 1;

/// Largest payload the 24-bit `payloadLength` field can describe, bytes.
pub const MAX_PAYLOAD_LEN: usize = (1 << 24) - 1;

/// `Kinova.Api.FrameTypes`: what a frame is. Values 0, 4 and 6 are unused by
/// the API (0 is `RESERVED`) and are refused on decode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum FrameType {
    /// `MSG_FRAME_REQUEST`: an RPC call from the client.
    Request = 1,
    /// `MSG_FRAME_RAW`: raw data, no RPC semantics.
    Raw = 2,
    /// `MSG_FRAME_RESPONSE`: the answer to a request (same message id).
    Response = 3,
    /// `MSG_FRAME_NOTIFICATION`: a published notification.
    Notification = 5,
    /// `MSG_FRAME_PING`: keep-alive probe.
    Ping = 7,
    /// `MSG_FRAME_PONG`: keep-alive answer.
    Pong = 8,
}

impl FrameType {
    /// The frame type for a 4-bit `frameType` value, `None` if it is not one
    /// of the values the API defines.
    pub fn from_bits(bits: u8) -> Option<Self> {
        match bits {
            1 => Some(Self::Request),
            2 => Some(Self::Raw),
            3 => Some(Self::Response),
            5 => Some(Self::Notification),
            7 => Some(Self::Ping),
            8 => Some(Self::Pong),
            _ => None,
        }
    }

    /// The 4-bit `frameType` value.
    pub fn bits(self) -> u8 {
        self as u8
    }
}

/// A service method: service (`@PROXY_ID`) and function (`@RPC_ID`) ids and
/// the service version, as they go into `service_info`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Rpc {
    /// `serviceId` (12 bits): the `@PROXY_ID` of the service.
    pub service_id: u16,
    /// `functionId` (16 bits): the `@RPC_ID` of the method.
    pub function_id: u16,
    /// `serviceVersion` (4 bits): the service's `ServiceVersion.CURRENT_VERSION`.
    pub service_version: u8,
}

impl Rpc {
    const fn v1(service_id: u16, function_id: u16) -> Self {
        Self {
            service_id,
            function_id,
            service_version: 1,
        }
    }

    /// The API's 28-bit function UID, `serviceId << 16 | functionId`.
    pub fn uid(self) -> u32 {
        (u32::from(self.service_id) << 16) | u32::from(self.function_id)
    }
}

/// The service ids (`@PROXY_ID`) and methods (`@RPC_ID`) this backend uses.
/// Every service here declares `ServiceVersion.CURRENT_VERSION = 1`.
pub mod rpc {
    use super::Rpc;

    /// `Session` service id (Session.proto `@PROXY_ID=1`).
    pub const SESSION_SERVICE: u16 = 1;
    /// `Base` service id (Base.proto `@PROXY_ID=2`).
    pub const BASE_SERVICE: u16 = 2;
    /// `BaseCyclic` service id (BaseCyclic.proto `@PROXY_ID=3`).
    pub const BASE_CYCLIC_SERVICE: u16 = 3;
    /// `ActuatorConfig` service id (ActuatorConfig.proto `@PROXY_ID=10`).
    pub const ACTUATOR_CONFIG_SERVICE: u16 = 10;

    /// `Session.CreateSession(CreateSessionInfo) -> Empty`, `@RPC_ID=1`.
    pub const CREATE_SESSION: Rpc = Rpc::v1(SESSION_SERVICE, 1);
    /// `Session.CloseSession(Empty) -> Empty`, `@RPC_ID=2`.
    pub const CLOSE_SESSION: Rpc = Rpc::v1(SESSION_SERVICE, 2);
    /// `Session.KeepAlive(Empty) -> Empty`, `@RPC_ID=3`.
    pub const KEEP_ALIVE: Rpc = Rpc::v1(SESSION_SERVICE, 3);
    /// `Base.SetServoingMode(ServoingModeInformation) -> Empty`, `@RPC_ID=152`.
    pub const SET_SERVOING_MODE: Rpc = Rpc::v1(BASE_SERVICE, 152);
    /// `Base.GetServoingMode(Empty) -> ServoingModeInformation`, `@RPC_ID=153`.
    pub const GET_SERVOING_MODE: Rpc = Rpc::v1(BASE_SERVICE, 153);
    /// `Base.GetActuatorCount(Empty) -> ActuatorInformation`, `@RPC_ID=171`.
    pub const GET_ACTUATOR_COUNT: Rpc = Rpc::v1(BASE_SERVICE, 171);
    /// `BaseCyclic.Refresh(Command) -> Feedback`, `@RPC_ID=1`.
    pub const REFRESH: Rpc = Rpc::v1(BASE_CYCLIC_SERVICE, 1);
    /// `BaseCyclic.RefreshCommand(Command) -> Empty`, `@RPC_ID=2`.
    pub const REFRESH_COMMAND: Rpc = Rpc::v1(BASE_CYCLIC_SERVICE, 2);
    /// `BaseCyclic.RefreshFeedback(Empty) -> Feedback`, `@RPC_ID=3`.
    pub const REFRESH_FEEDBACK: Rpc = Rpc::v1(BASE_CYCLIC_SERVICE, 3);
    /// `ActuatorConfig.GetControlMode(Empty) -> ControlModeInformation`, `@RPC_ID=6`.
    pub const GET_CONTROL_MODE: Rpc = Rpc::v1(ACTUATOR_CONFIG_SERVICE, 6);
    /// `ActuatorConfig.SetControlMode(ControlModeInformation) -> Empty`,
    /// `@RPC_ID=7`; routed to one actuator by the header's `deviceId`.
    pub const SET_CONTROL_MODE: Rpc = Rpc::v1(ACTUATOR_CONFIG_SERVICE, 7);
}

/// The decoded header of one frame (everything but `payloadLength`, which
/// the codec computes on encode and checks against the payload on decode).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HeaderInfo {
    /// `headerVersion` (4 bits); [`HEADER_VERSION`] on every frame we send.
    pub header_version: u8,
    /// `frameType` (4 bits).
    pub frame_type: FrameType,
    /// `deviceId` (8 bits): 0 addresses the base; actuators are 1..=n along
    /// the chain (used to route `ActuatorConfig` calls).
    pub device_id: u8,
    /// `errorCode` (4 bits), `Kinova.Api.ErrorCodes`; 0 = `ERROR_NONE`.
    pub error_code: u8,
    /// `errorSubCode` (12 bits), `Kinova.Api.SubErrorCodes`.
    pub error_sub_code: u16,
    /// `sessionId` (16 bits): assigned by the robot to a session.
    pub session_id: u16,
    /// `messageId` (16 bits): pairs a response with its request.
    pub message_id: u16,
    /// The method addressed (`service_info`).
    pub rpc: Rpc,
}

/// Checks that `value` fits in `bits` bits, naming `field` otherwise.
fn fits(field: &'static str, value: u32, bits: u32) -> Result<u32, EncodeError> {
    let max = (1u32 << bits) - 1;
    if value > max {
        return Err(EncodeError::FieldOutOfRange { field, value, max });
    }
    Ok(value)
}

impl HeaderInfo {
    /// A request header for `rpc`, no error, current header version.
    pub fn request(rpc: Rpc, session_id: u16, message_id: u16, device_id: u8) -> Self {
        Self {
            header_version: HEADER_VERSION,
            frame_type: FrameType::Request,
            device_id,
            error_code: 0,
            error_sub_code: 0,
            session_id,
            message_id,
            rpc,
        }
    }

    /// The successful response header to this request: same ids and method,
    /// frame type `Response`.
    pub fn response(&self) -> Self {
        Self {
            frame_type: FrameType::Response,
            error_code: 0,
            error_sub_code: 0,
            ..*self
        }
    }

    /// `Some((errorCode, errorSubCode))` if the frame reports an error.
    pub fn error(&self) -> Option<(u8, u16)> {
        (self.error_code != 0 || self.error_sub_code != 0)
            .then_some((self.error_code, self.error_sub_code))
    }

    /// Packs the four header words for a payload of `payload_len` bytes.
    /// Every bit field is range-checked; nothing is truncated.
    pub fn pack(&self, payload_len: usize) -> Result<Header, EncodeError> {
        let frame_info = fits("errorSubCode", u32::from(self.error_sub_code), 12)?
            | fits("errorCode", u32::from(self.error_code), 4)? << 12
            | u32::from(self.device_id) << 16
            | u32::from(self.frame_type.bits()) << 24
            | fits("headerVersion", u32::from(self.header_version), 4)? << 28;
        let message_info = u32::from(self.message_id) | u32::from(self.session_id) << 16;
        let service_info = u32::from(self.rpc.function_id)
            | fits("serviceId", u32::from(self.rpc.service_id), 12)? << 16
            | fits("serviceVersion", u32::from(self.rpc.service_version), 4)? << 28;
        let payload_len = u32::try_from(payload_len).unwrap_or(u32::MAX);
        let payload_info = fits("payloadLength", payload_len, 24)?;
        Ok(Header {
            frame_info,
            message_info,
            service_info,
            payload_info,
        })
    }

    /// Unpacks the header words; returns the header and the declared
    /// `payloadLength`. Refuses unknown frame types and header versions.
    pub fn unpack(header: &Header) -> Result<(Self, u32), DecodeError> {
        let fi = header.frame_info;
        let header_version = (fi >> 28) as u8;
        if header_version != HEADER_VERSION {
            return Err(DecodeError::UnsupportedHeaderVersion {
                value: header_version,
                expected: HEADER_VERSION,
            });
        }
        let type_bits = ((fi >> 24) & 0xF) as u8;
        let frame_type = FrameType::from_bits(type_bits)
            .ok_or(DecodeError::UnknownFrameType { value: type_bits })?;
        let si = header.service_info;
        let info = Self {
            header_version,
            frame_type,
            device_id: ((fi >> 16) & 0xFF) as u8,
            error_code: ((fi >> 12) & 0xF) as u8,
            error_sub_code: (fi & 0xFFF) as u16,
            session_id: (header.message_info >> 16) as u16,
            message_id: (header.message_info & 0xFFFF) as u16,
            rpc: Rpc {
                service_id: ((si >> 16) & 0xFFF) as u16,
                function_id: (si & 0xFFFF) as u16,
                service_version: (si >> 28) as u8,
            },
        };
        // The top 8 bits of payload_info are `reserved`: ignored, as a
        // reader should for reserved bits.
        Ok((info, header.payload_info & 0x00FF_FFFF))
    }
}
