//! The robot's TCP services: command codes, status codes, and the request
//! and response bodies, per protocol version. Offsets are from the start
//! of the message (the [`Header`] is bytes 0..12).
//!
//! Protocol 10 dropped three commands of protocol 5 (GetCartesianLimit,
//! SetFilters, LoadModelLibrary) and added GetRobotModel, so every code
//! from 3 on differs; it also inserted "rejected due to activated safety
//! functions" statuses, which shifts the later status codes. Both are
//! tables here ([`Command::code`], the `*Status::code` methods).

use super::{
    HEADER_LEN, Header, JOINTS, ProtocolError, Version, get_f64, get_f64s, get_u16, get_u32, need,
    put_f64, put_f64s, put_u16, put_u32,
};

/// A robot service.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// Version check and the client's UDP port.
    Connect,
    /// Start a motion (for Pliant: the external controller, torques).
    Move,
    /// Stop the running motion.
    StopMove,
    /// Protocol 5 only: a Cartesian limit's box.
    GetCartesianLimit,
    /// The collision and contact thresholds.
    SetCollisionBehavior,
    /// The internal joint impedance.
    SetJointImpedance,
    /// The internal Cartesian impedance.
    SetCartesianImpedance,
    /// Hand guiding's free axes.
    SetGuidingMode,
    /// The stiffness frame.
    SetEeToK,
    /// The end effector in the nominal end-effector frame.
    SetNeToEe,
    /// The payload's mass, centre of mass and inertia.
    SetLoad,
    /// Protocol 5 only: the robot's internal filters.
    SetFilters,
    /// Clear a reflex and return to idle.
    AutomaticErrorRecovery,
    /// Protocol 5 only: the robot's native model library.
    LoadModelLibrary,
    /// Protocol 10 only: the robot's URDF.
    GetRobotModel,
}

impl Command {
    /// The code on the wire, `None` where the version lacks the command.
    pub fn code(self, v: Version) -> Option<u32> {
        use Command::*;
        let (v5, v10) = match self {
            Connect => (Some(0), Some(0)),
            Move => (Some(1), Some(1)),
            StopMove => (Some(2), Some(2)),
            GetCartesianLimit => (Some(3), None),
            SetCollisionBehavior => (Some(4), Some(3)),
            SetJointImpedance => (Some(5), Some(4)),
            SetCartesianImpedance => (Some(6), Some(5)),
            SetGuidingMode => (Some(7), Some(6)),
            SetEeToK => (Some(8), Some(7)),
            SetNeToEe => (Some(9), Some(8)),
            SetLoad => (Some(10), Some(9)),
            SetFilters => (Some(11), None),
            AutomaticErrorRecovery => (Some(12), Some(10)),
            LoadModelLibrary => (Some(13), None),
            GetRobotModel => (None, Some(11)),
        };
        match v {
            Version::V5 => v5,
            Version::V10 => v10,
        }
    }

    /// The command a wire code names in `v`.
    pub fn from_code(code: u32, v: Version) -> Result<Self, ProtocolError> {
        use Command::*;
        [
            Connect,
            Move,
            StopMove,
            GetCartesianLimit,
            SetCollisionBehavior,
            SetJointImpedance,
            SetCartesianImpedance,
            SetGuidingMode,
            SetEeToK,
            SetNeToEe,
            SetLoad,
            SetFilters,
            AutomaticErrorRecovery,
            LoadModelLibrary,
            GetRobotModel,
        ]
        .into_iter()
        .find(|c| c.code(v) == Some(code))
        .ok_or(ProtocolError::UnknownCommand { code, version: v })
    }
}

