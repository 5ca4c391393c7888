//! HAL hot swap: the handover both `pliant swap-hal` (no supervisor) and
//! `pliant up` (supervised) run, and the monitor that measures a swap.
//!
//! Handover, in order:
//! 1. [`Handover::new`] opens a sensors reader and a release publisher
//!    *before* the new HAL starts, so that the new HAL's sensors publisher
//!    joining is seen (its `PUBLISHER_JOINED` event).
//! 2. The caller starts the new HAL with `--wait-for-port MS`: it opens
//!    everything but the arm's ownership token (`hal/owner`) and, for a sim
//!    HAL, the one-publisher currents service, and retries those.
//! 3. [`Handover::poll`], called every few ms: once the new HAL has joined
//!    (or after [`JOIN_FALLBACK`]), it publishes
//!    [`HalControl::release`] for the old instance on every call; the old HAL
//!    sees it within one period, stops driving (a Kortex arm goes back to
//!    position mode), drops its ports, then the token, and exits 0.
//! 4. The new HAL takes the token (and the currents port), starts driving
//!    (a Kortex HAL starts servoing only now), reads the device and
//!    publishes sensors under its own instance id; the controller, whose
//!    stream was not lost, follows it with its state kept (after a loss it
//!    re-initialises from the measurement) and answers it. The handover is
//!    done when a sensors sample with a new instance id arrives.
//!
//! In lockstep the plant does not move while no HAL commands it, so no
//! period passes without a command; in real time the plant runs on with the
//! last current and brakes after its own timeout if the gap is longer.

use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use hal_node::Registered;
use wire::ipc::{IpcNode, Receiver, Sender};
use wire::service::{self, Buffer, RobotName};
use wire::{HalControl, Readings, Sensors, Status, Truth};

/// How long a handover waits for the new HAL to join before releasing the
/// old one anyway (the new HAL then waits for the port).
pub const JOIN_FALLBACK: Duration = Duration::from_secs(3);

/// `--wait-for-port` given to a new HAL, ms.
pub const WAIT_FOR_PORT_MS: u64 = 10_000;

/// The registered backend `name` (one of [`hal_node::BACKENDS`], the
/// `hal --backend` values); the error names the accepted ones.
pub fn backend(name: &str) -> Result<&'static dyn Registered> {
    hal_node::find(hal_node::BACKENDS, name).map_err(anyhow::Error::msg)
}

/// Arguments that make a new HAL of backend `name` wait for the old one's
/// port, followed by the caller's `extra` backend options.
pub fn new_hal_args(name: &str, extra: &[String]) -> Vec<String> {
    let mut v = vec![
        "--backend".to_string(),
        name.to_string(),
        "--wait-for-port".to_string(),
        WAIT_FOR_PORT_MS.to_string(),
    ];
    v.extend(extra.iter().cloned());
    v
}

/// Where a handover stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HandoverState {
    /// The new HAL has not joined the sensors service yet.
    WaitingForNewHal,
    /// Release requests are going out; the new HAL has not published yet.
    Releasing,
    /// A HAL with this new instance id publishes sensors.
    Done(u64),
}

/// One HAL handover (see the module docs).
pub struct Handover {
    sensors: Receiver<Sensors>,
    release: Sender<HalControl>,
    old_instance_id: u64,
    started: Instant,
    joined: bool,
    releases_sent: u64,
}

impl Handover {
    /// Prepares the handover away from `old_instance_id`; call before the
    /// new HAL starts.
    pub fn new(node: &IpcNode, robot: &RobotName, old_instance_id: u64) -> Result<Self> {
        let sensors = Receiver::create(node, &service::sensors(robot), Buffer::Latest)?;
        let release = Sender::create(node, &service::hal_control(robot))?;
        Ok(Self {
            sensors,
            release,
            old_instance_id,
            started: Instant::now(),
            joined: false,
            releases_sent: 0,
        })
    }

    /// The instance being replaced.
    pub fn old_instance_id(&self) -> u64 {
        self.old_instance_id
    }

    /// Release requests published so far.
    pub fn releases_sent(&self) -> u64 {
        self.releases_sent
    }

    /// Advances the handover; never blocks.
    pub fn poll(&mut self) -> Result<HandoverState> {
        let wake = self.sensors.drain_events()?;
        // More than one publisher joining: only the new HAL joins now.
        self.joined |= wake.joined > 0;
        while let Some(s) = self.sensors.take_next()? {
            if s.hal_instance_id != self.old_instance_id {
                return Ok(HandoverState::Done(s.hal_instance_id));
            }
        }
        if !self.joined && self.started.elapsed() < JOIN_FALLBACK {
            return Ok(HandoverState::WaitingForNewHal);
        }
        let mut req = HalControl::release(self.old_instance_id);
        self.releases_sent += 1;
        req.seq = self.releases_sent;
        req.stamp_ns = wire::monotonic_ns();
        self.release.send(&req)?;
        Ok(HandoverState::Releasing)
    }
}

