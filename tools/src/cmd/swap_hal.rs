//! `pliant swap-hal`: replace the running HAL under a running controller and
//! report what the swap cost (see `tools::swap` for the handover).
//!
//! Who owns the new HAL: if `pliant up` supervises the system (it
//! subscribes to `pliant/<robot>/tools/supervisor`), the request goes there
//! and `pliant up` starts the new HAL as its own child and retires the old
//! one. Otherwise (or with `--detached`) swap-hal starts the new HAL itself
//! in a new session (setsid), output to a log file it names, and hands over.

use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Args;
use node::TimingMode;
use wire::SupervisorRequest;
use wire::ipc::Sender;
use wire::service;

use tools::client::RobotArgs;
use tools::supervise::sibling;
use tools::swap::{Handover, SwapMonitor, backend, new_hal_args};

/// Commands for the new HAL to answer before the swap counts as done.
const SETTLE_COMMANDS: u64 = 50;

/// `pliant swap-hal`.
#[derive(Debug, Args)]
pub struct SwapHalArgs {
    #[command(flatten)]
    robot: RobotArgs,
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

fn spawn_detached(a: &SwapHalArgs) -> Result<(Child, PathBuf)> {
    let log = match &a.log {
        Some(p) => p.clone(),
        None => std::env::temp_dir().join(format!(
            "pliant-hal-{}-{}.log",
            a.robot.robot,
            wire::monotonic_ns()
        )),
    };
    let file = std::fs::File::create(&log)
        .with_context(|| format!("cannot create --log {}", log.display()))?;
    let mut args = a.robot.to_args();
    args.extend(["--timing".to_string(), a.timing.as_str().to_string()]);
    args.extend(new_hal_args(&a.to, &a.hal_args));
    let mut cmd = Command::new(sibling("hal")?);
    cmd.args(&args)
        .stdin(Stdio::null())
        .stdout(file.try_clone()?)
        .stderr(file);
    // SAFETY: setsid is async-signal-safe; called between fork and exec. A
    // new session: Ctrl-C in this terminal and our exit do not stop the HAL.
    unsafe {
        cmd.pre_exec(|| {
            libc::setsid();
            Ok(())
        });
    }
    let child = cmd.spawn().context("cannot start hal")?;
    Ok((child, log))
}

fn swap(a: SwapHalArgs) -> Result<()> {
    let client = a.robot.connect("pliant-swap-hal")?;
    let timeout = Duration::from_secs(a.timeout);
    let (mut monitor, old) = SwapMonitor::start(&client.node, &client.robot, timeout)?;

    // A supervisor listens on the request service. The request is
    // re-sent (same seq; the supervisor serves a seq once) until a new HAL
    // answers, because a send reaches only subscribers already connected.
    let mut request = None;
    if !a.detached {
        let tx =
            Sender::<SupervisorRequest>::create(&client.node, &service::supervisor(&client.robot))?;
        if tx.subscriber_count() > 0 {
            let mut req = SupervisorRequest::swap_hal(&a.to, &a.hal_args, old)?;
            req.seq = wire::monotonic_ns();
            req.stamp_ns = req.seq;
            tx.send(&req)?;
            request = Some((tx, req, Instant::now()));
        }
    }
    let supervised = request.is_some();
    if !supervised {
        // Started here, from the `hal` next to this program: its backends.
        let b = backend(&a.to)?;
        if !b.lockstep() && a.timing == TimingMode::Lockstep {
            bail!(
                "--to {} with --timing lockstep: the {} backend runs only in real time (accepted: --timing realtime)",
                a.to,
                a.to
            );
        }
    }
    if !supervised && a.to == "kortex" && !a.hal_args.iter().any(|x| x == "--address") {
        bail!(
            "--to kortex without a supervising `pliant up`: give the arm's address after `--` (e.g. `-- --address 192.168.1.10`, or the loopback address and ports of a `pliant kortex-emulator --plant iceoryx2`); a real-time `pliant up` starts the emulator itself"
        );
    }
    let mut detached: Option<(Handover, Child, PathBuf)> = None;
    if supervised {
        eprintln!("pliant swap-hal: asked the supervising pliant up to start the new HAL");
    } else {
        // Before the new HAL starts, so that its joining is seen.
        let h = Handover::new(&client.node, &client.robot, old)?;
        let (child, log) = spawn_detached(&a)?;
        eprintln!(
            "pliant swap-hal: started hal pid {} detached (backend {}), log {}",
            child.id(),
            a.to,
            log.display()
        );
        println!("pid={} log={}", child.id(), log.display());
        detached = Some((h, child, log));
    }

    let end = Instant::now() + timeout;
    loop {
        monitor.pump()?;
        if monitor.new_samples() >= SETTLE_COMMANDS {
            break;
        }
        if let Some((tx, req, sent)) = &mut request
            && monitor.new_samples() == 0
            && sent.elapsed() >= Duration::from_millis(100)
        {
            tx.send(req)?;
            *sent = Instant::now();
        }
        if let Some((h, child, log)) = &mut detached {
            if let Some(status) = child.try_wait()? {
                let text = std::fs::read_to_string(&*log).unwrap_or_default();
                bail!("the new HAL exited ({status}) before taking over:\n{text}");
            }
            h.poll()?;
        }
        if Instant::now() > end {
            bail!(
                "the swap from HAL {old:#018x} did not complete within {timeout:?} ({} commands for a new HAL seen)",
                monitor.new_samples()
            );
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    let r = monitor.report().expect("a new HAL was seen");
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
