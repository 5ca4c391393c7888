//! `pliant latency bench`: a self-contained transport benchmark.
//!
//! Two processes (this one, the *pinger*, and a re-executed `pliant latency
//! echo`) play ping-pong with the loop's own sample types: a [`Sensors`]
//! ping and a [`Torques`] pong, as HAL and controller exchange them. Each
//! mode runs on both transports of [`Transport`] in alternating blocks
//! (so slow drift of the machine hits both alike):
//!
//! - `event`: back to back, the reader sleeps on the iceoryx2 event;
//! - `busy_poll`: back to back, the reader spins (skipped with `--pin`: two
//!   spinners on one CPU only measure the scheduler's time slice);
//! - `paced_1khz`: event wake-up, the pinger sleeping to absolute 1 kHz
//!   deadlines between round trips, so every hop pays a wake-up from sleep
//!   as in the real-time loop.
//!
//! Per round trip it records the one-way *hop* (ping stamp → echo's
//! receive stamp, CLOCK_MONOTONIC across processes) and the *round trip*.
//! Then a timer baseline: `clock_nanosleep` to absolute 1 kHz deadlines
//! ([`node::sleep_until`]), recording how late each wake-up is, as
//! cyclictest does. Everything runs under an iceoryx2 prefix of its own,
//! removed at the end.

use core::time::Duration;
use std::collections::HashMap;
use std::os::unix::process::CommandExt;
use std::process::{Child, Command, Stdio};
use std::time::Instant;

use node::StartupError;
use serde::{Deserialize, Serialize};
use wire::ipc;
use wire::{BackendKind, ControlMode, Sensors, Torques, monotonic_ns};

use super::ports::{Ports, PortsError, RAW_PING, RAW_PONG, Transport, pliant_specs};
use super::stats::{LatencyHistogram, Summary, ratios};

/// Schema name written in [`BenchReport::schema`].
pub const SCHEMA: &str = "pliant-latency-bench/v1";

/// Untimed round trips per transport before the first recorded one.
const WARMUP: u64 = 300;

/// Recorded blocks per mode and transport (alternating Pliant and raw).
const ROUNDS: u64 = 4;

/// Longest wait for one answer before the bench gives up.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(5);

/// Timer and paced period, ns (1 kHz).
const PERIOD_NS: u64 = 1_000_000;

/// How the reader waits and the writer paces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Back to back, event wake-up.
    Event,
    /// Back to back, spinning reader.
    BusyPoll,
    /// Event wake-up, one round trip per 1 ms tick.
    Paced,
}

impl Mode {
    /// JSON name.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Event => "event",
            Mode::BusyPoll => "busy_poll",
            Mode::Paced => "paced_1khz",
        }
    }
    fn busy(self) -> bool {
        self == Mode::BusyPoll
    }
}

/// One block of round trips.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Phase {
    /// Transport.
    pub transport: Transport,
    /// Mode.
    pub mode: Mode,
    /// Round trips.
    pub count: u64,
    /// Recorded (false: warm-up).
    pub record: bool,
}

/// What both processes run, in order: warm-up, then per mode `ROUNDS`
/// blocks per transport, alternating which goes first.
pub fn schedule(iterations: u64, busy_poll: bool) -> Vec<Phase> {
    let mut out = vec![
        Phase {
            transport: Transport::Pliant,
            mode: Mode::Event,
            count: WARMUP,
            record: false,
        },
        Phase {
            transport: Transport::Raw,
            mode: Mode::Event,
            count: WARMUP,
            record: false,
        },
    ];
    let rounds = ROUNDS.min(iterations.max(1));
    let modes: &[Mode] = if busy_poll {
        &[Mode::Event, Mode::BusyPoll, Mode::Paced]
    } else {
        &[Mode::Event, Mode::Paced]
    };
    for &mode in modes {
        for r in 0..rounds {
            let count = iterations / rounds + u64::from(r < iterations % rounds);
            let order = if r % 2 == 0 {
                [Transport::Pliant, Transport::Raw]
            } else {
                [Transport::Raw, Transport::Pliant]
            };
            for transport in order {
                out.push(Phase {
                    transport,
                    mode,
                    count,
                    record: true,
                });
            }
        }
    }
    out
}

/// The bench's settings (also handed to the echo process).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BenchOptions {
    /// Recorded round trips per mode and transport (also timer wake-ups).
    pub iterations: u64,
    /// SCHED_FIFO priority for both processes.
    pub fifo: Option<u8>,
    /// Pin both processes to this CPU.
    pub pin: Option<usize>,
    /// mlockall in both processes.
    pub mlock: bool,
}

