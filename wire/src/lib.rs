//! Pliant's wire contract: every sample that crosses a process boundary,
//! the service table that names them, and the iceoryx2 plumbing around them.
//! This is what every Pliant process and every outside client links, and
//! nothing else of Pliant's: it depends on iceoryx2 and small crates only.
//!
//! ```
//! use wire::{BackendKind, Sensors};
//!
//! // Samples are fixed-size; the active joints are a slice.
//! let s = Sensors::new(7, BackendKind::Sim)?;
//! assert_eq!(s.q_s().len(), 7);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Modules:
//! - the crate root: one `#[repr(C)]` sample struct per file, each declared
//!   in the `layout::sample!` form (every field with its doc and unit), with
//!   a versioned iceoryx2 type name (table below);
//! - [`service`]: robot namespaces, and one function per service giving its
//!   name and settings to both sides;
//! - [`ipc`]: node with an explicit config, typed [`ipc::Sender`] /
//!   [`ipc::Receiver`] pairs that wake on events, dead-node clean-up;
//! - [`layout`]: every sample's fields as data (name, offset, size, type,
//!   array length, unit, doc), declared once with the struct: what
//!   `pliant wire layout --json`, the recordings' JSON Schema and encoding
//!   and the Python mirrors (`pliant wire python`) follow from;
//! - [`schedule`]: setpoints and wrenches taken at given device times
//!   (exact repetition of a lockstep run: `pliant replay`);
//! - [`log_line!`]: one stderr line in one write.
//!
//! One file per sample (see the table in the project design):
//!
//! | sample | from → to | type name |
//! |---|---|---|
//! | [`Readings`] | plant → HAL | `pliant/Readings/v2` |
//! | [`Currents`] | HAL → plant | `pliant/Currents/v1` |
//! | [`Sensors`] | HAL → controller | `pliant/Sensors/v2` |
//! | [`Torques`] | controller → HAL | `pliant/Torques/v2` |
//! | [`Setpoint`] | tools → controller | `pliant/Setpoint/v2` |
//! | [`SetpointReply`] | controller → tools | `pliant/SetpointReply/v1` |
//! | [`Status`] | controller → tools | `pliant/Status/v1` |
//! | [`Wrench`] | tools → plant | `pliant/Wrench/v1` |
//! | [`Truth`] | plant → tools | `pliant/Truth/v1` |
//! | [`HalControl`] | tools → HAL | `pliant/HalControl/v1` |
//! | [`HalOwner`] | HAL → tools | `pliant/HalOwner/v1` |
//! | [`SupervisorRequest`] | tools → `pliant up` | `pliant/SupervisorRequest/v1` |
//! | [`ConfigRequest`] | tools → controller | `pliant/ConfigRequest/v1` |
//! | [`ConfigReply`] | controller → tools | `pliant/ConfigReply/v1` |
//! | [`GripperState`] | gripper node → tools | `pliant/GripperState/v1` |
//! | [`Contact`] | plant → tools | `pliant/Contact/v1` |
//!
//! Layout history: v2 of `Readings`, `Sensors` and `Torques` added the
//! CLOCK_MONOTONIC stamps (ns, u64) that split each hop of `pliant latency`
//! into pure transport and the waits around it: `Readings::currents_taken_ns`,
//! `Sensors::source_ready_ns` and `source_taken_ns`,
//! `Torques::sensor_taken_ns` and `sent_ns`. Every other field kept its
//! meaning.
//!
//! Rules every sample follows:
//! - `#[repr(C)]`, `Copy`, no pointers, fixed size: joint arrays hold
//!   [`MAX_JOINTS`] entries and `n_joints` says how many are active; entries
//!   past `n_joints` are zero and carry no meaning.
//! - f64 in SI units (rad, rad/s, Nm, A, m, N, s as ns in u64).
//! - Enumerations travel as `u32` codes with a checked decoder, because a
//!   Rust `enum` with an out-of-range discriminant written by another process
//!   would be undefined behaviour.
//! - iceoryx2 0.10 compares only type name, size and alignment when a second
//!   process opens a service, so each type name ends in a layout version
//!   (`/v1`, `/v2`, …): bump it whenever a field is added, removed, reordered or changes
//!   meaning, and mismatched builds then refuse to connect.
//! - Every sample carries `seq` (per-publisher counter starting at 1) and
//!   `stamp_ns` (CLOCK_MONOTONIC when the sample was written, see
//!   [`monotonic_ns`]); stamps are comparable across processes of one host.
//! - No implicit padding (the build checks size = sum of the fields), so two
//!   builds that agree on the type name agree on every byte.
//! - Every field has a doc that names its unit, and declares that unit
//!   (`#[unit = "rad"]`; none for counters, codes, masks and text): a test
//!   checks the two agree and that exactly the `*_ns` fields are in ns.

