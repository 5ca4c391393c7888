//! `HalControl`: a request to one running HAL instance, tools → HAL.

use super::{WireError, wire_sample};
use crate::layout::sample;
use iceoryx2::prelude::ZeroCopySend;

sample! {
    /// A request addressed to one HAL instance (by its
    /// [`Sensors::hal_instance_id`](super::Sensors::hal_instance_id)). The HAL
    /// loop looks for it without blocking once per period; a HAL ignores a
    /// request that names another instance.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
    #[type_name("pliant/HalControl/v1")]
    pub struct HalControl {
        /// Counter of the requesting tool, 1 for its first request.
        pub seq: u64,
        /// CLOCK_MONOTONIC when the request was published, ns.
        #[unit = "ns"]
        pub stamp_ns: u64,
        /// The HAL instance the request is for.
        pub instance_id: u64,
        /// What is asked: [`HalControl::RELEASE`] (1).
        pub request: u32,
        /// Zero (keeps the size a multiple of 8 without implicit padding).
        pub reserved: u32,
    }
}

wire_sample!(HalControl, |s| {
    match s.request {
        HalControl::RELEASE => Ok(()),
        value => Err(WireError::UnknownCode {
            sample: <HalControl as super::WireSample>::TYPE_NAME,
            field: "request",
            value,
            accepted: "1 = release",
        }),
    }
});

impl HalControl {
    /// Stop publishing, release every port (so that a successor can take the
    /// one-publisher currents service) and exit 0. Nothing is commanded on
    /// the way out: in lockstep the plant waits, in real time it keeps the
    /// last current until its own brake timeout.
    pub const RELEASE: u32 = 1;

    /// A release request for HAL instance `instance_id`.
    pub fn release(instance_id: u64) -> Self {
        Self {
            instance_id,
            request: Self::RELEASE,
            ..Self::default()
        }
    }
}