impl BenchOptions {
    fn apply(&self) -> Result<(), StartupError> {
        if self.mlock {
            node::lock_memory()?;
        }
        if let Some(cpu) = self.pin {
            node::pin_to_cpu(cpu)?;
        }
        if let Some(p) = self.fifo {
            node::set_fifo(p)?;
        }
        Ok(())
    }

    /// Arguments of `pliant latency echo` for these options.
    fn echo_args(&self, prefix: &str) -> Vec<String> {
        let mut a = vec![
            "latency".into(),
            "echo".into(),
            "--prefix".into(),
            prefix.into(),
            "--iterations".into(),
            self.iterations.to_string(),
        ];
        if let Some(p) = self.fifo {
            a.extend(["--fifo".into(), p.to_string()]);
        }
        if let Some(c) = self.pin {
            a.extend(["--pin".into(), c.to_string()]);
        }
        if self.mlock {
            a.push("--mlock".into());
        }
        a
    }
}

/// Why the bench failed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// iceoryx2 config or node.
    #[error(transparent)]
    Setup(#[from] anyhow::Error),
    /// A port failed.
    #[error(transparent)]
    Ports(#[from] PortsError),
    /// `--fifo`, `--pin` or `--mlock` refused.
    #[error(transparent)]
    Realtime(#[from] StartupError),
    /// The echo process could not be started.
    #[error("cannot start the echo process {program}: {source}")]
    Spawn {
        /// The executable.
        program: String,
        /// Why.
        source: std::io::Error,
    },
    /// The peer did not answer.
    #[error("no answer to ping {seq} ({transport:?}, {mode}) within {timeout:?}{why}")]
    Timeout {
        /// Ping seq.
        seq: u64,
        /// Transport.
        transport: Transport,
        /// Mode name.
        mode: &'static str,
        /// The wait.
        timeout: Duration,
        /// The echo's exit, if it exited.
        why: String,
    },
    /// The echo process exited with an error.
    #[error("the echo process failed: {0}")]
    Echo(String),
}

/// The results of one mode and measure for both transports.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BenchCase {
    /// `event`, `busy_poll` or `paced_1khz`.
    pub mode: String,
    /// `hop` (one way, ping → echo) or `round_trip`.
    pub measure: String,
    /// Pliant's ports.
    pub pliant: Option<Summary>,
    /// Plain iceoryx2.
    pub raw: Option<Summary>,
    /// Pliant / raw for min, p50, p90, p99, p99.9, p99.99, max (null where
    /// not defined).
    pub ratio: Option<Ratio>,
}

/// Pliant / raw per column.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Ratio {
    /// Of the minima.
    pub min: Option<f64>,
    /// Of the medians.
    pub p50: Option<f64>,
    /// Of p90.
    pub p90: Option<f64>,
    /// Of p99.
    pub p99: Option<f64>,
    /// Of p99.9.
    pub p99_9: Option<f64>,
    /// Of p99.99.
    pub p99_99: Option<f64>,
    /// Of the maxima.
    pub max: Option<f64>,
}

/// The JSON document of `pliant latency bench`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BenchReport {
    /// Always [`SCHEMA`].
    pub schema: String,
    /// Recorded round trips per mode and transport.
    pub iterations: u64,
    /// The bench's own iceoryx2 prefix (removed at the end).
    pub iceoryx2_prefix: String,
    /// `--pin`.
    pub pin: Option<usize>,
    /// `--fifo`.
    pub fifo: Option<u8>,
    /// `--mlock`.
    pub mlock: bool,
    /// Ping payload (Sensors), bytes.
    pub ping_bytes: usize,
    /// Pong payload (Torques), bytes.
    pub pong_bytes: usize,
    /// Per mode: hop and round trip.
    pub cases: Vec<BenchCase>,
    /// Modes not run, with the reason.
    pub skipped: Vec<String>,
    /// Lateness of 1 kHz absolute-deadline wake-ups, ns.
    pub timer_lateness: Option<Summary>,
    /// Files left under the prefix after clean-up (must be empty).
    pub leftover_files: Vec<String>,
}

/// A unique prefix for this run: no other process shares its services.
fn unique_prefix() -> String {
    format!(
        "plbench{}_{}_",
        std::process::id(),
        monotonic_ns() % 1_000_000_000
    )
}

/// Files in /dev/shm and /tmp/iceoryx2 whose name starts with `prefix`.
pub fn leftovers(prefix: &str) -> Vec<String> {
    fn walk(dir: &std::path::Path, prefix: &str, out: &mut Vec<String>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, prefix, out);
            } else if e.file_name().to_string_lossy().starts_with(prefix) {
                out.push(p.display().to_string());
            }
        }
    }
    let mut out = Vec::new();
    walk(std::path::Path::new("/dev/shm"), prefix, &mut out);
    walk(std::path::Path::new("/tmp/iceoryx2"), prefix, &mut out);
    out
}

