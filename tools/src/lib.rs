//! Library side of the `pliant` command: the logic its subcommands call.

#![warn(missing_docs)]

pub mod batch;
pub mod compare;
pub mod contact_phase;
pub mod demo;
pub mod latency_plot;
pub mod live;
pub mod plot;
pub mod record;
pub mod replay;
pub mod view;
