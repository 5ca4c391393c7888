//! The plan of a running system: which three processes, with which
//! arguments, from one optional system configuration file.
//!
//! A system file is TOML with up to three tables, merged over the defaults
//! and validated together by [`crate::config`]; each process is then handed
//! its complete merged table as its own configuration file:
//!
//! ```toml
//! [controller]   # controller TOML (gains, dt, extensions)
//! [plant]        # sim-plant TOML
//! [hal]          # hal TOML
//! ```

mod franka;
mod kortex;
mod programs;

pub use franka::{
    FRANKA_EMULATOR, FrankaPorts, GRIPPER_NODE, franka_emulator_spec, franka_hal_args,
    franka_ports_file, gripper_node_spec, parse_franka_port, wait_for_franka_port,
};
pub use kortex::{
    KORTEX_EMULATOR, emulator_spec, kortex_hal_args, parse_ports, ports_file, wait_for_ports,
};
pub use programs::{bin_dir, check_program, controller_program, sibling, sibling_in};

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::ValueEnum;
use node::{TargetArgs, TimingMode};

use crate::supervise::ProcessSpec;

/// The three processes in start order.
pub const PROCESSES: [&str; 3] = ["sim-plant", "hal", "controller"];

/// Which device the system's HAL drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum HalChoice {
    /// `sim-plant` over iceoryx2, `hal --backend sim`.
    #[default]
    Sim,
    /// `sim-plant` behind `pliant kortex-emulator --plant iceoryx2` on
    /// loopback (ephemeral ports), `hal --backend kortex`: the whole system
    /// runs through the real Kortex protocol code over real sockets, and the
    /// arm is the same sim-plant a `sim` HAL drives (so the two swap).
    KortexEmulated,
    /// `sim-plant` behind `pliant franka-emulator --plant iceoryx2` on
    /// loopback (an ephemeral port), `hal --backend franka`: the system
    /// runs through the Franka protocol code over real sockets, the arm the
    /// same sim-plant (the robot package's: `--robot panda`).
    FrankaEmulated,
}

/// Everything that shapes a system run.
#[derive(Debug, Clone)]
pub struct SystemOptions {
    /// The robot package, the namespace and the iceoryx2 settings.
    pub robot: TargetArgs,
    /// Lockstep or real time.
    pub timing: TimingMode,
    /// System configuration file (tables `controller`, `plant`, `hal`).
    pub config: Option<PathBuf>,
    /// The control law of the `controller` binary (`controller.law`),
    /// over the configuration's.
    pub law: Option<String>,
    /// Pin every loop process to this CPU (cross-CPU wake-ups cost 30-35 µs here).
    pub pin: Option<usize>,
    /// SCHED_FIFO priority for every loop process.
    pub fifo: Option<u8>,
    /// mlockall in every loop process.
    pub mlock: bool,
    /// Extra arguments per process (name, args).
    pub extra: Vec<(String, Vec<String>)>,
    /// The program run as the controller process instead of the
    /// `controller` binary, with the same arguments (a custom law's binary
    /// built on `controller_node::run_process`); checked by [`plan_for`].
    pub controller_cmd: Option<PathBuf>,
}

/// Load the system file with [`crate::config::load_file_for`] (merged over the
/// package, validated as a whole: nothing starts on a bad file) and write
/// each process's complete configuration into `dir`; returns
/// `(process, path)` for `sim-plant`, `hal` and `controller`.
pub fn split_config(
    path: &Path,
    pkg: &robots::Package,
    dir: &Path,
) -> Result<Vec<(String, PathBuf)>> {
    let system = crate::config::load_file_for(path, pkg)?;
    system.write_process_files(dir)
}

/// The system configuration of `opts` (the package's, a `--config` file
/// over it, `--law` over that), validated as a whole; `None` when neither
/// a file nor a law is given (each process then reads the package itself).
fn system_config(
    opts: &SystemOptions,
    pkg: &robots::Package,
) -> Result<Option<crate::config::SystemConfig>> {
    let model = crate::config::package_model(pkg)?;
    let base = crate::config::package_config(pkg, &model)?;
    if opts.config.is_none() && opts.law.is_none() {
        return Ok(None);
    }
    let mut system = match &opts.config {
        Some(p) => crate::config::load_file_for(p, pkg)?,
        None => base,
    };
    if let Some(law) = &opts.law {
        let over = format!("[controller]\nlaw = {law:?}\n");
        let base = system.clone();
        system = crate::config::load_str_over(&over, &format!("--law {law}"), &model, &base)
            .map_err(|mut e| {
                // The text is ours, not a file: no line to point at.
                e.line = None;
                e
            })?;
    }
    Ok(Some(system))
}

