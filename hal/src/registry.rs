//! The backend descriptor: what the `hal` binary (and the tools that start
//! it) need to know of a backend, so that a backend is one crate and its
//! registration one line in a list of `&dyn` descriptors (the `hal-node`
//! crate's `BACKENDS`, or a lab's own `hal` binary:
//! `hal_node::main(&[&hal::sim::SimBackend, &MyBackend])`).
//!
//! A backend implements [`Backend`]: its name (the `hal --backend` value),
//! the [`BackendKind`] category stamped on its sensor samples, whether it
//! can run in lockstep, its own command-line options (a `clap::Args`
//! struct, flattened into the `hal` command line) and its open function.
//! The `hal` binary then runs the generic HAL loop instantiated for that
//! backend's [`Hal`] type (no dynamic dispatch per period).

use core::time::Duration;

use crate::actuator::Actuators;
use crate::backend::Hal;
use node::TimingMode;
use wire::BackendKind;
use wire::ipc::IpcNode;
use wire::service::Namespace;

/// Why a backend could not open, in words naming what was wrong.
pub type OpenError = Box<dyn std::error::Error + Send + Sync>;

/// What the `hal` binary hands a backend's [`Backend::open`].
#[derive(Debug)]
pub struct OpenContext<'a> {
    /// The process's iceoryx2 node (for backends whose device is on it).
    pub node: &'a IpcNode,
    /// The robot (service namespace) the HAL serves.
    pub robot: &'a Namespace,
    /// The arm's actuator constants (config file and command line merged).
    pub actuators: Actuators,
    /// This HAL's instance id: the backend stamps it ([`crate::HalIdentity`]).
    pub instance_id: u64,
    /// Lockstep or real time (a backend with [`Backend::lockstep`] false is
    /// opened only in real time).
    pub timing: TimingMode,
    /// Silence of the device after which it counts as lost (`--device-timeout`).
    pub device_timeout: Duration,
    /// Hot swap: how long the backend may wait for a one-owner device port
    /// that the previous HAL still holds (`--wait-for-port`; zero: fail at
    /// once).
    pub port_wait: Duration,
    /// The device's network address (`hal --address`), for a network
    /// backend; `None`: the backend's default.
    pub address: Option<std::net::IpAddr>,
    /// g(q) from the robot package's model, for a backend whose device
    /// adds its own gravity compensation (`None` where the caller has no
    /// model, e.g. a test's stand-in device).
    pub gravity: Option<&'a dyn crate::gravity::GravitySource>,
}

/// A HAL backend as the `hal` binary sees it.
///
/// `open` connects to the device and allocates, but does not drive it: the
/// binary then takes the arm's ownership token and calls [`Hal::start`]
/// (see the lifecycle on [`Hal`]).
pub trait Backend: Sync {
    /// The backend's own command-line options, flattened into the `hal`
    /// command line (every backend's options are accepted whichever backend
    /// runs; prefix their names with the backend's, e.g. `--kortex-mode`).
    /// [`NoOptions`] for none.
    type Options: clap::Args;
    /// The backend.
    type Hal: Hal;

    /// The `hal --backend` value (lower case, `-` between words).
    fn name(&self) -> &'static str;

    /// One line for `hal --help`.
    fn about(&self) -> &'static str;

    /// The category stamped on the backend's sensor samples.
    fn kind(&self) -> BackendKind;

    /// Whether the backend runs in lockstep (the plant advances one period
    /// per command; a real robot's protocol usually cannot wait).
    fn lockstep(&self) -> bool;

    /// Opens the backend (see the trait docs).
    fn open(&self, options: &Self::Options, ctx: &OpenContext<'_>) -> Result<Self::Hal, OpenError>;

    /// A line about the backend's own counters, logged when the HAL stops.
    fn report(&self, hal: &Self::Hal) -> Option<String> {
        let _ = hal;
        None
    }
}

/// The options of a backend that has none.
#[derive(Debug, Clone, Copy, Default, clap::Args)]
pub struct NoOptions {}
