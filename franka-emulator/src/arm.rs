//! The emulated arm's physics: the embedded [`Plant`], or a running
//! `sim-plant` over iceoryx2 ([`hal::plant_link`]), the plant a `sim` HAL
//! drives too, so that a system swaps between the two HALs on one arm.

use hal::plant_link::PlantLink;
use hal_franka::protocol::JOINTS;
use sim_plant::Plant;

pub(crate) enum Arm {
    Embedded(Box<Plant>),
    Bridge {
        link: Box<PlantLink>,
        /// Joint stiffness, Nm/rad: the link side is θ − τ_s / K.
        stiffness: [f64; JOINTS],
    },
}

impl Arm {
    /// The link-side position, rad: the plant's truth, or through the
    /// bridge θ − τ_s / K (what a link-side encoder reads).
    pub(crate) fn q(&self, out: &mut [f64; JOINTS]) {
        match self {
            Arm::Embedded(p) => out.copy_from_slice(&p.true_state().q.as_slice()[..JOINTS]),
            Arm::Bridge { link, stiffness } => {
                let r = link.last();
                for i in 0..JOINTS {
                    out[i] = r.position()[i] - r.torque()[i] / stiffness[i];
                }
            }
        }
    }

    /// The link-side velocity, rad/s (bridge: the motor's).
    pub(crate) fn qd(&self, out: &mut [f64; JOINTS]) {
        match self {
            Arm::Embedded(p) => out.copy_from_slice(&p.true_state().qd.as_slice()[..JOINTS]),
            Arm::Bridge { link, .. } => out.copy_from_slice(&link.last().velocity()[..JOINTS]),
        }
    }

    /// Motor position θ, rad.
    pub(crate) fn theta(&self) -> &[f64] {
        match self {
            Arm::Embedded(p) => p.readings().theta.as_slice(),
            Arm::Bridge { link, .. } => link.last().position(),
        }
    }

    /// Motor velocity θ̇, rad/s.
    pub(crate) fn theta_dot(&self) -> &[f64] {
        match self {
            Arm::Embedded(p) => p.readings().theta_dot.as_slice(),
            Arm::Bridge { link, .. } => link.last().velocity(),
        }
    }

    /// Joint torque sensor τ_s, Nm.
    pub(crate) fn tau_s(&self) -> &[f64] {
        match self {
            Arm::Embedded(p) => p.readings().tau_s.as_slice(),
            Arm::Bridge { link, .. } => link.last().torque(),
        }
    }

    /// One period: `current` (A) with the brakes released, or braked
    /// (bridge: the currents port given back, the plant followed).
    pub(crate) fn step(&mut self, current: &[f64], brake: bool) -> Result<(), String> {
        match self {
            Arm::Embedded(p) => {
                let c = sim_plant::Command { current, brake };
                p.step(Some(&c)).map(|_| ()).map_err(|e| e.to_string())
            }
            Arm::Bridge { link, .. } if brake => {
                link.release();
                link.take_latest()
            }
            Arm::Bridge { link, .. } => link.exchange(current).map(|_| ()),
        }
    }

    /// Bridge: the running plant's device time, ms (its newest readings).
    pub(crate) fn plant_time_ms(&self) -> Option<u64> {
        match self {
            Arm::Embedded(_) => None,
            Arm::Bridge { link, .. } => Some(link.last().device_time_ns / 1_000_000),
        }
    }

    /// Bridge: the link's counters.
    pub(crate) fn link_stats(&self) -> Option<hal::plant_link::PlantLinkStats> {
        match self {
            Arm::Embedded(_) => None,
            Arm::Bridge { link, .. } => Some(link.stats()),
        }
    }

    /// Bridge: brake and give the currents port back.
    pub(crate) fn shutdown(&mut self) {
        if let Arm::Bridge { link, .. } = self {
            link.release();
        }
    }
}
