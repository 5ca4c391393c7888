//! `pliant up`: start plant, HAL and controller as separate processes, show
//! their state, stop all cleanly on Ctrl-C or when one dies; serve hot swaps
//! of the HAL (see [`system::up`]).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Args;
use wire::{ControlMode, ControllerState};

use system::plan::check_program;
use system::supervise::Outcome;
use system::up::{Up, UpOptions, timing};
use system::{HalChoice, SystemOptions, TargetArgs};

/// `pliant up`.
#[derive(Debug, Args)]
pub struct UpArgs {
    #[command(flatten)]
    robot: TargetArgs,
    /// Lockstep: the plant advances one period per command (deterministic;
    /// the default with `--hal sim`).
    #[arg(long, conflicts_with = "realtime")]
    lockstep: bool,
    /// Real time: the HAL ticks on absolute 1 kHz deadlines (always so with
    /// `--hal kortex-emulated` or `franka-emulated`).
    #[arg(long)]
    realtime: bool,
    /// System configuration file (TOML tables `controller`, `plant`, `scene`, `hal`).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The control law: compliant (the formulation, default),
    /// joint-impedance or cartesian-impedance (sets `controller.law`).
    #[arg(long, value_name = "NAME")]
    law: Option<String>,
    /// Pin all three processes to this CPU.
    #[arg(long, value_name = "CPU")]
    pin: Option<usize>,
    /// SCHED_FIFO priority for the three processes.
    #[arg(long, value_name = "PRIO")]
    fifo: Option<u8>,
    /// mlockall in the three processes.
    #[arg(long)]
    mlock: bool,
    /// Restart a process that crashed instead of stopping the system.
    #[arg(long)]
    restart: bool,
    /// Print no state lines.
    #[arg(long, short)]
    quiet: bool,
    /// The device behind the HAL: `sim` (sim-plant over iceoryx2),
    /// `kortex-emulated` (the same sim-plant behind `pliant kortex-emulator`
    /// on loopback, driven by `hal --backend kortex` over real TCP/UDP
    /// sockets) or `franka-emulated` (behind `pliant franka-emulator`,
    /// `hal --backend franka`; with `--robot panda`). Each can be swapped
    /// for another while running.
    #[arg(long, value_enum, default_value_t = HalChoice::Sim)]
    hal: HalChoice,
    /// Run this program as the HAL instead of the `hal` next to `pliant`
    /// (also for swaps): a lab's own HAL binary, `hal_node::main` with its
    /// backends (its first is the default). Checked before anything starts.
    #[arg(long, value_name = "PROGRAM")]
    hal_cmd: Option<PathBuf>,
    /// Run PROGRAM as the controller process instead of the `controller`
    /// binary, with the same arguments: a custom control law's binary built
    /// on `controller_node::run_process` (see examples/custom-law). A path,
    /// or a name on PATH; checked before anything starts.
    #[arg(long, value_name = "PROGRAM")]
    controller_cmd: Option<PathBuf>,
    /// Passed to the HAL (swapped-in ones too) and the controller, not to
    /// a --hal-cmd or --controller-cmd program (a law in Python has no
    /// black box; one on `controller_node::run_process` keeps its default
    /// and reads PLIANT_BLACK_BOX_DIR).
    #[command(flatten)]
    black_box: recording::black_box::BlackBoxArgs,
}

/// Run `pliant up`.
pub fn run(a: UpArgs) -> ExitCode {
    // Gives the prefix back (iceoryx2's global segment) after the system
    // stopped, when no node of the prefix is left alive.
    let owned = a
        .robot
        .iceoryx2()
        .ok()
        .map(|c| wire::ipc::PrefixGuard::new(&c));
    let code = match up(a) {
        Ok(code) => code,
        Err(e) => {
            wire::log_line!("pliant up: error: {e:#}");
            ExitCode::from(2)
        }
    };
    drop(owned);
    code
}

/// The `--black-box-*` options for the HAL and the controller; the seconds
/// checked here, before anything starts.
fn black_box_args(
    b: &recording::black_box::BlackBoxArgs,
    to: &[&str],
) -> anyhow::Result<Vec<(String, Vec<String>)>> {
    recording::black_box::check_seconds(b.black_box_seconds, "--black-box-seconds")
        .map_err(anyhow::Error::msg)?;
    let mut args = vec![
        "--black-box-seconds".to_string(),
        b.black_box_seconds.to_string(),
    ];
    if let Some(dir) = &b.black_box_dir {
        args.push("--black-box-dir".into());
        args.push(dir.display().to_string());
    }
    Ok(to.iter().map(|n| (n.to_string(), args.clone())).collect())
}

fn up(a: UpArgs) -> anyhow::Result<ExitCode> {
    let timing = timing(a.hal, a.lockstep, a.realtime)?;
    let hal_cmd = match &a.hal_cmd {
        Some(p) => Some(check_program("--hal-cmd", p)?),
        None => None,
    };
    let built_in = [
        ("hal", a.hal_cmd.is_none()),
        ("controller", a.controller_cmd.is_none()),
    ];
    let opts = UpOptions {
        system: SystemOptions {
            robot: a.robot.clone(),
            timing,
            config: a.config.clone(),
            law: a.law.clone(),
            pin: a.pin,
            fifo: a.fifo,
            mlock: a.mlock,
            extra: black_box_args(
                &a.black_box,
                &built_in
                    .iter()
                    .filter_map(|&(n, built_in)| built_in.then_some(n))
                    .collect::<Vec<_>>(),
            )?,
            controller_cmd: a.controller_cmd.clone(),
        },
        hal: a.hal,
        hal_cmd,
        restart: a.restart,
    };
    let mut system = Up::start(&opts)?;
    wire::log_line!(
        "pliant up: robot '{}', {} mode, HAL {}, controller {}",
        a.robot.robot,
        timing.as_str(),
        match a.hal {
            HalChoice::Sim => "sim",
            HalChoice::KortexEmulated => "kortex (emulated Gen3 on loopback)",
            HalChoice::FrankaEmulated => "franka (emulated Franka arm on loopback)",
        },
        system
            .program("controller")
            .map_or_else(String::new, |p| p.display().to_string())
    );
    for (name, pid) in system.pids() {
        wire::log_line!("  {name:<15} pid {pid}");
    }
    let mut last_print = Instant::now();
    let outcome = system.run(|s| {
        if !a.quiet && last_print.elapsed() >= Duration::from_secs(1) {
            last_print = Instant::now();
            print_status(s);
        }
    })?;
    match outcome {
        Outcome::Requested => {
            wire::log_line!("pliant up: stopped on request; all processes stopped");
            Ok(ExitCode::SUCCESS)
        }
        Outcome::Died { name, status } => {
            wire::log_line!("pliant up: {name} exited ({status}); stopped the others");
            Ok(ExitCode::from(1))
        }
    }
}

/// One state line (at most once a second).
fn print_status(s: &wire::Status) {
    let state = ControllerState::from_code("status", s.state)
        .map(|x| format!("{x:?}"))
        .unwrap_or_else(|_| "?".into());
    let mode = ControlMode::from_code("status", s.mode)
        .map(|x| format!("{x:?}"))
        .unwrap_or_else(|_| "?".into());
    wire::log_line!(
        "  t = {:9.3} s  controller {state:<17} {mode:<5}  commands {:>9}  compute {:>6.2} µs  HAL {:x}",
        s.device_time_ns as f64 * 1e-9,
        s.commands,
        s.compute_ns as f64 * 1e-3,
        s.hal_instance_id
    );
}
