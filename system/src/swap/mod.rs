//! HAL hot swap: the handover both `pliant swap-hal` (no supervisor) and
//! `pliant up` (supervised) run, the monitor that measures a swap
//! ([`SwapMonitor`]), and the requester's side ([`swap_hal`]).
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

mod monitor;
mod requester;

pub use monitor::{SwapMonitor, SwapReport};
pub use requester::{SwapEvent, SwapRequest, swap_hal};

use std::time::{Duration, Instant};

use anyhow::Result;
use hal_node::Registered;
use wire::ipc::{IpcNode, Receiver, Sender};
use wire::service::{self, Buffer, Namespace};
use wire::{HalControl, Sensors};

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
    pub fn new(node: &IpcNode, ns: &Namespace, old_instance_id: u64) -> Result<Self> {
        let sensors = Receiver::create(node, &service::sensors(ns), Buffer::Latest)?;
        let release = Sender::create(node, &service::hal_control(ns))?;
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
