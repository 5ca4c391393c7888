//! Running a scenario: a lockstep session with the scenario's schedules,
//! run to the scenario's end, every truth and status sample kept.
//!
//! Or, behind an emulated vendor arm ([`Target::hal`]), a real-time
//! system planned and started as `pliant up --hal …` starts it: the
//! emulator's clock is the plant's (it starts the robot's clock at the
//! plant's time), so the HAL's device time, the truth's and the schedules'
//! are one clock. The scenario's time 0 is then [`REALTIME_START_NS`] of
//! device time after the plant's first period (the system has started and
//! holds by then): every input is scheduled that much later, and the log
//! reads every sample that much earlier ([`Log::shifted`]).
//!
//! The loop runs some 40 000 periods a second in lockstep and nothing
//! waits for the tool that records it, so the recorder's queues are what
//! lets it fall behind for a while (a thread off the CPU on a loaded
//! machine): the run's truth and status services are created here, before
//! any process, with queues of [`QUEUE`] samples (about 0.1 s of the loop;
//! the iceoryx2 segments then hold 8 × that many samples, some 60 MB for
//! both services, touched as they are used). A run that lost samples all
//! the same is started again ([`super::SamplesLost`]).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use model::Model;
use node::TimingMode;
use wire::ipc::{PrefixGuard, Receiver};
use wire::service::{self, Buffer};
use wire::{Status, Truth};

use super::log::{Log, SamplesLost};
use super::{Scenario, Schedules};
use crate::Connect;
use crate::SystemOptions;
use crate::TargetArgs;
use crate::config::SystemConfig;
use crate::plan::{HalChoice, plan_for};
use crate::session::{Session, SessionOptions, lockstep_patience};

/// Starts of one run at most (see [`Outcome::attempts`]).
pub const MAX_ATTEMPTS: u32 = 3;

/// Samples the run's recorder may fall behind by, per service (see the
/// module docs).
pub const QUEUE: usize = 4096;

/// Device time of a real-time run's scenario time 0, ns: the processes
/// start one after another (150 ms apart, the emulator's ports awaited),
/// and the controller holds the arm well within this.
pub const REALTIME_START_NS: u64 = 3_000_000_000;

/// Periods a real-time run goes on past the scenario's end (on both
/// clocks, the plant's and the HAL's).
const REALTIME_TAIL_PERIODS: f64 = 50.0;

/// Where and how a scenario runs.
pub struct Target<'a> {
    /// Robot package, namespace and iceoryx2 prefix (the run's own: it is
    /// given back when the run ends, however it ends).
    pub robot: &'a TargetArgs,
    /// The whole configuration (the run's system file).
    pub system: &'a SystemConfig,
    /// Append the processes' output to this file (None: inherited).
    pub output: Option<PathBuf>,
    /// The device behind the HAL: [`HalChoice::Sim`] runs in lockstep; an
    /// emulated vendor arm in real time, through its backend (see the
    /// module docs).
    pub hal: HalChoice,
    /// SCHED_FIFO priority for every loop process (real time only; None:
    /// normal scheduling).
    pub fifo: Option<u8>,
    /// mlockall in every loop process (real time only).
    pub mlock: bool,
}

/// What a run gave.
pub struct Outcome {
    /// Its samples.
    pub log: Log,
    /// The inputs it ran with.
    pub schedules: Schedules,
    /// The scenario's end, ns of device time.
    pub end_ns: u64,
    /// Periods the HAL held the previous current (the controller was late
    /// past the HAL's lockstep answer timeout, 10 s here); 0 =
    /// bit-reproducible.
    pub hal_misses: u64,
    /// Simulated time when the run stopped, s.
    pub sim_s: f64,
    /// Wall-clock time from the first start to the last stop, s.
    pub wall_s: f64,
    /// Times the run was started: one whose samples the session lost
    /// ([`SamplesLost`]) is started again, up to [`MAX_ATTEMPTS`].
    pub attempts: u32,
}

