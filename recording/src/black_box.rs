//! A loop process's black box: the last N periods of what its loop read and
//! wrote, kept in a ring allocated at start, and written as an MCAP file
//! (the channels and schemas of `pliant record`, log time = device time)
//! when the process meets a fault.
//!
//! - **On the loop**: [`BlackBox::push`] copies one [`Period`] into the
//!   ring (no allocation, no lock, no system call); [`BlackBox::trigger`]
//!   freezes the ring by swapping it with a spare one of the same size and
//!   hands the frozen one to the writer thread through a preallocated
//!   single-producer queue (`rtrb`), then wakes the thread (one `futex`
//!   wake, which never blocks). While the writer still holds the spare, a
//!   further trigger is counted ([`BlackBox::skipped`]) and dropped: the
//!   loop never waits for the disk.
//! - **The writer thread** encodes, compresses (LZ4) and writes the file,
//!   prints `<role>: black box: <path>` on stderr and hands the ring back.
//! - **A stopping process** triggers and then [`BlackBox::close`]s, which
//!   waits for every file handed over to be written.
//!
//! A file holds the channels of the samples the ring kept (sensors,
//! torques, status; topic = service name, JSON Schema of [`crate::schema`]),
//! the metadata record `pliant` (robot, ns, joints) and the metadata record
//! [`FAULT_METADATA`] (role, fault, detail, device time of the fault,
//! periods kept, period).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{Context as _, Result};
use wire::service::Namespace;
use wire::{Sensors, Status, Torques};

use crate::sample::{AnySample, Item, channels};
use crate::sink::Sink;
use crate::system::SystemInfo;

/// Name of the metadata record naming the fault.
pub const FAULT_METADATA: &str = "pliant/black_box";
/// Longest black box accepted, s of device time (at 1 kHz the two rings
/// take 3 MB per second: 1496 B a period).
pub const MAX_SECONDS: f64 = 60.0;
/// The environment variable `--black-box-dir` defaults to (the
/// end-to-end tests point it into each test's temporary directory, and
/// `pliant up`'s children inherit it).
pub const DIR_ENV: &str = "PLIANT_BLACK_BOX_DIR";
/// Default length, s of device time.
pub const DEFAULT_SECONDS: f64 = 2.0;

/// A fixed-capacity ring, oldest entries overwritten; its storage is
/// allocated once, at creation.
#[derive(Debug, Clone)]
pub struct Ring<T: Copy> {
    buf: Vec<T>,
    capacity: usize,
    /// Index of the next write once the ring is full (= the oldest entry).
    next: usize,
}

impl<T: Copy> Ring<T> {
    /// An empty ring of `capacity` entries (0: every push is dropped).
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            buf: Vec::with_capacity(capacity),
            capacity,
            next: 0,
        }
    }

    /// Appends `v`, overwriting the oldest entry when full; never allocates.
    pub fn push(&mut self, v: T) {
        if self.capacity == 0 {
            return;
        }
        if self.buf.len() < self.capacity {
            self.buf.push(v);
        } else {
            self.buf[self.next] = v;
            self.next = (self.next + 1) % self.capacity;
        }
    }

    /// Entries held.
    pub fn len(&self) -> usize {
        self.buf.len()
    }

    /// True when nothing is held.
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// Entries it holds at most.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Forgets every entry (keeps the storage).
    pub fn clear(&mut self) {
        self.buf.clear();
        self.next = 0;
    }

    /// The entries, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &T> {
        let (newer, older) = self.buf.split_at(self.next);
        older.iter().chain(newer)
    }
}

/// One period of a loop: the sensor sample it read (HAL: published;
/// controller: answered) and what it wrote.
#[derive(Debug, Clone, Copy)]
pub struct Period {
    /// The sensor sample of the period.
    pub sensors: Sensors,
    /// The torque command of the period (HAL: the one taken, applied or
    /// rejected; controller: the one published), if any.
    pub torques: Option<Torques>,
    /// The controller's status after the period (None in the HAL).
    pub status: Option<Status>,
}

/// Why a black box was written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// The HAL's command watchdog expired: it entered the safe state after
    /// having been commanded (a controller that stopped answering or died).
    Watchdog,
    /// The controller's sensor stream stopped (a HAL that died or stalled).
    SensorsLost,
    /// The HAL's device stopped sending measurements, or failed.
    DeviceLost,
    /// The device stopped on a fault of its own (a Franka reflex), named
    /// in the trigger's detail.
    DeviceFault,
    /// The HAL's backend refused a command (non-finite, out of limit,
    /// malformed).
    CommandRejected,
    /// The control law produced a non-finite command.
    LawFault,
    /// iceoryx2 failed under the loop.
    Ipc,
}

