//! `pliant view`: a running namespace, live, in Foxglove (see
//! [`tools::view`]).

use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Args;

use system::TargetArgs;
use tools::view::{self, ViewOptions};

/// `pliant view`.
#[derive(Debug, Args)]
pub struct ViewArgs {
    #[command(flatten)]
    robot: TargetArgs,
    /// TCP port of the Foxglove WebSocket server (0: any free one, printed).
    #[arg(long, default_value_t = 8765, value_name = "P")]
    port: u16,
    /// Address to listen on: loopback by default; 0.0.0.0 serves every
    /// network interface (anyone who reaches it sees the robot's data).
    #[arg(long, default_value = "127.0.0.1", value_name = "ADDR")]
    bind: String,
    /// Write the Foxglove layout for this namespace and robot (plots of
    /// positions against the setpoint, torques, friction observer,
    /// latency) to FILE and exit.
    #[arg(long, value_name = "FILE.json")]
    layout: Option<PathBuf>,
    /// How long to wait for the first sensor sample of the system, s.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    wait: f64,
    /// No per-second line on stderr.
    #[arg(long)]
    quiet: bool,
}

/// Run `pliant view`.
pub fn run(a: ViewArgs) -> ExitCode {
    if let Some(path) = &a.layout {
        return match view::write_layout(&a.robot, path) {
            Ok(()) => {
                println!(
                    "{}: Foxglove layout; in Foxglove: Layouts > Import from file",
                    path.display()
                );
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("pliant view: error: {e:#}");
                ExitCode::from(1)
            }
        };
    }
    if !(a.wait > 0.0 && a.wait <= 3600.0) {
        eprintln!(
            "pliant view: error: --wait {}: accepted 0 < S <= 3600 (s)",
            a.wait
        );
        return ExitCode::from(2);
    }
    let opts = ViewOptions {
        robot: a.robot,
        bind: a.bind,
        port: a.port,
        first_sample: Duration::from_secs_f64(a.wait),
    };
    let quiet = a.quiet;
    let result = view::view(
        &opts,
        |l| {
            println!(
                "view: url={} port={} channels={}",
                l.url(),
                l.port,
                l.topics.len()
            );
            println!(
                "Open it in Foxglove: Open connection > Foxglove WebSocket > {}; \
                 plots: `pliant view --layout pliant.json`, then Layouts > Import from file.",
                l.url()
            );
            println!("Ctrl-C stops.");
            let _ = std::io::stdout().flush();
        },
        move |t| {
            if !quiet {
                eprintln!(
                    "pliant view: {} samples/s taken, {} messages/s sent, {} client(s)",
                    t.taken, t.sent, t.clients
                );
            }
        },
    );
    match result {
        Ok(f) => {
            println!("view: stopped taken={} sent={}", f.taken, f.sent);
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("pliant view: error: {e:#}");
            ExitCode::from(1)
        }
    }
}