/// Runs `sc` on `target` (a robot of `model`); `attempts` counts the
/// starts, also when the run fails.
pub fn run(model: &Model, sc: &Scenario, target: &Target, attempts: &mut u32) -> Result<Outcome> {
    let wall = Instant::now();
    let schedules = sc.schedules(model.nq())?;
    let (log, hal_misses, sim_s) = loop {
        *attempts += 1;
        let attempt = (|| {
            // Gives the run's prefix back once its processes and nodes
            // are gone (declared first: dropped last), however it ends.
            let _owned = PrefixGuard::new(&target.robot.iceoryx2()?);
            drive(model, sc, &schedules, target)
        })();
        match attempt {
            Err(e) if e.is::<SamplesLost>() && *attempts < MAX_ATTEMPTS => continue,
            other => break other?,
        }
    };
    Ok(Outcome {
        log,
        schedules,
        end_ns: sc.end_ns,
        hal_misses,
        sim_s,
        wall_s: wall.elapsed().as_secs_f64(),
        attempts: *attempts,
    })
}

/// Every truth and status sample of a run, taken from subscribers of
/// its own whose services it created (queues of [`QUEUE`]).
struct Recorder {
    truth: Receiver<Truth>,
    status: Receiver<Status>,
    all_truth: Vec<Truth>,
    all_status: Vec<Status>,
}

impl Recorder {
    /// Subscribes on `client`'s node before any process of the run exists
    /// (its first period is seen too), room for `reserve` samples of each:
    /// a vector that grows copies itself at every power of two, which
    /// stalls the recorder longer than its queues last.
    fn open(client: &crate::Client, reserve: usize) -> Result<Recorder> {
        let mut truth = service::truth(&client.ns);
        truth.max_buffer = QUEUE;
        let mut status = service::status(&client.ns);
        status.max_buffer = QUEUE;
        Ok(Recorder {
            truth: Receiver::create(&client.node, &truth, Buffer::All)?,
            status: Receiver::create(&client.node, &status, Buffer::All)?,
            all_truth: Vec::with_capacity(reserve),
            all_status: Vec::with_capacity(reserve),
        })
    }

    /// Takes every sample that arrived.
    fn pump(&mut self) -> Result<()> {
        while let Some(s) = self.status.take_next()? {
            self.all_status.push(s);
        }
        while let Some(s) = self.truth.take_next()? {
            self.all_truth.push(s);
        }
        Ok(())
    }
}

/// Starts the system, runs it to the scenario's end, stops it: the
/// samples, the HAL's missed periods, the simulated seconds.
fn drive(
    model: &Model,
    sc: &Scenario,
    sched: &Schedules,
    target: &Target,
) -> Result<(Log, u64, f64)> {
    let scratch = tempfile::tempdir()?;
    let dir = scratch.path();
    let realtime = target.hal != HalChoice::Sim;
    let t0_ns = if realtime { REALTIME_START_NS } else { 0 };
    let opts = system_options(sched, target, dir, t0_ns)?;
    let period = target.system.plant.control_period;
    let end = (sc.end_ns + t0_ns) as f64 * 1e-9;
    let session_opts = SessionOptions {
        keep_all: false,
        reserve: 0,
        log: target.output.clone(),
    };
    let robot = target.robot;
    let client = robot.connect("pliant-scenario")?;
    // The whole run and its stop, with room to spare.
    let mut rec = Recorder::open(&client, (end / period) as usize + 2_000)?;
    let mut s = if realtime {
        let specs = plan_for(&opts, target.hal, dir)?;
        let log = target.output.clone();
        let mut s = Session::launch(
            robot,
            "pliant-session",
            specs,
            model.nq(),
            &session_opts,
            |specs| {
                let mut specs = specs.to_vec();
                let output = (true, log.as_deref());
                crate::up::start_processes(&mut specs, target.hal, dir, robot, output)
                    .map(|(sup, _)| sup)
            },
        )?;
        s.wait_status("the system", Duration::from_secs(30))?;
        s
    } else {
        Session::start_with(&opts, robot, model.nq(), dir, &session_opts)?
    };
    let sensors = Receiver::create(&client.node, &service::sensors(&client.ns), Buffer::Latest)?;
    // Past the end, so the last figures' period is in; the session watches
    // the processes and the loop's progress meanwhile.
    let tail = if realtime {
        REALTIME_TAIL_PERIODS * period
    } else {
        period
    };
    // Real time: until the HAL's clock (the status) is past the end too;
    // it may trail the plant's (an emulated Kortex arm's by some 0.3 s).
    let hal_t = |s: &Session| s.status().device_time_ns as f64 * 1e-9;
    while s.t() < end + tail || (realtime && hal_t(&s) < end + tail) {
        s.advance(period)?;
        rec.pump()?;
    }
    let misses = wait_sensors(&sensors)?;
    let sim_s = s.t();
    s.stop();
    rec.pump()?;
    let dt_ns = (period * 1e9).round() as u64;
    let log = if realtime {
        Log::shifted(dt_ns, &rec.all_truth, &rec.all_status, sc.end_ns, t0_ns)?
    } else {
        Log::new(dt_ns, &rec.all_truth, &rec.all_status, sc.end_ns)?
    };
    Ok((log, misses, sim_s))
}

