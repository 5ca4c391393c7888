//! `pliant replay`: repeat a lockstep recording and compare (see
//! [`tools::replay`]).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use system::TargetArgs;
use tools::replay::{self, ReplayOptions};

/// `pliant replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The recording (`pliant record` of a lockstep system).
    #[arg(value_name = "FILE.mcap")]
    input: PathBuf,
    /// The replay's own recording (default: FILE.replay.mcap next to FILE).
    #[arg(long, value_name = "FILE.mcap")]
    out: Option<PathBuf>,
    /// Namespace of the replayed system (default: the recording's); it
    /// runs under an iceoryx2 prefix of its own (PLIANT_IOX2_PREFIX or
    /// --iceoryx2-prefix to choose), so a running system is not disturbed.
    #[arg(long, value_name = "NAME")]
    ns: Option<String>,
    /// iceoryx2 prefix of the replayed system.
    #[arg(long, value_name = "PREFIX", env = "PLIANT_IOX2_PREFIX")]
    iceoryx2_prefix: Option<String>,
}

/// Run `pliant replay`: exit 0 when the replay equals the recording.
pub fn run(a: ReplayArgs) -> ExitCode {
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| a.input.with_extension("replay.mcap"));
    let prefix = a
        .iceoryx2_prefix
        .clone()
        .unwrap_or_else(|| format!("preplay{}_", std::process::id()));
    let robot = TargetArgs {
        robot: robots::DEFAULT_ROBOT.to_string(),
        ns: a.ns.clone(),
        iceoryx2_config: None,
        iceoryx2_prefix: Some(prefix),
    };
    // Gives the prefix back once the replay's processes and nodes are gone.
    let owned = match robot.iceoryx2() {
        Ok(cfg) => wire::ipc::PrefixGuard::new(&cfg),
        Err(e) => {
            eprintln!("pliant replay: error: {e:#}");
            return ExitCode::from(2);
        }
    };
    let r = replay::replay(&ReplayOptions {
        input: a.input.clone(),
        out,
        robot,
    });
    drop(owned);
    let r = match r {
        Ok(r) => r,
        Err(e) => {
            eprintln!("pliant replay: error: {e:#}");
            return ExitCode::from(1);
        }
    };
    println!(
        "{:<22} {:>9} {:>9} {:>9}",
        "channel", "original", "replay", "equal"
    );
    for c in &r.channels {
        println!(
            "{:<22} {:>9} {:>9} {:>9}",
            c.service, c.original, c.replay, c.equal
        );
    }
    let (t0, t1) = r.window_ns;
    let messages: usize = r.channels.iter().map(|c| c.original).sum();
    println!(
        "replay: identical={} messages={messages} setpoints={} wrenches={} window_s={:.3}..{:.3} out={}",
        r.identical(),
        r.setpoints,
        r.wrenches,
        t0 as f64 * 1e-9,
        t1 as f64 * 1e-9,
        r.out.display()
    );
    if let Some(d) = &r.first_difference {
        eprintln!("pliant replay: the replay differs: {d}");
    }
    if r.identical() {
        println!(
            "the replay equals the recording bit for bit on every loop channel (wall-clock fields excluded: {})",
            replay::WALL_CLOCK_FIELDS.join(", ")
        );
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}
