//! `pliant franka-emulator`: an emulated Franka arm serving Franka's
//! research interface (protocol 5 or 10) at `--address` on TCP 1337 and
//! UDP, its physics the plant of `--robot` (the Panda package by default):
//! what libfranka and the `franka` HAL backend connect to without a robot.
//!
//! Prints one line to stderr with the bound address and the protocol
//! (`franka-emulator: tcp 127.0.0.2:1337 protocol 10 …`), runs until
//! SIGINT/SIGTERM, then prints a summary. Exit 0 on a signal, 1 on a
//! start-up error.

use std::net::IpAddr;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;
use franka_emulator::{DEFAULT_MAX_MISSED, Emulator, EmulatorConfig, EmulatorStats};
use hal_franka::{COMMAND_PORT, Version};

/// Serve an emulated Franka arm over Franka's research interface.
#[derive(Debug, Args)]
pub struct FrankaEmulatorArgs {
    /// Address to bind: any of 127.0.0.0/8 (libfranka always connects to
    /// port 1337, so emulators side by side take distinct addresses);
    /// anything but loopback needs --allow-remote.
    #[arg(long, default_value = "127.0.0.1")]
    pub address: IpAddr,
    /// TCP port; libfranka connects to 1337 only (0 = any free port, for
    /// Pliant's own backend).
    #[arg(long, default_value_t = COMMAND_PORT)]
    pub port: u16,
    /// Protocol version served: 5 (libfranka 0.9.x, the Panda) or 10
    /// (libfranka 0.18 to 0.21, the FR3).
    #[arg(long, value_name = "VERSION", default_value = "10")]
    pub protocol: Version,
    /// The robot: a built-in name (panda) or a robot package folder; its
    /// plant is the arm, its model the robot's own compensation. 7 joints.
    #[arg(long, value_name = "NAME|DIR", default_value = "panda")]
    pub robot: String,
    /// Start pose, rad, comma-separated (default: the package's home pose).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub q0: Option<Vec<f64>>,
    /// States in a row without a command (1 ms each) that stop a motion
    /// with the communication_constraints_violation reflex, >= 1.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_MAX_MISSED)]
    pub max_missed: u32,
    /// Allow binding a non-loopback address (the emulator has no
    /// authentication).
    #[arg(long)]
    pub allow_remote: bool,
}

/// Runs the emulator until a signal.
pub fn run(args: FrankaEmulatorArgs) -> ExitCode {
    match serve(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let msg = format!("{e:#}");
            match msg.strip_prefix("franka-emulator: ") {
                Some(m) => wire::log_line!("franka-emulator: {m}"),
                None => wire::log_line!("franka-emulator: {msg}"),
            }
            ExitCode::from(1)
        }
    }
}

fn serve(args: FrankaEmulatorArgs) -> Result<()> {
    let config = emulator_config(&args)?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("signal handler")?;
    }
    let v = config.protocol;
    let emu = Emulator::start(config)?;
    wire::log_line!(
        "franka-emulator: tcp {} protocol {v} ({}), robot {}, embedded sim-plant physics at 1 kHz ({})",
        emu.tcp_addr(),
        v.libfranka(),
        args.robot,
        if emu.realtime() {
            "clock thread SCHED_FIFO 80"
        } else {
            "clock thread at normal priority: SCHED_FIFO not permitted"
        }
    );
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let s = emu.stats();
    let q = emu.true_q();
    emu.stop();
    // The plant's truth, for whoever drove the arm to check against.
    wire::log_line!(
        "franka-emulator: stopped: {}; true q [{}] rad",
        summary(&s),
        q.iter()
            .map(|x| format!("{x:.6}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

fn emulator_config(args: &FrankaEmulatorArgs) -> Result<EmulatorConfig> {
    if !args.address.is_loopback() && !args.allow_remote {
        bail!(
            "--address {} is not a loopback address: accepted 127.0.0.0/8 or ::1 (or pass --allow-remote)",
            args.address
        );
    }
    if args.max_missed == 0 {
        bail!("--max-missed = 0: accepted >= 1 (periods of 1 ms)");
    }
    let pkg = robots::Package::resolve(&args.robot).context("--robot")?;
    let model = system::config::package_model(&pkg)?;
    if model.nq() != hal_franka::protocol::JOINTS {
        bail!(
            "--robot {}: {} joints driven; the Franka protocol carries 7",
            args.robot,
            model.nq()
        );
    }
    let params = system::config::package_config(&pkg, &model)?.plant;
    let q0 = args.q0.clone().unwrap_or_else(|| pkg.robot.home.clone());
    if q0.len() != model.nq() {
        bail!(
            "--q0 has {} values: accepted {} (one per joint, rad)",
            q0.len(),
            model.nq()
        );
    }
    Ok(EmulatorConfig {
        address: args.address,
        tcp_port: args.port,
        protocol: args.protocol,
        model,
        params,
        q0,
        max_missed: args.max_missed,
        log_capacity: 0,
    })
}

fn summary(s: &EmulatorStats) -> String {
    format!(
        "{} clients ({} refused for their version), {} states sent, {} commands in time, {} late, {} malformed, {} states unanswered in motions, {} motions, {} reflexes, {} recoveries, lowest success rate {:.3}",
        s.connects,
        s.refused_versions,
        s.states_sent,
        s.commands_in_time,
        s.commands_late,
        s.commands_malformed,
        s.states_missed,
        s.motions,
        s.reflexes,
        s.recoveries,
        s.min_success_rate
    )
}