impl FaultKind {
    /// The name in file names and metadata (`device_lost`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            FaultKind::Watchdog => "watchdog",
            FaultKind::SensorsLost => "sensors_lost",
            FaultKind::DeviceLost => "device_lost",
            FaultKind::DeviceFault => "device_fault",
            FaultKind::CommandRejected => "command_rejected",
            FaultKind::LawFault => "law_fault",
            FaultKind::Ipc => "ipc",
        }
    }
}

/// The `--black-box-*` options of a loop process.
#[derive(Debug, Clone, clap::Args)]
pub struct BlackBoxArgs {
    /// Black box: keep the last S seconds of device time of what the loop
    /// read and wrote, and write them as MCAP on a fault (0 disables;
    /// 0 <= S <= 60), s.
    #[arg(long = "black-box-seconds", value_name = "S", default_value_t = DEFAULT_SECONDS)]
    pub black_box_seconds: f64,
    /// Directory the black box files go to (created when needed; default
    /// `<system temp dir>/pliant-black-box/<ns>`).
    #[arg(long = "black-box-dir", value_name = "DIR", env = DIR_ENV)]
    pub black_box_dir: Option<PathBuf>,
}

impl BlackBoxArgs {
    /// Periods kept at `period_ns` (0: disabled); the error names the flag,
    /// the value and the accepted range.
    pub fn periods(&self, period_ns: u64) -> Result<usize, String> {
        periods(self.black_box_seconds, period_ns, "--black-box-seconds")
    }

    /// The directory for robot namespace `ns`.
    pub fn dir(&self, ns: &str) -> PathBuf {
        self.black_box_dir
            .clone()
            .unwrap_or_else(|| default_dir(ns))
    }
}

/// Checks a black box length, s of device time: 0 (disabled) to
/// [`MAX_SECONDS`]; `what` names the option in the error. (What a launcher
/// checks before it knows its processes' control period.)
pub fn check_seconds(seconds: f64, what: &str) -> Result<(), String> {
    if !(seconds.is_finite() && (0.0..=MAX_SECONDS).contains(&seconds)) {
        return Err(format!(
            "{what} {seconds} is out of range: accepted 0 <= S <= {MAX_SECONDS} (s of device time; 0 disables)"
        ));
    }
    Ok(())
}

/// Periods of `period_ns` in `seconds` of device time, rounded up; `what`
/// names the option in the error.
pub fn periods(seconds: f64, period_ns: u64, what: &str) -> Result<usize, String> {
    check_seconds(seconds, what)?;
    if period_ns == 0 {
        return Err(format!("{what}: the control period is 0 ns"));
    }
    Ok((seconds * 1e9 / period_ns as f64).ceil() as usize)
}

/// `<system temp dir>/pliant-black-box/<ns>`.
pub fn default_dir(ns: &str) -> PathBuf {
    std::env::temp_dir().join("pliant-black-box").join(ns)
}

/// What the writer thread needs to know of its process.
#[derive(Debug, Clone)]
pub struct Context {
    /// `hal` or `controller`: in the file name, the metadata and the line
    /// printed.
    pub role: String,
    /// The robot package (`--robot`).
    pub robot: String,
    /// The namespace.
    pub ns: Namespace,
    /// The active joints, in order (the keys of the joint fields).
    pub joints: Vec<String>,
    /// The control period, ns.
    pub period_ns: u64,
    /// `lockstep` or `realtime`.
    pub timing: String,
    /// Where the files go.
    pub dir: PathBuf,
}

struct Job {
    ring: Box<Ring<Period>>,
    kind: FaultKind,
    device_time_ns: u64,
    detail: Cow<'static, str>,
}

struct Armed {
    ring: Box<Ring<Period>>,
    spare: Option<Box<Ring<Period>>>,
    jobs: rtrb::Producer<Job>,
    returned: rtrb::Consumer<Box<Ring<Period>>>,
    stop: Arc<AtomicBool>,
    writer: JoinHandle<()>,
}

/// The black box of one loop process (see the module docs).
pub struct BlackBox {
    armed: Option<Armed>,
    skipped: u64,
}

impl BlackBox {
    /// A black box that keeps nothing (`--black-box-seconds 0`).
    pub fn disabled() -> Self {
        Self {
            armed: None,
            skipped: 0,
        }
    }

