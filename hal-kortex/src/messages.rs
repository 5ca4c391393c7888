//! The protobuf messages of the low-level servoing flow, written from the
//! field numbers of the Kortex `.proto` files (proto3; see the module docs
//! of [`super`] for the source of each).
//!
//! Units are the robot's: degrees, degrees per second, Nm, A, V, °C. Convert
//! with [`super::units`] at the boundary; nothing in here is SI.
//!
//! Fields this backend does not need are left out; their field numbers are
//! listed on each struct. Protobuf decoders skip unknown fields, so a
//! message carrying them still decodes; they are simply not re-encoded.

/// `Kinova.Api.Frame` (Frame.proto): every message on either transport.
/// [`super::decode_frame`] walks this message by hand (to borrow the
/// payload instead of copying it); the struct serves tools and tests.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Frame {
    /// `Header header = 1`.
    #[prost(message, optional, tag = "1")]
    pub header: Option<Header>,
    /// `bytes payload = 2`: the encoded request, response or error message.
    #[prost(bytes = "vec", tag = "2")]
    pub payload: Vec<u8>,
}

/// `Kinova.Api.Header` (Frame.proto): four packed bit-field words, see
/// [`super::header::HeaderInfo`].
#[derive(Clone, Copy, PartialEq, Eq, prost::Message)]
pub struct Header {
    /// `fixed32 frame_info = 1`.
    #[prost(fixed32, tag = "1")]
    pub frame_info: u32,
    /// `fixed32 message_info = 2`.
    #[prost(fixed32, tag = "2")]
    pub message_info: u32,
    /// `fixed32 service_info = 3`.
    #[prost(fixed32, tag = "3")]
    pub service_info: u32,
    /// `fixed32 payload_info = 4`.
    #[prost(fixed32, tag = "4")]
    pub payload_info: u32,
}

/// `Kinova.Api.Error` (Frame.proto): the payload of a response whose header
/// carries a non-zero error code.
#[derive(Clone, PartialEq, prost::Message)]
pub struct ApiError {
    /// `ErrorCodes error_code = 1` (Errors.proto: 0 none, 1 protocol server,
    /// 2 protocol client, 3 device, 4 internal).
    #[prost(uint32, tag = "1")]
    pub error_code: u32,
    /// `uint32 error_sub_code = 2` (Errors.proto `SubErrorCodes`).
    #[prost(uint32, tag = "2")]
    pub error_sub_code: u32,
    /// `string error_sub_string = 3`: human-readable detail.
    #[prost(string, tag = "3")]
    pub error_sub_string: String,
}

/// `Kinova.Api.Common.Empty` (Common.proto): no fields.
#[derive(Clone, Copy, PartialEq, Eq, prost::Message)]
pub struct Empty {}

/// `Kinova.Api.Session.CreateSessionInfo` (Session.proto).
#[derive(Clone, PartialEq, prost::Message)]
pub struct CreateSessionInfo {
    /// `string username = 1`.
    #[prost(string, tag = "1")]
    pub username: String,
    /// `uint32 session_inactivity_timeout = 2`, ms: the session closes
    /// after this long without traffic.
    #[prost(uint32, tag = "2")]
    pub session_inactivity_timeout: u32,
    /// `string password = 3`.
    #[prost(string, tag = "3")]
    pub password: String,
    /// `uint32 connection_inactivity_timeout = 4`, ms: the robot-side
    /// watchdog; after it the robot stops motions started by this session.
    #[prost(uint32, tag = "4")]
    pub connection_inactivity_timeout: u32,
}

/// `Kinova.Api.Base.ServoingMode` (Base.proto).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum ServoingMode {
    /// `UNSPECIFIED_SERVOING_MODE = 0`.
    Unspecified = 0,
    /// `SINGLE_LEVEL_SERVOING = 2`: the base's own controllers (high level).
    SingleLevel = 2,
    /// `LOW_LEVEL_SERVOING = 3`: the client drives each actuator at 1 kHz.
    LowLevel = 3,
    /// `BYPASS_SERVOING = 4`.
    Bypass = 4,
}

/// `Kinova.Api.Base.ServoingModeInformation` (Base.proto).
#[derive(Clone, Copy, PartialEq, Eq, prost::Message)]
pub struct ServoingModeInformation {
    /// `ServoingMode servoing_mode = 1`.
    #[prost(enumeration = "ServoingMode", tag = "1")]
    pub servoing_mode: i32,
}

/// `Kinova.Api.Base.ActuatorInformation` (Base.proto), answer of
/// `GetActuatorCount`.
#[derive(Clone, Copy, PartialEq, Eq, prost::Message)]
pub struct ActuatorInformation {
    /// `uint32 count = 1`: number of actuators in the arm.
    #[prost(uint32, tag = "1")]
    pub count: u32,
}