#![warn(missing_docs)]

pub mod ipc;
pub mod layout;
mod log;
pub mod schedule;
pub mod service;

/// The iceoryx2 crate this contract is built on, so that binaries and tests
/// use exactly the same version (WaitSet, config, prelude).
pub use iceoryx2;

mod config_request;
mod contact;
mod currents;
mod gripper;
mod hal_control;
mod hal_owner;
mod readings;
mod sensors;
mod setpoint;
mod setpoint_reply;
mod status;
mod supervisor;
mod torques;
mod truth;
mod wrench;

pub use config_request::{CONFIG_TEXT_CAPACITY, ConfigReply, ConfigRequest, ConfigTextTooLong};
pub use contact::{Contact, MAX_CONTACTS, OBSTACLE_NAME_CAPACITY, pad_name};
pub use currents::Currents;
pub use gripper::{GripperState, HAND_ADDRESS_CAPACITY};
pub use hal_control::HalControl;
pub use hal_owner::HalOwner;
pub use readings::Readings;
pub use sensors::Sensors;
pub use setpoint::{Setpoint, SetpointError};
pub use setpoint_reply::{SETPOINT_REPLY_MESSAGE_CAPACITY, SetpointReply};
pub use status::Status;
pub use supervisor::{SUPERVISOR_ARGS_CAPACITY, SupervisorRequest, SupervisorRequestError};
pub use torques::Torques;
pub use truth::Truth;
pub use wrench::{LINK_NAME_CAPACITY, Wrench, WrenchError};

use iceoryx2::prelude::ZeroCopySend;

/// Largest joint count any sample can carry. Chosen as 16 so that arms up to
/// 16 DOF (and a 7-DOF arm plus a gripper and a torso) fit; the active count
/// is per sample (`n_joints`).
pub const MAX_JOINTS: usize = 16;

/// Fixed-size storage of one value per joint, in the joint's own frame (the
/// joint axis), SI units. Entries past the active count are zero.
pub type JointArray = [f64; MAX_JOINTS];

/// A joint array with every entry zero.
pub const ZERO_JOINTS: JointArray = [0.0; MAX_JOINTS];

/// What every wire sample offers beyond its fields: its versioned type name
/// and the common header (sequence number, monotonic stamp, active joints).
pub trait WireSample: Copy + core::fmt::Debug + ZeroCopySend + 'static {
    /// The iceoryx2 type name, layout version included (e.g.
    /// `pliant/Sensors/v2`); equal to the `#[type_name]` the struct derives.
    const TYPE_NAME: &'static str;
    /// Per-publisher sequence number (1 for the first sample, 0 = unset).
    fn seq(&self) -> u64;
    /// CLOCK_MONOTONIC time when the sample was written, ns.
    fn stamp_ns(&self) -> u64;
    /// Checks what a receiver must not trust blindly: the active joint count
    /// is within [`MAX_JOINTS`] and enumeration codes decode.
    fn check(&self) -> Result<(), WireError>;
}

/// A received sample that breaks the contract.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// `n_joints` is larger than the fixed capacity.
    #[error("{sample}: n_joints = {value} exceeds MAX_JOINTS = {MAX_JOINTS}")]
    TooManyJoints {
        /// Type name of the sample.
        sample: &'static str,
        /// The value found.
        value: u32,
    },
    /// A text field is not NUL-padded UTF-8.
    #[error("{sample}: field `{field}` is not NUL-padded UTF-8")]
    InvalidText {
        /// Type name of the sample.
        sample: &'static str,
        /// The field name.
        field: &'static str,
    },
    /// An enumeration field holds a code that this build does not know.
    #[error("{sample}: field `{field}` holds unknown code {value} (accepted: {accepted})")]
    UnknownCode {
        /// Type name of the sample.
        sample: &'static str,
        /// The field name.
        field: &'static str,
        /// The value found.
        value: u32,
        /// The accepted codes, for the message.
        accepted: &'static str,
    },
}

