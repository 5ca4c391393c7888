//! Every sample's fields as data, declared once: each sample struct is
//! written in the crate's `sample!` form, which declares
//! the `#[repr(C)]` struct (every field with its doc and its unit) and, from
//! the same lines, its [`TypeLayout`]: the name, offset, size, element type,
//! array length, unit and doc of every field, offsets and sizes taken from
//! the compiler ([`core::mem::offset_of!`], [`core::mem::size_of`]). The
//! build fails when a struct has padding or a field of a type the table
//! cannot describe.
//!
//! What follows from the table, so that a new field is written nowhere else:
//! - `pliant wire layout [--json]`: the byte layout, for clients in other
//!   languages to check their mirrors against;
//! - the recordings (crate `recording`): each sample's JSON Schema and its
//!   JSON encoding and decoding walk the table ([`Shape`] says how a field
//!   is written);
//! - the Python package's ctypes mirrors: `pliant wire python` prints the
//!   table as the module `python/pliant/_layout.py` ([`python::module`]),
//!   which is committed and which a test compares with this table.
//!
//! ```
//! let status = wire::layout::all()
//!     .iter()
//!     .find(|t| t.type_name == "pliant/Status/v1")
//!     .unwrap();
//! assert_eq!(status.fields[0].name, "seq");
//! assert_eq!(status.fields[0].offset, 0);
//! let q_n = status.field("q_n").unwrap();
//! assert_eq!((q_n.kind().as_str(), q_n.unit), ("f64[16]", "rad"));
//! ```

mod declare;
pub mod python;
mod text;

pub(crate) use declare::sample;
pub use text::plain;

use crate::{
    CONFIG_TEXT_CAPACITY, ConfigReply, ConfigRequest, Contact, Currents, GripperState, HalControl,
    HalOwner, LINK_NAME_CAPACITY, MAX_JOINTS, Readings, SETPOINT_REPLY_MESSAGE_CAPACITY,
    SUPERVISOR_ARGS_CAPACITY, Sensors, Setpoint, SetpointReply, Status, SupervisorRequest, Torques,
    Truth, WireSample, Wrench,
};

/// The element type of a field (of each entry, for an array).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Scalar {
    /// A byte of NUL-padded UTF-8 text.
    U8,
    /// A 32-bit count, code or bit mask.
    U32,
    /// A 64-bit counter, identifier, bit mask or time (ns).
    U64,
    /// A real value in SI units.
    F64,
}

impl Scalar {
    /// Its name in the layout (`u8`, `u32`, `u64`, `f64`).
    pub const fn name(self) -> &'static str {
        match self {
            Self::U8 => "u8",
            Self::U32 => "u32",
            Self::U64 => "u64",
            Self::F64 => "f64",
        }
    }

    /// Its size, bytes.
    pub const fn size(self) -> usize {
        match self {
            Self::U8 => 1,
            Self::U32 => 4,
            Self::U64 | Self::F64 => 8,
        }
    }
}

/// The components of a 3-vector (position, force, torque), in order.
pub const XYZ: &[&str] = &["x", "y", "z"];
/// The components of a unit quaternion, scalar first, in order.
pub const WXYZ: &[&str] = &["w", "x", "y", "z"];

/// How a field reads as a value, the same for every client (the recordings'
/// JSON, plots): a rule of the contract, checked for every field when the
/// crate is built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// A `u32` or `u64`: a counter, identifier, code, bit mask or time.
    Integer,
    /// One `f64`.
    Number,
    /// A [`JointArray`](crate::JointArray): one `f64` per joint, the active
    /// ones being the first `n_joints`.
    Joints,
    /// An `f64` array of 3 (components [`XYZ`]) or 4 (a unit quaternion,
    /// components [`WXYZ`]).
    Vector(&'static [&'static str]),
    /// A `u8` array: NUL-padded UTF-8.
    Text,
}

impl Shape {
    /// The shape of a field of `scalar` entries (`array_len` of them, or one
    /// scalar); None for the fields the contract has no rule for (a lone
    /// `u8`, an integer array, an `f64` array of another length).
    pub const fn of(scalar: Scalar, array_len: Option<usize>) -> Option<Shape> {
        match (scalar, array_len) {
            (Scalar::U32 | Scalar::U64, None) => Some(Shape::Integer),
            (Scalar::F64, None) => Some(Shape::Number),
            (Scalar::F64, Some(MAX_JOINTS)) => Some(Shape::Joints),
            (Scalar::F64, Some(3)) => Some(Shape::Vector(XYZ)),
            (Scalar::F64, Some(4)) => Some(Shape::Vector(WXYZ)),
            (Scalar::U8, Some(_)) => Some(Shape::Text),
            _ => None,
        }
    }
}

