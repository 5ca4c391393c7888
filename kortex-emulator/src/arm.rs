//! The emulated arm's physics: the embedded [`Plant`] or the bridge to a
//! running `sim-plant` over iceoryx2 (its ports live on the UDP thread).

use std::time::Duration;

use hal::plant_link::{PlantLink, PlantLinkError};
use model::Model;
use sim_plant::{Plant, PlantParams};

use super::config::{EmulatorError, PhysicsSource, PlantBridge};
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
            PhysicsSource::PlantBridge(b) => Ok(Self::Bridge(Box::new(connect(&b)?))),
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
            Self::Bridge(b) => b.last().position(),
        }
    }

    /// Motor velocity θ̇, rad/s.
    pub(super) fn theta_dot(&self) -> &[f64] {
        match self {
            Self::Embedded(p) => p.readings().theta_dot.as_slice(),
            Self::Bridge(b) => b.last().velocity(),
        }
    }

    /// Joint torque sensor τ_s, Nm (command sign).
    pub(super) fn tau_s(&self) -> &[f64] {
        match self {
            Self::Embedded(p) => p.readings().tau_s.as_slice(),
            Self::Bridge(b) => b.last().torque(),
        }
    }

    /// Measured motor current, A.
    pub(super) fn current(&self) -> &[f64] {
        match self {
            Self::Embedded(p) => p.readings().current.as_slice(),
            Self::Bridge(b) => b.last().current(),
        }
    }

    /// See [`Emulator::true_q`], rad.
    pub(super) fn true_q(&self) -> &[f64] {
        match self {
            Self::Embedded(p) => p.true_state().q.as_slice(),
            Self::Bridge(b) => b.last().position(),
        }
    }

    /// Copies the bridge counters and the position into `stats`/`true_q`.
    pub(super) fn sync(&self, inner: &mut Inner) {
        inner.true_q.copy_from_slice(self.true_q());
        if let Self::Bridge(b) = self {
            let s = &mut inner.stats;
            let l = b.stats();
            s.plant_port_busy = l.port_busy;
            s.plant_late = l.late;
            s.plant_currents_sent = l.sent;
            s.plant_readings_seq = b.last().seq;
            s.plant_port_held = l.port_held;
        }
    }

    /// Bridge: brake and let go of the currents port.
    pub(super) fn shutdown(&mut self) {
        if let Self::Bridge(b) = self {
            b.release();
        }
    }
}

/// The emulator as a HAL-like client of a running `sim-plant`: the link
/// both vendor emulators share ([`hal::plant_link`]).
pub(super) type Bridge = PlantLink;

/// Opens the link of `cfg` (errors as the emulator's).
fn connect(cfg: &PlantBridge) -> Result<Bridge, EmulatorError> {
    PlantLink::connect(
        "kortex-emulator",
        &cfg.robot,
        &cfg.iceoryx2,
        cfg.startup_timeout,
    )
    .map_err(|e| match e {
        PlantLinkError::Ipc(m) => EmulatorError::Ipc(m),
        PlantLinkError::NoPlant {
            robot,
            service,
            waited,
        } => EmulatorError::NoPlant {
            robot,
            service,
            waited,
        },
    })
}
