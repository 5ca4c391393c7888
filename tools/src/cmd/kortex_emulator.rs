//! `pliant kortex-emulator`: an emulated Kinova Gen3 serving the Kortex
//! protocol (TCP sessions/configuration, UDP `BaseCyclic` refresh) on
//! loopback, backed by the `sim-plant` physics: an embedded plant (one
//! period per refresh, the default) or, with `--plant iceoryx2`, the
//! running `sim-plant` process of `--robot` (the same arm a sim HAL drives,
//! so `pliant swap-hal` can switch between the two).
//!
//! Prints one line to stderr with the bound addresses and the physics served
//! (`kortex-emulator: tcp 127.0.0.1:P udp 127.0.0.1:Q …`), runs until
//! SIGINT/SIGTERM, then prints a summary. Exit 0 on a signal, 1 on a
//! start-up error (bridge: also when no sim-plant answers).

use std::net::IpAddr;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use kortex_emulator::{Emulator, EmulatorConfig, EmulatorStats, Faults, PhysicsSource};
use system::TargetArgs;

/// Where the emulated arm's physics come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum PlantKind {
    /// A plant inside the emulator (one period per refresh).
    #[default]
    Embedded,
    /// The running `sim-plant` process of --robot, over iceoryx2.
    Iceoryx2,
}

/// Serve an emulated Gen3 over the Kortex protocol (loopback only by default).
#[derive(Debug, Args)]
pub struct KortexEmulatorArgs {
    /// Address to bind; anything but loopback needs --allow-remote.
    #[arg(long, default_value = "127.0.0.1")]
    pub address: IpAddr,
    /// TCP port (sessions, configuration); 0 = any free port.
    #[arg(long, default_value_t = 10_000)]
    pub tcp_port: u16,
    /// UDP port (the cyclic refresh); 0 = any free port.
    #[arg(long, default_value_t = 10_001)]
    pub udp_port: u16,
    /// Allow binding a non-loopback address (the emulator has no
    /// authentication worth the name).
    #[arg(long)]
    pub allow_remote: bool,
    /// Physics: `embedded` (default) or `iceoryx2` (bridge to the running
    /// `sim-plant` of --robot; it must be running in the same iceoryx2
    /// prefix).
    #[arg(long, value_enum, default_value_t = PlantKind::Embedded)]
    pub plant: PlantKind,
    /// The robot namespace of `--plant iceoryx2`.
    #[command(flatten)]
    pub robot: TargetArgs,
    /// Start pose, rad, comma-separated (default: the Gen3 home pose);
    /// embedded physics only.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub q0: Option<Vec<f64>>,
    /// Plant parameters (sim-plant TOML); default: the Gen3's. With
    /// `--plant iceoryx2` only the torque constants are used.
    #[arg(long)]
    pub plant_config: Option<std::path::PathBuf>,
    /// Drop the reply to every K-th refresh.
    #[arg(long, value_name = "K")]
    pub drop_every: Option<u64>,
    /// Send the reply to every K-th refresh late (after the next one).
    #[arg(long, value_name = "K")]
    pub late_every: Option<u64>,
    /// Send the reply to every K-th refresh truncated.
    #[arg(long, value_name = "K")]
    pub corrupt_every: Option<u64>,
    /// Stop answering refreshes after N (TCP keeps answering).
    #[arg(long, value_name = "N")]
    pub stop_after: Option<u64>,
    /// Once bound, write the ports as `tcp=P udp=Q` to FILE (written to a
    /// temporary name and renamed, so a reader never sees half a file):
    /// how `pliant up --hal kortex-emulated` learns ephemeral ports.
    #[arg(long, value_name = "FILE")]
    pub ports_file: Option<std::path::PathBuf>,
}