/// The sim-plant TOML that [`split_config`] wrote into `scratch` for
/// `opts.config`, if any.
pub fn plant_config(opts: &SystemOptions, scratch: &Path) -> Option<PathBuf> {
    let file = scratch.join("sim-plant.toml");
    ((opts.config.is_some() || opts.law.is_some()) && file.exists()).then_some(file)
}

/// The processes to start, in order (plant, HAL, controller).
pub fn plan(opts: &SystemOptions, scratch: &Path) -> Result<Vec<ProcessSpec>> {
    plan_for(opts, HalChoice::Sim, scratch)
}

/// The processes to start for `hal`, in order (plant, for
/// [`HalChoice::KortexEmulated`] the emulator, HAL, controller). For
/// `KortexEmulated` the HAL's args lack the backend options: the emulator's
/// ports are known only once it runs (append `--backend kortex` and
/// [`kortex_hal_args`] then).
pub fn plan_for(opts: &SystemOptions, hal: HalChoice, scratch: &Path) -> Result<Vec<ProcessSpec>> {
    plan_with(opts, hal, scratch, None)
}

/// [`plan_for`] with the Pliant binaries found in `bin_dir` (a build's
/// `target/<profile>`) instead of beside the running program: for a test
/// or an example, whose executable lives elsewhere.
pub fn plan_in(
    opts: &SystemOptions,
    hal: HalChoice,
    scratch: &Path,
    bin_dir: &Path,
) -> Result<Vec<ProcessSpec>> {
    plan_with(opts, hal, scratch, Some(bin_dir))
}

fn plan_with(
    opts: &SystemOptions,
    hal: HalChoice,
    scratch: &Path,
    bin_dir: Option<&Path>,
) -> Result<Vec<ProcessSpec>> {
    // The package is checked whole (model, tables, cross-checks) before
    // anything starts, with or without a system file over it.
    let pkg = opts.robot.package()?;
    let configs = match system_config(opts, &pkg)? {
        Some(system) => system.write_process_files(scratch)?,
        None => Vec::new(),
    };
    let mut out = Vec::new();
    for name in PROCESSES {
        if name == "hal" && hal != HalChoice::Sim {
            let plant = configs
                .iter()
                .find(|(n, _)| n == "sim-plant")
                .map(|(_, f)| f.as_path());
            let mut emulator = match hal {
                HalChoice::FrankaEmulated => franka_emulator_spec(opts, scratch, plant)?,
                _ => emulator_spec(opts, scratch, plant)?,
            };
            if let Some(dir) = bin_dir {
                emulator.program = sibling_in(dir, "pliant")?;
            }
            out.push(emulator);
        }
        let mut args = opts.robot.to_args();
        args.push("--timing".into());
        args.push(opts.timing.as_str().into());
        if let Some((_, file)) = configs.iter().find(|(n, _)| n == name) {
            args.push("--config".into());
            args.push(file.display().to_string());
        }
        if let Some(cpu) = opts.pin {
            args.push("--pin".into());
            args.push(cpu.to_string());
        }
        if let Some(p) = opts.fifo {
            args.push("--fifo".into());
            args.push(p.to_string());
        }
        if opts.mlock {
            args.push("--mlock".into());
        }
        for (n, extra) in &opts.extra {
            if n == name {
                args.extend(extra.iter().cloned());
            }
        }
        let program = match &opts.controller_cmd {
            Some(cmd) if name == "controller" => controller_program(cmd)?,
            _ => match bin_dir {
                Some(dir) => sibling_in(dir, name)?,
                None => sibling(name)?,
            },
        };
        out.push(ProcessSpec {
            name: name.to_string(),
            program,
            args,
        });
    }
    Ok(out)
}
