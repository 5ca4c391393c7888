//! Pliant's bottom layer: the wire contract between the processes, the
//! service graph, the iceoryx2 plumbing, and the hardware abstraction (the
//! [`Hal`] trait and its `sim` backend).
//!
//! ```
//! use hal::{Actuators, CommandRejected, torque_to_current, wire::{Sensors, BackendKind}};
//!
//! // The current loop of a Kinova Gen3: i = tau / k_t, limits checked, nothing clamped.
//! let gen3 = Actuators::gen3();
//! let mut current = [0.0; 7];
//! torque_to_current(&gen3, &[11.0, 0.0, 0.0, 0.0, 7.6, 0.0, 0.0], &mut current)?;
//! assert_eq!(current[0], 1.0);
//! assert_eq!(current[4], 1.0);
//! let err = torque_to_current(&gen3, &[0.0, 0.0, 0.0, 0.0, 31.0, 0.0, 0.0], &mut current);
//! assert!(matches!(err, Err(CommandRejected::OutOfLimit { joint: 4, .. })));
//!
//! // Samples are fixed-size; the active joints are a slice.
//! let s = Sensors::new(7, BackendKind::Sim)?;
//! assert_eq!(s.q_s().len(), 7);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Modules:
//! - [`wire`]: one `#[repr(C)]` sample struct per file, with a versioned
//!   iceoryx2 type name;
//! - [`service`]: robot namespaces, and one function per service giving its
//!   name and settings to both sides;
//! - [`ipc`]: node with an explicit config, typed [`ipc::Sender`] /
//!   [`ipc::Receiver`] pairs that wake on events, dead-node clean-up;
//! - [`actuator`]: torque ↔ current conversion with per-joint constants;
//! - [`Hal`] (in `backend`) and [`sim::SimHal`];
//! - [`owner`]: the arm-ownership token every driving HAL holds;
//! - [`runner`]: the `hal` binary's loop (lockstep and real time, watchdog);
//! - [`config`]: the `hal` binary's TOML file (actuator constants).

#![warn(missing_docs)]

pub mod actuator;
mod backend;
pub mod config;
pub mod ipc;
pub mod kortex;
pub mod owner;
pub mod runner;
pub mod runtime;
pub mod service;
pub mod sim;
pub mod wire;

/// The iceoryx2 crate this contract is built on, so that binaries and tests
/// use exactly the same version (WaitSet, config, prelude).
pub use iceoryx2;

pub use actuator::{
    ActuatorError, Actuators, CommandRejected, check_torque, current_to_torque, torque_to_current,
};
pub use backend::{CommandError, DeviceError, Hal, HalIdentity, HalStats, new_instance_id};
pub use wire::{MAX_JOINTS, monotonic_ns};
