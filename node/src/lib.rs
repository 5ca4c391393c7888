//! Pliant's process runtime. What every Pliant process shares at start-up: the common command-line
//! options ([`TargetArgs`]: robot, namespace, iceoryx2 settings; config file, timing mode,
//! real-time settings) and the operating-system calls behind the real-time
//! options, each with a clear message when the system refuses it; and the
//! lifecycle of a process's work ([`Node`]) with the one loop that runs it
//! ([`run()`]): the plant, the HAL and the controller all run in it.

#![warn(missing_docs)]

pub mod lifecycle;
pub mod run;
pub mod stats;
pub mod target;
pub mod watchdog;

pub use lifecycle::{Event, Input, Next, Node, Woke};
pub use run::{Exit, RunOptions, RunSummary, StopSignal, run};
pub use stats::CycleStats;
pub use target::TargetArgs;
pub use watchdog::Watchdog;

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use wire::ipc::{self, ConfigError, IpcNode, NodeOpenError};
use wire::service::{Namespace, NamespaceError};

/// Who sets the pace of the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Default)]
pub enum TimingMode {
    /// The plant advances exactly one control period per command; the loop
    /// runs as fast as it can and is bit-for-bit deterministic.
    #[default]
    Lockstep,
    /// The HAL ticks on absolute monotonic deadlines (1 kHz default); a late
    /// command holds the previous current and counts as a miss.
    Realtime,
}

impl TimingMode {
    /// Name as on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            TimingMode::Lockstep => "lockstep",
            TimingMode::Realtime => "realtime",
        }
    }
}

/// Options every Pliant process takes (flattened into each binary's CLI).
#[derive(Debug, Clone, Args)]
#[command(
    mut_arg("robot", |a| a.help(target::PROCESS_HELP[0].1).global(false)),
    mut_arg("ns", |a| a.global(false)),
    mut_arg("iceoryx2_config", |a| a.help(target::PROCESS_HELP[1].1).global(false)),
    mut_arg("iceoryx2_prefix", |a| a.help(target::PROCESS_HELP[2].1).global(false)),
)]
pub struct CommonArgs {
    /// The robot package, the namespace and the iceoryx2 settings.
    #[command(flatten)]
    pub target: TargetArgs,
    /// Configuration file (TOML), merged over the robot package's values.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Timing mode.
    #[arg(long, value_enum, default_value_t = TimingMode::Lockstep)]
    pub timing: TimingMode,
    /// Spin on the ports instead of sleeping on iceoryx2 events (costs a
    /// whole core; never a default).
    #[arg(long)]
    pub busy_poll: bool,
    /// Run the loop thread at SCHED_FIFO with this priority (1-99).
    #[arg(long, value_name = "PRIO", value_parser = clap::value_parser!(u8).range(1..=99))]
    pub fifo: Option<u8>,
    /// Pin the process to this CPU.
    #[arg(long, value_name = "CPU")]
    pub pin: Option<usize>,
    /// Lock all memory (mlockall) so the loop never page-faults.
    #[arg(long)]
    pub mlock: bool,
    /// Spin-then-block budget per wait, µs (0..=1000; 0 = always sleep on
    /// the iceoryx2 event). The HAL, having published a sensor sample, polls
    /// for the answering command for up to this long before it sleeps on
    /// the event (in lockstep also for the plant's readings after a current
    /// command); the controller polls for the next sensor sample, in real
    /// time within a window of this length around its expected arrival, in
    /// lockstep from its command on; the plant (lockstep only) polls for the
    /// next current command after each reading. Polls yield the CPU in
    /// between (`sched_yield`), so processes sharing one CPU still run;
    /// outside the window everything sleeps. Ignored with --busy-poll.
    /// Also read from `PLIANT_SPIN_US`, which the processes `pliant up`
    /// starts inherit.
    #[arg(
        long,
        default_value_t = DEFAULT_SPIN_US,
        value_name = "US",
        env = "PLIANT_SPIN_US",
        value_parser = clap::value_parser!(u64).range(0..=MAX_SPIN_US)
    )]
    pub spin_us: u64,
}

/// Default of `--spin-us`, µs: covers the controller's answer on this
/// machine kind (wake-up plus control law, p99 about 30 µs) and costs at
/// most this much CPU per period when the answer is late.
pub const DEFAULT_SPIN_US: u64 = 50;

/// Largest accepted `--spin-us`, µs (a whole period at 1 kHz).
pub const MAX_SPIN_US: u64 = 1000;

