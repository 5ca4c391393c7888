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
use clap::{Args, ValueEnum};
use franka_emulator::PhysicsSource;
use franka_emulator::{DEFAULT_MAX_MISSED, Emulator, EmulatorConfig, EmulatorStats};
use hal_franka::{COMMAND_PORT, Version};
use system::TargetArgs;

/// Where the emulated arm's physics come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum PlantKind {
    /// A plant inside the emulator (one step per robot period).
    #[default]
    Embedded,
    /// The running `sim-plant` process of --robot, over iceoryx2 (the
    /// plant a `sim` HAL drives: what `pliant up --hal franka-emulated`
    /// runs, so that the HALs swap).
    Iceoryx2,
}

/// Serve an emulated Franka arm over Franka's research interface.
#[derive(Debug, Args)]
#[command(mut_arg("robot", |a| a.default_value("panda")))]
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
    /// The robot (default panda; a package of 7 joints): its plant is the
    /// arm, its model the robot's own compensation; with `--plant
    /// iceoryx2` the namespace and prefix of the running sim-plant.
    #[command(flatten)]
    pub robot: TargetArgs,
    /// Physics: `embedded` (default) or `iceoryx2` (the running
    /// `sim-plant` of --robot in the same iceoryx2 prefix).
    #[arg(long, value_enum, default_value_t = PlantKind::Embedded)]
    pub plant: PlantKind,
    /// Plant parameters (sim-plant TOML) over the package's: the friction
    /// the robot compensates, the stiffness (bridge: link side θ − τ_s/K).
    #[arg(long, value_name = "FILE")]
    pub plant_config: Option<std::path::PathBuf>,
    /// Once bound, write the ports as `tcp=P` and (serving a hand)
    /// `gripper=G` lines to FILE (written to a temporary name and renamed):
    /// how `pliant up --hal franka-emulated` learns ephemeral ports.
    #[arg(long, value_name = "FILE")]
    pub ports_file: Option<std::path::PathBuf>,
    /// Start pose, rad, comma-separated (default: the package's home pose;
    /// embedded physics only).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub q0: Option<Vec<f64>>,
    /// States in a row without a command (1 ms each) that stop a motion
    /// with the communication_constraints_violation reflex, >= 1.
    #[arg(long, value_name = "N", default_value_t = DEFAULT_MAX_MISSED)]
    pub max_missed: u32,
    /// The Franka Hand's TCP port (libfranka's Gripper connects to 1338;
    /// 0 = any free port).
    #[arg(long, value_name = "PORT", default_value_t = hal_franka::GRIPPER_PORT)]
    pub gripper_port: u16,
    /// No hand on this arm.
    #[arg(long)]
    pub no_gripper: bool,
    /// An object of this width between the fingers, m (0 ..= 0.08): what a
    /// grasp closes on (default: nothing there).
    #[arg(long, value_name = "M")]
    pub object_width: Option<f64>,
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
        "franka-emulator: tcp {} protocol {v} ({}), robot {}, {} at 1 kHz ({})",
        emu.tcp_addr(),
        v.libfranka(),
        args.robot.robot,
        match args.plant {
            PlantKind::Embedded => "embedded sim-plant physics",
            PlantKind::Iceoryx2 => "the running sim-plant over iceoryx2",
        },
        if emu.realtime() {
            "clock thread SCHED_FIFO 80"
        } else {
            "clock thread at normal priority: SCHED_FIFO not permitted"
        }
    );
    if let Some(addr) = emu.gripper_addr() {
        wire::log_line!(
            "franka-emulator: hand tcp {addr} (gripper protocol {}), {}",
            hal_franka::protocol::gripper::VERSION,
            match args.object_width {
                Some(w) => format!("an object of {w} m between the fingers"),
                None => "nothing between the fingers".to_string(),
            }
        );
    }
    if let Some(path) = &args.ports_file {
        write_ports(
            path,
            emu.tcp_addr().port(),
            emu.gripper_addr().map(|a| a.port()),
        )
        .with_context(|| format!("--ports-file {}", path.display()))?;
    }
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
    let pkg = args.robot.package().context("--robot")?;
    let model = system::config::package_model(&pkg)?;
    if model.nq() != hal_franka::protocol::JOINTS {
        bail!(
            "--robot {}: {} joints driven; the Franka protocol carries 7",
            args.robot.robot,
            model.nq()
        );
    }
    let mut params = system::config::package_config(&pkg, &model)?.plant;
    if let Some(path) = &args.plant_config {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("--plant-config {}", path.display()))?;
        params = params
            .merged_with_toml(&text)
            .with_context(|| format!("--plant-config {}", path.display()))?;
    }
    let object_width = match args.object_width {
        Some(w) if !(0.0..=franka_emulator::hand::MAX_WIDTH).contains(&w) => bail!(
            "--object-width {w} m: accepted 0 ..= {} m (the hand's opening)",
            franka_emulator::hand::MAX_WIDTH
        ),
        w => w,
    };
    let physics = match args.plant {
        PlantKind::Embedded => PhysicsSource::Embedded,
        PlantKind::Iceoryx2 => {
            if args.q0.is_some() {
                bail!(
                    "--q0 with --plant iceoryx2: the running sim-plant has its own pose (give --q0 to sim-plant, or use --plant embedded)"
                );
            }
            PhysicsSource::PlantBridge {
                robot: args.robot.namespace().context("--robot")?,
                iceoryx2: Box::new(
                    args.robot
                        .iceoryx2()
                        .context("--iceoryx2-config/--iceoryx2-prefix")?,
                ),
                startup: Duration::from_secs(5),
            }
        }
    };
    let q0 = args.q0.clone().unwrap_or_else(|| pkg.robot.home.clone());
    if q0.len() != model.nq() {
        bail!(
            "--q0 has {} values: accepted {} (one per joint, rad)",
            q0.len(),
            model.nq()
        );
    }
    // The robot's own model knows the arm, not what it carries: a payload
    // reaches it by SetLoad, as on a Franka arm.
    let mut bare = pkg.clone();
    bare.robot.payload = None;
    let robot_model = system::config::package_model(&bare)?;
    Ok(EmulatorConfig {
        address: args.address,
        tcp_port: args.port,
        protocol: args.protocol,
        robot_model,
        flange: pkg.robot.flange.clone(),
        model,
        params,
        q0,
        max_missed: args.max_missed,
        physics,
        gripper_port: (!args.no_gripper).then_some(args.gripper_port),
        object_width,
        // Nobody reads the log of the command: keep none (no allocation).
        log_capacity: 0,
    })
}

/// `tcp=P` to a temporary name, then renamed into place: a reader sees
/// the whole file or none.
fn write_ports(path: &std::path::Path, tcp: u16, gripper: Option<u16>) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp");
    let mut text = format!("tcp={tcp}\n");
    if let Some(g) = gripper {
        text.push_str(&format!("gripper={g}\n"));
    }
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path)
}

fn summary(s: &EmulatorStats) -> String {
    format!(
        "{} clients ({} refused for their version), {} states sent, {} commands in time, {} late, {} malformed, {} states unanswered in motions, {} motions, {} reflexes, {} recoveries, lowest success rate {:.3}, plant port busy {} periods, plant late {}",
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
        s.min_success_rate,
        s.plant_port_busy,
        s.plant_late
    )
}