/// Runs the emulator until a signal.
pub fn run(args: KortexEmulatorArgs) -> ExitCode {
    match serve(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Start-up errors of the library already name the command.
            let msg = format!("{e:#}");
            match msg.strip_prefix("kortex-emulator: ") {
                Some(m) => wire::log_line!("kortex-emulator: {m}"),
                None => wire::log_line!("kortex-emulator: {msg}"),
            }
            ExitCode::from(1)
        }
    }
}

fn serve(args: KortexEmulatorArgs) -> Result<()> {
    let (config, serving) = emulator_config(&args)?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("signal handler")?;
    }
    let emu = Emulator::start(config)?;
    wire::log_line!(
        "kortex-emulator: tcp {} udp {} (emulated Gen3, {} joints, {serving})",
        emu.tcp_addr(),
        emu.udp_addr(),
        emu.n_joints()
    );
    // Embedded: the link start pose; bridge: the plant's motor position now.
    let q_start = emu.true_q();
    if let Some(path) = &args.ports_file {
        emu.write_ports(path)
            .with_context(|| format!("--ports-file {}", path.display()))?;
    }
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let s = emu.stats();
    let drift = emu
        .true_q()
        .iter()
        .zip(&q_start)
        .map(|(q, q0)| (q - q0).abs())
        .fold(0.0, f64::max);
    emu.stop();
    wire::log_line!("kortex-emulator: stopped: {}", summary(&s, drift));
    Ok(())
}

/// The emulator the arguments describe, checked, and a phrase for the
/// physics it serves.
fn emulator_config(args: &KortexEmulatorArgs) -> Result<(EmulatorConfig, String)> {
    if !args.address.is_loopback() && !args.allow_remote {
        bail!(
            "--address {} is not a loopback address: accepted 127.0.0.0/8 or ::1 (or pass --allow-remote)",
            args.address
        );
    }
    for (name, v) in [
        ("--drop-every", args.drop_every),
        ("--late-every", args.late_every),
        ("--corrupt-every", args.corrupt_every),
    ] {
        if v == Some(0) {
            bail!("{name} = 0: accepted >= 1");
        }
    }
    let pkg = args.robot.package()?;
    let model = system::config::package_model(&pkg)?;
    let base = system::config::package_config(&pkg, &model)?.plant;
    let params = match &args.plant_config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("--plant-config {}", path.display()))?;
            base.merged_with_toml(&text)
                .with_context(|| format!("--plant-config {}", path.display()))?
        }
        None => base,
    };
    let physics = match args.plant {
        PlantKind::Embedded => PhysicsSource::Embedded,
        PlantKind::Iceoryx2 => {
            if args.q0.is_some() {
                bail!(
                    "--q0 with --plant iceoryx2: the running sim-plant has its own pose (give --q0 to sim-plant, or use --plant embedded)"
                );
            }
            PhysicsSource::bridge(
                args.robot.namespace().context("--robot")?,
                args.robot
                    .iceoryx2()
                    .context("--iceoryx2-config/--iceoryx2-prefix")?,
            )
        }
    };
    let serving = physics.to_string();
    let q0 = args.q0.clone().unwrap_or_else(|| pkg.robot.home.clone());
    let config = EmulatorConfig {
        address: args.address,
        tcp_port: args.tcp_port,
        udp_port: args.udp_port,
        physics,
        params,
        q0,
        faults: Faults {
            drop_every: args.drop_every,
            late_every: args.late_every,
            corrupt_every: args.corrupt_every,
            stop_after: args.stop_after,
        },
        // Nobody reads the log of the command: keep none (no allocation).
        log_capacity: 0,
        ..EmulatorConfig {
            model,
            ..EmulatorConfig::gen3_loopback()
        }
    };
    Ok((config, serving))
}

/// The stop summary: the emulator's counters and the largest joint drift
/// from the start pose, rad.
fn summary(s: &EmulatorStats, drift: f64) -> String {
    let faulted = if s.faulted {
        ", FAULTED (following error)"
    } else {
        ""
    };
    format!("{s}, max |q - q0| = {drift:.4} rad{faulted}")
}