/// Declares a status enumeration with its codes in protocol 5 and 10
/// (`None`: the version lacks the status).
macro_rules! statuses {
    ($(#[$m:meta])* $name:ident, $what:literal { $($(#[$vm:meta])* $var:ident = $v5:expr, $v10:expr;)* }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name { $($(#[$vm])* $var,)* }

        impl $name {
            /// The code on the wire, `None` where the version lacks it.
            pub fn code(self, v: Version) -> Option<u8> {
                match (self, v) {
                    $(($name::$var, Version::V5) => $v5,
                      ($name::$var, Version::V10) => $v10,)*
                }
            }

            /// The status a wire code names in `v`.
            pub fn from_code(code: u8, v: Version) -> Result<Self, ProtocolError> {
                [$($name::$var),*]
                    .into_iter()
                    .find(|s| s.code(v) == Some(code))
                    .ok_or(ProtocolError::UnknownStatus { what: $what, code, version: v })
            }
        }
    };
}

statuses!(
    /// `Connect`'s answer.
    ConnectStatus, "Connect" {
        /// Connected.
        Success = Some(0), Some(0);
        /// The robot speaks another version (it names its own).
        IncompatibleLibraryVersion = Some(1), Some(1);
    }
);

statuses!(
    /// `Move`'s two answers: `MotionStarted` at once, then how it ended.
    MoveStatus, "Move" {
        /// The motion finished as commanded.
        Success = Some(0), Some(0);
        /// The motion runs (the first answer).
        MotionStarted = Some(1), Some(1);
        /// Another command took over.
        Preempted = Some(2), Some(2);
        /// Preempted by a safety function (protocol 10).
        PreemptedDueToActivatedSafetyFunctions = None, Some(3);
        /// Refused by a safety function (protocol 10).
        CommandRejectedDueToActivatedSafetyFunctions = None, Some(4);
        /// Not possible in the robot's mode.
        CommandNotPossibleRejected = Some(3), Some(5);
        /// Refused at a singular pose.
        StartAtSingularPoseRejected = Some(4), Some(6);
        /// An argument out of range.
        InvalidArgumentRejected = Some(5), Some(7);
        /// Stopped by a reflex (the state's `reflex_reason` says which).
        ReflexAborted = Some(6), Some(8);
        /// Stopped by the user stop.
        EmergencyAborted = Some(7), Some(9);
        /// Stopped by an invalid input.
        InputErrorAborted = Some(8), Some(10);
        /// Stopped otherwise.
        Aborted = Some(9), Some(11);
    }
);

statuses!(
    /// `StopMove`'s answer.
    StopMoveStatus, "StopMove" {
        /// Stopped.
        Success = Some(0), Some(0);
        /// Not possible in the robot's mode.
        CommandNotPossibleRejected = Some(1), Some(1);
        /// Refused by a safety function (protocol 10).
        CommandRejectedDueToActivatedSafetyFunctions = None, Some(2);
        /// The user stop.
        EmergencyAborted = Some(2), Some(3);
        /// A reflex.
        ReflexAborted = Some(3), Some(4);
        /// Otherwise.
        Aborted = Some(4), Some(5);
    }
);

statuses!(
    /// `AutomaticErrorRecovery`'s answer.
    RecoveryStatus, "AutomaticErrorRecovery" {
        /// Recovered: the robot is idle.
        Success = Some(0), Some(0);
        /// Not possible in the robot's mode.
        CommandNotPossibleRejected = Some(1), Some(1);
        /// Refused by a safety function (protocol 10).
        CommandRejectedDueToActivatedSafetyFunctions = None, Some(2);
        /// Only a person at the robot can recover it.
        ManualErrorRecoveryRequiredRejected = Some(2), Some(3);
        /// A reflex during the recovery.
        ReflexAborted = Some(3), Some(4);
        /// The user stop.
        EmergencyAborted = Some(4), Some(5);
        /// Otherwise.
        Aborted = Some(5), Some(6);
    }
);

statuses!(
    /// The answer of every `Set*` command.
    SetterStatus, "setter" {
        /// Applied.
        Success = Some(0), Some(0);
        /// Not possible in the robot's mode.
        CommandNotPossibleRejected = Some(1), Some(1);
        /// An argument out of range.
        InvalidArgumentRejected = Some(2), Some(2);
        /// Refused by a safety function (protocol 10).
        CommandRejectedDueToActivatedSafetyFunctions = None, Some(3);
    }
);

statuses!(
    /// `GetRobotModel`'s answer (protocol 10).
    ModelStatus, "GetRobotModel" {
        /// The URDF follows.
        Success = Some(0), Some(0);
        /// Not possible in the robot's mode.
        CommandNotPossibleRejected = Some(1), Some(1);
        /// Refused by a safety function.
        CommandRejectedDueToActivatedSafetyFunctions = None, Some(2);
    }
);

/// `Move`'s controller mode (u32 in the request, u8 in the state: the same
/// numbers).
pub mod controller_mode {
    /// The robot's joint impedance controller.
    pub const JOINT_IMPEDANCE: u32 = 0;
    /// The robot's Cartesian impedance controller.
    pub const CARTESIAN_IMPEDANCE: u32 = 1;
    /// The client's torques (what Pliant commands).
    pub const EXTERNAL_CONTROLLER: u32 = 2;
}

/// `Move`'s motion generator mode as requested (the state's numbers are one
/// higher: 0 there is "idle").
pub mod motion_generator {
    /// Joint positions.
    pub const JOINT_POSITION: u32 = 0;
    /// Joint velocities (protocol 5's torque control runs one at zero).
    pub const JOINT_VELOCITY: u32 = 1;
    /// Cartesian poses.
    pub const CARTESIAN_POSITION: u32 = 2;
    /// Cartesian velocities.
    pub const CARTESIAN_VELOCITY: u32 = 3;
    /// No generator: torques alone (protocol 10).
    pub const NONE: u32 = 4;
}

/// The deviations libfranka sends with every `Move` (translation m,
/// rotation rad, elbow rad).
pub const DEFAULT_DEVIATION: [f64; 3] = [10.0, 3.12, 2.0 * core::f64::consts::PI];

/// Bytes of `Connect`'s request.
pub const CONNECT_REQUEST_LEN: usize = 16;
/// Bytes of `Connect`'s response.
pub const CONNECT_RESPONSE_LEN: usize = 15;
/// Bytes of a response that is a status alone.
pub const STATUS_RESPONSE_LEN: usize = 13;

/// `Connect`: the client's version and UDP port.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConnectRequest {
    /// The client's protocol version.
    pub version: u16,
    /// The client's UDP port, where the robot sends its states.
    pub udp_port: u16,
}

