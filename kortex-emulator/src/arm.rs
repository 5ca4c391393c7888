//! The emulated arm's physics: the embedded [`Plant`] or the bridge to a
//! running `sim-plant` over iceoryx2 (its ports live on the UDP thread).

use std::time::{Duration, Instant};

use model::Model;
use sim_plant::{Plant, PlantParams};
use wire::iceoryx2::prelude::SignalHandlingMode;
use wire::ipc::{self, IpcNode, PortError, Receiver, Sender};
use wire::service::{self, Buffer, ServiceSpec};
use wire::{Currents, Readings as PlantReadings, monotonic_ns};

use super::config::{EmulatorError, PLANT_REPLY_WAIT, PhysicsSource, PlantBridge};
use super::{BRIDGE_POLL, Inner, WATCHDOG_POLL};

/// The emulated arm's physics, as the refresh sees them: step with
/// currents or brake; read θ, θ̇, τ_s and the motor current.
pub(super) enum Arm {
    Embedded(Box<Plant>),
    Bridge(Box<Bridge>),
}

impl Arm {
    pub(super) fn build(
        physics: PhysicsSource,
        model: Model,
        params: PlantParams,
        q0: &[f64],
    ) -> Result<Self, EmulatorError> {
        match physics {
            PhysicsSource::Embedded => {
                let mut plant =
                    Plant::new(model, params).map_err(|e| EmulatorError::Plant(e.to_string()))?;
                plant
                    .reset_at_rest(q0)
                    .map_err(|e| EmulatorError::Plant(format!("q0: {e}")))?;
                plant.engage_brakes();
                Ok(Self::Embedded(Box::new(plant)))
            }
            PhysicsSource::PlantBridge(b) => Ok(Self::Bridge(Box::new(Bridge::connect(&b)?))),
        }
    }

    /// Physics from a running `sim-plant`?
    pub(super) fn is_bridge(&self) -> bool {
        matches!(self, Self::Bridge(_))
    }

    pub(super) fn n(&self) -> usize {
        self.theta().len()
    }

    /// UDP read timeout: how often the thread wakes without a request.
    pub(super) fn poll_interval(&self) -> Duration {
        match self {
            Self::Embedded(_) => WATCHDOG_POLL,
            Self::Bridge(_) => BRIDGE_POLL,
        }
    }

    /// One refresh's period: `current` (A) with the brakes released, or
    /// braked. Returns whether the physics were commanded (bridge: false
    /// while another process holds the currents port).
    pub(super) fn step(&mut self, current: &[f64], brake: bool) -> Result<bool, String> {
        match self {
            Self::Embedded(p) => {
                let command = sim_plant::Command { current, brake };
                p.step(Some(&command)).map_err(|e| e.to_string())?;
                Ok(!brake)
            }
            Self::Bridge(b) if brake => {
                b.release();
                b.take_latest()?;
                Ok(false)
            }
            Self::Bridge(b) => b.exchange(current),
        }
    }

    /// On every wake of the UDP thread: the bridge releases the currents
    /// port when the arm is no longer `active`, and takes queued readings.
    pub(super) fn poll(&mut self, active: bool) -> Result<(), String> {
        match self {
            Self::Embedded(_) => Ok(()),
            Self::Bridge(b) => {
                if !active {
                    b.release();
                }
                b.take_latest()
            }
        }
    }

    /// Motor position θ, rad.
    pub(super) fn theta(&self) -> &[f64] {
        match self {
            Self::Embedded(p) => p.readings().theta.as_slice(),
            Self::Bridge(b) => b.last.position(),
        }
    }

    /// Motor velocity θ̇, rad/s.
    pub(super) fn theta_dot(&self) -> &[f64] {
        match self {
            Self::Embedded(p) => p.readings().theta_dot.as_slice(),
            Self::Bridge(b) => b.last.velocity(),
        }
    }

    /// Joint torque sensor τ_s, Nm (command sign).
    pub(super) fn tau_s(&self) -> &[f64] {
        match self {
            Self::Embedded(p) => p.readings().tau_s.as_slice(),
            Self::Bridge(b) => b.last.torque(),
        }
    }

    /// Measured motor current, A.
    pub(super) fn current(&self) -> &[f64] {
        match self {
            Self::Embedded(p) => p.readings().current.as_slice(),
            Self::Bridge(b) => b.last.current(),
        }
    }

