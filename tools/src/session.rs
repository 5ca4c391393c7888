//! A lockstep system under test: its processes, the ports a tool drives
//! it with, and the samples seen, timed by the plant's simulated clock.
//! `pliant demo` and `pliant compare` run their scenarios on it.

use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use wire::ipc::{Receiver, Sender};
use wire::service::{self, Buffer};
use wire::{Setpoint, Status, Truth, Wrench};

use crate::client::{Client, RobotArgs, SetpointAnswer};
use crate::supervise::{ProcessSpec, Supervisor};
use crate::system::{SystemOptions, plan};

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
pub struct Session {
    sup: Supervisor,
    specs: Vec<ProcessSpec>,
    client: Client,
    truth: Receiver<Truth>,
    status: Receiver<Status>,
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
    pub log: Option<std::path::PathBuf>,
}

impl Session {
    /// Start the lockstep system `opts` describes (`n` joints) and wait
    /// until the plant and the controller publish.
    pub fn start(
        opts: &SystemOptions,
        robot: &RobotArgs,
        n: usize,
        scratch: &std::path::Path,
    ) -> Result<Session> {
        Self::start_with(opts, robot, n, scratch, &SessionOptions::default())
    }

    /// [`Session::start`] with `extra`: every sample kept, the processes'
    /// output to a file.
    pub fn start_with(
        opts: &SystemOptions,
        robot: &RobotArgs,
        n: usize,
        scratch: &std::path::Path,
        extra: &SessionOptions,
    ) -> Result<Session> {
        let specs = plan(opts, scratch)?;
        // Subscribed before any process exists: the first period the plant
        // publishes is seen too, so a lockstep run's samples are all there.
        let client = robot.connect("pliant-session")?;
        let truth = Receiver::create(&client.node, &service::truth(&client.robot), Buffer::All)?;
        let status = Receiver::create(&client.node, &service::status(&client.robot), Buffer::All)?;
        let wrench = Sender::create(&client.node, &service::wrench(&client.robot))?;
        // Each process gets 150 ms to create its services before the next
        // opens them; not the last (the controller): the loop runs as soon
        // as it answers, and a session asleep then would lose the first
        // periods from its queue.
        let (last, head) = specs.split_last().context("an empty plan")?;
        let settle = Duration::from_millis(150);
        let mut sup = Supervisor::start_logged(head, settle, true, extra.log.as_deref())?;
        sup.add(last, Duration::ZERO, true)?;
        let mut s = Session {
            sup,
            specs,
            client,
            truth,
            status,
            wrench,
            last_truth: None,
            last_status: None,
            compute_ns: Vec::new(),
            trace: Vec::new(),
            goal: vec![f64::NAN; n],
            all_truth: extra.keep_all.then(|| Vec::with_capacity(extra.reserve)),
            all_status: extra.keep_all.then(|| Vec::with_capacity(extra.reserve)),
            n,
        };
        s.wait_status("the system", Duration::from_secs(30))?;
        Ok(s)
    }

    /// Pump until a status and a truth sample have been seen (clear
    /// `last_status` first to wait for a new one), within `timeout` of
    /// wall-clock time.
    pub fn wait_status(&mut self, what: &str, timeout: Duration) -> Result<()> {
        let wall = Instant::now();
        while self.last_status.is_none() || self.last_truth.is_none() {
            self.pump()?;
            if wall.elapsed() > timeout {
                bail!("{what} did not start within {timeout:?}");
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Ok(())
    }

    /// Simulated time of the newest truth sample, s.
    pub fn t(&self) -> f64 {
        self.last_truth
            .map_or(0.0, |s| s.device_time_ns as f64 * 1e-9)
    }

    /// Take every sample that arrived; record one trace point per 5 ms.
    pub fn pump(&mut self) -> Result<()> {
        if let Some(o) = self.sup.poll()? {
            bail!("a process died during the demo: {o:?}");
        }
        while let Some(s) = self.status.take_next()? {
            self.compute_ns.push(s.compute_ns);
            if let Some(all) = &mut self.all_status {
                all.push(s);
            }
            self.last_status = Some(s);
        }
        while let Some(s) = self.truth.take_next()? {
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
            if let Some(all) = &mut self.all_truth {
                all.push(s);
            }
            self.last_truth = Some(s);
        }
        Ok(())
    }

    /// Run until simulated time has advanced by `dt` s (wall-clock watchdog 120 s).
    pub fn advance(&mut self, dt: f64) -> Result<()> {
        let start = self.t();
        let wall = Instant::now();
        while self.t() < start + dt {
            self.pump()?;
            if wall.elapsed() > Duration::from_secs(120) {
                bail!(
                    "the loop stopped advancing (simulated t = {:.3} s)",
                    self.t()
                );
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        Ok(())
    }

    /// Send `sp` and wait for the controller's answer; a refusal is an
    /// error. `goal` is what the trace records as q_d.
    pub fn set(&mut self, sp: Setpoint, goal: Vec<f64>) -> Result<()> {
        match self.client.send_setpoint(sp, Duration::from_secs(10))? {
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
        match self.client.send_setpoint(sp, Duration::from_secs(10))? {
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
        self.sup.stop_all();
    }

    /// The newest truth sample.
    pub fn truth(&self) -> Truth {
        self.last_truth.expect("truth seen")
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
        self.sup.replace("controller", &spec)?;
        Ok(())
    }
}
