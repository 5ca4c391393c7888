//! What the tests share: the Panda's g(q) for the backend, and a backend
//! opened on an emulator.

use std::net::{IpAddr, Ipv4Addr};
use std::time::Duration;

use franka_emulator::{Emulator, EmulatorConfig};
use hal::Actuators;
use hal::gravity::Gravity;
use hal_franka::{FrankaConfig, FrankaHal, FrankaStartError, Version};
use model::math::JointVector;
use model::{Data, Model};

/// g(q) of the built-in Panda's model (what `hal-node` hands the backend
/// from the package).
pub struct PandaGravity {
    model: Model,
    data: Data,
    q: JointVector,
}

impl PandaGravity {
    pub fn new() -> Self {
        let model = panda_model();
        Self {
            data: Data::new(&model),
            q: JointVector::zeros(model.nq()),
            model,
        }
    }
}

impl Gravity for PandaGravity {
    fn gravity(&mut self, q: &[f64], tau_g: &mut [f64]) {
        self.q.as_mut_slice().copy_from_slice(q);
        tau_g.copy_from_slice(model::gravity(&self.model, &mut self.data, &self.q).as_slice());
    }
}

pub fn panda_model() -> Model {
    Model::from_package(&robots::Package::builtin("panda").unwrap()).unwrap()
}

/// The Panda's actuator constants (its package's `[hal]`: k_t 1, the
/// torque limits as current limits).
pub fn panda_actuators() -> Actuators {
    let pkg = robots::Package::builtin("panda").unwrap();
    hal::config::HalConfig::for_package(&pkg)
        .unwrap()
        .actuators()
        .unwrap()
}

/// An emulator of protocol `v` on loopback, any port.
pub fn emulator(v: Version) -> Emulator {
    Emulator::start(EmulatorConfig::panda_loopback(v).unwrap()).unwrap()
}

/// The backend's configuration for `emu` (loaded-machine margins: a
/// device timeout of 2 s).
pub fn config(emu: &Emulator) -> FrankaConfig {
    FrankaConfig {
        port: emu.tcp_addr().port(),
        device_timeout: Duration::from_secs(2),
        ..FrankaConfig::new(IpAddr::V4(Ipv4Addr::LOCALHOST), &panda_actuators())
    }
}

/// A backend on `emu`, not started.
pub fn open(emu: &Emulator, instance_id: u64) -> Result<FrankaHal, FrankaStartError> {
    FrankaHal::open(
        config(emu),
        panda_actuators(),
        instance_id,
        Box::new(PandaGravity::new()),
    )
}
