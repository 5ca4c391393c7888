//! What a running Pliant system is, for the programs that start, drive and
//! check one (the `pliant` command, the end-to-end tests, a lab's own
//! tools):
//!
//! - [`config`]: the system configuration, one TOML file with a table per
//!   process merged over the robot package and validated as a whole;
//! - [`plan`]: which processes run, with which arguments and programs;
//! - [`supervise`]: starting them, watching them, stopping them all;
//! - [`up`]: a supervised system that serves HAL swaps (`pliant up`);
//! - [`swap`]: the HAL handover, its cost, and the requester's side;
//! - [`session`]: a running system driven through its ports, timed by the
//!   plant's clock (scenarios and tests);
//! - [`client`]: a tool's node in a running system, named by the target
//!   arguments every process and tool shares ([`TargetArgs`]);
//! - [`status`]: what lives in a namespace.

#![warn(missing_docs)]

pub mod client;
pub mod config;
pub mod plan;
pub mod session;
pub mod status;
pub mod supervise;
pub mod swap;
pub mod up;

pub use client::{Client, Connect, SetpointAnswer, TargetArgs};
pub use node::TimingMode;
pub use plan::{HalChoice, SystemOptions};
pub use session::{Processes, Session, SessionOptions};
