//! Library side of the `pliant` command: the logic its subcommands call.

pub mod client;
pub mod demo;
pub mod plot;
pub mod supervise;
pub mod system;
