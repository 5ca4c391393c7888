//! `pliant up`: start plant, HAL and controller as separate processes, show
//! their state, stop all cleanly on Ctrl-C or when one dies.
//!
//! Hot swap: `pliant up` listens on `pliant/<robot>/tools/supervisor`. On a
//! swap request (from `pliant swap-hal`) it starts the new HAL as its own
//! child (the old HAL's arguments plus `--backend`, `--wait-for-port` and the
//! request's backend options), moves the old HAL to a retiring list so that
//! its exit is not a crash, and asks it to release its ports
//! ([`tools::swap::Handover`]). The new HAL is then the supervised `hal`
//! (restarted with the same arguments by `--restart`).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Args;
use hal::runtime::TimingMode;
use hal::wire::{ControlMode, ControllerState};

use hal::ipc::Receiver;
use hal::service::{self, Buffer};
use hal::wire::SupervisorRequest;
use tools::client::{Client, RobotArgs};
use tools::supervise::{Outcome, ProcessSpec, Supervisor, sibling, stop_flag};
use tools::swap::{HalBackend, Handover, HandoverState, new_hal_args};
use tools::system::{SystemOptions, plan};

/// A handover that takes longer than this is abandoned (old HAL stopped).
const HANDOVER_TIMEOUT: Duration = Duration::from_secs(15);

/// `pliant up`.
#[derive(Debug, Args)]
pub struct UpArgs {
    #[command(flatten)]
    robot: RobotArgs,
    /// Lockstep: the plant advances one period per command (deterministic; the default).
    #[arg(long, conflicts_with = "realtime")]
    lockstep: bool,
    /// Real time: the HAL ticks on absolute 1 kHz deadlines.
    #[arg(long)]
    realtime: bool,
    /// System configuration file (TOML tables `controller`, `plant`, `hal`).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Pin all three processes to this CPU.
    #[arg(long, value_name = "CPU")]
    pin: Option<usize>,
    /// SCHED_FIFO priority for the three processes.
    #[arg(long, value_name = "PRIO")]
    fifo: Option<u8>,
    /// mlockall in the three processes.
    #[arg(long)]
    mlock: bool,
    /// Restart a process that crashed instead of stopping the system.
    #[arg(long)]
    restart: bool,
    /// Print no state lines.
    #[arg(long, short)]
    quiet: bool,
}

