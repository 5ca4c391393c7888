//! `pliant record`: every service of a running namespace into one MCAP
//! file (see [`tools::record`]).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use system::TargetArgs;
use tools::record::{self, RecordOptions};

/// `pliant record`.
#[derive(Debug, Args)]
pub struct RecordArgs {
    #[command(flatten)]
    robot: TargetArgs,
    /// Device time to record, s (default: until Ctrl-C).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// The MCAP file written.
    #[arg(long, default_value = "pliant.mcap", value_name = "FILE.mcap")]
    out: PathBuf,
    /// Only these services (comma-separated, e.g. hal/sensors,status);
    /// default: every one.
    #[arg(long, value_delimiter = ',', value_name = "NAME,...")]
    services: Option<Vec<String>>,
}

/// Run `pliant record`.
pub fn run(a: RecordArgs) -> ExitCode {
    let (started, start_rx) = std::sync::mpsc::channel::<u64>();
    // Says when the window starts, so that a user (or a test) knows from
    // when on what they send is in the file.
    let say_start = std::thread::spawn(move || {
        if let Ok(t0) = start_rx.recv() {
            eprintln!(
                "pliant record: recording from device time {:.3} s",
                t0 as f64 * 1e-9
            );
        }
    });
    let opts = RecordOptions {
        before_start: None,
        started: Some(started),
        robot: a.robot,
        duration_s: a.duration,
        out: a.out,
        services: a.services,
    };
    let recorded = record::record(&opts);
    drop(opts);
    let _ = say_start.join();
    match recorded {
        Ok(r) => {
            println!("{:<40} {:>9} {:>6}", "channel", "messages", "lost");
            for c in &r.channels {
                println!(
                    "{:<40} {:>9} {:>6}",
                    c.service,
                    c.messages,
                    c.lost + c.unjoined
                );
            }
            let (a, b) = r.span_s.unwrap_or((0.0, 0.0));
            println!(
                "{}: {} messages, {} bytes, device time {a:.3}..{b:.3} s ({:?})",
                r.path.display(),
                r.messages,
                r.bytes,
                r.end
            );
            println!(
                "record: file={} messages={} lost={} bytes={} span_s={:.6}",
                r.path.display(),
                r.messages,
                r.lost,
                r.bytes,
                b - a
            );
            if r.lost > 0 {
                eprintln!(
                    "pliant record: {} samples were not taken (the recorder fell behind)",
                    r.lost
                );
                return ExitCode::from(1);
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("pliant record: error: {e:#}");
            ExitCode::from(1)
        }
    }
}