impl ConnectRequest {
    /// The whole message.
    pub fn encode(&self, command_id: u32) -> Vec<u8> {
        let mut b = message(
            Command::Connect.code(Version::V5),
            command_id,
            CONNECT_REQUEST_LEN,
        );
        put_u16(&mut b, 12, self.version);
        put_u16(&mut b, 14, self.udp_port);
        b
    }

    /// From a whole message (either version: the layout is the same).
    pub fn decode(b: &[u8]) -> Result<Self, ProtocolError> {
        need(b, CONNECT_REQUEST_LEN, "Connect request")?;
        Ok(Self {
            version: get_u16(b, 12),
            udp_port: get_u16(b, 14),
        })
    }
}

/// `Connect`'s answer: the status and the robot's version.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConnectResponse {
    /// Connected, or the versions differ.
    pub status: ConnectStatus,
    /// The robot's protocol version.
    pub version: u16,
}

impl ConnectResponse {
    /// The whole message.
    pub fn encode(&self, command_id: u32) -> Vec<u8> {
        let mut b = message(Some(0), command_id, CONNECT_RESPONSE_LEN);
        b[12] = self.status.code(Version::V5).unwrap_or(1);
        put_u16(&mut b, 13, self.version);
        b
    }

    /// From a whole message.
    pub fn decode(b: &[u8]) -> Result<Self, ProtocolError> {
        need(b, CONNECT_RESPONSE_LEN, "Connect response")?;
        Ok(Self {
            status: ConnectStatus::from_code(b[12], Version::V5)?,
            version: get_u16(b, 13),
        })
    }
}

/// `Move`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveRequest {
    /// [`controller_mode`].
    pub controller_mode: u32,
    /// [`motion_generator`].
    pub motion_generator_mode: u32,
    /// Path deviation allowed: translation m, rotation rad, elbow rad.
    pub maximum_path_deviation: [f64; 3],
    /// Goal deviation allowed: translation m, rotation rad, elbow rad.
    pub maximum_goal_deviation: [f64; 3],
    /// Protocol 10: the asynchronous joint-position generator.
    pub use_async_motion_generator: bool,
    /// Protocol 10: its velocity limits, rad/s.
    pub maximum_velocity: [f64; JOINTS],
}