    /// A black box of `periods` periods (0: [`BlackBox::disabled`]): two
    /// rings of that size and the writer thread. Call it before the loop
    /// thread takes its real-time settings (`--fifo`, `--pin`): the writer
    /// thread inherits them otherwise.
    pub fn new(periods: usize, ctx: Context) -> Result<Self> {
        if periods == 0 {
            return Ok(Self::disabled());
        }
        let (jobs, mut job_rx) = rtrb::RingBuffer::<Job>::new(1);
        let (mut back_tx, returned) = rtrb::RingBuffer::<Box<Ring<Period>>>::new(1);
        let stop = Arc::new(AtomicBool::new(false));
        let stopping = stop.clone();
        let writer = std::thread::Builder::new()
            .name(format!("{}-black-box", ctx.role))
            .spawn(move || {
                let mut count = 0u32;
                loop {
                    // Read the flag first: a job pushed before it was set is
                    // seen by the pop that follows.
                    let stopping = stopping.load(Ordering::Acquire);
                    match job_rx.pop() {
                        Ok(mut job) => {
                            count += 1;
                            match write(&ctx, &job, count) {
                                Ok(path) => {
                                    wire::log_line!("{}: black box: {}", ctx.role, path.display())
                                }
                                Err(e) => wire::log_line!(
                                    "{}: black box ({}) not written: {e:#}",
                                    ctx.role,
                                    job.kind.as_str()
                                ),
                            }
                            job.ring.clear();
                            let _ = back_tx.push(job.ring);
                        }
                        Err(_) if stopping => return,
                        Err(_) => std::thread::park_timeout(Duration::from_millis(200)),
                    }
                }
            })
            .context("cannot start the black box's writer thread")?;
        Ok(Self {
            armed: Some(Armed {
                ring: prefaulted(periods),
                spare: Some(prefaulted(periods)),
                jobs,
                returned,
                stop,
                writer,
            }),
            skipped: 0,
        })
    }

    /// Periods kept at most (0: disabled).
    pub fn capacity(&self) -> usize {
        self.armed.as_ref().map_or(0, |a| a.ring.capacity())
    }

    /// Periods held now.
    pub fn len(&self) -> usize {
        self.armed.as_ref().map_or(0, |a| a.ring.len())
    }

    /// True when nothing is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Triggers dropped because the writer still held the spare ring.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Keeps one period (the loop's path: a copy, no allocation).
    pub fn push(&mut self, p: &Period) {
        if let Some(a) = &mut self.armed {
            a.ring.push(*p);
        }
    }

    /// Freezes what is held and hands it to the writer (see the module
    /// docs); the ring goes on empty. `device_time_ns` is the device time
    /// of the fault. Returns false when nothing was handed over (disabled,
    /// empty, or the writer still busy: then counted in [`Self::skipped`]).
    /// No allocation with a borrowed `detail`.
    pub fn trigger(
        &mut self,
        kind: FaultKind,
        device_time_ns: u64,
        detail: impl Into<Cow<'static, str>>,
    ) -> bool {
        let Some(a) = &mut self.armed else {
            return false;
        };
        if a.ring.is_empty() {
            return false;
        }
        if a.spare.is_none() {
            a.spare = a.returned.pop().ok();
        }
        let Some(spare) = a.spare.take() else {
            self.skipped += 1;
            return false;
        };
        let frozen = std::mem::replace(&mut a.ring, spare);
        let job = Job {
            ring: frozen,
            kind,
            device_time_ns,
            detail: detail.into(),
        };
        match a.jobs.push(job) {
            Ok(()) => {
                a.writer.thread().unpark();
                true
            }
            Err(rtrb::PushError::Full(job)) => {
                // Cannot happen (one spare, one slot), but keep the periods.
                a.ring = job.ring;
                self.skipped += 1;
                false
            }
        }
    }

    /// Waits until every file handed over is written, then ends the writer.
    pub fn close(self) {
        if let Some(a) = self.armed {
            a.stop.store(true, Ordering::Release);
            a.writer.thread().unpark();
            let _ = a.writer.join();
        }
    }
}

/// A ring of `periods` whose pages have all been written once, so that the
/// loop's first pushes take no page fault.
fn prefaulted(periods: usize) -> Box<Ring<Period>> {
    let mut r = Box::new(Ring::with_capacity(periods));
    let blank = Period {
        sensors: Sensors::default(),
        torques: None,
        status: None,
    };
    for _ in 0..periods {
        r.push(blank);
    }
    r.clear();
    r
}

/// The file name: role, fault, wall time (ms since the Unix epoch), pid
/// and a counter.
fn file_name(ctx: &Context, kind: FaultKind, count: u32) -> String {
    let ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis());
    format!(
        "{}-{}-{ms}-{}-{count}.mcap",
        ctx.role,
        kind.as_str(),
        std::process::id()
    )
}

fn write(ctx: &Context, job: &Job, count: u32) -> Result<PathBuf> {
    std::fs::create_dir_all(&ctx.dir)
        .with_context(|| format!("cannot create {}", ctx.dir.display()))?;
    let path = ctx.dir.join(file_name(ctx, job.kind, count));
    write_file(&path, ctx, job)?;
    Ok(path)
}