    /// See [`Emulator::true_q`], rad.
    pub(super) fn true_q(&self) -> &[f64] {
        match self {
            Self::Embedded(p) => p.true_state().q.as_slice(),
            Self::Bridge(b) => b.last.position(),
        }
    }

    /// Copies the bridge counters and the position into `stats`/`true_q`.
    pub(super) fn sync(&self, inner: &mut Inner) {
        inner.true_q.copy_from_slice(self.true_q());
        if let Self::Bridge(b) = self {
            let s = &mut inner.stats;
            s.plant_port_busy = b.port_busy;
            s.plant_late = b.late;
            s.plant_currents_sent = b.sent;
            s.plant_readings_seq = b.last.seq;
            s.plant_port_held = b.tx.is_some();
        }
    }

    /// Bridge: brake and let go of the currents port.
    pub(super) fn shutdown(&mut self) {
        if let Self::Bridge(b) = self {
            b.release();
        }
    }
}

/// The emulator as a HAL-like client of a running `sim-plant`.
pub(super) struct Bridge {
    // Field order = drop order: ports before their node.
    readings: Receiver<PlantReadings>,
    tx: Option<Sender<Currents>>,
    node: IpcNode,
    currents_spec: ServiceSpec<Currents>,
    /// Preallocated sample (seq, id, joint count fixed at start).
    currents: Currents,
    /// The newest readings seen.
    last: PlantReadings,
    port_busy: u64,
    late: u64,
    sent: u64,
}

impl Bridge {
    /// Opens the node and the readings port and waits for the first
    /// readings; the currents port is opened only when the arm is active.
    fn connect(cfg: &PlantBridge) -> Result<Self, EmulatorError> {
        let ipc_err = |e: &dyn std::fmt::Display| EmulatorError::Ipc(e.to_string());
        // The CLI installs its own SIGINT/SIGTERM handlers.
        let node = ipc::open_node_with(
            "kortex-emulator",
            &cfg.iceoryx2,
            SignalHandlingMode::Disabled,
        )
        .map_err(|e| ipc_err(&e))?;
        let spec = service::readings(&cfg.robot);
        let readings = Receiver::create(&node, &spec, Buffer::Latest).map_err(|e| ipc_err(&e))?;
        let first = readings
            .recv_timeout(cfg.startup_timeout)
            .map_err(|e| ipc_err(&e))?
            .ok_or_else(|| EmulatorError::NoPlant {
                robot: cfg.robot.to_string(),
                service: spec.name.clone(),
                waited: cfg.startup_timeout,
            })?;
        let mut currents =
            Currents::new(first.n_joints()).expect("readings passed the wire joint-count check");
        currents.hal_instance_id = hal::new_instance_id();
        Ok(Self {
            readings,
            tx: None,
            node,
            currents_spec: service::currents(&cfg.robot),
            currents,
            last: first,
            port_busy: 0,
            late: 0,
            sent: 0,
        })
    }

    fn accept(&mut self, r: PlantReadings) -> Result<(), String> {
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
    fn take_latest(&mut self) -> Result<(), String> {
        match self.readings.take_latest() {
            Ok(Some(r)) => self.accept(r),
            Ok(None) => Ok(()),
            Err(e) => Err(e.to_string()),
        }
    }

    /// Sends one currents sample answering the latest readings.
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
        self.sent += 1;
        Ok(())
    }

    /// An active period: take the port if free, send `current` (A), wait
    /// for the plant's next readings.
    fn exchange(&mut self, current: &[f64]) -> Result<bool, String> {
        if self.tx.is_none() {
            match Sender::create(&self.node, &self.currents_spec) {
                Ok(tx) => self.tx = Some(tx),
                Err(PortError::PublisherTaken { .. }) => {
                    // A killed holder's port is freed by the clean-up.
                    ipc::cleanup_dead_nodes(&self.node);
                    self.port_busy += 1;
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
                    self.late += 1;
                    return Ok(true);
                }
                Err(e) => return Err(e.to_string()),
            }
        }
    }

    /// Brakes the plant (zero current, `BRAKE`) and drops the publisher, so
    /// another HAL can take the currents service. No-op when not held.
    fn release(&mut self) {
        if self.tx.is_some() {
            // Best effort: the plant brakes on its own timeout anyway.
            let _ = self.send(&[], Currents::BRAKE);
            self.tx = None;
        }
    }
}