impl MoveRequest {
    /// Torque control as libfranka starts it in `v`: the external
    /// controller, with protocol 5's zero joint-velocity generator or
    /// protocol 10's none.
    pub fn torque(v: Version) -> Self {
        Self {
            controller_mode: controller_mode::EXTERNAL_CONTROLLER,
            motion_generator_mode: match v {
                Version::V5 => motion_generator::JOINT_VELOCITY,
                Version::V10 => motion_generator::NONE,
            },
            maximum_path_deviation: DEFAULT_DEVIATION,
            maximum_goal_deviation: DEFAULT_DEVIATION,
            use_async_motion_generator: false,
            maximum_velocity: [0.0; JOINTS],
        }
    }

    /// Bytes of the message in `v`.
    pub fn len(v: Version) -> usize {
        match v {
            Version::V5 => 68,
            Version::V10 => 125,
        }
    }

    /// The whole message.
    pub fn encode(&self, v: Version, command_id: u32) -> Vec<u8> {
        let mut b = message(Command::Move.code(v), command_id, Self::len(v));
        put_u32(&mut b, 12, self.controller_mode);
        put_u32(&mut b, 16, self.motion_generator_mode);
        put_f64s(&mut b, 20, &self.maximum_path_deviation);
        put_f64s(&mut b, 44, &self.maximum_goal_deviation);
        if v == Version::V10 {
            b[68] = u8::from(self.use_async_motion_generator);
            put_f64s(&mut b, 69, &self.maximum_velocity);
        }
        b
    }

    /// From a whole message.
    pub fn decode(b: &[u8], v: Version) -> Result<Self, ProtocolError> {
        need(b, Self::len(v), "Move request")?;
        let mut r = Self {
            controller_mode: get_u32(b, 12),
            motion_generator_mode: get_u32(b, 16),
            maximum_path_deviation: [0.0; 3],
            maximum_goal_deviation: [0.0; 3],
            use_async_motion_generator: false,
            maximum_velocity: [0.0; JOINTS],
        };
        get_f64s(b, 20, &mut r.maximum_path_deviation);
        get_f64s(b, 44, &mut r.maximum_goal_deviation);
        if v == Version::V10 {
            r.use_async_motion_generator = b[68] != 0;
            get_f64s(b, 69, &mut r.maximum_velocity);
        }
        Ok(r)
    }

    /// The state's motion generator mode once this motion runs.
    pub fn state_motion_generator_mode(&self) -> u8 {
        // The state counts "idle" as 0; every requested mode is one higher.
        (self.motion_generator_mode + 1) as u8
    }
}

/// `SetCollisionBehavior`: the torque (Nm, per joint) and force (N, Nm, in
/// the stiffness frame) thresholds above which the robot reports contact
/// (lower) and stops with a reflex (upper), while accelerating and
/// otherwise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionBehavior {
    /// Contact thresholds while accelerating, Nm.
    pub lower_torque_acceleration: [f64; JOINTS],
    /// Reflex thresholds while accelerating, Nm.
    pub upper_torque_acceleration: [f64; JOINTS],
    /// Contact thresholds otherwise, Nm.
    pub lower_torque_nominal: [f64; JOINTS],
    /// Reflex thresholds otherwise, Nm.
    pub upper_torque_nominal: [f64; JOINTS],
    /// Contact thresholds while accelerating: force N, torque Nm.
    pub lower_force_acceleration: [f64; 6],
    /// Reflex thresholds while accelerating: force N, torque Nm.
    pub upper_force_acceleration: [f64; 6],
    /// Contact thresholds otherwise: force N, torque Nm.
    pub lower_force_nominal: [f64; 6],
    /// Reflex thresholds otherwise: force N, torque Nm.
    pub upper_force_nominal: [f64; 6],
}

impl CollisionBehavior {
    /// Bytes of the message.
    pub const LEN: usize = 428;

    /// One set of thresholds for both phases (libfranka's four-argument
    /// call sends each array twice).
    pub fn uniform(
        lower_torque: [f64; JOINTS],
        upper_torque: [f64; JOINTS],
        lower_force: [f64; 6],
        upper_force: [f64; 6],
    ) -> Self {
        Self {
            lower_torque_acceleration: lower_torque,
            upper_torque_acceleration: upper_torque,
            lower_torque_nominal: lower_torque,
            upper_torque_nominal: upper_torque,
            lower_force_acceleration: lower_force,
            upper_force_acceleration: upper_force,
            lower_force_nominal: lower_force,
            upper_force_nominal: upper_force,
        }
    }

