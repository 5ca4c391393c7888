//! `custom-law`: the controller process running [`custom_law::PdGravity`]
//! instead of the formulation's law. Start a system with it:
//! `pliant up --controller-cmd target/release/custom-law`.

#![forbid(unsafe_code)]

use std::process::ExitCode;

fn main() -> ExitCode {
    controller_node::run_process(custom_law::PdGravity::new)
}