fn config(prefix: &str) -> Result<wire::iceoryx2::config::Config, anyhow::Error> {
    let mut cfg = ipc::config(None)?;
    ipc::set_prefix(&mut cfg, prefix)?;
    Ok(cfg)
}

/// Kills and reaps the echo if the pinger fails half way.
struct EchoGuard(Option<Child>);

impl Drop for EchoGuard {
    fn drop(&mut self) {
        if let Some(mut c) = self.0.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Runs the bench, `progress` told the fraction done; returns the report.
pub fn run(opts: &BenchOptions, mut progress: impl FnMut(f64)) -> Result<BenchReport, BenchError> {
    let prefix = unique_prefix();
    let cfg = config(&prefix)?;
    // Declared before the echo's guard and the node, so dropped after them:
    // the prefix is given back on every way out, errors included.
    let owned = ipc::PrefixGuard::new(&cfg);
    opts.apply()?;
    let busy = opts.pin.is_none();
    let plan = schedule(opts.iterations, busy);
    let total: u64 = plan.iter().map(|p| p.count).sum::<u64>() + opts.iterations;
    let mut hists: HashMap<(Mode, Transport), (LatencyHistogram, LatencyHistogram)> =
        HashMap::new();
    {
        let node = ipc::open_node("pliant-bench-ping", &cfg).map_err(anyhow::Error::from)?;
        let (ping, pong) = pliant_specs();
        let ports: Ports<Sensors, Torques> = Ports::open(&node, &ping, &pong, RAW_PING, RAW_PONG)?;
        let exe = std::env::current_exe().map_err(anyhow::Error::from)?;
        let mut cmd = Command::new(&exe);
        cmd.args(opts.echo_args(&prefix))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit());
        // SAFETY: prctl is async-signal-safe; run between fork and exec so the
        // echo dies with the pinger.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
                Ok(())
            });
        }
        let child = cmd.spawn().map_err(|source| BenchError::Spawn {
            program: exe.display().to_string(),
            source,
        })?;
        let mut echo = EchoGuard(Some(child));
        wait_hello(&ports, &mut echo)?;

        let mut ping = Sensors::new(7, BackendKind::Sim).expect("7 joints fit");
        let mut seq = 0u64;
        let mut done = 0u64;
        for ph in &plan {
            let busy = ph.mode.busy();
            let mut tick = monotonic_ns() + PERIOD_NS;
            for _ in 0..ph.count {
                seq += 1;
                if ph.mode == Mode::Paced {
                    node::sleep_until(tick);
                    tick += PERIOD_NS;
                }
                let t0 = monotonic_ns();
                ping.seq = seq;
                ping.stamp_ns = t0;
                ports.send(ph.transport, busy, &ping)?;
                let pong = loop {
                    match ports.recv(ph.transport, busy, ANSWER_TIMEOUT)? {
                        Some(p) if p.sensor_seq == seq => break p,
                        Some(_) => continue,
                        None => {
                            return Err(BenchError::Timeout {
                                seq,
                                transport: ph.transport,
                                mode: ph.mode.as_str(),
                                timeout: ANSWER_TIMEOUT,
                                why: echo_exit(&mut echo),
                            });
                        }
                    }
                };
                let t2 = monotonic_ns();
                if ph.record {
                    let (hop, rt) = hists.entry((ph.mode, ph.transport)).or_default();
                    hop.record(pong.stamp_ns.saturating_sub(t0));
                    rt.record(t2 - t0);
                }
            }
            done += ph.count;
            progress(done as f64 / total as f64);
        }
        if let Some(mut c) = echo.0.take() {
            let status = c.wait().map_err(anyhow::Error::from)?;
            if !status.success() {
                return Err(BenchError::Echo(format!("exited with {status}")));
            }
        }
        drop(ports);
        drop(node);
    }
    let timer = timer_baseline(opts.iterations, |i| {
        if i % 100 == 0 {
            progress((total - opts.iterations + i) as f64 / total as f64);
        }
    });
    // The echo has exited and this process dropped its node: give the
    // prefix back (global segment included) before the leftover check.
    drop(owned);
    progress(1.0);
    Ok(report(opts, &prefix, &hists, timer.summary(), busy))
}

/// Waits for the echo's hello (a pong with seq 0) on Pliant's pong service.
fn wait_hello(ports: &Ports<Sensors, Torques>, echo: &mut EchoGuard) -> Result<(), BenchError> {
    let end = Instant::now() + Duration::from_secs(30);
    while Instant::now() < end {
        if let Some(p) = ports.recv(Transport::Pliant, false, Duration::from_millis(50))?
            && p.seq == 0
        {
            return Ok(());
        }
        let why = echo_exit(echo);
        if !why.is_empty() {
            return Err(BenchError::Echo(why));
        }
    }
    Err(BenchError::Echo("no hello within 30 s".into()))
}