/// Run `pliant up`.
pub fn run(a: UpArgs) -> ExitCode {
    match up(a) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("pliant up: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn up(a: UpArgs) -> anyhow::Result<ExitCode> {
    let timing = if a.realtime {
        TimingMode::Realtime
    } else {
        TimingMode::Lockstep
    };
    let opts = SystemOptions {
        robot: a.robot.clone(),
        timing,
        config: a.config.clone(),
        pin: a.pin,
        fifo: a.fifo,
        mlock: a.mlock,
        extra: Vec::new(),
    };
    let scratch = tempfile::tempdir()?;
    let specs = plan(&opts, scratch.path())?;
    let stop = stop_flag()?;
    // The swap-request port exists before any child: a `swap-hal` that sees
    // the system running always finds its supervisor.
    let client = a.robot.connect("pliant-up")?;
    let status = client.status()?;
    let requests = Receiver::create(
        &client.node,
        &service::supervisor(&client.robot),
        Buffer::Exactly(8),
    )?;
    let mut sup = Supervisor::start(&specs, Duration::from_millis(150), false)?;
    eprintln!(
        "pliant up: robot '{}', {} mode",
        a.robot.robot,
        timing.as_str()
    );
    for (name, pid) in sup.pids() {
        eprintln!("  {name:<11} pid {pid}");
    }
    let hal_base_args = specs
        .iter()
        .find(|p| p.name == "hal")
        .map(|p| p.args.clone())
        .unwrap_or_default();
    let mut hal_id = 0u64;
    let mut handover: Option<(Handover, Instant)> = None;
    let mut served_seq = 0u64;
    let mut last_print = Instant::now();
    let outcome = sup.run_until(&stop, a.restart, |sup| {
        let mut latest = None;
        while let Ok(Some(s)) = status.take_next() {
            latest = Some(s);
        }
        if let Some(s) = &latest {
            hal_id = s.hal_instance_id;
        }
        serve_swaps(
            sup,
            &client,
            &requests,
            &hal_base_args,
            hal_id,
            &mut handover,
            &mut served_seq,
        );
        if let Some(s) = latest
            && !a.quiet
            && last_print.elapsed() >= Duration::from_secs(1)
        {
            last_print = Instant::now();
            print_status(&s);
        }
    })?;
    match outcome {
        Outcome::Requested => {
            eprintln!("pliant up: stopped on request; all processes stopped");
            Ok(ExitCode::SUCCESS)
        }
        Outcome::Died { name, status } => {
            eprintln!("pliant up: {name} exited ({status}); stopped the others");
            Ok(ExitCode::from(1))
        }
    }
}

/// Takes swap requests and advances a running handover (see the module docs).
fn serve_swaps(
    sup: &mut Supervisor,
    client: &Client,
    requests: &Receiver<SupervisorRequest>,
    hal_base_args: &[String],
    hal_id: u64,
    handover: &mut Option<(Handover, Instant)>,
    served_seq: &mut u64,
) {
    loop {
        let req = match requests.take_next() {
            Ok(Some(r)) => r,
            Ok(None) => break,
            Err(e) => {
                eprintln!("pliant up: ignored a supervisor request: {e}");
                continue;
            }
        };
        // A requester repeats its request until served: serve each seq once.
        if req.seq == *served_seq {
            continue;
        }
        *served_seq = req.seq;
        if handover.is_some() {
            eprintln!("pliant up: swap request ignored: a handover is already running");
            continue;
        }
        match start_swap(sup, client, &req, hal_base_args, hal_id) {
            Ok(h) => *handover = Some((h, Instant::now())),
            Err(e) => eprintln!("pliant up: swap refused: {e:#}"),
        }
    }
    let Some((h, since)) = handover else {
        return;
    };
    match h.poll() {
        Ok(HandoverState::Done(new)) => {
            eprintln!(
                "pliant up: HAL handed over: {:#018x} -> {new:#018x} ({} release requests)",
                h.old_instance_id(),
                h.releases_sent()
            );
            *handover = None;
        }
        Ok(_) if since.elapsed() > HANDOVER_TIMEOUT => {
            eprintln!(
                "pliant up: handover from HAL {:#018x} did not complete within {HANDOVER_TIMEOUT:?}; stopping the old HAL",
                h.old_instance_id()
            );
            sup.stop_retiring();
            *handover = None;
        }
        Ok(_) => {}
        Err(e) => {
            eprintln!("pliant up: handover failed: {e:#}");
            *handover = None;
        }
    }
}

fn start_swap(
    sup: &mut Supervisor,
    client: &Client,
    req: &SupervisorRequest,
    hal_base_args: &[String],
    hal_id: u64,
) -> anyhow::Result<Handover> {
    let backend = HalBackend::from_name(req.backend_name()?)?;
    let extra = req.arg_list()?;
    let old = if req.old_instance_id != 0 {
        req.old_instance_id
    } else {
        hal_id
    };
    if old == 0 {
        anyhow::bail!("no HAL instance is known yet (the controller has not reported one)");
    }
    let mut args = hal_base_args.to_vec();
    args.extend(new_hal_args(backend, &extra));
    let spec = ProcessSpec {
        name: "hal".into(),
        program: sibling("hal")?,
        args,
    };
    // Before the new HAL starts, so that its joining is seen.
    let h = Handover::new(&client.node, &client.robot, old)?;
    let pid = sup.hand_over("hal", &spec)?;
    eprintln!(
        "pliant up: swap: started hal pid {pid} (backend {}), releasing HAL {old:#018x}",
        backend.as_str()
    );
    Ok(h)
}

/// One state line (at most once a second).
fn print_status(s: &hal::wire::Status) {
    let state = ControllerState::from_code("status", s.state)
        .map(|x| format!("{x:?}"))
        .unwrap_or_else(|_| "?".into());
    let mode = ControlMode::from_code("status", s.mode)
        .map(|x| format!("{x:?}"))
        .unwrap_or_else(|_| "?".into());
    eprintln!(
        "  t = {:9.3} s  controller {state:<17} {mode:<5}  commands {:>9}  compute {:>6.2} µs  HAL {:x}",
        s.device_time_ns as f64 * 1e-9,
        s.commands,
        s.compute_ns as f64 * 1e-3,
        s.hal_instance_id
    );
}