/// `Kinova.Api.ActuatorConfig.ControlMode` (ActuatorConfig.proto).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum ControlMode {
    /// `NONE = 0`.
    None = 0,
    /// `POSITION = 1`.
    Position = 1,
    /// `VELOCITY = 2`.
    Velocity = 2,
    /// `TORQUE = 3`: the actuator closes a joint-torque loop on `torque_joint`.
    Torque = 3,
    /// `CURRENT = 4`: the actuator closes a motor-current loop on `current_motor`.
    Current = 4,
    /// `CUSTOM = 5`.
    Custom = 5,
    /// `TORQUE_HIGH_VELOCITY = 6` (reported unreliable; not used).
    TorqueHighVelocity = 6,
}

/// `Kinova.Api.ActuatorConfig.ControlModeInformation` (ActuatorConfig.proto).
#[derive(Clone, Copy, PartialEq, Eq, prost::Message)]
pub struct ControlModeInformation {
    /// `ControlMode control_mode = 1`.
    #[prost(enumeration = "ControlMode", tag = "1")]
    pub control_mode: i32,
}

/// `Kinova.Api.Common.ArmState` (Common.proto), as reported in
/// [`BaseFeedback::active_state`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, prost::Enumeration)]
#[repr(i32)]
pub enum ArmState {
    /// `ARMSTATE_UNSPECIFIED = 0`.
    Unspecified = 0,
    /// `ARMSTATE_BASE_INITIALIZATION = 1`.
    BaseInitialization = 1,
    /// `ARMSTATE_IDLE = 2`.
    Idle = 2,
    /// `ARMSTATE_INITIALIZATION = 3`.
    Initialization = 3,
    /// `ARMSTATE_IN_FAULT = 4`.
    InFault = 4,
    /// `ARMSTATE_MAINTENANCE = 5`.
    Maintenance = 5,
    /// `ARMSTATE_SERVOING_LOW_LEVEL = 6`.
    ServoingLowLevel = 6,
    /// `ARMSTATE_SERVOING_READY = 7`.
    ServoingReady = 7,
    /// `ARMSTATE_SERVOING_PLAYING_SEQUENCE = 8`.
    ServoingPlayingSequence = 8,
    /// `ARMSTATE_SERVOING_MANUALLY_CONTROLLED = 9`.
    ServoingManuallyControlled = 9,
    /// `ARMSTATE_BRAKE_RELEASING = 10`.
    BrakeReleasing = 10,
    /// `ARMSTATE_RESERVED = 255`.
    Reserved = 255,
}

/// `Kinova.Api.BaseCyclic.ActuatorCommand` (BaseCyclic.proto): one
/// actuator's part of a refresh. All fields kept.
#[derive(Clone, Copy, PartialEq, prost::Message)]
pub struct ActuatorCommand {
    /// `fixed32 command_id = 1`: sequence number the actuator uses to drop
    /// out-of-time commands.
    #[prost(fixed32, tag = "1")]
    pub command_id: u32,
    /// `fixed32 flags = 2`.
    #[prost(fixed32, tag = "2")]
    pub flags: u32,
    /// `float position = 3`, degrees: in torque or current mode, the
    /// measured position (following-error safety, and the hold on loss).
    #[prost(float, tag = "3")]
    pub position: f32,
    /// `float velocity = 4`, degrees per second.
    #[prost(float, tag = "4")]
    pub velocity: f32,
    /// `float torque_joint = 5`, Nm, joint side.
    #[prost(float, tag = "5")]
    pub torque_joint: f32,
    /// `float current_motor = 6`, A.
    #[prost(float, tag = "6")]
    pub current_motor: f32,
}

/// `Kinova.Api.BaseCyclic.Command` (BaseCyclic.proto), the `Refresh`
/// request. Skipped: `InterconnectCyclic.Command interconnect = 3` (tool
/// interface; not commanded by this backend).
#[derive(Clone, PartialEq, prost::Message)]
pub struct Command {
    /// `fixed32 frame_id = 1`.
    #[prost(fixed32, tag = "1")]
    pub frame_id: u32,
    /// `repeated ActuatorCommand actuators = 2`, base to tip.
    #[prost(message, repeated, tag = "2")]
    pub actuators: Vec<ActuatorCommand>,
}

