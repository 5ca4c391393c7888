//! The integration tests of this crate, one test binary: each file of
//! `tests/` is a module (one binary links once instead of once per file).

mod gripper;
mod kortex;
mod kortex_bridge;
mod latency;
mod model_cli;
mod robot_package;
