//! `pliant kortex-emulator`: an emulated Kinova Gen3 serving the Kortex
//! protocol (TCP sessions/configuration, UDP `BaseCyclic` refresh) on
//! loopback, backed by the `sim-plant` physics (one period per refresh).
//!
//! Prints one line to stderr with the bound addresses (`kortex-emulator:
//! tcp 127.0.0.1:P udp 127.0.0.1:Q …`), runs until SIGINT/SIGTERM, then
//! prints a summary. Exit 0 on a signal, 1 on a start-up error.

use std::net::IpAddr;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;
use model::Model;
use sim_plant::PlantParams;
use tools::kortex_emulator::{Emulator, EmulatorConfig, Faults, GEN3_Q0};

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
    /// Start pose, rad, comma-separated (default: the Gen3 home pose).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub q0: Option<Vec<f64>>,
    /// Plant parameters (sim-plant TOML); default: the Gen3's.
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
            eprintln!("kortex-emulator: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn serve(args: KortexEmulatorArgs) -> Result<()> {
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
    let params = match &args.plant_config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("--plant-config {}", path.display()))?;
            PlantParams::from_toml_str(&text)
                .with_context(|| format!("--plant-config {}", path.display()))?
        }
        None => PlantParams::gen3(),
    };
    let q0 = args.q0.clone().unwrap_or_else(|| GEN3_Q0.to_vec());
    let q_start = q0.clone();
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("signal handler")?;
    }
    let emu = Emulator::start(EmulatorConfig {
        address: args.address,
        tcp_port: args.tcp_port,
        udp_port: args.udp_port,
        params,
        q0,
        faults: Faults {
            drop_every: args.drop_every,
            late_every: args.late_every,
            corrupt_every: args.corrupt_every,
            stop_after: args.stop_after,
        },
        ..EmulatorConfig {
            model: Model::gen3(),
            ..EmulatorConfig::gen3_loopback()
        }
    })?;
    eprintln!(
        "kortex-emulator: tcp {} udp {} (emulated Gen3, sim-plant physics, one period per refresh)",
        emu.tcp_addr(),
        emu.udp_addr()
    );
    if let Some(path) = &args.ports_file {
        let tmp = path.with_extension("tmp");
        let text = format!(
            "tcp={} udp={}\n",
            emu.tcp_addr().port(),
            emu.udp_addr().port()
        );
        std::fs::write(&tmp, text)
            .and_then(|()| std::fs::rename(&tmp, path))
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
    eprintln!(
        "kortex-emulator: stopped: {} refreshes, {} replies, {} dropped, {} late, {} corrupted, {} malformed requests, {} refused, {} active periods, max |q - q0| = {:.4} rad{}",
        s.refreshes,
        s.replies,
        s.dropped,
        s.delayed,
        s.corrupted,
        s.malformed_requests,
        s.refused,
        s.active_periods,
        drift,
        if s.faulted {
            ", FAULTED (following error)"
        } else {
            ""
        }
    );
    Ok(())
}
