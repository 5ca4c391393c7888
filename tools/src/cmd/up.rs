//! `pliant up`: start plant, HAL and controller as separate processes, show
//! their state, stop all cleanly on Ctrl-C or when one dies.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Args;
use hal::runtime::TimingMode;
use hal::wire::{ControlMode, ControllerState};

use tools::client::RobotArgs;
use tools::supervise::{Outcome, Supervisor, stop_flag};
use tools::system::{SystemOptions, plan};

/// `pliant up`.
#[derive(Debug, Args)]
pub struct UpArgs {
    #[command(flatten)]
    robot: RobotArgs,
    /// Lockstep: the plant advances one period per command (deterministic; the default).
    #[arg(long, conflicts_with = "realtime")]
    lockstep: bool,
    /// Real time: the HAL ticks on absolute 1 kHz deadlines.
    #[arg(long)]
    realtime: bool,
    /// System configuration file (TOML tables `controller`, `plant`, `hal`).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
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
}

/// Run `pliant up`.
pub fn run(a: UpArgs) -> ExitCode {
    match up(a) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("pliant up: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn up(a: UpArgs) -> anyhow::Result<ExitCode> {
    let timing = if a.realtime {
        TimingMode::Realtime
    } else {
        TimingMode::Lockstep
    };
    let opts = SystemOptions {
        robot: a.robot.clone(),
        timing,
        config: a.config.clone(),
        pin: a.pin,
        fifo: a.fifo,
        mlock: a.mlock,
        extra: Vec::new(),
    };
    let scratch = tempfile::tempdir()?;
    let specs = plan(&opts, scratch.path())?;
    let stop = stop_flag()?;
    let mut sup = Supervisor::start(&specs, Duration::from_millis(150), false)?;
    eprintln!(
        "pliant up: robot '{}', {} mode",
        a.robot.robot,
        timing.as_str()
    );
    for (name, pid) in sup.pids() {
        eprintln!("  {name:<11} pid {pid}");
    }
    let client = a.robot.connect("pliant-up")?;
    let status = client.status()?;
    let mut last_print = Instant::now();
    let outcome = sup.run_until(&stop, a.restart, |_| {
            let mut latest = None;
            while let Ok(Some(s)) = status.take_next() {
                latest = Some(s);
            }
            if let Some(s) = latest {
                if !a.quiet && last_print.elapsed() >= Duration::from_secs(1) {
                    last_print = Instant::now();
                    let state = ControllerState::from_code("status", s.state).map(|x| format!("{x:?}")).unwrap_or_else(|_| "?".into());
                    let mode = ControlMode::from_code("status", s.mode).map(|x| format!("{x:?}")).unwrap_or_else(|_| "?".into());
                    eprintln!(
                        "  t = {:9.3} s  controller {state:<17} {mode:<5}  commands {:>9}  compute {:>6.2} µs  HAL {:x}",
                        s.device_time_ns as f64 * 1e-9,
                        s.commands,
                        s.compute_ns as f64 * 1e-3,
                        s.hal_instance_id
                    );
                }
            }
    })?;
    match outcome {
        Outcome::Requested => {
            eprintln!("pliant up: stopped on request; all processes stopped");
            Ok(ExitCode::SUCCESS)
        }
        Outcome::Died { name, status } => {
            eprintln!("pliant up: {name} exited ({status}); stopped the others");
            Ok(ExitCode::from(1))
        }
    }
}