/// What one swap cost, measured from the controller's status (every sample)
/// and the plant's truth (every sample).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwapReport {
    /// The HAL instance replaced.
    pub old_instance_id: u64,
    /// The HAL instance that took over.
    pub new_instance_id: u64,
    /// Plant periods that passed without a command from either HAL: the
    /// plant's truth samples flagged [`Readings::UNCOMMANDED`] stamped after
    /// the controller's last command for the old HAL and up to its first for
    /// the new one. Counted at the plant because the HALs' device clocks
    /// differ (a sim HAL stamps plant time, a Kortex HAL its own clock).
    pub lost_periods: u64,
    /// Largest |Δtau_c| over the joints between the last command for the old
    /// HAL and the first for the new one, Nm.
    pub torque_step_nm: f64,
    /// Largest |Δtau_c| between consecutive commands before the swap (the
    /// normal step, for comparison), Nm.
    pub steady_step_nm: f64,
    /// Largest link-position change of any joint during the swap, relative
    /// to the pose when the swap began, rad.
    pub max_link_deviation_rad: f64,
    /// The plant reported its brakes engaged at some time during the swap.
    pub brakes_engaged: bool,
    /// Plant period, ns (from consecutive truth samples).
    pub period_ns: u64,
}

impl SwapReport {
    /// One `key=value` line (what `swap-hal` prints on stdout).
    pub fn line(&self) -> String {
        format!(
            "old_hal={:#018x} new_hal={:#018x} lost_periods={} torque_step_nm={:.6} steady_step_nm={:.6} max_link_deviation_rad={:.3e} brakes_engaged={} period_ns={}",
            self.old_instance_id,
            self.new_instance_id,
            self.lost_periods,
            self.torque_step_nm,
            self.steady_step_nm,
            self.max_link_deviation_rad,
            self.brakes_engaged,
            self.period_ns
        )
    }
}

fn max_step(a: &Status, b: &Status) -> f64 {
    a.tau_c()
        .iter()
        .zip(b.tau_c())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Follows status and truth while a swap runs; call [`SwapMonitor::pump`]
/// often (the queues hold 256 samples, a quarter second of a 1 kHz loop).
pub struct SwapMonitor {
    status: Receiver<Status>,
    truth: Receiver<Truth>,
    old: u64,
    last_old: Option<Status>,
    first_new: Option<Status>,
    new_count: u64,
    prev: Option<Status>,
    steady: f64,
    q0: Option<Truth>,
    last_truth_time: Option<u64>,
    period_ns: u64,
    deviation: f64,
    brakes: bool,
    /// Stamps (CLOCK_MONOTONIC, ns) of uncommanded plant periods.
    uncommanded: Vec<u64>,
}

impl SwapMonitor {
    /// Opens the readers; waits up to `timeout` for a first status and
    /// returns the monitor and the instance id of the HAL that the
    /// controller currently follows.
    pub fn start(node: &IpcNode, robot: &RobotName, timeout: Duration) -> Result<(Self, u64)> {
        let status = Receiver::create(node, &service::status(robot), Buffer::All)?;
        let truth = Receiver::create(node, &service::truth(robot), Buffer::All)?;
        let end = Instant::now() + timeout;
        let first = loop {
            if let Some(s) = status.recv_timeout(Duration::from_millis(20))?
                && s.hal_instance_id != 0
            {
                break s;
            }
            if Instant::now() > end {
                bail!(
                    "no controller following a HAL for robot '{}' (no status with a HAL id within {timeout:?})",
                    robot.as_str()
                );
            }
        };
        let old = first.hal_instance_id;
        let m = Self {
            status,
            truth,
            old,
            last_old: Some(first),
            first_new: None,
            new_count: 0,
            prev: Some(first),
            steady: 0.0,
            q0: None,
            last_truth_time: None,
            period_ns: 0,
            deviation: 0.0,
            brakes: false,
            uncommanded: Vec::new(),
        };
        Ok((m, old))
    }

    /// Takes every queued sample.
    pub fn pump(&mut self) -> Result<()> {
        while let Some(s) = self.status.take_next()? {
            if s.hal_instance_id == self.old && self.first_new.is_none() {
                if let Some(p) = &self.prev {
                    self.steady = self.steady.max(max_step(p, &s));
                }
                self.last_old = Some(s);
            } else if s.hal_instance_id != self.old && s.hal_instance_id != 0 {
                if self.first_new.is_none() {
                    self.first_new = Some(s);
                }
                self.new_count += 1;
            }
            self.prev = Some(s);
        }
        while let Some(t) = self.truth.take_next()? {
            if let Some(prev) = self.last_truth_time {
                let d = t.device_time_ns.saturating_sub(prev);
                if d > 0 && (self.period_ns == 0 || d < self.period_ns) {
                    self.period_ns = d;
                }
            }
            self.last_truth_time = Some(t.device_time_ns);
            let q0 = *self.q0.get_or_insert(t);
            let dev = t
                .q()
                .iter()
                .zip(q0.q())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            self.deviation = self.deviation.max(dev);
            self.brakes |= t.flags & Readings::BRAKES_ENGAGED != 0;
            if t.flags & Readings::UNCOMMANDED != 0 {
                self.uncommanded.push(t.stamp_ns);
            }
        }
        Ok(())
    }

    /// Status samples seen for the new HAL so far.
    pub fn new_samples(&self) -> u64 {
        self.new_count
    }

    /// The report, once a command for a new HAL was seen.
    pub fn report(&self) -> Option<SwapReport> {
        let new = self.first_new?;
        let old = self.last_old?;
        let period = if self.period_ns > 0 {
            self.period_ns
        } else {
            1_000_000
        };
        let lost = self
            .uncommanded
            .iter()
            .filter(|&&t| t > old.stamp_ns && t <= new.stamp_ns)
            .count() as u64;
        Some(SwapReport {
            old_instance_id: self.old,
            new_instance_id: new.hal_instance_id,
            lost_periods: lost,
            torque_step_nm: max_step(&old, &new),
            steady_step_nm: self.steady,
            max_link_deviation_rad: self.deviation,
            brakes_engaged: self.brakes,
            period_ns: period,
        })
    }
}
