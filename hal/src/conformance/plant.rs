//! A stand-in for the simulated plant: the device side of the
//! readings/currents services for a backend's conformance test.

use core::time::Duration;

use super::Applied;
use crate::registry::OpenError;
use wire::ipc::{IpcNode, Receiver, Sender};
use wire::service::{self, Buffer, Namespace};
use wire::{Currents, Readings};

/// The device side of the readings/currents services for tests: publishes a
/// reading, and answers each currents sample with the next one (the plant
/// standing still at `q`). What it was sent is [`super::Rig::next_applied`] for a
/// backend whose device these services are.
pub struct StandInPlant {
    node: IpcNode,
    readings_tx: Sender<Readings>,
    currents_rx: Receiver<Currents>,
    reading: Readings,
    torque_constant: Vec<f64>,
}

impl StandInPlant {
    /// Opens the plant's ports for `robot` on its own node of `config` and
    /// publishes the first reading (position `q`, rad; `torque_constant`
    /// per joint, Nm/A, turns currents back into torques).
    pub fn new(
        config: &wire::iceoryx2::config::Config,
        robot: &Namespace,
        q: &[f64],
        torque_constant: &[f64],
    ) -> Result<Self, OpenError> {
        let node = wire::ipc::open_node("stand-in-plant", config)?;
        let readings_tx = Sender::create(&node, &service::readings(robot))?;
        let currents_rx = Receiver::create(&node, &service::currents(robot), Buffer::All)?;
        let mut reading = Readings::new(q.len())?;
        reading.position_mut().copy_from_slice(q);
        let mut p = Self {
            node,
            readings_tx,
            currents_rx,
            reading,
            torque_constant: torque_constant.to_vec(),
        };
        p.publish()?;
        Ok(p)
    }

    /// The plant's node.
    pub fn node(&self) -> &IpcNode {
        &self.node
    }

    /// The reading published next (edit its fields to move the plant).
    pub fn reading_mut(&mut self) -> &mut Readings {
        &mut self.reading
    }

    /// Publishes the reading again with the next sequence number.
    pub fn publish(&mut self) -> Result<(), wire::ipc::SendError> {
        self.reading.seq += 1;
        self.reading.device_time_ns = self.reading.seq * 1_000_000;
        self.reading.stamp_ns = wire::monotonic_ns();
        self.readings_tx.send(&self.reading).map(|_| ())
    }

    /// The next currents sample as torques, answered with a new reading;
    /// waits up to `timeout`.
    pub fn next_applied(&mut self, timeout: Duration) -> Option<Applied> {
        let c = self.currents_rx.recv_timeout(timeout).ok()??;
        let tau = c
            .current()
            .iter()
            .zip(&self.torque_constant)
            .map(|(i, k)| i * k)
            .collect();
        let brake = c.flags & Currents::BRAKE != 0;
        if brake {
            self.reading.flags |= Readings::BRAKES_ENGAGED;
        } else {
            self.reading.flags &= !Readings::BRAKES_ENGAGED;
        }
        self.publish().ok()?;
        Some(Applied { tau, safe: brake })
    }
}