/// The requested active joint count does not fit a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("n_joints = {value} is out of range: accepted 1..={MAX_JOINTS}")]
pub struct JointCountError {
    /// The value asked for.
    pub value: usize,
}

/// Checks a joint count for a constructor: 1..=[`MAX_JOINTS`].
pub(crate) fn joint_count(n: usize) -> Result<u32, JointCountError> {
    if (1..=MAX_JOINTS).contains(&n) {
        Ok(n as u32)
    } else {
        Err(JointCountError { value: n })
    }
}

/// Checks a received `n_joints` field.
pub(crate) fn check_joint_count(sample: &'static str, n: u32) -> Result<(), WireError> {
    if n as usize <= MAX_JOINTS {
        Ok(())
    } else {
        Err(WireError::TooManyJoints { sample, value: n })
    }
}

/// The active prefix of a joint array. `n` is clamped to the capacity only so
/// that a corrupted sample cannot make an accessor panic; receivers reject
/// such samples with [`WireSample::check`] first.
#[inline]
pub(crate) fn active(a: &JointArray, n: u32) -> &[f64] {
    &a[..(n as usize).min(MAX_JOINTS)]
}

/// Mutable twin of [`active`].
#[inline]
pub(crate) fn active_mut(a: &mut JointArray, n: u32) -> &mut [f64] {
    &mut a[..(n as usize).min(MAX_JOINTS)]
}

/// Which kind of HAL backend published a sensor sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum BackendKind {
    /// The simulated plant (`sim-plant`) behind the `sim` backend.
    Sim = 1,
    /// A real robot's protocol (e.g. Kortex over UDP).
    Real = 2,
}

impl BackendKind {
    /// The wire code of this kind.
    pub const fn code(self) -> u32 {
        self as u32
    }
    /// Decodes a wire code.
    pub fn from_code(sample: &'static str, value: u32) -> Result<Self, WireError> {
        match value {
            1 => Ok(Self::Sim),
            2 => Ok(Self::Real),
            _ => Err(WireError::UnknownCode {
                sample,
                field: "backend_kind",
                value,
                accepted: "1 = sim, 2 = real",
            }),
        }
    }
    /// Lower-case name as used on command lines (`sim`, `real`).
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::Sim => "sim",
            Self::Real => "real",
        }
    }
}

/// Control mode of a setpoint or of the running controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum ControlMode {
    /// Joint space: track `q_d`, `qd_d`.
    Joint = 1,
    /// Task space: track the end-frame pose `x_d`.
    Task = 2,
}

impl ControlMode {
    /// The wire code of this mode.
    pub const fn code(self) -> u32 {
        self as u32
    }
    /// Decodes a wire code.
    pub fn from_code(sample: &'static str, value: u32) -> Result<Self, WireError> {
        match value {
            1 => Ok(Self::Joint),
            2 => Ok(Self::Task),
            _ => Err(WireError::UnknownCode {
                sample,
                field: "mode",
                value,
                accepted: "1 = joint, 2 = task",
            }),
        }
    }
}

/// State of the controller's state machine, as reported in [`Status`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum ControllerState {
    /// Started, no sensor sample seen yet; commands nothing.
    WaitingForSensors = 1,
    /// Closing the loop: one command per sensor sample.
    Running = 2,
    /// Sensor samples are older than the configured number of periods; the
    /// controller stopped commanding and waits for any HAL instance.
    SensorsLost = 3,
    /// A fault the controller cannot recover from alone (e.g. a model error).
    Fault = 4,
}

impl ControllerState {
    /// The wire code of this state.
    pub const fn code(self) -> u32 {
        self as u32
    }
    /// Decodes a wire code.
    pub fn from_code(sample: &'static str, value: u32) -> Result<Self, WireError> {
        match value {
            1 => Ok(Self::WaitingForSensors),
            2 => Ok(Self::Running),
            3 => Ok(Self::SensorsLost),
            4 => Ok(Self::Fault),
            _ => Err(WireError::UnknownCode {
                sample,
                field: "state",
                value,
                accepted: "1 = waiting, 2 = running, 3 = sensors lost, 4 = fault",
            }),
        }
    }
}

