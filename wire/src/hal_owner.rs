//! `HalOwner`: the HAL instance that drives the arm now, hal → tools.

use super::{BackendKind, wire_sample};
use crate::layout::sample;
use iceoryx2::prelude::ZeroCopySend;

sample! {
    /// Published once by a HAL when it takes the one-publisher
    /// [`hal_owner`](crate::service::hal_owner) service, i.e. when it becomes
    /// the only HAL allowed to drive the arm. Holding that publisher *is* the
    /// ownership: a second HAL cannot create it until the first has dropped it
    /// (or died and been cleaned up), whatever device either one drives.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
    #[type_name("pliant/HalOwner/v1")]
    pub struct HalOwner {
        /// 1 for the one sample a HAL publishes.
        pub seq: u64,
        /// CLOCK_MONOTONIC when ownership was taken, ns.
        #[unit = "ns"]
        pub stamp_ns: u64,
        /// The owning HAL's instance id (as stamped on its sensor samples).
        pub instance_id: u64,
        /// Its process id.
        pub pid: u32,
        /// Its backend, a [`BackendKind`] code: 1 sim, 2 real.
        pub backend_kind: u32,
    }
}

wire_sample!(HalOwner, |s| {
    BackendKind::from_code(<HalOwner as super::WireSample>::TYPE_NAME, s.backend_kind).map(|_| ())
});
