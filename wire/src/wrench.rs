//! `Wrench`: an external push on the simulated robot, tools → plant.

use super::{WireError, wire_sample};
use crate::layout::sample;
use iceoryx2::prelude::ZeroCopySend;

/// Bytes available for the link name, NUL-padded UTF-8.
pub const LINK_NAME_CAPACITY: usize = 64;

sample! {
    /// An external wrench applied to a named link of the simulated robot for a
    /// duration of device (simulated) time. A new sample replaces the previous
    /// one; a sample with zero duration releases the push.
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
    #[type_name("pliant/Wrench/v1")]
    pub struct Wrench {
        /// Counter of the publishing tool, 1 for its first wrench.
        pub seq: u64,
        /// CLOCK_MONOTONIC when the wrench was published, ns.
        #[unit = "ns"]
        pub stamp_ns: u64,
        /// How long the plant applies the wrench, ns of device time from the
        /// moment it receives it; 0 releases any active push.
        #[unit = "ns"]
        pub duration_ns: u64,
        /// Name of the link (URDF link or frame name), NUL-padded UTF-8.
        pub link_name: [u8; LINK_NAME_CAPACITY],
        /// Force at the link frame's origin, base (world) frame axes, N.
        #[unit = "N"]
        pub force: [f64; 3],
        /// Torque, base (world) frame axes, Nm.
        #[unit = "Nm"]
        pub torque: [f64; 3],
    }
}

wire_sample!(Wrench, |s| { s.link().map(|_| ()) });

/// Why a wrench could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WrenchError {
    /// The link name is empty, too long or contains a NUL byte.
    #[error(
        "wrench link name {name:?} is invalid: 1..={LINK_NAME_CAPACITY} bytes of UTF-8 without NUL are accepted"
    )]
    LinkName {
        /// The name given.
        name: String,
    },
    /// A force or torque component is NaN or infinite.
    #[error("wrench {field}[{index}] = {value} is not finite")]
    NonFinite {
        /// `force` or `torque`.
        field: &'static str,
        /// Component index (0 = x, 1 = y, 2 = z).
        index: usize,
        /// The value.
        value: f64,
    },
}

impl Wrench {
    /// A wrench on `link` (force in N, torque in Nm, both in base-frame axes)
    /// held for `duration_ns` of device time.
    pub fn new(
        link: &str,
        force: [f64; 3],
        torque: [f64; 3],
        duration_ns: u64,
    ) -> Result<Self, WrenchError> {
        let bytes = link.as_bytes();
        if bytes.is_empty() || bytes.len() > LINK_NAME_CAPACITY || bytes.contains(&0) {
            return Err(WrenchError::LinkName {
                name: link.to_owned(),
            });
        }
        for (field, v) in [("force", &force), ("torque", &torque)] {
            if let Some(index) = v.iter().position(|x| !x.is_finite()) {
                return Err(WrenchError::NonFinite {
                    field,
                    index,
                    value: v[index],
                });
            }
        }
        let mut link_name = [0u8; LINK_NAME_CAPACITY];
        link_name[..bytes.len()].copy_from_slice(bytes);
        Ok(Self {
            seq: 0,
            stamp_ns: 0,
            duration_ns,
            link_name,
            force,
            torque,
        })
    }

    /// The link name, or an error when the bytes are not NUL-padded UTF-8.
    pub fn link(&self) -> Result<&str, WireError> {
        let end = self
            .link_name
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(LINK_NAME_CAPACITY);
        let bad = WireError::InvalidText {
            sample: <Self as super::WireSample>::TYPE_NAME,
            field: "link_name",
        };
        if self.link_name[end..].iter().any(|&b| b != 0) {
            return Err(bad);
        }
        core::str::from_utf8(&self.link_name[..end]).map_err(|_| bad)
    }
}
