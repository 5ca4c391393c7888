//! Library side of the `pliant` command: the logic its subcommands call.

pub mod supervise;
