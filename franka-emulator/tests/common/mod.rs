//! What the tests share: the Panda's g(q) for the backend, and a backend
//! opened on an emulator.

use std::net::{IpAddr, Ipv4Addr};
use std::time::Duration;

use franka_emulator::{Emulator, EmulatorConfig};
use hal::Actuators;
use hal::gravity::{Gravity, GravitySource};
use hal_franka::{FrankaConfig, FrankaHal, FrankaStartError, Version};
use hal_node::gravity::PackageGravity;
use model::Model;

/// g(q) of the built-in Panda's model, as the `hal` process hands it to
/// the backend.
pub fn gravity() -> Box<dyn Gravity> {
    let pkg = robots::Package::builtin("panda").unwrap();
    PackageGravity::new(panda_model(), &pkg, "panda").make()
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
    FrankaHal::open(config(emu), panda_actuators(), instance_id, gravity())
}
