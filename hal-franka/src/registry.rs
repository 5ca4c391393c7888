//! The `franka` backend's registration ([`hal::registry::Backend`]): `hal
//! --backend franka --address IP [--franka-protocol 5|10]
//! [--franka-recover]`, real time only.

use hal::gravity::GravitySource;
use hal::registry::{Backend, OpenContext, OpenError};
use wire::BackendKind;

use crate::Version;
use crate::backend::{DEFAULT_ADDRESS, FrankaConfig, FrankaHal, FrankaStartError};
use crate::protocol::services::Load;

/// The franka backend's own `hal` options.
#[derive(Debug, Clone, clap::Args)]
pub struct FrankaOptions {
    /// franka: the protocol version to speak (5: libfranka 0.9.x, the
    /// original Panda's system; 10: libfranka 0.18 and later, FR3).
    /// Default: the robot's own.
    #[arg(long, value_name = "VERSION")]
    pub franka_protocol: Option<Version>,
    /// franka: the robot's command port (TCP; the robot's is 1337, an
    /// emulator's may be any).
    #[arg(long, value_name = "PORT", default_value_t = crate::COMMAND_PORT)]
    pub franka_port: u16,
    /// franka: clear a reflex the robot is in at start (libfranka's
    /// automatic error recovery; logged). Without it the HAL refuses to
    /// start, naming the reflex.
    #[arg(long)]
    pub franka_recover: bool,
}

/// The `franka` backend's descriptor.
#[derive(Debug, Clone, Copy, Default)]
pub struct FrankaBackend;

impl Backend for FrankaBackend {
    type Options = FrankaOptions;
    type Hal = FrankaHal;

    fn name(&self) -> &'static str {
        "franka"
    }

    fn about(&self) -> &'static str {
        "a Franka Panda or FR3 (or `pliant franka-emulator`) in torque control over Franka's research interface (protocol 5 or 10) at --address, port 1337"
    }

    fn kind(&self) -> BackendKind {
        BackendKind::Real
    }

    /// The robot's clock runs at 1 kHz whether the HAL is ready or not.
    fn lockstep(&self) -> bool {
        false
    }

    fn open(&self, o: &FrankaOptions, ctx: &OpenContext<'_>) -> Result<FrankaHal, OpenError> {
        let source = ctx.gravity.ok_or(FrankaStartError::NoGravity)?;
        // Before anything reaches the robot: a refused start changes nothing.
        let load = robot_load(source)?;
        let gravity = source.make();
        let config = FrankaConfig {
            version: o.franka_protocol,
            port: o.franka_port,
            recover: o.franka_recover,
            device_timeout: ctx.device_timeout,
            load,
            ..FrankaConfig::new(ctx.address.unwrap_or(DEFAULT_ADDRESS), &ctx.actuators)
        };
        Ok(FrankaHal::open(
            config,
            ctx.actuators.clone(),
            ctx.instance_id,
            gravity,
        )?)
    }

    fn report(&self, f: &FrankaHal) -> Option<String> {
        let l = f.link_stats();
        Some(format!(
            "franka link (protocol {}): {} states, {} skipped, {} commands, {} repeats unanswered, {} malformed, {} motions, success rate last {:.4} lowest {:.4}",
            f.version(),
            l.states,
            l.states_skipped,
            l.commands,
            l.repeats,
            l.malformed,
            l.motions,
            l.success_rate,
            l.min_success_rate
        ))
    }
}

/// The load to tell the robot of (`SetLoad`): the payload g(q) includes,
/// in the flange's frame, as a point mass (no inertia about its centre:
/// g(q), all the torque mapping needs, does not depend on it); none
/// without a payload. A payload that cannot be given is refused.
pub fn robot_load(source: &dyn GravitySource) -> Result<Load, FrankaStartError> {
    let l = source.flange_load().map_err(FrankaStartError::Payload)?;
    Ok(Load {
        mass: l.map_or(0.0, |l| l.mass),
        com: l.map_or([0.0; 3], |l| l.com),
        inertia: [0.0; 9],
    })
}
