//! `pliant latency`: per-hop and end-to-end latency of a running system,
//! and `pliant latency bench`, the transport benchmark. See
//! [`tools::latency`] for what is measured and the JSON schemas.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use system::TargetArgs;
use tools::latency::{self, BenchOptions, attach, stats};

/// `pliant latency`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct LatencyArgs {
    #[command(subcommand)]
    command: Option<LatencyCommand>,
    #[command(flatten)]
    robot: TargetArgs,
    /// How long to measure, s (0 < S <= 3600).
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    duration: f64,
    /// Also write the figures as JSON (schema pliant-latency/v1).
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write the latency histograms as SVG (log-log).
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
enum LatencyCommand {
    /// Transport benchmark: two processes in ping-pong over Pliant's ports
    /// and over plain iceoryx2, plus a 1 kHz timer baseline.
    Bench(BenchArgs),
    /// The answering side of the bench (started by `bench` itself).
    #[command(hide = true)]
    Echo(EchoArgs),
}

/// `pliant latency bench`.
#[derive(Debug, Args)]
struct BenchArgs {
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
struct EchoArgs {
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

/// Run `pliant latency`: 0 measured, 1 no system / bad option / failure.
pub fn run(a: LatencyArgs) -> ExitCode {
    let r = match &a.command {
        None => attach_run(&a),
        Some(LatencyCommand::Bench(b)) => bench_run(b),
        Some(LatencyCommand::Echo(e)) => {
            latency::bench::echo(&e.prefix, &e.rt.options(e.iterations)).map_err(Into::into)
        }
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pliant latency: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// A progress bar on stderr, hidden when stderr is not a terminal.
fn progress_bar(what: &str) -> ProgressBar {
    let target = if std::io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let pb = ProgressBar::with_draw_target(Some(1000), target);
    if let Ok(style) = ProgressStyle::with_template("{msg} [{bar:40}] {percent:>3}% {elapsed}") {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(what.to_string());
    pb
}

fn attach_run(a: &LatencyArgs) -> Result<()> {
    if !(a.duration > 0.0 && a.duration <= 3600.0) {
        bail!(
            "argument '--duration' = {} is out of range: accepted 0 < S <= 3600",
            a.duration
        );
    }
    let pb = progress_bar("measuring");
    let m = attach::measure(&a.robot, Duration::from_secs_f64(a.duration), |f| {
        pb.set_position((f * 1000.0) as u64)
    });
    pb.finish_and_clear();
    let m = m?;
    let r = &m.report;
    let w = &r.window;
    println!(
        "pliant latency: robot '{}', {:.2} s, sensor seq {}..={} ({} cycles, {} seen, {} lost), nominal period {:.0} µs",
        r.robot,
        r.duration_s,
        w.sensor_seq_first,
        w.sensor_seq_last,
        w.cycles,
        w.sensors_seen,
        w.sensors_lost,
        w.period_nominal_ns as f64 * 1e-3
    );
    let lw = 27;
    println!("{}", stats::header(lw));
    for (label, s) in attach::table_rows(&r.metrics) {
        println!("{}", stats::row(label, lw, s));
    }
    println!(
        "jitter reference: {} period {:.1} µs; deadline misses {} (longest run of consecutive misses {}, held commands seen {})",
        r.metrics.jitter_reference,
        r.metrics.jitter_reference_ns as f64 * 1e-3,
        r.deadline_misses.count,
        r.deadline_misses.longest_run,
        r.deadline_misses.held_commands_seen
    );
    if let Some(p) = &a.json {
        std::fs::write(p, serde_json::to_string_pretty(r)? + "\n")
            .with_context(|| format!("cannot write --json {}", p.display()))?;
        println!("wrote {}", p.display());
    }
    if let Some(p) = &a.plot {
        let series: Vec<_> = m.histograms.iter().map(|(k, h)| (*k, h)).collect();
        let title = format!("pliant latency, robot '{}', {} cycles", r.robot, w.cycles);
        std::fs::write(p, latency::plot::svg(&title, &series)?)
            .with_context(|| format!("cannot write --plot {}", p.display()))?;
        println!("wrote {}", p.display());
    }
    Ok(())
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

fn bench_run(b: &BenchArgs) -> Result<()> {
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