/// CLOCK_MONOTONIC now, in ns: the clock of every `stamp_ns` on the wire.
/// Costs one vDSO clock read (no system call, no allocation).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    debug_assert_eq!(rc, 0, "clock_gettime(CLOCK_MONOTONIC) failed");
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

/// Implements [`WireSample`] for a sample declared with `layout::sample!`
/// (which has its type name) with `seq` and `stamp_ns` fields; `$check` is
/// the sample's own checks.
macro_rules! wire_sample {
    ($ty:ty, |$s:ident| $check:block) => {
        impl $crate::WireSample for $ty {
            const TYPE_NAME: &'static str = <$ty as $crate::layout::Sample>::LAYOUT.type_name;
            #[inline]
            fn seq(&self) -> u64 {
                self.seq
            }
            #[inline]
            fn stamp_ns(&self) -> u64 {
                self.stamp_ns
            }
            fn check(&self) -> Result<(), $crate::WireError> {
                let $s = self;
                $check
            }
        }
    };
}
pub(crate) use wire_sample;

/// Generates `name()` / `name_mut()` slice accessors over the active joints
/// (`..n_joints`) of joint-array fields.
macro_rules! joint_slices {
    ($($field:ident / $field_mut:ident),* $(,)?) => {
        $(
            #[doc = concat!("The active joints of [`Self::", stringify!($field), "`] (`..n_joints`).")]
            #[inline]
            pub fn $field(&self) -> &[f64] {
                $crate::active(&self.$field, self.n_joints)
            }
            #[doc = concat!("Mutable active joints of [`Self::", stringify!($field), "`] (`..n_joints`).")]
            #[inline]
            pub fn $field_mut(&mut self) -> &mut [f64] {
                $crate::active_mut(&mut self.$field, self.n_joints)
            }
        )*
        /// The active joint count as `usize` (capped at [`MAX_JOINTS`](crate::MAX_JOINTS)).
        #[inline]
        pub fn n_joints(&self) -> usize {
            (self.n_joints as usize).min($crate::MAX_JOINTS)
        }
    };
}
pub(crate) use joint_slices;

/// Asserts at compile time that a sample is `Copy` and has the documented
/// size and 8-byte alignment. The size is the sum of the fields (no implicit
/// padding). Changing a layout breaks the build here: bump the `/vN` of its
/// type name together with the size.
macro_rules! fixed_layout {
    ($($ty:ty => $size:expr),* $(,)?) => {
        $(
            const _: () = {
                const fn copy<T: Copy>() {}
                copy::<$ty>();
                assert!(core::mem::size_of::<$ty>() == $size);
                assert!(core::mem::align_of::<$ty>() == 8);
            };
        )*
    };
}

fixed_layout! {
    Readings => 5 * 8 + 4 * 4 + 4 * MAX_JOINTS * 8,
    Currents => 5 * 8 + 2 * 4 + MAX_JOINTS * 8,
    Sensors => 13 * 8 + 2 * 4 + 3 * MAX_JOINTS * 8,
    Torques => 7 * 8 + 2 * 4 + MAX_JOINTS * 8,
    Setpoint => 2 * 8 + 2 * 4 + 2 * MAX_JOINTS * 8 + 3 * 8 + 4 * 8 + 2 * 3 * 8 + 8,
    SetpointReply => 3 * 8 + 2 * 4 + SETPOINT_REPLY_MESSAGE_CAPACITY,
    Status => 10 * 8 + 4 * 4 + 5 * MAX_JOINTS * 8 + 3 * 8 + 4 * 8,
    Wrench => 3 * 8 + LINK_NAME_CAPACITY + 6 * 8,
    Truth => 3 * 8 + 2 * 4 + 7 * MAX_JOINTS * 8,
    HalControl => 3 * 8 + 2 * 4,
    HalOwner => 3 * 8 + 2 * 4,
    SupervisorRequest => 3 * 8 + 2 * 4 + 16 + SUPERVISOR_ARGS_CAPACITY,
    ConfigRequest => 3 * 8 + 2 * 4 + CONFIG_TEXT_CAPACITY,
    ConfigReply => 5 * 8 + 3 * 8 + 6 * 4 + CONFIG_TEXT_CAPACITY,
    GripperState => 6 * 8 + 2 * 4 + HAND_ADDRESS_CAPACITY,
    Contact => 3 * 8 + 4 * 4 + LINK_NAME_CAPACITY + OBSTACLE_NAME_CAPACITY + 10 * 8,
}
