//! The recordable services of a namespace, and one type that holds a sample
//! of any of them (what the poll thread hands to the writer thread).

use anyhow::Result;
use serde_json::Value;
use wire::service::{self, Namespace};
use wire::{
    Contact, Currents, GripperState, HalControl, HalOwner, Readings, Sensors, Setpoint,
    SetpointReply, Status, SupervisorRequest, Torques, Truth, Wrench,
};

use crate::schema::{self, Recordable};

/// Which way a service's log time is found (see the crate docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Timing {
    /// The sample carries its device time.
    Own,
    /// A current command: the device time of the readings it answers.
    AnswersReadings,
    /// A torque command: the device time of the sensor sample it answers.
    AnswersSensors,
    /// Published by a tool or once: the device time of the newest sensor
    /// sample the recorder had when it took it.
    Newest,
}

macro_rules! samples {
    ($( $var:ident : $ty:ty = $spec:path, $timing:expr, $loop_ch:expr; )*) => {
        /// A sample of any recordable service.
        #[derive(Debug, Clone, Copy)]
        #[allow(clippy::large_enum_variant)]
        pub enum AnySample {
            $(
                #[doc = concat!("A `", stringify!($ty), "` sample.")]
                $var($ty),
            )*
        }

        $(
            impl From<$ty> for AnySample {
                fn from(s: $ty) -> Self {
                    AnySample::$var(s)
                }
            }
        )*

        impl AnySample {
            /// The per-publisher sequence number.
            pub fn seq(&self) -> u64 {
                match self { $( AnySample::$var(s) => wire::WireSample::seq(s), )* }
            }
            /// The publisher's CLOCK_MONOTONIC stamp, ns.
            pub fn stamp_ns(&self) -> u64 {
                match self { $( AnySample::$var(s) => wire::WireSample::stamp_ns(s), )* }
            }
            /// The device time the sample carries, ns.
            pub fn device_time(&self) -> Option<u64> {
                match self { $( AnySample::$var(s) => Recordable::device_time(s), )* }
            }
            /// The sample as one JSON message (see [`schema`]).
            pub fn encode(&self, _codecs: &Codecs, joints: &[String], out: &mut Vec<u8>) {
                match self { $( AnySample::$var(s) => schema::encode(s, joints, out), )* }
            }
        }

        /// Every recordable service, in drain order: answers before what
        /// they answer (see the crate docs), then the tools' services.
        pub fn channels(robot: &Namespace) -> Vec<ChannelDef> {
            vec![ $(
                ChannelDef {
                    service: $spec(robot).name,
                    type_name: <$ty as wire::WireSample>::TYPE_NAME,
                    timing: $timing,
                    loop_channel: $loop_ch,
                    schema: schema::schema::<$ty>,
                    open: |node, robot| crate::tap::open_tap::<$ty>(node, &$spec(robot)),
                    create: |node, robot| crate::tap::create_tap::<$ty>(node, &$spec(robot)),
                },
            )* ]
        }
    };
}

samples! {
    Currents: Currents = service::currents, Timing::AnswersReadings, true;
    Torques: Torques = service::torques, Timing::AnswersSensors, true;
    Status: Status = service::status, Timing::Own, true;
    Sensors: Sensors = service::sensors, Timing::Own, true;
    Truth: Truth = service::truth, Timing::Own, true;
    Contact: Contact = service::contacts, Timing::Own, false;
    Readings: Readings = service::readings, Timing::Own, true;
    SetpointReply: SetpointReply = service::setpoint_reply, Timing::Newest, false;
    Setpoint: Setpoint = service::setpoint, Timing::Newest, false;
    Wrench: Wrench = service::wrench, Timing::Newest, false;
    HalOwner: HalOwner = service::hal_owner, Timing::Newest, false;
    HalControl: HalControl = service::hal_control, Timing::Newest, false;
    SupervisorRequest: SupervisorRequest = service::supervisor, Timing::Newest, false;
    GripperState: GripperState = service::gripper, Timing::Newest, false;
}

/// What encoding a sample needed before the field tables were constants of
/// `wire` (each sample's `wire::layout::Sample::LAYOUT`): nothing now. Kept
/// so that the callers of [`AnySample::encode`] need no change.
#[derive(Debug, Clone, Copy, Default)]
pub struct Codecs {
    _nothing: (),
}

/// A service the recorder can take, and how.
pub struct ChannelDef {
    /// The iceoryx2 service name, also the MCAP topic.
    pub service: String,
    /// The sample's versioned type name, also the MCAP schema name.
    pub type_name: &'static str,
    /// Where its log time comes from.
    pub timing: Timing,
    /// Published once per period by a loop process (readings, truth,
    /// currents, sensors, torques, status): the recording ends once each
    /// of these has passed the end time, and gaps in its `seq` are losses.
    pub loop_channel: bool,
    /// Its JSON Schema for a robot's active joints.
    pub schema: fn(&[String]) -> Value,
    /// Opens a subscriber; `Ok(None)` while the service does not exist.
    pub open: OpenFn,
    /// Opens or creates the service and subscribes.
    pub create: OpenFn,
}

/// Opens the tap of one service on `node` (None: the service does not exist yet).
pub type OpenFn = fn(&wire::ipc::IpcNode, &Namespace) -> Result<Option<Box<dyn crate::tap::Tap>>>;

impl ChannelDef {
    /// The service path under the namespace (`hal/sensors`).
    pub fn short_name(&self) -> &str {
        self.service.splitn(3, '/').nth(2).unwrap_or(&self.service)
    }
}

/// One message for the writer: which channel (index into the channel
/// list), its times, the sample.
#[derive(Debug, Clone, Copy)]
pub struct Item {
    /// Index of the channel in the recorder's list.
    pub channel: usize,
    /// Device time, ns (the MCAP log time).
    pub log_time: u64,
    /// The publisher's CLOCK_MONOTONIC stamp, ns (the MCAP publish time).
    pub publish_time: u64,
    /// The sample.
    pub sample: AnySample,
}