/// One field of a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldLayout {
    /// Field name as in the Rust struct.
    pub name: &'static str,
    /// Offset from the start of the struct, bytes.
    pub offset: usize,
    /// Size, bytes.
    pub size: usize,
    /// The element type.
    pub scalar: Scalar,
    /// The entry count of an array field (`[T; N]`), None for a scalar.
    pub array_len: Option<usize>,
    /// SI unit of the value (`ns`, `rad`, `rad/s`, `Nm`, `A`, `m`, `N`),
    /// `1` for a dimensionless quantity (a unit quaternion), empty for what
    /// is no quantity (a counter, identifier, code, bit mask, count, text).
    pub unit: &'static str,
    /// The field's doc comment as written (rustdoc markup, one line per
    /// source line); [`FieldLayout::text`] is it as plain text.
    pub doc: &'static str,
}

impl FieldLayout {
    /// Entries: the array length, 1 for a scalar.
    pub const fn count(&self) -> usize {
        match self.array_len {
            Some(n) => n,
            None => 1,
        }
    }

    /// Scalar kind and element count as `pliant wire layout` prints them:
    /// `u32`, `u64`, `f64`, `u8[64]`, `f64[16]`.
    pub fn kind(&self) -> String {
        match self.array_len {
            Some(n) => format!("{}[{n}]", self.scalar.name()),
            None => self.scalar.name().to_string(),
        }
    }

    /// How the field reads as a value.
    pub fn shape(&self) -> Shape {
        Shape::of(self.scalar, self.array_len)
            .expect("every declared field has a shape (checked when wire is built)")
    }

    /// The doc as plain text (see [`plain`]).
    pub fn text(&self) -> String {
        plain(self.doc)
    }
}

/// One sample type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TypeLayout {
    /// The Rust struct's name (`Status`).
    pub rust_name: &'static str,
    /// The iceoryx2 type name with its layout version (`pliant/Status/v1`).
    pub type_name: &'static str,
    /// `size_of`, bytes.
    pub size: usize,
    /// `align_of`, bytes.
    pub align: usize,
    /// The struct's doc comment as written (rustdoc markup).
    pub doc: &'static str,
    /// Every field, in declaration (= offset) order.
    pub fields: &'static [FieldLayout],
}

impl TypeLayout {
    /// The field called `name`.
    pub fn field(&self, name: &str) -> Option<&'static FieldLayout> {
        self.fields.iter().find(|f| f.name == name)
    }

    /// The first paragraph of the struct's doc, as plain text.
    pub fn summary(&self) -> String {
        let text = plain(self.doc);
        match text.split_once("\n\n") {
            Some((first, _)) => first.to_string(),
            None => text,
        }
    }
}

/// Checks a declared layout when the crate is built (the `sample!` form
/// calls it in a constant): the fields tile the struct from offset 0 to its
/// size (no implicit padding, so every byte of a sample is a field's),
/// every field has a [`Shape`], the alignment is 8.
pub(crate) const fn check_declared(t: &TypeLayout) {
    assert!(t.align == 8, "a wire sample is 8-byte aligned");
    let mut end = 0;
    let mut i = 0;
    while i < t.fields.len() {
        let f = &t.fields[i];
        assert!(
            f.offset == end,
            "a wire sample has implicit padding before a field: reorder its fields or add a `reserved` one"
        );
        assert!(f.size == f.scalar.size() * f.count());
        assert!(
            Shape::of(f.scalar, f.array_len).is_some(),
            "a wire sample field must be u32, u64, f64, [u8; N], [f64; MAX_JOINTS], [f64; 3] or [f64; 4] (wire::layout::Shape)"
        );
        end += f.size;
        i += 1;
    }
    assert!(
        end == t.size,
        "a wire sample has trailing padding: add a `reserved` field"
    );
}

/// A field type a sample may have: `u8`, `u32`, `u64`, `f64` or an array
/// of one of them. Sealed: the table can describe exactly these, and every
/// bit pattern is a valid value of each (what [`Sample::as_bytes_mut`]
/// relies on).
pub trait FieldType: sealed::Sealed {
    /// The element type.
    const SCALAR: Scalar;
    /// The entry count of an array, None for a scalar.
    const ARRAY_LEN: Option<usize>;
}

/// A scalar field type (`u8`, `u32`, `u64`, `f64`); sealed.
pub trait ScalarType: sealed::Sealed {
    /// Which one.
    const SCALAR: Scalar;
}

mod sealed {
    /// Implemented by the field types of [`super::FieldType`] only.
    pub trait Sealed {}
    /// Implemented by the `sample!` form only, for a struct whose fields
    /// are all [`super::FieldType`]s and tile it without padding: every
    /// byte of it belongs to a field and any bytes make a valid value.
    ///
    /// # Safety
    /// Only the `sample!` form implements it, after [`super::check_declared`].
    pub unsafe trait Plain: Copy + 'static {}
}
pub(crate) use sealed::Plain;

