//! A vendor emulator's link to a running `sim-plant` over iceoryx2: the
//! emulator is then a HAL-like client of the same plant a `sim` HAL
//! drives, so that a system can swap between the two. The currents port
//! (one publisher per robot) is taken only while the emulated arm is
//! driven and given back when it brakes, so that another HAL can take it.
//! What `kortex-emulator` and `franka-emulator` run with `--plant
//! iceoryx2`.
//!
//! Allocation: none per exchange (the currents sample is made once; the
//! ports' own). Opening and re-taking the port allocate.

use core::time::Duration;
use std::time::Instant;

use wire::iceoryx2::config::Config as Iceoryx2Config;
use wire::iceoryx2::prelude::SignalHandlingMode;
use wire::ipc::{self, IpcNode, PortError, Receiver, Sender};
use wire::service::{self, Buffer, Namespace, ServiceSpec};
use wire::{Currents, Readings, monotonic_ns};

/// How long an exchange waits for the plant's answer.
pub const PLANT_REPLY_WAIT: Duration = Duration::from_millis(3);

/// Why the link could not open.
#[derive(Debug, thiserror::Error)]
pub enum PlantLinkError {
    /// The node or a port could not be opened.
    #[error("iceoryx2: {0}")]
    Ipc(String),
    /// No plant publishes readings.
    #[error(
        "no sim-plant publishes readings for robot '{robot}' (service {service:?}, none within {waited:?}); start `sim-plant --robot {robot}` with the same iceoryx2 prefix first"
    )]
    NoPlant {
        /// The robot namespace.
        robot: String,
        /// The readings service.
        service: String,
        /// How long it waited.
        waited: Duration,
    },
}

/// Counters of the link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PlantLinkStats {
    /// Exchanges that found the currents port held by another process.
    pub port_busy: u64,
    /// Exchanges whose readings did not come within [`PLANT_REPLY_WAIT`].
    pub late: u64,
    /// Currents samples sent.
    pub sent: u64,
    /// The currents port is held now.
    pub port_held: bool,
}

/// The link; see the module docs.
pub struct PlantLink {
    // Field order = drop order: ports before their node.
    readings: Receiver<Readings>,
    tx: Option<Sender<Currents>>,
    node: IpcNode,
    currents_spec: ServiceSpec<Currents>,
    currents: Currents,
    last: Readings,
    stats: PlantLinkStats,
}

impl PlantLink {
    /// Opens a node named `node_name` and the readings port of `robot`,
    /// and waits up to `startup` for the first readings. Signal handling
    /// is left to the caller's process.
    pub fn connect(
        node_name: &str,
        robot: &Namespace,
        iceoryx2: &Iceoryx2Config,
        startup: Duration,
    ) -> Result<Self, PlantLinkError> {
        let ipc_err = |e: &dyn std::fmt::Display| PlantLinkError::Ipc(e.to_string());
        let node = ipc::open_node_with(node_name, iceoryx2, SignalHandlingMode::Disabled)
            .map_err(|e| ipc_err(&e))?;
        let spec = service::readings(robot);
        let readings = Receiver::create(&node, &spec, Buffer::Latest).map_err(|e| ipc_err(&e))?;
        let first = readings
            .recv_timeout(startup)
            .map_err(|e| ipc_err(&e))?
            .ok_or_else(|| PlantLinkError::NoPlant {
                robot: robot.to_string(),
                service: spec.name.clone(),
                waited: startup,
            })?;
        let mut currents =
            Currents::new(first.n_joints()).expect("readings passed the wire joint-count check");
        currents.hal_instance_id = crate::new_instance_id();
        Ok(Self {
            readings,
            tx: None,
            node,
            currents_spec: service::currents(robot),
            currents,
            last: first,
            stats: PlantLinkStats::default(),
        })
    }

    /// The newest readings seen.
    pub fn last(&self) -> &Readings {
        &self.last
    }

    /// The counters.
    pub fn stats(&self) -> PlantLinkStats {
        PlantLinkStats {
            port_held: self.tx.is_some(),
            ..self.stats
        }
    }

    fn accept(&mut self, r: Readings) -> Result<(), String> {
        if r.n_joints() != self.last.n_joints() {
            return Err(format!(
                "plant readings have {} joints, the emulated arm {}",
                r.n_joints(),
                self.last.n_joints()
            ));
        }
        self.last = r;
        Ok(())
    }

    /// Takes the newest queued readings, without blocking.
    pub fn take_latest(&mut self) -> Result<(), String> {
        match self.readings.take_latest() {
            Ok(Some(r)) => self.accept(r),
            Ok(None) => Ok(()),
            Err(e) => Err(e.to_string()),
        }
    }

    fn send(&mut self, current: &[f64], flags: u32) -> Result<(), String> {
        let Some(tx) = &self.tx else {
            return Ok(());
        };
        let c = &mut self.currents;
        c.seq += 1;
        c.flags = flags;
        c.readings_seq = self.last.seq;
        c.stamp_ns = monotonic_ns();
        match current {
            [] => c.current_mut().fill(0.0),
            _ => c.current_mut().copy_from_slice(current),
        }
        tx.send(c).map_err(|e| e.to_string())?;
        self.stats.sent += 1;
        Ok(())
    }

    /// A driven period: takes the currents port if free, sends `current`
    /// (A), waits up to [`PLANT_REPLY_WAIT`] for the plant's next readings.
    /// `Ok(false)`: another process holds the port (nothing was sent).
    pub fn exchange(&mut self, current: &[f64]) -> Result<bool, String> {
        if self.tx.is_none() {
            match Sender::create(&self.node, &self.currents_spec) {
                Ok(tx) => self.tx = Some(tx),
                Err(PortError::PublisherTaken { .. }) => {
                    // A killed holder's port is freed by the clean-up.
                    ipc::cleanup_dead_nodes(&self.node);
                    self.stats.port_busy += 1;
                    self.take_latest()?;
                    return Ok(false);
                }
                Err(e) => return Err(e.to_string()),
            }
        }
        let answered = self.last.seq;
        self.send(current, 0)?;
        let deadline = Instant::now() + PLANT_REPLY_WAIT;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.readings.recv_timeout(left) {
                Ok(Some(r)) => {
                    self.accept(r)?;
                    if r.seq > answered {
                        return Ok(true);
                    }
                }
                Ok(None) => {
                    self.stats.late += 1;
                    return Ok(true);
                }
                Err(e) => return Err(e.to_string()),
            }
        }
    }

    /// Brakes the plant (zero current, `BRAKE`) and gives the currents
    /// port back, so another HAL can take it. No-op when not held.
    pub fn release(&mut self) {
        if self.tx.is_some() {
            // Best effort: the plant brakes on its own timeout anyway.
            let _ = self.send(&[], Currents::BRAKE);
            self.tx = None;
        }
    }
}
