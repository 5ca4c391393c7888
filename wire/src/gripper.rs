//! `GripperState`: the hand's width and grasp, gripper node → tools.

use super::{WireError, wire_sample};
use crate::layout::sample;
use iceoryx2::prelude::ZeroCopySend;

/// Bytes available for the hand's address, NUL-padded UTF-8.
pub const HAND_ADDRESS_CAPACITY: usize = 64;

sample! {
    /// The state of a gripper as its own controller reports it (a Franka
    /// Hand's UDP state), published by `pliant gripper serve` at the hand's
    /// rate. The hand is not part of the arm's loop: nothing here is on the
    /// loop's path, and the arm's device time does not stamp it (the
    /// recorder logs it at the newest sensor sample's).
    #[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
    #[type_name("pliant/GripperState/v1")]
    pub struct GripperState {
        /// Counter of the publishing node, 1 for its first state.
        pub seq: u64,
        /// CLOCK_MONOTONIC when the state was published, ns.
        #[unit = "ns"]
        pub stamp_ns: u64,
        /// The hand's own clock when it measured the state, ns.
        #[unit = "ns"]
        pub hand_time_ns: u64,
        /// Opening between the fingers, m.
        #[unit = "m"]
        pub width: f64,
        /// The largest opening the hand found at its last homing, m.
        #[unit = "m"]
        pub max_width: f64,
        /// The hand's temperature, K.
        #[unit = "K"]
        pub temperature: f64,
        /// 1 while the hand holds an object (its last grasp succeeded and
        /// the fingers still stand within that grasp's tolerances), else 0.
        pub is_grasped: u32,
        /// The hand's own counter of its state messages.
        pub hand_seq: u32,
        /// Where the publisher reaches the hand (`IP:PORT`, NUL-padded
        /// UTF-8): what `pliant gripper` commands without `--address`.
        pub hand_address: [u8; HAND_ADDRESS_CAPACITY],
    }
}

wire_sample!(GripperState, |s| {
    if s.is_grasped > 1 {
        return Err(WireError::UnknownCode {
            sample: <GripperState as super::WireSample>::TYPE_NAME,
            field: "is_grasped",
            value: s.is_grasped,
            accepted: "0 (not grasped), 1 (grasped)",
        });
    }
    s.address().map(|_| ())
});

impl GripperState {
    /// A state with every field zero (the hand's address empty).
    pub const ZERO: Self = Self {
        seq: 0,
        stamp_ns: 0,
        hand_time_ns: 0,
        width: 0.0,
        max_width: 0.0,
        temperature: 0.0,
        is_grasped: 0,
        hand_seq: 0,
        hand_address: [0; HAND_ADDRESS_CAPACITY],
    };

    /// Sets the hand's address; `Err` (nothing changed) when `address` is
    /// longer than [`HAND_ADDRESS_CAPACITY`] bytes or contains a NUL byte.
    pub fn set_address(&mut self, address: &str) -> Result<(), WireError> {
        let b = address.as_bytes();
        if b.len() > HAND_ADDRESS_CAPACITY || b.contains(&0) {
            return Err(WireError::InvalidText {
                sample: <Self as super::WireSample>::TYPE_NAME,
                field: "hand_address",
            });
        }
        self.hand_address = [0; HAND_ADDRESS_CAPACITY];
        self.hand_address[..b.len()].copy_from_slice(b);
        Ok(())
    }

    /// The hand's address, or an error when the bytes are not NUL-padded UTF-8.
    pub fn address(&self) -> Result<&str, WireError> {
        let end = self
            .hand_address
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(HAND_ADDRESS_CAPACITY);
        let bad = WireError::InvalidText {
            sample: <Self as super::WireSample>::TYPE_NAME,
            field: "hand_address",
        };
        if self.hand_address[end..].iter().any(|&b| b != 0) {
            return Err(bad);
        }
        core::str::from_utf8(&self.hand_address[..end]).map_err(|_| bad)
    }
}

impl Default for GripperState {
    fn default() -> Self {
        Self::ZERO
    }
}
