//! A running system as a program drives it: its processes, the ports a tool
//! drives it with, and the samples seen, timed by the plant's simulated
//! clock. `pliant demo`, `pliant compare` and `pliant sim batch` run their
//! scenarios on a [`Session`] of supervised processes; the end-to-end tests
//! run theirs on the same type with their own guarded children
//! ([`Session::launch`] takes whatever runs the processes).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use wire::ipc::{Receiver, Sender};
use wire::service::{self, Buffer};
use wire::{Setpoint, Status, Truth, Wrench};

use crate::client::{Client, Connect, SetpointAnswer, TargetArgs};
use crate::plan::{SystemOptions, plan};
use crate::supervise::{ProcessSpec, Supervisor};

/// Extra process arguments of a scenario run in lockstep: simulated time
/// does not pass while a process waits, so the wall-clock timeouts that
/// guard a real arm (the HAL's device timeout, the controller's sensor
/// timeout: 100 ms and 50 periods) only turn a slow or loaded machine into
/// a failed run. Ten seconds each. (The HAL's lockstep answer timeout stays
/// at its 100 ms: a late answer costs one period without a new command,
/// and a 10 s answer timeout makes this machine's lockstep loop ten times
/// slower, 1.3x instead of 14x real time in the demo, for a reason not yet
/// found.)
pub fn lockstep_patience() -> Vec<(String, Vec<String>)> {
    let v = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    vec![
        ("hal".into(), v(&["--device-timeout", "10000"])),
        ("controller".into(), v(&["--sensor-timeout", "10000"])),
    ]
}

/// Whatever runs a session's processes: a [`Supervisor`], or a test's
/// guarded children.
pub trait Processes {
    /// An error naming the first process that exited, if one did.
    fn check(&mut self) -> Result<()>;
    /// Stops every process.
    fn stop_all(&mut self);
    /// What the processes said so far (their output), for an error about
    /// the system; empty when they write nowhere to read back.
    fn describe(&self) -> String {
        String::new()
    }
}

impl Processes for Supervisor {
    fn check(&mut self) -> Result<()> {
        if let Some(o) = self.poll()? {
            bail!("a process died during the demo: {o:?}");
        }
        Ok(())
    }

    fn stop_all(&mut self) {
        Supervisor::stop_all(self);
    }
}

/// One sample of a recorded run, for summaries and plots.
#[derive(Debug, Clone)]
pub struct Trace {
    /// Simulated time, s.
    pub t: f64,
    /// True link positions, rad.
    pub q: Vec<f64>,
    /// Goal in joint space at that time (NaN in task mode), rad.
    pub q_d: Vec<f64>,
    /// Commanded torque, Nm.
    pub tau_c: Vec<f64>,
}

/// A running system: processes, ports and the last samples seen.
pub struct Session<P: Processes = Supervisor> {
    /// The session's node in the system's namespace.
    pub client: Client,
    /// Every truth sample, in order ([`Session::pump`] takes them).
    pub truth_rx: Receiver<Truth>,
    /// Every status sample, in order ([`Session::pump`] takes them).
    pub status_rx: Receiver<Status>,
    wrench: Sender<Wrench>,
    /// The newest truth sample seen.
    pub last_truth: Option<Truth>,
    /// The newest status sample seen.
    pub last_status: Option<Status>,
    /// The controller's compute time of every status seen, ns.
    pub compute_ns: Vec<u64>,
    /// One point per 5 ms of simulated time.
    pub trace: Vec<Trace>,
    /// The joint goal the trace records (NaN: none or a task goal), rad.
    pub goal: Vec<f64>,
    /// Every truth sample seen, in order ([`SessionOptions::keep_all`]).
    pub all_truth: Option<Vec<Truth>>,
    /// Every status sample seen, in order ([`SessionOptions::keep_all`]).
    pub all_status: Option<Vec<Status>>,
    n: usize,
    specs: Vec<ProcessSpec>,
    /// The processes; the last field, so they stop after the ports close
    /// (a test's namespace, dropped with them, gives its prefix back then).
    pub processes: P,
}

/// What a [`Session`] keeps and where its processes write.
#[derive(Debug, Clone, Default)]
pub struct SessionOptions {
    /// Keep every truth and status sample ([`Session::all_truth`],
    /// [`Session::all_status`]): about 1.7 kB per control period.
    pub keep_all: bool,
    /// With `keep_all`: room for this many samples of each, reserved at
    /// start. A vector that grows copies itself at every power of two, and
    /// at 16 384 periods (two 13–15 MB copies) that stalled the session
    /// longer than the subscribers' 256 samples last in lockstep.
    pub reserve: usize,
    /// Append the processes' stdout and stderr to this file (None: inherited).
    pub log: Option<PathBuf>,
}

