//! `custom-hal`: a lab's own HAL binary. Pliant's backends plus this
//! crate's, registered in one line; everything else (command line, loop,
//! watchdog, hot swap) is the `hal` binary's. Its first backend is the
//! default, so `pliant up --hal-cmd custom-hal` runs `calibrated-sim`.

#![forbid(unsafe_code)]

fn main() -> std::process::ExitCode {
    hal_node::main(&[&custom_hal::CalibratedSim, &hal::sim::SimBackend])
}
