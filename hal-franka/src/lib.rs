//! Franka's research interface ("FCI") in Rust, written from the public
//! facts of Franka's `libfranka-common` headers and checked against
//! Franka's own libfranka (the `panda-python` and `pylibfranka` wheels) in
//! the tests: the wire layouts of protocols 5 and 10 ([`protocol`]), the
//! TCP services ([`client`]) and the `franka` HAL backend ([`backend`],
//! registered as [`FrankaBackend`]). The production backend links no
//! physics: the emulated arm that serves this protocol without hardware is
//! the `franka-emulator` crate, which links this one's protocol code.

pub mod backend;
pub mod client;
pub mod gripper_client;
pub mod protocol;
mod registry;

pub use backend::{FrankaConfig, FrankaHal, FrankaStartError, LinkStats};
pub use client::FrankaError;
pub use protocol::{COMMAND_PORT, GRIPPER_PORT, Version};
pub use registry::{FrankaBackend, FrankaOptions, robot_load};
