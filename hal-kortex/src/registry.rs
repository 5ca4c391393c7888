//! The `kortex` backend's registration ([`hal::registry::Backend`]): `hal
//! --backend kortex --address IP --kortex-tcp-port P --kortex-udp-port Q
//! --kortex-mode current|torque`, real time only.

use hal::registry::{Backend, OpenContext, OpenError};
use wire::BackendKind;

use crate::backend::{
    DEFAULT_ADDRESS, DEFAULT_TCP_PORT, DEFAULT_UDP_PORT, EffortMode, KortexConfig, KortexHal,
};

/// The actuator loop on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum KortexMode {
    /// Motor current (A) = tau / k_t.
    Current,
    /// The actuator's own joint-torque loop (Nm).
    Torque,
}

/// The kortex backend's own `hal` options.
#[derive(Debug, Clone, clap::Args)]
pub struct KortexOptions {
    /// kortex: TCP port (sessions, configuration).
    #[arg(long, value_name = "PORT", default_value_t = DEFAULT_TCP_PORT)]
    pub kortex_tcp_port: u16,
    /// kortex: UDP port (the cyclic refresh).
    #[arg(long, value_name = "PORT", default_value_t = DEFAULT_UDP_PORT)]
    pub kortex_udp_port: u16,
    /// kortex: actuator control mode in low-level servoing.
    #[arg(long, value_enum, default_value_t = KortexMode::Current)]
    pub kortex_mode: KortexMode,
}

/// The `kortex` backend's descriptor.
#[derive(Debug, Clone, Copy, Default)]
pub struct KortexBackend;

impl Backend for KortexBackend {
    type Options = KortexOptions;
    type Hal = KortexHal;

    fn name(&self) -> &'static str {
        "kortex"
    }

    fn about(&self) -> &'static str {
        "a Kinova Gen3 (or `pliant kortex-emulator`) over the Kortex protocol: TCP --kortex-tcp-port and UDP --kortex-udp-port at --address"
    }

    fn kind(&self) -> BackendKind {
        BackendKind::Real
    }

    /// A Kortex arm is refreshed at 1 kHz and watches its sessions for
    /// silence; a lockstep HAL waits for the controller as long as it takes
    /// and would leave both without traffic.
    fn lockstep(&self) -> bool {
        false
    }

    /// Sessions only: the arm is driven from [`hal::Hal::start`], once it
    /// is this HAL's.
    fn open(&self, o: &KortexOptions, ctx: &OpenContext<'_>) -> Result<KortexHal, OpenError> {
        let mut config = KortexConfig {
            tcp_port: o.kortex_tcp_port,
            udp_port: o.kortex_udp_port,
            effort_mode: match o.kortex_mode {
                KortexMode::Current => EffortMode::Current,
                KortexMode::Torque => EffortMode::Torque,
            },
            device_timeout: ctx.device_timeout,
            ..KortexConfig::new(ctx.address.unwrap_or(DEFAULT_ADDRESS))
        };
        // The re-send of an unanswered refresh must come before the device
        // counts as lost.
        config.reply_timeout = config.reply_timeout.min(ctx.device_timeout / 2);
        Ok(KortexHal::open_with_id(
            config,
            ctx.actuators.clone(),
            ctx.instance_id,
        )?)
    }

    fn report(&self, k: &KortexHal) -> Option<String> {
        let l = k.link_stats();
        Some(format!(
            "kortex link: {} refreshes sent, {} replies, {} dropped, {} late, {} malformed, {} unexpected, {} with a fault bank set, {} keep-alives ({} answered)",
            l.refreshes_sent,
            l.replies,
            l.replies_dropped,
            l.replies_late,
            l.malformed,
            l.unexpected,
            l.faulted_replies,
            l.keep_alives_sent,
            l.keep_alive_replies
        ))
    }
}
