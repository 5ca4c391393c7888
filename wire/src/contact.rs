//! `Contact`: one contact between a link and an obstacle of the simulated
//! plant's scene, plant → tools (evaluation only).

use super::{LINK_NAME_CAPACITY, WireError, wire_sample};
use crate::layout::sample;
use iceoryx2::prelude::ZeroCopySend;

/// Bytes available for an obstacle's name, NUL-padded UTF-8.
pub const OBSTACLE_NAME_CAPACITY: usize = 32;

/// Most contacts the plant publishes per step; further ones are counted in
/// [`Contact::count`] but not sent.
pub const MAX_CONTACTS: u32 = 16;

sample! {
    /// One contact of the simulated arm with its scene at the end of a plant
    /// step: a link's contact sphere inside an obstacle, where and with what
    /// force. `sim-plant` publishes one sample per contact of the step
    /// (`index` 0 ..`count`, all with the step's `seq` and device time),
    /// and, on the step the last contact ends, one with `count` 0: a step
    /// without samples has the contacts of the last one that had some, none
    /// after a `count` 0. A real HAL never publishes it.
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
    #[type_name("pliant/Contact/v1")]
    pub struct Contact {
        /// Plant sample counter, the `seq` of the readings and truth of the
        /// same step.
        pub seq: u64,
        /// CLOCK_MONOTONIC when published, ns.
        #[unit = "ns"]
        pub stamp_ns: u64,
        /// Simulated time, ns since the plant started.
        #[unit = "ns"]
        pub device_time_ns: u64,
        /// This contact's place among the step's, 0 ..`count`.
        pub index: u32,
        /// Contacts of the step (0: none any more; may exceed the
        /// [`MAX_CONTACTS`] sent).
        pub count: u32,
        /// Index of the touching sphere in the plant's `contact_sphere` list.
        pub sphere: u32,
        /// Index of the obstacle in the scene's `obstacle` list.
        pub obstacle: u32,
        /// The link the sphere is on (URDF link), NUL-padded UTF-8.
        pub link_name: [u8; LINK_NAME_CAPACITY],
        /// The obstacle's name, NUL-padded UTF-8.
        pub obstacle_name: [u8; OBSTACLE_NAME_CAPACITY],
        /// The sphere's deepest point, world, m.
        #[unit = "m"]
        pub point: [f64; 3],
        /// Unit normal from the obstacle into the sphere, world axes
        /// (dimensionless, 1).
        #[unit = "1"]
        pub normal: [f64; 3],
        /// Force of the obstacle on the link, world axes, N (normal and
        /// friction).
        #[unit = "N"]
        pub force: [f64; 3],
        /// Penetration depth, m.
        #[unit = "m"]
        pub depth: f64,
    }
}

wire_sample!(Contact, |s| {
    if s.count > 0 && s.index >= s.count.min(MAX_CONTACTS) {
        return Err(WireError::UnknownCode {
            sample: <Contact as super::WireSample>::TYPE_NAME,
            field: "index",
            value: s.index,
            accepted: "below count and below MAX_CONTACTS (16)",
        });
    }
    Ok(())
});

impl Contact {
    /// A sample with every field zero.
    pub const ZERO: Self = Self {
        seq: 0,
        stamp_ns: 0,
        device_time_ns: 0,
        index: 0,
        count: 0,
        sphere: 0,
        obstacle: 0,
        link_name: [0; LINK_NAME_CAPACITY],
        obstacle_name: [0; OBSTACLE_NAME_CAPACITY],
        point: [0.0; 3],
        normal: [0.0; 3],
        force: [0.0; 3],
        depth: 0.0,
    };

    /// The link name as text (empty in a `count` 0 sample).
    pub fn link(&self) -> &str {
        text(&self.link_name)
    }

    /// The obstacle's name as text.
    pub fn obstacle(&self) -> &str {
        text(&self.obstacle_name)
    }
}

impl Default for Contact {
    fn default() -> Self {
        Self::ZERO
    }
}

/// NUL-padded UTF-8 up to its first NUL; invalid UTF-8 reads as empty.
fn text(b: &[u8]) -> &str {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    core::str::from_utf8(&b[..end]).unwrap_or("")
}

/// `name` NUL-padded into a fixed field, cut at a character boundary when
/// longer.
pub fn pad_name<const N: usize>(name: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let mut end = name.len().min(N);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    out[..end].copy_from_slice(&name.as_bytes()[..end]);
    out
}
