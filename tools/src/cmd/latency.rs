//! `pliant latency`: per-hop and end-to-end latency of a running system,
//! and `pliant latency bench`, the transport benchmark. See
//! [`latency`] for what is measured and the JSON schemas.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use latency::{attach, stats};
use system::TargetArgs;

#[path = "latency_bench.rs"]
mod bench;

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
    Bench(bench::BenchArgs),
    /// The answering side of the bench (started by `bench` itself).
    #[command(hide = true)]
    Echo(bench::EchoArgs),
}

/// Run `pliant latency`: 0 measured, 1 no system / bad option / failure.
pub fn run(a: LatencyArgs) -> ExitCode {
    let r = match &a.command {
        None => attach_run(&a),
        Some(LatencyCommand::Bench(b)) => bench::run(b),
        Some(LatencyCommand::Echo(e)) => bench::echo(e),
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
pub(super) fn progress_bar(what: &str) -> ProgressBar {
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
        std::fs::write(p, tools::latency_plot::svg(&title, &series)?)
            .with_context(|| format!("cannot write --plot {}", p.display()))?;
        println!("wrote {}", p.display());
    }
    Ok(())
}