    /// The whole message.
    pub fn encode(&self, v: Version, command_id: u32) -> Vec<u8> {
        let mut b = message(Command::SetCollisionBehavior.code(v), command_id, Self::LEN);
        put_f64s(&mut b, 12, &self.lower_torque_acceleration);
        put_f64s(&mut b, 68, &self.upper_torque_acceleration);
        put_f64s(&mut b, 124, &self.lower_torque_nominal);
        put_f64s(&mut b, 180, &self.upper_torque_nominal);
        put_f64s(&mut b, 236, &self.lower_force_acceleration);
        put_f64s(&mut b, 284, &self.upper_force_acceleration);
        put_f64s(&mut b, 332, &self.lower_force_nominal);
        put_f64s(&mut b, 380, &self.upper_force_nominal);
        b
    }

    /// From a whole message.
    pub fn decode(b: &[u8]) -> Result<Self, ProtocolError> {
        need(b, Self::LEN, "SetCollisionBehavior request")?;
        let mut c = Self::uniform([0.0; JOINTS], [0.0; JOINTS], [0.0; 6], [0.0; 6]);
        get_f64s(b, 12, &mut c.lower_torque_acceleration);
        get_f64s(b, 68, &mut c.upper_torque_acceleration);
        get_f64s(b, 124, &mut c.lower_torque_nominal);
        get_f64s(b, 180, &mut c.upper_torque_nominal);
        get_f64s(b, 236, &mut c.lower_force_acceleration);
        get_f64s(b, 284, &mut c.upper_force_acceleration);
        get_f64s(b, 332, &mut c.lower_force_nominal);
        get_f64s(b, 380, &mut c.upper_force_nominal);
        Ok(c)
    }
}

/// `SetLoad`: the payload the robot's own model adds (flange frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Load {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the flange frame, m.
    pub com: [f64; 3],
    /// Inertia about the centre of mass, column-major, kg m².
    pub inertia: [f64; 9],
}

impl Load {
    /// Bytes of the message.
    pub const LEN: usize = 116;

    /// The whole message.
    pub fn encode(&self, v: Version, command_id: u32) -> Vec<u8> {
        let mut b = message(Command::SetLoad.code(v), command_id, Self::LEN);
        put_f64(&mut b, 12, self.mass);
        put_f64s(&mut b, 20, &self.com);
        put_f64s(&mut b, 44, &self.inertia);
        b
    }

    /// From a whole message.
    pub fn decode(b: &[u8]) -> Result<Self, ProtocolError> {
        need(b, Self::LEN, "SetLoad request")?;
        let mut l = Self {
            mass: get_f64(b, 12),
            com: [0.0; 3],
            inertia: [0.0; 9],
        };
        get_f64s(b, 20, &mut l.com);
        get_f64s(b, 44, &mut l.inertia);
        Ok(l)
    }
}

/// A request that is its header alone (`StopMove`,
/// `AutomaticErrorRecovery`, `GetRobotModel`).
pub fn header_only(c: Command, v: Version, command_id: u32) -> Vec<u8> {
    message(c.code(v), command_id, HEADER_LEN)
}

/// A response that is a status alone (13 bytes).
pub fn status_response(command: u32, command_id: u32, status: u8) -> Vec<u8> {
    let mut b = message(Some(command), command_id, STATUS_RESPONSE_LEN);
    b[12] = status;
    b
}

/// `GetRobotModel`'s answer: the status, then the URDF's bytes to the
/// message's end (no terminator, no length of its own).
pub fn robot_model_response(command_id: u32, urdf: &str) -> Vec<u8> {
    let code = Command::GetRobotModel.code(Version::V10);
    let mut b = message(code, command_id, STATUS_RESPONSE_LEN + urdf.len());
    b[12] = 0;
    b[STATUS_RESPONSE_LEN..].copy_from_slice(urdf.as_bytes());
    b
}

/// A zeroed message of `len` bytes with its header written (an absent
/// command code writes `u32::MAX`, which no robot accepts).
fn message(code: Option<u32>, command_id: u32, len: usize) -> Vec<u8> {
    let mut b = vec![0u8; len];
    Header {
        command: code.unwrap_or(u32::MAX),
        command_id,
        size: len as u32,
    }
    .write(&mut b);
    b
}
