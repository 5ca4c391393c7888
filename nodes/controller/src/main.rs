//! `controller`: the formulation's compliant law ([`controller::Controller`],
//! joint or task space by the setpoint's kind) as its own process; the
//! process itself is [`controller_node::run_process`].

#![forbid(unsafe_code)]

use controller::Controller;
use std::process::ExitCode;

fn main() -> ExitCode {
    controller_node::run_process(Controller::new)
}
