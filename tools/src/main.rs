//! `pliant`: one command for the whole runtime. Each subcommand is a module in
//! `cmd/` with an `Args` struct and a `run` that returns the exit code.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod cmd;

/// Pliant: compliant control for torque-controlled robot arms.
#[derive(Debug, Parser)]
#[command(name = "pliant", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Robot packages: write one from a URDF (`init`), list the built-ins.
    #[command(subcommand)]
    Robot(cmd::robot::RobotCommand),
    /// Inspect the robot model: joints, frames, kinematics and dynamics.
    #[command(subcommand)]
    Model(cmd::model::ModelCommand),
    /// Run the simulated plant offline (no IPC) and write CSV.
    #[command(subcommand)]
    Sim(cmd::sim::SimCommand),
    /// Check a system configuration file, or show it merged over the defaults.
    #[command(subcommand)]
    Config(cmd::config::ConfigCommand),
    /// Start plant, HAL and controller as separate processes and supervise them.
    Up(cmd::up::UpArgs),
    /// Send a validated setpoint (joint or pose) to the running controller.
    Set(cmd::set::SetArgs),
    /// Push the simulated robot with an external wrench.
    Push(cmd::push::PushArgs),
    /// Run the whole system through hold, joint step, task move, push and
    /// friction observer off/on; print a summary and write a plot.
    Demo(cmd::demo::DemoArgs),
    /// Run one scenario (hold, joint step, task move, push and release,
    /// stiction) under each control law on the same seeded plant in
    /// lockstep; print a table per law and write a plot.
    Compare(cmd::compare::CompareArgs),
    /// Record every service of a running namespace into an MCAP file.
    Record(cmd::record::RecordArgs),
    /// Start a lockstep recording's system again, feed it the recorded
    /// setpoints and wrenches at their device times, and check that the
    /// new run equals the recording bit for bit.
    Replay(cmd::replay::ReplayArgs),
    /// Serve a running namespace live to Foxglove (WebSocket, the channels
    /// of `pliant record`); `--layout`: write its Foxglove layout.
    View(cmd::view::ViewArgs),
    /// Plot signals of a recording (pliant record) as SVG or PNG.
    Plot(cmd::plot::PlotArgs),
    /// Show the live processes and services of a robot namespace.
    Status(cmd::status::StatusArgs),
    /// Measure a running system's latency per hop and end to end; `bench`:
    /// the transport benchmark against raw iceoryx2.
    Latency(cmd::latency::LatencyArgs),
    /// Replace the running HAL under the running controller (hot swap) and
    /// report the periods without a command and the torque step.
    SwapHal(cmd::swap_hal::SwapHalArgs),
    /// Serve an emulated Kinova Gen3 (Kortex protocol over TCP and UDP on
    /// loopback) backed by the sim-plant physics.
    KortexEmulator(cmd::kortex_emulator::KortexEmulatorArgs),
    /// Serve an emulated Franka arm (Franka's research interface, protocol
    /// 5 or 10, on TCP 1337 and UDP; the Panda package's plant behind it).
    FrankaEmulator(cmd::franka_emulator::FrankaEmulatorArgs),
    /// Command the Franka Hand over its own protocol (move, grasp, homing,
    /// stop, state); one JSON line when the hand has done it.
    Gripper(cmd::gripper::GripperArgs),
    /// A ROS 2 node for a running namespace over Zenoh (rmw_zenoh's wire
    /// format): joint states, commands, the end pose out; goals in, with
    /// --allow-commands.
    Ros2(cmd::ros2::Ros2Args),
    /// A robot on another host, seen here: mirror its namespace's services
    /// into this host's iceoryx2 from its `pliant ros2 --relay`, so that
    /// status, record, view, set and push work here.
    Remote(cmd::ros2::RemoteArgs),
    /// The wire contract as data: every sample's type name, size, alignment
    /// and field offsets (for clients in other languages).
    #[command(subcommand)]
    Wire(cmd::wire::WireCommand),
}

/// With this variable in the environment the command only parses its
/// arguments and exits 0 (a usage error still exits 2): how the README test
/// checks the commands it cannot run here, the ones that need a real Gen3.
const CHECK_ARGS_ENV: &str = "PLIANT_CHECK_ARGS";

fn main() -> ExitCode {
    let cli = Cli::parse();
    if std::env::var_os(CHECK_ARGS_ENV).is_some() {
        eprintln!("pliant: the arguments parse ({CHECK_ARGS_ENV} is set: nothing run)");
        return ExitCode::SUCCESS;
    }
    match cli.command {
        Command::Robot(c) => cmd::robot::run(c),
        Command::Model(c) => cmd::model::run(c),
        Command::Sim(c) => cmd::sim::run(c),
        Command::Config(c) => cmd::config::run(c),
        Command::Up(a) => cmd::up::run(a),
        Command::Set(a) => cmd::set::run(a),
        Command::Push(a) => cmd::push::run(a),
        Command::Record(a) => cmd::record::run(a),
        Command::View(a) => cmd::view::run(a),
        Command::Plot(a) => cmd::plot::run(a),
        Command::Replay(a) => cmd::replay::run(a),
        Command::Status(a) => cmd::status::run(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Compare(a) => cmd::compare::run(a),
        Command::Latency(a) => cmd::latency::run(a),
        Command::SwapHal(a) => cmd::swap_hal::run(a),
        Command::KortexEmulator(a) => cmd::kortex_emulator::run(a),
        Command::FrankaEmulator(a) => cmd::franka_emulator::run(a),
        Command::Gripper(a) => cmd::gripper::run(a),
        Command::Ros2(a) => cmd::ros2::run(a),
        Command::Remote(a) => cmd::ros2::run_remote(a),
        Command::Wire(c) => cmd::wire::run(c),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_definition_is_consistent() {
        Cli::command().debug_assert();
    }
}