/// Why a process could not set itself up.
#[derive(Debug, thiserror::Error)]
pub enum StartupError {
    /// Bad namespace.
    #[error(transparent)]
    Namespace(#[from] NamespaceError),
    /// The robot package could not be read.
    #[error(transparent)]
    Package(#[from] robots::PackageError),
    /// iceoryx2 config could not be loaded.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// iceoryx2 node could not be created.
    #[error(transparent)]
    Node(#[from] NodeOpenError),
    /// A real-time setting was refused by the system.
    #[error("{what} refused by the system: {reason}{hint}")]
    Realtime {
        /// The setting.
        what: String,
        /// errno text.
        reason: String,
        /// What to do about it.
        hint: &'static str,
    },
}

impl CommonArgs {
    /// Create this process's node, named `<role>@<ns>` so that `pliant
    /// status` can tell the processes of one namespace, after removing what
    /// dead processes of earlier runs left behind.
    pub fn open_node(&self, role: &str) -> Result<IpcNode, StartupError> {
        let cfg = self.target.iceoryx2()?;
        let ns = self.target.namespace()?;
        let node = ipc::open_node(&node_name(role, &ns), &cfg)?;
        ipc::cleanup_dead_nodes(&node);
        Ok(node)
    }

    /// Apply `--mlock`, `--pin` and `--fifo` to the calling thread/process.
    pub fn apply_realtime(&self) -> Result<(), StartupError> {
        if self.mlock {
            lock_memory()?;
        }
        if let Some(cpu) = self.pin {
            pin_to_cpu(cpu)?;
        }
        if let Some(prio) = self.fifo {
            set_fifo(prio)?;
        }
        Ok(())
    }
}

/// The node name of process `role` in namespace `ns`.
pub fn node_name(role: &str, ns: &Namespace) -> String {
    format!("{role}@{}", ns.as_str())
}

fn os_error(what: String, hint: &'static str) -> StartupError {
    StartupError::Realtime {
        what,
        reason: std::io::Error::last_os_error().to_string(),
        hint,
    }
}

/// mlockall(MCL_CURRENT | MCL_FUTURE).
pub fn lock_memory() -> Result<(), StartupError> {
    // SAFETY: plain syscall without pointers.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        return Err(os_error(
            "--mlock (mlockall)".into(),
            " (raise `ulimit -l` or run with CAP_IPC_LOCK)",
        ));
    }
    Ok(())
}

/// Pin the calling thread to `cpu`.
pub fn pin_to_cpu(cpu: usize) -> Result<(), StartupError> {
    // SAFETY: cpu_set_t is plain data; CPU_SET indexes within it (checked below).
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if cpu >= libc::CPU_SETSIZE as usize {
            return Err(StartupError::Realtime {
                what: format!("--pin {cpu}"),
                reason: "CPU index too large".into(),
                hint: "",
            });
        }
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(os_error(
                format!("--pin {cpu} (sched_setaffinity)"),
                " (is that CPU online? see `nproc`)",
            ));
        }
    }
    Ok(())
}

/// SCHED_FIFO at `prio` for the calling thread.
pub fn set_fifo(prio: u8) -> Result<(), StartupError> {
    let param = libc::sched_param {
        sched_priority: prio as i32,
    };
    // SAFETY: valid pointer to a local sched_param.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
        return Err(os_error(
            format!("--fifo {prio} (sched_setscheduler SCHED_FIFO)"),
            " (needs root or CAP_SYS_NICE and an rtprio limit: `ulimit -r`)",
        ));
    }
    Ok(())
}

/// Sleep until the absolute CLOCK_MONOTONIC time `deadline_ns` (immune to
/// the drift of relative sleeps). Returns early only on a signal.
pub fn sleep_until(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: valid timespec pointer; remaining-time pointer may be null with TIMER_ABSTIME.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    };
}

/// True once SIGINT or SIGTERM reached the process (the iceoryx2 node's
/// handlers record it). Costs one zero-length sleep; call it once per loop
/// iteration. iceoryx2 resets the record when it reports it, so the caller
/// must act on the first `true`.
pub fn stop_requested(node: &IpcNode) -> bool {
    node.wait(core::time::Duration::ZERO).is_err()
}

/// True when a receive failed only because a signal interrupted the wait:
/// the caller checks [`stop_requested`] and, if no stop was asked, waits again.
pub fn is_interrupt(error: &ipc::RecvError) -> bool {
    matches!(
        error,
        ipc::RecvError::Wait {
            source: wire::iceoryx2::port::listener::ListenerWaitError::InterruptSignal,
            ..
        }
    )
}