macro_rules! scalar_type {
    ($($t:ty => $s:ident),*) => {
        $(
            impl sealed::Sealed for $t {}
            impl ScalarType for $t {
                const SCALAR: Scalar = Scalar::$s;
            }
            impl FieldType for $t {
                const SCALAR: Scalar = Scalar::$s;
                const ARRAY_LEN: Option<usize> = None;
            }
        )*
    };
}
scalar_type!(u8 => U8, u32 => U32, u64 => U64, f64 => F64);

impl<T: ScalarType, const N: usize> sealed::Sealed for [T; N] {}
impl<T: ScalarType, const N: usize> FieldType for [T; N] {
    const SCALAR: Scalar = T::SCALAR;
    const ARRAY_LEN: Option<usize> = Some(N);
}

/// A sample of the contract with its layout table, and its bytes: what a
/// generic encoder (the recordings) needs. Implemented by every sample
/// struct of this crate, and sealed.
pub trait Sample: WireSample + Plain {
    /// The table of the struct's fields.
    const LAYOUT: &'static TypeLayout;

    /// The sample's bytes (its size; field `f` at `f.offset..f.offset +
    /// f.size`, native byte order).
    fn as_bytes(&self) -> &[u8] {
        // SAFETY: `Plain` guarantees the struct has no padding, so all of its
        // `size_of` bytes are initialised field bytes; the slice borrows `self`.
        unsafe {
            core::slice::from_raw_parts((self as *const Self).cast::<u8>(), size_of::<Self>())
        }
    }

    /// The sample's bytes, writable: whatever is written leaves a valid
    /// sample (its fields are integers, floats and bytes).
    fn as_bytes_mut(&mut self) -> &mut [u8] {
        // SAFETY: as `as_bytes`; and by `Plain` every bit pattern of every
        // field is a valid value, so no write through the slice can make
        // `self` invalid. The slice borrows `self` exclusively.
        unsafe {
            core::slice::from_raw_parts_mut((self as *mut Self).cast::<u8>(), size_of::<Self>())
        }
    }

    /// A sample with every byte zero.
    fn zeroed() -> Self {
        // SAFETY: by `Plain` all-zero bytes are a valid value of every field.
        unsafe { core::mem::zeroed() }
    }
}

/// Every sample type of the wire contract, in a fixed order (that of the
/// Python mirrors).
const ALL: [&TypeLayout; 16] = [
    Readings::LAYOUT,
    Currents::LAYOUT,
    Sensors::LAYOUT,
    Torques::LAYOUT,
    Setpoint::LAYOUT,
    SetpointReply::LAYOUT,
    Status::LAYOUT,
    Wrench::LAYOUT,
    Truth::LAYOUT,
    HalControl::LAYOUT,
    HalOwner::LAYOUT,
    SupervisorRequest::LAYOUT,
    ConfigRequest::LAYOUT,
    ConfigReply::LAYOUT,
    GripperState::LAYOUT,
    Contact::LAYOUT,
];

/// Every sample type of the wire contract.
pub fn all() -> &'static [&'static TypeLayout] {
    &ALL
}

/// The contract's named sizes and codes a client needs besides the
/// layouts: `(name, value)`.
pub fn constants() -> Vec<(&'static str, u64)> {
    use crate::service::event_id;
    vec![
        ("MAX_JOINTS", MAX_JOINTS as u64),
        ("LINK_NAME_CAPACITY", LINK_NAME_CAPACITY as u64),
        (
            "SETPOINT_REPLY_MESSAGE_CAPACITY",
            SETPOINT_REPLY_MESSAGE_CAPACITY as u64,
        ),
        ("SUPERVISOR_ARGS_CAPACITY", SUPERVISOR_ARGS_CAPACITY as u64),
        ("EVENT_DATA", event_id::DATA as u64),
        ("EVENT_PUBLISHER_JOINED", event_id::PUBLISHER_JOINED as u64),
        ("EVENT_PUBLISHER_LEFT", event_id::PUBLISHER_LEFT as u64),
        ("EVENT_PUBLISHER_DEAD", event_id::PUBLISHER_DEAD as u64),
        (
            "SETPOINT_REPLY_ACCEPTED",
            u64::from(SetpointReply::ACCEPTED),
        ),
        ("SETPOINT_REPLY_REFUSED", u64::from(SetpointReply::REFUSED)),
        ("CONFIG_TEXT_CAPACITY", CONFIG_TEXT_CAPACITY as u64),
        ("CONFIG_REQUEST_SHOW", u64::from(ConfigRequest::SHOW)),
        ("CONFIG_REQUEST_CHANGE", u64::from(ConfigRequest::CHANGE)),
        ("CONFIG_REPLY_ACCEPTED", u64::from(ConfigReply::ACCEPTED)),
        ("CONFIG_REPLY_REFUSED", u64::from(ConfigReply::REFUSED)),
        ("CONFIG_REPLY_APPLIED", u64::from(ConfigReply::APPLIED)),
        ("CONFIG_REPLY_DEFERRED", u64::from(ConfigReply::DEFERRED)),
    ]
}

#[cfg(test)]
mod tests;
