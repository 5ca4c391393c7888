//! Pliant's hardware abstraction: the [`Hal`] trait (read the sensors,
//! write the joint command through the current loop, safe state), the
//! generic HAL loop around it, arm ownership, and the `sim` backend that
//! drives the simulated plant. The wire samples it reads and writes come
//! from the `wire` crate; other backends (Kortex: `hal-kortex`) are crates
//! of their own.
//!
//! ```
//! use hal::{Actuators, CommandRejected, torque_to_current};
//!
//! // The current loop of a Kinova Gen3: i = tau / k_t, limits checked, nothing clamped.
//! let gen3 = Actuators::gen3();
//! let mut current = [0.0; 7];
//! torque_to_current(&gen3, &[11.0, 0.0, 0.0, 0.0, 7.6, 0.0, 0.0], &mut current)?;
//! assert_eq!(current[0], 1.0);
//! assert_eq!(current[4], 1.0);
//! let err = torque_to_current(&gen3, &[0.0, 0.0, 0.0, 0.0, 31.0, 0.0, 0.0], &mut current);
//! assert!(matches!(err, Err(CommandRejected::OutOfLimit { joint: 4, .. })));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Modules:
//! - [`actuator`]: torque ↔ current conversion with per-joint constants;
//! - [`Hal`] (in `backend`) and [`sim::SimHal`];
//! - [`owner`]: the arm-ownership token every driving HAL holds;
//! - [`runner`]: the HAL loop (lockstep and real time, watchdog) and the
//!   checks every command passes before a backend sees it
//!   ([`runner::Checked`], [`ValidCommand`]);
//! - [`registry`]: the backend descriptor a `hal` binary registers;
//! - [`conformance`]: the contract checks any backend can run;
//! - [`config`]: the HAL's TOML table (actuator constants).

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod actuator;
mod backend;
pub mod config;
pub mod conformance;
pub mod gravity;
pub mod owner;
pub mod plant_link;
pub mod registry;
pub mod runner;
pub mod sim;

pub use actuator::{
    ActuatorError, Actuators, CommandRejected, check_torque, current_to_torque, torque_to_current,
};
pub use backend::{CommandError, DeviceError, Hal, HalIdentity, HalStats, new_instance_id};
pub use runner::{Checked, ValidCommand};
