//! `hal`: the hardware abstraction process with Pliant's backends (see the
//! `hal_node` library and `hal --help`).

#![forbid(unsafe_code)]

fn main() -> std::process::ExitCode {
    hal_node::main(hal_node::BACKENDS)
}
