//! `pliant latency bench`: two processes in ping-pong over Pliant's ports
//! and over plain iceoryx2, plus a 1 kHz timer baseline (and `echo`, its
//! answering side). See [`latency::bench`].

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use latency::{BenchOptions, stats};

use super::progress_bar;

/// `pliant latency bench`.
#[derive(Debug, Args)]
pub(super) struct BenchArgs {
    #[command(flatten)]
    rt: RtArgs,
    /// Recorded round trips per mode and transport, and timer wake-ups
    /// (paced mode and timer take 1 ms each).
    #[arg(long, default_value_t = 10_000, value_name = "N",
          value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    iterations: u64,
    /// Also write the figures as JSON (schema pliant-latency-bench/v1).
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub(super) struct EchoArgs {
    #[command(flatten)]
    rt: RtArgs,
    #[arg(long)]
    prefix: String,
    #[arg(long)]
    iterations: u64,
}

#[derive(Debug, Args)]
struct RtArgs {
    /// SCHED_FIFO priority for both processes (1-99).
    #[arg(long, value_name = "PRIO", value_parser = clap::value_parser!(u8).range(1..=99))]
    fifo: Option<u8>,
    /// Pin both processes to this CPU (busy-poll mode is then skipped).
    #[arg(long, value_name = "CPU")]
    pin: Option<usize>,
    /// mlockall in both processes.
    #[arg(long)]
    mlock: bool,
}

impl RtArgs {
    fn options(&self, iterations: u64) -> BenchOptions {
        BenchOptions {
            iterations,
            fifo: self.fifo,
            pin: self.pin,
            mlock: self.mlock,
        }
    }
}

/// The answering side, started by `bench` itself.
pub(super) fn echo(e: &EchoArgs) -> Result<()> {
    latency::bench::echo(&e.prefix, &e.rt.options(e.iterations)).map_err(Into::into)
}

fn ratio_row(label: &str, lw: usize, r: &latency::bench::Ratio) -> String {
    let mut out = format!("{label:<lw$} {:>9}", "");
    for v in [r.min, r.p50, r.p90, r.p99, r.p99_9, r.p99_99, r.max] {
        match v {
            Some(x) => out.push_str(&format!(" {:>8.2}x", x)),
            None => out.push_str(&format!(" {:>9}", "-")),
        }
    }
    out
}

pub(super) fn run(b: &BenchArgs) -> Result<()> {
    let opts = b.rt.options(b.iterations);
    let pb = progress_bar("bench");
    let r = latency::bench::run(&opts, |f| pb.set_position((f * 1000.0) as u64));
    pb.finish_and_clear();
    let r = r?;
    println!(
        "pliant latency bench: {} recorded round trips per mode and transport; ping Sensors {} B, pong Torques {} B; 2 processes; pin {}, SCHED_FIFO {}, mlockall {}; iceoryx2 prefix {}",
        r.iterations,
        r.ping_bytes,
        r.pong_bytes,
        r.pin.map_or("none".into(), |c| format!("CPU {c}")),
        r.fifo.map_or("no".into(), |p| format!("prio {p}")),
        if r.mlock { "yes" } else { "no" },
        r.iceoryx2_prefix
    );
    let lw = 34;
    println!("{}", stats::header(lw));
    for c in &r.cases {
        let what = format!("{} {}", c.mode, c.measure);
        println!(
            "{}",
            stats::row(&format!("{what}, pliant"), lw, c.pliant.as_ref())
        );
        println!(
            "{}",
            stats::row(&format!("{what}, raw iceoryx2"), lw, c.raw.as_ref())
        );
        if let Some(ratio) = &c.ratio {
            println!(
                "{}",
                ratio_row(&format!("{what}, ratio pliant/raw"), lw, ratio)
            );
        }
    }
    println!(
        "{}",
        stats::row(
            "timer 1 kHz wake-up lateness",
            lw,
            r.timer_lateness.as_ref()
        )
    );
    for s in &r.skipped {
        println!("skipped {s}");
    }
    if !r.leftover_files.is_empty() {
        println!(
            "warning: files left under the prefix: {:?}",
            r.leftover_files
        );
    }
    if let Some(p) = &b.json {
        std::fs::write(p, serde_json::to_string_pretty(&r)? + "\n")
            .with_context(|| format!("cannot write --json {}", p.display()))?;
        println!("wrote {}", p.display());
    }
    Ok(())
}
