//! The requester's side of a swap (`pliant swap-hal`): who starts the new
//! HAL, and the wait until it drives the arm.
//!
//! If a `pliant up` supervises the system (it subscribes to
//! `pliant/<ns>/tools/supervisor`), the request goes there and `pliant up`
//! starts the new HAL as its own child and retires the old one. Otherwise
//! (or when asked to run it detached) the requester starts the new HAL
//! itself in a new session (setsid), output to a log file, and hands over.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use node::{TargetArgs, TimingMode};
use wire::SupervisorRequest;
use wire::ipc::Sender;
use wire::service;

use super::{Handover, SwapMonitor, SwapReport, backend, new_hal_args};
use crate::client::Connect;
use crate::plan::sibling;

/// Commands for the new HAL to answer before the swap counts as done.
const SETTLE_COMMANDS: u64 = 50;

/// What a swap is asked to do.
#[derive(Debug, Clone)]
pub struct SwapRequest {
    /// The running system.
    pub target: TargetArgs,
    /// Backend of the new HAL (a `hal --backend` value).
    pub to: String,
    /// Timing mode of the running system, for a HAL started here.
    pub timing: TimingMode,
    /// Start the new HAL here even if a `pliant up` supervises.
    pub detached: bool,
    /// Log file of a HAL started here (default: a new file in the temp dir).
    pub log: Option<PathBuf>,
    /// Give up when the swap has not completed within this long.
    pub timeout: Duration,
    /// Backend options for the new HAL.
    pub hal_args: Vec<String>,
}

/// How the new HAL came to be, as soon as it is known.
#[derive(Debug)]
pub enum SwapEvent<'a> {
    /// The supervising `pliant up` was asked to start it.
    Supervised,
    /// It was started here, detached.
    Detached {
        /// Its process id.
        pid: u32,
        /// The file its output goes to.
        log: &'a Path,
    },
}

/// Replaces the running HAL with one of backend `req.to` and measures what
/// it cost; `on` hears how the new HAL was started.
pub fn swap_hal(req: &SwapRequest, mut on: impl FnMut(SwapEvent)) -> Result<SwapReport> {
    let client = req.target.connect("pliant-swap-hal")?;
    let timeout = req.timeout;
    let (mut monitor, old) = SwapMonitor::start(&client.node, &client.ns, timeout)?;

    // A supervisor listens on the request service. The request is
    // re-sent (same seq; the supervisor serves a seq once) until a new HAL
    // answers, because a send reaches only subscribers already connected.
    let mut request = None;
    if !req.detached {
        let tx =
            Sender::<SupervisorRequest>::create(&client.node, &service::supervisor(&client.ns))?;
        if tx.subscriber_count() > 0 {
            let mut sample = SupervisorRequest::swap_hal(&req.to, &req.hal_args, old)?;
            sample.seq = wire::monotonic_ns();
            sample.stamp_ns = sample.seq;
            tx.send(&sample)?;
            request = Some((tx, sample, Instant::now()));
        }
    }
    let supervised = request.is_some();
    if !supervised {
        check_unsupervised(req)?;
    }
    let mut detached: Option<(Handover, Child, PathBuf)> = None;
    if supervised {
        on(SwapEvent::Supervised);
    } else {
        // Before the new HAL starts, so that its joining is seen.
        let h = Handover::new(&client.node, &client.ns, old)?;
        let (child, log) = spawn_detached(req)?;
        on(SwapEvent::Detached {
            pid: child.id(),
            log: &log,
        });
        detached = Some((h, child, log));
    }

    let end = Instant::now() + timeout;
    loop {
        monitor.pump()?;
        if monitor.new_samples() >= SETTLE_COMMANDS {
            break;
        }
        if let Some((tx, sample, sent)) = &mut request
            && monitor.new_samples() == 0
            && sent.elapsed() >= Duration::from_millis(100)
        {
            tx.send(sample)?;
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
    Ok(monitor.report().expect("a new HAL was seen"))
}

/// A HAL started here runs a backend of the `hal` next to this program,
/// in the system's timing; a Kortex one needs the arm's address.
fn check_unsupervised(req: &SwapRequest) -> Result<()> {
    let b = backend(&req.to)?;
    if !b.lockstep() && req.timing == TimingMode::Lockstep {
        bail!(
            "--to {} with --timing lockstep: the {} backend runs only in real time (accepted: --timing realtime)",
            req.to,
            req.to
        );
    }
    if req.to == "kortex" && !req.hal_args.iter().any(|x| x == "--address") {
        bail!(
            "--to kortex without a supervising `pliant up`: give the arm's address after `--` (e.g. `-- --address 192.168.1.10`, or the loopback address and ports of a `pliant kortex-emulator --plant iceoryx2`); a real-time `pliant up` starts the emulator itself"
        );
    }
    if req.to == "franka" && !req.hal_args.iter().any(|x| x == "--address") {
        bail!(
            "--to franka without a supervising `pliant up`: give the arm's address after `--` (e.g. `-- --address 172.16.0.2`, or `-- --address 127.0.0.1 --franka-port P` of a `pliant franka-emulator --plant iceoryx2`); a real-time `pliant up` starts the emulator itself"
        );
    }
    Ok(())
}

/// Starts the new HAL in a session of its own, output to its log file.
fn spawn_detached(req: &SwapRequest) -> Result<(Child, PathBuf)> {
    let log = match &req.log {
        Some(p) => p.clone(),
        None => std::env::temp_dir().join(format!(
            "pliant-hal-{}-{}.log",
            req.target.robot,
            wire::monotonic_ns()
        )),
    };
    let file = std::fs::File::create(&log)
        .with_context(|| format!("cannot create --log {}", log.display()))?;
    let mut args = req.target.to_args();
    args.extend(["--timing".to_string(), req.timing.as_str().to_string()]);
    args.extend(new_hal_args(&req.to, &req.hal_args));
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
