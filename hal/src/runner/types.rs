//! What the HAL loop is told (its settings) and what it reports: its
//! counters, why it ended, its faults, and the observer it tells about each
//! period.

use crate::backend::{DeviceError, HalStats};
use node::TimingMode;
use wire::ipc::{RecvError, SendError};
use wire::{Sensors, Torques};

/// How the loop runs (validated by the binary's CLI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopSettings {
    /// Who sets the pace.
    pub timing: TimingMode,
    /// Control period, ns: the real-time tick, and stamped on every sensor
    /// sample as `period_ns` in both modes.
    pub period_ns: u64,
    /// Real time: after tick k the HAL waits for the answering command until
    /// tick k + `command_window_ns`, ns (default 0.8 × period).
    pub command_window_ns: u64,
    /// Lockstep: wall time the HAL waits for the answering command once the
    /// controller has answered once, ns (before that it waits forever).
    pub lockstep_timeout_ns: u64,
    /// Consecutive periods without a valid command after which the HAL
    /// commands the safe state (≥ 1).
    pub watchdog_periods: u32,
    /// Wall time without a new device measurement after which the device
    /// counts as lost, ns: counted from the first current command sent after
    /// the latest new measurement (from that measurement while none was
    /// sent: a device that waits for a command and re-publishes its last
    /// measurement is alive). Only after the first measurement.
    pub device_timeout_ns: u64,
    /// Stop cleanly after this many periods (None: run until a signal).
    pub cycles: Option<u64>,
    /// Spin instead of sleeping on events and on the tick.
    pub busy_poll: bool,
}

/// Loop counters, printed at stop.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LoopStats {
    /// Periods ended with a current command to the device.
    pub cycles: u64,
    /// Periods without an answer in time, after the controller had answered
    /// once (lockstep timeout or real-time deadline).
    pub misses: u64,
    /// Answers refused by the loop's checks ([`super::Checked`]:
    /// non-finite, out of limit, wrong length) plus malformed command
    /// samples.
    pub rejections: u64,
    /// … of which malformed samples (bad joint count or mode code).
    pub malformed: u64,
    /// Commands ignored because they answer another sample or HAL instance.
    pub stale: u64,
    /// Transitions into the safe state.
    pub safe_state_entries: u64,
    /// Real time: ticks skipped because a period overran the next tick.
    pub overruns: u64,
    /// Sensor samples published (repeats included).
    pub sensors_published: u64,
    /// The HAL's counters ([`super::Checked::stats`]).
    pub hal: HalStats,
}

/// Why the loop ended without a fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopEnd {
    /// SIGINT or SIGTERM.
    Signal,
    /// `--cycles` periods done.
    CyclesDone,
    /// A [`wire::HalControl::RELEASE`] for this instance arrived (hot swap).
    Released,
}

/// Why the loop stopped on a runtime fault (exit code 3).
#[derive(Debug, thiserror::Error)]
pub enum LoopFault {
    /// The device stopped sending measurements.
    #[error(
        "device lost: no measurement for {silent_ms} ms (device timeout {timeout_ms} ms) after {readings} readings; commanding nothing"
    )]
    DeviceLost {
        /// Silence when detected, ms.
        silent_ms: u64,
        /// The configured timeout, ms.
        timeout_ms: u64,
        /// Measurements read before.
        readings: u64,
    },
    /// The backend failed to reach the device.
    #[error(transparent)]
    Device(#[from] DeviceError),
    /// Publishing a sensor sample failed.
    #[error(transparent)]
    Send(#[from] SendError),
    /// Receiving commands failed.
    #[error(transparent)]
    Receive(#[from] RecvError),
}

/// What the loop tells an observer (the `hal` process's black box) at
/// the end of each period; called on the loop's path, so it must not
/// allocate, lock or block.
pub trait PeriodObserver {
    /// A period ended: `sensors` is its sample (as published), `command`
    /// the answer taken (applied or rejected; None: none in time).
    fn period(&mut self, sensors: &Sensors, command: Option<&Torques>);
    /// Something went wrong that the loop survives: `event` says what.
    fn event(&mut self, event: LoopEvent, sensors: &Sensors);
}

/// A fault the loop survives, reported to a [`PeriodObserver`] once per
/// occurrence (not every period it lasts).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopEvent {
    /// The loop's checks refused an answer (the first of a run of
    /// refusals).
    CommandRejected,
    /// The watchdog expired after the HAL had been commanded: it entered
    /// the safe state (a controller that stopped or died).
    Watchdog,
}