/// How long the session waits for the controller's answer to a setpoint.
const SETPOINT_TIMEOUT: Duration = Duration::from_secs(10);

/// Wall-clock watchdog of [`Session::advance`].
const ADVANCE_WATCHDOG: Duration = Duration::from_secs(120);

impl Session<Supervisor> {
    /// Start the lockstep system `opts` describes (`n` joints) and wait
    /// until the plant and the controller publish.
    pub fn start(
        opts: &SystemOptions,
        robot: &TargetArgs,
        n: usize,
        scratch: &Path,
    ) -> Result<Session> {
        Self::start_with(opts, robot, n, scratch, &SessionOptions::default())
    }

    /// [`Session::start`] with `extra`: every sample kept, the processes'
    /// output to a file.
    pub fn start_with(
        opts: &SystemOptions,
        robot: &TargetArgs,
        n: usize,
        scratch: &Path,
        extra: &SessionOptions,
    ) -> Result<Session> {
        let specs = plan(opts, scratch)?;
        let mut s = Session::launch(robot, "pliant-session", specs, n, extra, |specs| {
            // Each process gets 150 ms to create its services before the
            // next opens them; not the last (the controller): the loop runs
            // as soon as it answers, and a session asleep then would lose
            // the first periods from its queue.
            let (last, head) = specs.split_last().context("an empty plan")?;
            let settle = Duration::from_millis(150);
            let mut sup = Supervisor::start_logged(head, settle, true, extra.log.as_deref())?;
            sup.add(last, Duration::ZERO, true)?;
            Ok(sup)
        })?;
        s.wait_status("the system", Duration::from_secs(30))?;
        Ok(s)
    }

    /// Replace the controller process with one started with `extra` arguments.
    pub fn restart_controller(&mut self, extra: &[&str]) -> Result<()> {
        let mut spec = self
            .specs
            .iter()
            .find(|p| p.name == "controller")
            .cloned()
            .expect("controller in plan");
        spec.args.extend(extra.iter().map(|s| s.to_string()));
        self.processes.replace("controller", &spec)?;
        Ok(())
    }
}

impl<P: Processes> Session<P> {
    /// Opens the session's ports in `target`'s namespace (node `role`),
    /// then has `start` start the planned processes `specs` (`n` joints).
    /// Subscribed before any process exists: the first period the plant
    /// publishes is seen too, so a lockstep run's samples are all there.
    pub fn launch(
        target: &TargetArgs,
        role: &str,
        specs: Vec<ProcessSpec>,
        n: usize,
        keep: &SessionOptions,
        start: impl FnOnce(&[ProcessSpec]) -> Result<P>,
    ) -> Result<Session<P>> {
        let client = target.connect(role)?;
        let truth_rx = Receiver::create(&client.node, &service::truth(&client.ns), Buffer::All)?;
        let status_rx = Receiver::create(&client.node, &service::status(&client.ns), Buffer::All)?;
        let wrench = Sender::create(&client.node, &service::wrench(&client.ns))?;
        let processes = start(&specs)?;
        Ok(Session {
            client,
            truth_rx,
            status_rx,
            wrench,
            last_truth: None,
            last_status: None,
            compute_ns: Vec::new(),
            trace: Vec::new(),
            goal: vec![f64::NAN; n],
            all_truth: keep.keep_all.then(|| Vec::with_capacity(keep.reserve)),
            all_status: keep.keep_all.then(|| Vec::with_capacity(keep.reserve)),
            n,
            specs,
            processes,
        })
    }

    /// The processes as planned (name, program, arguments).
    pub fn specs(&self) -> &[ProcessSpec] {
        &self.specs
    }

