//! `pliant swap-hal`: replace the running HAL under a running controller and
//! report what the swap cost (see [`system::swap`] for the handover and for
//! who starts the new HAL: a supervising `pliant up`, or this command, in a
//! session of its own with its output to a log file it names).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Args;
use node::TimingMode;

use system::TargetArgs;
use system::swap::{SwapEvent, SwapRequest, swap_hal};

/// `pliant swap-hal`.
#[derive(Debug, Args)]
pub struct SwapHalArgs {
    #[command(flatten)]
    robot: TargetArgs,
    /// Backend of the new HAL: a `hal --backend` value (registered in
    /// `hal_node::BACKENDS`, or in the supervising `pliant up --hal-cmd`
    /// program).
    #[arg(long, value_name = "BACKEND")]
    to: String,
    /// Timing mode of the running system; used only when swap-hal starts the
    /// HAL itself (a supervising `pliant up` uses its own).
    #[arg(long, value_enum, default_value_t = TimingMode::Lockstep)]
    timing: TimingMode,
    /// Start the new HAL detached even if a `pliant up` supervises.
    #[arg(long)]
    detached: bool,
    /// Log file of a detached HAL (default: a new file in the temp dir).
    #[arg(long, value_name = "FILE")]
    log: Option<PathBuf>,
    /// Give up when the swap has not completed within this long, s.
    #[arg(long, value_name = "S", default_value_t = 20,
          value_parser = clap::value_parser!(u64).range(1..=3600))]
    timeout: u64,
    /// Backend options for the new HAL, after `--` (e.g. `-- --watchdog 10`).
    #[arg(last = true, value_name = "HAL_ARGS")]
    hal_args: Vec<String>,
}

/// Run `pliant swap-hal`.
pub fn run(a: SwapHalArgs) -> ExitCode {
    match swap(a) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pliant swap-hal: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn swap(a: SwapHalArgs) -> anyhow::Result<()> {
    let req = SwapRequest {
        target: a.robot,
        to: a.to,
        timing: a.timing,
        detached: a.detached,
        log: a.log,
        timeout: Duration::from_secs(a.timeout),
        hal_args: a.hal_args,
    };
    let r = swap_hal(&req, |event| match event {
        SwapEvent::Supervised => {
            eprintln!("pliant swap-hal: asked the supervising pliant up to start the new HAL")
        }
        SwapEvent::Detached { pid, log } => {
            eprintln!(
                "pliant swap-hal: started hal pid {pid} detached (backend {}), log {}",
                req.to,
                log.display()
            );
            println!("pid={pid} log={}", log.display());
        }
    })?;
    eprintln!(
        "pliant swap-hal: HAL {:#018x} -> {:#018x}: {} control periods without a command, largest torque step {:.4} Nm (steady step {:.4} Nm), brakes engaged: {}, largest link deviation {:.2e} rad",
        r.old_instance_id,
        r.new_instance_id,
        r.lost_periods,
        r.torque_step_nm,
        r.steady_step_nm,
        if r.brakes_engaged { "yes" } else { "no" },
        r.max_link_deviation_rad
    );
    println!("{}", r.line());
    Ok(())
}