/// `Kinova.Api.BaseCyclic.ActuatorFeedback` (BaseCyclic.proto): one
/// actuator's measurement. All fields kept.
#[derive(Clone, Copy, PartialEq, prost::Message)]
pub struct ActuatorFeedback {
    /// `fixed32 command_id = 1`: id of the last command applied.
    #[prost(fixed32, tag = "1")]
    pub command_id: u32,
    /// `fixed32 status_flags = 2`.
    #[prost(fixed32, tag = "2")]
    pub status_flags: u32,
    /// `fixed32 jitter_comm = 3`, µs.
    #[prost(fixed32, tag = "3")]
    pub jitter_comm: u32,
    /// `float position = 4`, degrees (the robot reports 0..360).
    #[prost(float, tag = "4")]
    pub position: f32,
    /// `float velocity = 5`, degrees per second.
    #[prost(float, tag = "5")]
    pub velocity: f32,
    /// `float torque = 6`, Nm, measured at the output; sign reversed
    /// relative to the command (see [`super::units::measured_torque_to_joint`]).
    #[prost(float, tag = "6")]
    pub torque: f32,
    /// `float current_motor = 7`, A.
    #[prost(float, tag = "7")]
    pub current_motor: f32,
    /// `float voltage = 8`, V.
    #[prost(float, tag = "8")]
    pub voltage: f32,
    /// `float temperature_motor = 9`, °C.
    #[prost(float, tag = "9")]
    pub temperature_motor: f32,
    /// `float temperature_core = 10`, °C.
    #[prost(float, tag = "10")]
    pub temperature_core: f32,
    /// `fixed32 fault_bank_a = 11` (ActuatorConfig `SafetyIdentifierBankA`).
    #[prost(fixed32, tag = "11")]
    pub fault_bank_a: u32,
    /// `fixed32 fault_bank_b = 12`.
    #[prost(fixed32, tag = "12")]
    pub fault_bank_b: u32,
    /// `fixed32 warning_bank_a = 13`.
    #[prost(fixed32, tag = "13")]
    pub warning_bank_a: u32,
    /// `fixed32 warning_bank_b = 14`.
    #[prost(fixed32, tag = "14")]
    pub warning_bank_b: u32,
}

/// `Kinova.Api.BaseCyclic.BaseFeedback` (BaseCyclic.proto), the base's
/// state. Kept: 1–6 and the fault/warning banks 31–34. Skipped: IMU
/// 7–12, tool pose 13–18, tool twist 19–24, external wrench 25–30,
/// commanded tool pose 35–40 (all `float`; Cartesian features are off in
/// low-level servoing and this backend computes its own kinematics).
#[derive(Clone, Copy, PartialEq, prost::Message)]
pub struct BaseFeedback {
    /// `uint32 active_state_connection_identifier = 1`.
    #[prost(uint32, tag = "1")]
    pub active_state_connection_identifier: u32,
    /// `Common.ArmState active_state = 2`.
    #[prost(enumeration = "ArmState", tag = "2")]
    pub active_state: i32,
    /// `float arm_voltage = 3`, V.
    #[prost(float, tag = "3")]
    pub arm_voltage: f32,
    /// `float arm_current = 4`, A.
    #[prost(float, tag = "4")]
    pub arm_current: f32,
    /// `float temperature_cpu = 5`, °C.
    #[prost(float, tag = "5")]
    pub temperature_cpu: f32,
    /// `float temperature_ambient = 6`, °C.
    #[prost(float, tag = "6")]
    pub temperature_ambient: f32,
    /// `fixed32 fault_bank_a = 31` (Base `SafetyIdentifier`; 0 = no fault).
    #[prost(fixed32, tag = "31")]
    pub fault_bank_a: u32,
    /// `fixed32 fault_bank_b = 32`.
    #[prost(fixed32, tag = "32")]
    pub fault_bank_b: u32,
    /// `fixed32 warning_bank_a = 33`.
    #[prost(fixed32, tag = "33")]
    pub warning_bank_a: u32,
    /// `fixed32 warning_bank_b = 34`.
    #[prost(fixed32, tag = "34")]
    pub warning_bank_b: u32,
}

/// `Kinova.Api.BaseCyclic.Feedback` (BaseCyclic.proto), the `Refresh`
/// answer. Skipped: `InterconnectCyclic.Feedback interconnect = 4`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Feedback {
    /// `fixed32 frame_id = 1`: the frame id of the command answered.
    #[prost(fixed32, tag = "1")]
    pub frame_id: u32,
    /// `BaseFeedback base = 2`.
    #[prost(message, optional, tag = "2")]
    pub base: Option<BaseFeedback>,
    /// `repeated ActuatorFeedback actuators = 3`, base to tip.
    #[prost(message, repeated, tag = "3")]
    pub actuators: Vec<ActuatorFeedback>,
}