    /// Pump until a status and a truth sample have been seen (clear
    /// `last_status` first to wait for a new one), within `timeout` of
    /// wall-clock time.
    pub fn wait_status(&mut self, what: &str, timeout: Duration) -> Result<()> {
        let wall = Instant::now();
        while self.last_status.is_none() || self.last_truth.is_none() {
            self.pump()?;
            if wall.elapsed() > timeout {
                bail!("{what} did not start within {timeout:?}{}", self.said());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Ok(())
    }

    /// Pump until the loop has run: a status seen, and a truth sample after
    /// the plant's first period; within `timeout` of wall-clock time.
    pub fn wait_running(&mut self, timeout: Duration) -> Result<()> {
        let wall = Instant::now();
        while self.last_status.is_none() || self.last_truth.is_none() || self.t() <= 0.0 {
            self.pump()?;
            if wall.elapsed() > timeout {
                bail!("the system did not start within {timeout:?}{}", self.said());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Ok(())
    }

    /// `:` and what the processes said, for an error (nothing when they
    /// said nothing readable).
    fn said(&self) -> String {
        let d = self.processes.describe();
        if d.is_empty() { d } else { format!(":\n{d}") }
    }

    /// Simulated time of the newest truth sample, s.
    pub fn t(&self) -> f64 {
        self.last_truth
            .map_or(0.0, |s| s.device_time_ns as f64 * 1e-9)
    }

    /// Take every sample that arrived; record one trace point per 5 ms.
    pub fn pump(&mut self) -> Result<()> {
        self.pump_with(&mut |_| {})
    }

    /// [`Session::pump`], calling `each` on every truth sample taken.
    fn pump_with(&mut self, each: &mut dyn FnMut(&Truth)) -> Result<()> {
        self.processes.check()?;
        while let Some(s) = self.status_rx.take_next()? {
            self.compute_ns.push(s.compute_ns);
            if let Some(all) = &mut self.all_status {
                all.push(s);
            }
            self.last_status = Some(s);
        }
        while let Some(s) = self.truth_rx.take_next()? {
            let t = s.device_time_ns as f64 * 1e-9;
            if self.trace.last().is_none_or(|p| t - p.t >= 0.005) {
                let tau_c = self
                    .last_status
                    .map_or(vec![0.0; self.n], |st| st.tau_c[..self.n].to_vec());
                self.trace.push(Trace {
                    t,
                    q: s.q[..self.n].to_vec(),
                    q_d: self.goal.clone(),
                    tau_c,
                });
            }
            each(&s);
            if let Some(all) = &mut self.all_truth {
                all.push(s);
            }
            self.last_truth = Some(s);
        }
        Ok(())
    }

    /// Run until simulated time has advanced by `dt` s (wall-clock watchdog 120 s).
    pub fn advance(&mut self, dt: f64) -> Result<()> {
        self.advance_with(dt, |_| {})
    }

    /// [`Session::advance`], calling `each` on every truth sample on the way.
    pub fn advance_with(&mut self, dt: f64, mut each: impl FnMut(&Truth)) -> Result<()> {
        let start = self.t();
        let wall = Instant::now();
        while self.t() < start + dt {
            self.pump_with(&mut each)?;
            if wall.elapsed() > ADVANCE_WATCHDOG {
                bail!(
                    "the loop stopped advancing (simulated t = {:.3} s){}",
                    self.t(),
                    self.said()
                );
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        Ok(())
    }

    /// Send `sp` and wait (up to `timeout`) for the controller's answer, as
    /// it is; the trace's goal is left as it was.
    pub fn send_setpoint(&self, sp: Setpoint, timeout: Duration) -> Result<SetpointAnswer> {
        self.client.send_setpoint(sp, timeout)
    }

    /// Send `sp` and wait for the controller's answer; a refusal is an
    /// error. `goal` is what the trace records as q_d.
    pub fn set(&mut self, sp: Setpoint, goal: Vec<f64>) -> Result<()> {
        match self.client.send_setpoint(sp, SETPOINT_TIMEOUT)? {
            SetpointAnswer::Accepted => {
                self.goal = goal;
                Ok(())
            }
            SetpointAnswer::Refused(why) => {
                bail!("the controller refused the setpoint: {why}")
            }
        }
    }

    /// Send `sp`; `Ok(false)` when the controller refuses it (nothing changes).
    pub fn try_set(&mut self, sp: Setpoint, goal: Vec<f64>) -> Result<bool> {
        match self.client.send_setpoint(sp, SETPOINT_TIMEOUT)? {
            SetpointAnswer::Accepted => {
                self.goal = goal;
                Ok(true)
            }
            SetpointAnswer::Refused(_) => Ok(false),
        }
    }

    /// Apply wrench `w` on the plant (stamped now); an error when no plant
    /// takes it within 1 s.
    pub fn push(&mut self, mut w: Wrench) -> Result<()> {
        w.seq = wire::monotonic_ns();
        w.stamp_ns = w.seq;
        for _ in 0..100 {
            self.wrench.update_connections()?;
            if self.wrench.send(&w)? > 0 {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        bail!("the plant did not receive the push")
    }

    /// Stop every process of the system.
    pub fn stop(&mut self) {
        self.processes.stop_all();
    }

    /// The newest truth sample.
    pub fn truth(&self) -> Truth {
        self.last_truth.expect("truth seen")
    }

    /// The newest status sample.
    pub fn status(&self) -> Status {
        self.last_status.expect("status seen")
    }

    /// Closes the session's ports and hands back its processes (still
    /// running): for a caller that stops them itself and checks how.
    pub fn into_processes(self) -> P {
        let Session {
            client,
            truth_rx,
            status_rx,
            wrench,
            processes,
            ..
        } = self;
        drop((truth_rx, status_rx, wrench, client));
        processes
    }
}
