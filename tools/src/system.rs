//! The plan of a running system: which three processes, with which
//! arguments, from one optional system configuration file.
//!
//! A system file is TOML with up to three tables, each handed to its process
//! as that process's own configuration:
//!
//! ```toml
//! [controller]   # controller TOML (gains, dt, extensions), over the Gen3 defaults
//! [plant]        # sim-plant TOML
//! [hal]          # hal TOML
//! ```

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use hal::runtime::TimingMode;

use crate::client::RobotArgs;
use crate::supervise::{ProcessSpec, sibling};

/// The three processes in start order.
pub const PROCESSES: [&str; 3] = ["sim-plant", "hal", "controller"];

/// Everything that shapes a system run.
#[derive(Debug, Clone)]
pub struct SystemOptions {
    /// Namespace and iceoryx2 settings.
    pub robot: RobotArgs,
    /// Lockstep or real time.
    pub timing: TimingMode,
    /// System configuration file (tables `controller`, `plant`, `hal`).
    pub config: Option<PathBuf>,
    /// Pin every loop process to this CPU (cross-CPU wake-ups cost 30-35 µs here).
    pub pin: Option<usize>,
    /// SCHED_FIFO priority for every loop process.
    pub fifo: Option<u8>,
    /// mlockall in every loop process.
    pub mlock: bool,
    /// Extra arguments per process (name, args).
    pub extra: Vec<(String, Vec<String>)>,
}

/// Split a system file into one file per process in `dir`; returns the
/// per-process paths (absent tables give `None`).
pub fn split_config(path: &Path, dir: &Path) -> Result<Vec<(String, PathBuf)>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read --config {}", path.display()))?;
    let table: toml::Table = toml::from_str(&text)
        .with_context(|| format!("--config {} is not valid TOML", path.display()))?;
    let mut out = Vec::new();
    for (key, value) in table {
        let proc_name = match key.as_str() {
            "controller" => "controller",
            "plant" => "sim-plant",
            "hal" => "hal",
            other => bail!(
                "--config {}: unknown table '{other}' (accepted: controller, plant, hal)",
                path.display()
            ),
        };
        let toml::Value::Table(t) = value else {
            bail!("--config {}: '{key}' must be a table", path.display());
        };
        let file = dir.join(format!("{proc_name}.toml"));
        std::fs::write(&file, toml::to_string(&t)?)?;
        out.push((proc_name.to_string(), file));
    }
    Ok(out)
}

/// The processes to start, in order (plant, HAL, controller).
pub fn plan(opts: &SystemOptions, scratch: &Path) -> Result<Vec<ProcessSpec>> {
    let configs = match &opts.config {
        Some(p) => split_config(p, scratch)?,
        None => Vec::new(),
    };
    let mut out = Vec::new();
    for name in PROCESSES {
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
        out.push(ProcessSpec {
            name: name.to_string(),
            program: sibling(name)?,
            args,
        });
    }
    Ok(out)
}
