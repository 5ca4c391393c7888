//! [`AnyHal`]: one type for the `hal` binary's backends, so that the loop
//! (generic over [`Hal`]) is instantiated once whichever backend the
//! command line picks. Every method delegates.

use core::time::Duration;

use hal::actuator::Actuators;
use hal::sim::SimHal;
use hal::{CommandError, DeviceError, Hal, HalIdentity, HalStats};
use wire::{Sensors, Torques};

use super::backend::KortexHal;

/// The `sim` or the `kortex` backend.
// One value per process, made once: the variants' size difference costs
// nothing worth a heap indirection on every call.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum AnyHal {
    /// The simulated plant over iceoryx2.
    Sim(SimHal),
    /// A Gen3 (or its emulator) over the Kortex protocol.
    Kortex(KortexHal),
}

macro_rules! delegate {
    ($self:ident, $h:ident => $e:expr) => {
        match $self {
            AnyHal::Sim($h) => $e,
            AnyHal::Kortex($h) => $e,
        }
    };
}

impl Hal for AnyHal {
    fn identity(&self) -> HalIdentity {
        delegate!(self, h => h.identity())
    }

    fn actuators(&self) -> &Actuators {
        delegate!(self, h => h.actuators())
    }

    fn read_sensors(&mut self, timeout: Duration, out: &mut Sensors) -> Result<bool, DeviceError> {
        delegate!(self, h => h.read_sensors(timeout, out))
    }

    fn device_seq(&self) -> Option<u64> {
        delegate!(self, h => h.device_seq())
    }

    fn write_command(&mut self, command: &Torques, arrival_ns: u64) -> Result<(), CommandError> {
        delegate!(self, h => h.write_command(command, arrival_ns))
    }

    fn hold(&mut self) -> Result<(), DeviceError> {
        delegate!(self, h => h.hold())
    }

    fn safe_state(&mut self) -> Result<(), DeviceError> {
        delegate!(self, h => h.safe_state())
    }

    fn stats(&self) -> HalStats {
        delegate!(self, h => h.stats())
    }
}
