//! The `sim` backend: a [`Hal`] whose device is `sim-plant`, reached over
//! the readings and currents services. It needs only the wire types and the
//! service specs, not the plant library.

use core::time::Duration;

use crate::actuator::Actuators;
use crate::backend::{DeviceError, Hal, HalIdentity, new_instance_id};
use crate::runner::ValidCommand;
use wire::ipc::{IpcNode, PortError, Receiver, Sender};
use wire::service::{self, Buffer, Namespace};
use wire::{BackendKind, Currents, Readings, Sensors, monotonic_ns};

/// The HAL backend that drives the simulated plant.
///
/// Each [`Hal::write_command`], [`Hal::hold`] or [`Hal::safe_state`] sends
/// one [`Currents`] sample; in lockstep the plant advances one period per
/// sample, so the loop sends exactly one of them per period (a rejected
/// command is answered with `hold`).
#[derive(Debug)]
pub struct SimHal {
    identity: HalIdentity,
    actuators: Actuators,
    readings: Receiver<Readings>,
    currents_tx: Sender<Currents>,
    /// Last currents sent (preallocated; `hold` re-sends its current).
    currents: Currents,
    last_readings: Readings,
    have_readings: bool,
    in_safe_state: bool,
}

/// Why the sim backend could not start.
#[derive(Debug, thiserror::Error)]
pub enum SimHalError {
    /// A service could not be opened (e.g. another HAL holds the currents
    /// service: [`PortError::PublisherTaken`]).
    #[error(transparent)]
    Port(#[from] PortError),
}

impl SimHal {
    /// Opens the readings subscriber and the currents publisher of `robot`
    /// on `node`, with a fresh instance id. Call on the loop's thread.
    pub fn new(
        node: &IpcNode,
        robot: &Namespace,
        actuators: Actuators,
    ) -> Result<Self, SimHalError> {
        Self::with_instance_id(node, robot, actuators, new_instance_id())
    }

    /// [`SimHal::new`] with a given instance id (tests, reproducible runs).
    pub fn with_instance_id(
        node: &IpcNode,
        robot: &Namespace,
        actuators: Actuators,
        instance_id: u64,
    ) -> Result<Self, SimHalError> {
        Self::waiting_for_port(node, robot, actuators, instance_id, Duration::ZERO)
    }

    /// [`SimHal::with_instance_id`] that, while another HAL still holds the
    /// one-publisher currents service ([`PortError::PublisherTaken`]),
    /// retries every millisecond for up to `wait` (hot swap: the old HAL
    /// releases its ports on request). Dead nodes are cleaned up between
    /// tries, so a killed predecessor's port is freed too.
    pub fn waiting_for_port(
        node: &IpcNode,
        robot: &Namespace,
        actuators: Actuators,
        instance_id: u64,
        wait: Duration,
    ) -> Result<Self, SimHalError> {
        let readings = Receiver::create(node, &service::readings(robot), Buffer::Latest)?;
        let give_up = std::time::Instant::now() + wait;
        let currents_tx = loop {
            match Sender::create(node, &service::currents(robot)) {
                Ok(tx) => break tx,
                Err(PortError::PublisherTaken { .. }) if std::time::Instant::now() < give_up => {
                    wire::ipc::cleanup_dead_nodes(node);
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(e) => return Err(e.into()),
            }
        };
        let n = actuators.n_joints();
        let mut currents = Currents::new(n).expect("Actuators holds 1..=MAX_JOINTS joints");
        currents.hal_instance_id = instance_id;
        Ok(Self {
            identity: HalIdentity {
                instance_id,
                backend: BackendKind::Sim,
            },
            actuators,
            readings,
            currents_tx,
            currents,
            last_readings: Readings::default(),
            have_readings: false,
            in_safe_state: false,
        })
    }

    fn send_currents(&mut self, flags: u32, source_stamp_ns: u64) -> Result<(), DeviceError> {
        self.currents.seq += 1;
        self.currents.flags = flags;
        self.currents.source_stamp_ns = source_stamp_ns;
        self.currents.readings_seq = if self.have_readings {
            self.last_readings.seq
        } else {
            0
        };
        self.currents.stamp_ns = monotonic_ns();
        self.currents_tx.send(&self.currents)?;
        Ok(())
    }

    /// The last currents sample sent (its `current` is what `hold` repeats).
    pub fn last_currents(&self) -> &Currents {
        &self.currents
    }
}

impl Hal for SimHal {
    fn identity(&self) -> HalIdentity {
        self.identity
    }

    fn actuators(&self) -> &Actuators {
        &self.actuators
    }

    fn read_sensors(&mut self, timeout: Duration, out: &mut Sensors) -> Result<bool, DeviceError> {
        let Some(r) = self.readings.recv_timeout(timeout)? else {
            return Ok(false);
        };
        let n = self.actuators.n_joints();
        if r.n_joints() != n {
            return Err(DeviceError::JointCount {
                expected: n,
                got: r.n_joints(),
            });
        }
        self.last_readings = r;
        self.have_readings = true;
        out.device_time_ns = r.device_time_ns;
        out.source_stamp_ns = r.stamp_ns;
        let mut flags = 0;
        if r.has(Readings::FAULT) {
            flags |= Sensors::DEVICE_FAULT;
        }
        if r.has(Readings::BRAKES_ENGAGED) {
            flags |= Sensors::BRAKES_ENGAGED;
        }
        out.flags = flags;
        out.q_s_mut().copy_from_slice(r.position());
        out.qd_s_mut().copy_from_slice(r.velocity());
        out.tau_s_mut().copy_from_slice(r.torque());
        Ok(true)
    }

    fn device_seq(&self) -> Option<u64> {
        self.have_readings.then_some(self.last_readings.seq)
    }

    /// Sends the command's motor currents (checked and converted by the
    /// loop), stamped with the controller's `stamp_ns`.
    fn write_command(&mut self, command: &ValidCommand) -> Result<(), DeviceError> {
        self.currents
            .current_mut()
            .copy_from_slice(command.current());
        self.in_safe_state = false;
        self.send_currents(0, command.stamp_ns())
    }

    fn hold(&mut self) -> Result<(), DeviceError> {
        // In the safe state "previous current" is zero with brakes on: keep it.
        let flags = if self.in_safe_state {
            Currents::BRAKE | Currents::HELD
        } else {
            Currents::HELD
        };
        self.send_currents(flags, 0)
    }

    fn safe_state(&mut self) -> Result<(), DeviceError> {
        self.in_safe_state = true;
        self.currents.current_mut().fill(0.0);
        self.send_currents(Currents::BRAKE, 0)
    }
}

/// The `sim` backend's registration ([`crate::registry::Backend`]): `hal
/// --backend sim`, lockstep or real time, no options of its own.
#[derive(Debug, Clone, Copy, Default)]
pub struct SimBackend;

impl crate::registry::Backend for SimBackend {
    type Options = crate::registry::NoOptions;
    type Hal = SimHal;

    fn name(&self) -> &'static str {
        "sim"
    }

    fn about(&self) -> &'static str {
        "the simulated plant (`sim-plant`) over the readings/currents services"
    }

    fn kind(&self) -> BackendKind {
        BackendKind::Sim
    }

    fn lockstep(&self) -> bool {
        true
    }

    fn open(
        &self,
        _options: &Self::Options,
        ctx: &crate::registry::OpenContext<'_>,
    ) -> Result<SimHal, crate::registry::OpenError> {
        Ok(SimHal::waiting_for_port(
            ctx.node,
            ctx.robot,
            ctx.actuators.clone(),
            ctx.instance_id,
            ctx.port_wait,
        )?)
    }
}