/// The run's system: the configuration as a system file, the schedules as
/// the controller's and the plant's inputs, in `dir`.
fn system_options(
    sched: &Schedules,
    target: &Target,
    dir: &Path,
    t0_ns: u64,
) -> Result<SystemOptions> {
    let system_file = dir.join("system.toml");
    std::fs::write(&system_file, toml::to_string(&target.system.to_table())?)?;
    // Scenario time 0 at device time t0_ns (0 in lockstep).
    let mut sched = sched.clone();
    for e in &mut sched.setpoints {
        e.at_device_time_ns += t0_ns;
    }
    for e in &mut sched.wrenches {
        e.at_device_time_ns += t0_ns;
    }
    for e in &mut sched.changes {
        e.at_device_time_ns += t0_ns;
    }
    let setpoints = dir.join("setpoints.jsonl");
    std::fs::write(&setpoints, wire::schedule::to_lines(&sched.setpoints))?;
    let wrenches = dir.join("wrenches.jsonl");
    std::fs::write(&wrenches, wire::schedule::to_lines(&sched.wrenches))?;
    if let Some(out) = &target.output {
        let _ = std::fs::remove_file(out);
    }
    let path = |p: &Path| p.display().to_string();
    let realtime = target.hal != HalChoice::Sim;
    let mut extra = if realtime {
        // The real arm's timeouts, as `pliant up` runs it.
        Vec::new()
    } else {
        lockstep_patience()
    };
    // The HAL's answer timeout too (10 s, not 100 ms): a controller late
    // past it costs a period without a new command, and the run then
    // differs from every other. It no longer slows the loop (a demo ran
    // 0.96-1.97 s wall with it, the same as with 100 ms); the session's
    // note that it did predates the spin-then-block waits.
    if !realtime {
        extra.push((
            "hal".into(),
            vec!["--lockstep-timeout".into(), "10000".into()],
        ));
    }
    let mut controller = vec!["--setpoints".into(), path(&setpoints)];
    if !sched.changes.is_empty() {
        let changes = dir.join("changes.jsonl");
        std::fs::write(&changes, wire::schedule::to_lines(&sched.changes))?;
        controller.extend(["--changes".into(), path(&changes)]);
    }
    extra.push(("controller".into(), controller));
    extra.push((
        "sim-plant".into(),
        vec!["--wrenches".into(), path(&wrenches)],
    ));
    Ok(SystemOptions {
        robot: target.robot.clone(),
        timing: if realtime {
            TimingMode::Realtime
        } else {
            TimingMode::Lockstep
        },
        config: Some(system_file),
        law: None,
        pin: None,
        fifo: if realtime { target.fifo } else { None },
        mlock: realtime && target.mlock,
        extra,
        controller_cmd: None,
    })
}

/// The HAL's count of periods without the controller's answer in time,
/// from its newest sensor sample.
fn wait_sensors(sensors: &Receiver<wire::Sensors>) -> Result<u64> {
    let end = Instant::now() + Duration::from_secs(5);
    loop {
        if let Some(s) = sensors.take_latest()? {
            return Ok(s.deadline_misses);
        }
        if Instant::now() > end {
            bail!("no sensor sample from the HAL within 5 s");
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}