fn write_file(path: &Path, ctx: &Context, job: &Job) -> Result<()> {
    let defs = channels(&ctx.ns);
    let index = |name: &str| {
        defs.iter()
            .position(|d| d.type_name == name)
            .expect("every wire type has a channel")
    };
    let (sensors, torques, status) = (
        index(<Sensors as wire::WireSample>::TYPE_NAME),
        index(<Torques as wire::WireSample>::TYPE_NAME),
        index(<Status as wire::WireSample>::TYPE_NAME),
    );
    let mut selected = vec![false; defs.len()];
    selected[sensors] = true;
    selected[torques] = job.ring.iter().any(|p| p.torques.is_some());
    selected[status] = job.ring.iter().any(|p| p.status.is_some());
    let info = SystemInfo {
        robot: ctx.robot.clone(),
        ns: ctx.ns.as_str().to_string(),
        joints: ctx.joints.clone(),
        timing: Some(ctx.timing.clone()),
        processes: Vec::new(),
    };
    let mut sink = Sink::create(path, &defs, &selected, &info)?;
    let mut meta = BTreeMap::new();
    meta.insert("role".to_string(), ctx.role.clone());
    meta.insert("fault".to_string(), job.kind.as_str().to_string());
    meta.insert("detail".to_string(), job.detail.to_string());
    meta.insert(
        "fault_device_time_ns".to_string(),
        job.device_time_ns.to_string(),
    );
    meta.insert("periods".to_string(), job.ring.len().to_string());
    meta.insert("capacity".to_string(), job.ring.capacity().to_string());
    meta.insert("period_ns".to_string(), ctx.period_ns.to_string());
    meta.insert("pid".to_string(), std::process::id().to_string());
    sink.write_metadata(FAULT_METADATA, meta)?;
    for p in job.ring.iter() {
        // Log time = device time: a command and a status get that of the
        // sensor sample of their period (as `pliant record` does).
        let t = p.sensors.device_time_ns;
        let mut put = |channel: usize, sample: AnySample| {
            sink.write(&Item {
                channel,
                log_time: t,
                publish_time: sample.stamp_ns(),
                sample,
            })
        };
        put(sensors, p.sensors.into())?;
        if let Some(c) = p.torques {
            put(torques, c.into())?;
        }
        if let Some(s) = p.status {
            put(status, s.into())?;
        }
    }
    sink.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ring_keeps_the_newest_oldest_first() {
        let mut r = Ring::with_capacity(4);
        assert!(r.is_empty());
        for i in 0..3 {
            r.push(i);
        }
        assert_eq!(r.iter().copied().collect::<Vec<_>>(), [0, 1, 2]);
        for i in 3..10 {
            r.push(i);
        }
        assert_eq!(r.len(), 4);
        assert_eq!(r.iter().copied().collect::<Vec<_>>(), [6, 7, 8, 9]);
        r.push(10);
        assert_eq!(r.iter().copied().collect::<Vec<_>>(), [7, 8, 9, 10]);
        r.clear();
        r.push(11);
        assert_eq!(r.iter().copied().collect::<Vec<_>>(), [11]);
        let mut z = Ring::with_capacity(0);
        z.push(1);
        assert!(z.is_empty());
    }

    #[test]
    fn a_gen3_black_box_of_two_seconds_takes_six_mb() {
        // Two rings (the live one and the spare) of 2000 periods at 1 kHz.
        let periods = periods(DEFAULT_SECONDS, 1_000_000, "x").unwrap();
        let bytes = 2 * periods * std::mem::size_of::<Period>();
        println!(
            "Period {} B (Sensors {} B, Torques {} B, Status {} B); two rings of {periods}: {bytes} B",
            std::mem::size_of::<Period>(),
            std::mem::size_of::<Sensors>(),
            std::mem::size_of::<Torques>(),
            std::mem::size_of::<Status>(),
        );
        assert_eq!(periods, 2000);
        // 1496 B a period: 2.99 MB a ring, 5.98 MB both (16-joint arrays).
        assert!(bytes < 6_000_000, "{bytes} B");
    }

    #[test]
    fn seconds_out_of_range_are_refused_by_name() {
        for bad in [-1.0, 61.0, f64::NAN] {
            let e = periods(bad, 1_000_000, "--black-box-seconds").unwrap_err();
            assert!(
                e.contains("--black-box-seconds") && e.contains("0 <= S <= 60"),
                "{e}"
            );
        }
        assert_eq!(periods(2.0, 1_000_000, "x").unwrap(), 2000);
        assert_eq!(periods(0.0, 1_000_000, "x").unwrap(), 0);
        assert_eq!(periods(0.0015, 1_000_000, "x").unwrap(), 2);
    }
}