fn echo_exit(echo: &mut EchoGuard) -> String {
    match echo.0.as_mut().map(|c| c.try_wait()) {
        Some(Ok(Some(s))) => format!(" (the echo process exited with {s})"),
        _ => String::new(),
    }
}

/// `pliant latency echo`: the answering side. Runs the same [`schedule`].
pub fn echo(prefix: &str, opts: &BenchOptions) -> Result<(), BenchError> {
    let cfg = config(prefix)?;
    opts.apply()?;
    let node = ipc::open_node("pliant-bench-echo", &cfg).map_err(anyhow::Error::from)?;
    let (ping, pong) = pliant_specs();
    let ports: Ports<Torques, Sensors> = Ports::open(&node, &pong, &ping, RAW_PONG, RAW_PING)?;
    let mut answer = Torques::new(7, ControlMode::Joint).expect("7 joints fit");
    // Hello until the first ping (the first phase is Pliant, event).
    let end = Instant::now() + Duration::from_secs(30);
    let mut first = loop {
        answer.seq = 0;
        ports.send(Transport::Pliant, false, &answer)?;
        if let Some(p) = ports.recv(Transport::Pliant, false, Duration::from_millis(20))? {
            break Some(p);
        }
        if Instant::now() > end {
            return Err(BenchError::Echo("no ping within 30 s".into()));
        }
    };
    for ph in schedule(opts.iterations, opts.pin.is_none()) {
        let busy = ph.mode.busy();
        for _ in 0..ph.count {
            let p = match first.take() {
                Some(p) => p,
                None => match ports.recv(ph.transport, busy, ANSWER_TIMEOUT)? {
                    Some(p) => p,
                    None => {
                        return Err(BenchError::Echo(format!(
                            "no ping in {:?} mode {} within {ANSWER_TIMEOUT:?}",
                            ph.transport,
                            ph.mode.as_str()
                        )));
                    }
                },
            };
            answer.stamp_ns = monotonic_ns();
            answer.seq = p.seq;
            answer.sensor_seq = p.seq;
            answer.sensor_stamp_ns = p.stamp_ns;
            ports.send(ph.transport, busy, &answer)?;
        }
    }
    Ok(())
}

/// Lateness of `n` wake-ups at absolute 1 kHz deadlines, ns.
pub fn timer_baseline(n: u64, mut each: impl FnMut(u64)) -> LatencyHistogram {
    let mut h = LatencyHistogram::new();
    let mut deadline = monotonic_ns() + PERIOD_NS;
    for i in 0..n {
        node::sleep_until(deadline);
        h.record(monotonic_ns().saturating_sub(deadline));
        deadline += PERIOD_NS;
        each(i);
    }
    h
}

fn report(
    opts: &BenchOptions,
    prefix: &str,
    hists: &HashMap<(Mode, Transport), (LatencyHistogram, LatencyHistogram)>,
    timer: Option<Summary>,
    busy: bool,
) -> BenchReport {
    let mut cases = Vec::new();
    for mode in [Mode::Event, Mode::BusyPoll, Mode::Paced] {
        for (measure, pick) in [("hop", 0), ("round_trip", 1)] {
            let get = |t| {
                hists
                    .get(&(mode, t))
                    .and_then(|(a, b)| if pick == 0 { a.summary() } else { b.summary() })
            };
            let (p, r) = (get(Transport::Pliant), get(Transport::Raw));
            if p.is_none() && r.is_none() {
                continue;
            }
            let ratio = p.zip(r).map(|(p, r)| {
                let x = ratios(&p, &r);
                Ratio {
                    min: x[0],
                    p50: x[1],
                    p90: x[2],
                    p99: x[3],
                    p99_9: x[4],
                    p99_99: x[5],
                    max: x[6],
                }
            });
            cases.push(BenchCase {
                mode: mode.as_str().into(),
                measure: measure.into(),
                pliant: p,
                raw: r,
                ratio,
            });
        }
    }
    let skipped = if busy {
        Vec::new()
    } else {
        vec!["busy_poll: both processes are pinned to one CPU (--pin), where two spinning processes only measure the scheduler's time slice".into()]
    };
    BenchReport {
        schema: SCHEMA.into(),
        iterations: opts.iterations,
        iceoryx2_prefix: prefix.into(),
        pin: opts.pin,
        fifo: opts.fifo,
        mlock: opts.mlock,
        ping_bytes: core::mem::size_of::<Sensors>(),
        pong_bytes: core::mem::size_of::<Torques>(),
        cases,
        skipped,
        timer_lateness: timer,
        leftover_files: leftovers(prefix),
    }
}

#[cfg(test)]
mod tests;
