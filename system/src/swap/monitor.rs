//! What a swap cost: the controller's status and the plant's truth,
//! followed while the swap runs.

use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use wire::ipc::{IpcNode, Receiver};
use wire::service::{self, Buffer, Namespace};
use wire::{Readings, Status, Truth};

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
    /// Plant period, ns, the shortest device-time step of consecutive truth
    /// samples; 0 when fewer than two were seen (nothing is assumed).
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
    pub fn start(node: &IpcNode, ns: &Namespace, timeout: Duration) -> Result<(Self, u64)> {
        let status = Receiver::create(node, &service::status(ns), Buffer::All)?;
        let truth = Receiver::create(node, &service::truth(ns), Buffer::All)?;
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
                    ns.as_str()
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
            period_ns: self.period_ns,
        })
    }
}
