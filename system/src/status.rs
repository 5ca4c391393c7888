//! `pliant status`: the processes and services of a namespace, and what its
//! controller reports.

use std::time::Duration;

use anyhow::Result;
use wire::iceoryx2::node::{Node, NodeState, NodeView};
use wire::iceoryx2::prelude::{CallbackProgression, MessagingPattern, ServiceName};
use wire::iceoryx2::service::Service as _;
use wire::ipc::{Receiver, Service};
use wire::service::{self, Buffer, Namespace};
use wire::{GripperState, Status};

use crate::client::{Connect, TargetArgs};

/// What lives in a namespace.
#[derive(Debug, Clone)]
pub struct Listing {
    /// The namespace.
    pub ns: Namespace,
    /// The processes' nodes (role, alive), sorted; a dead one's resources
    /// are removed at the next start.
    pub processes: Vec<(String, bool)>,
    /// Every service of the control loop (name, exists), in loop order.
    pub services: Vec<(String, bool)>,
}

impl Listing {
    /// Whether some process of the namespace is alive.
    pub fn live(&self) -> bool {
        self.processes.iter().any(|(_, a)| *a)
    }
}

/// The nodes and services of `target`'s namespace.
pub fn list(target: &TargetArgs) -> Result<Listing> {
    let ns = target.namespace()?;
    let cfg = target.iceoryx2()?;
    let suffix = format!("@{}", ns.as_str());
    let mut processes = Vec::new();
    Node::<Service>::list(&cfg, |state| {
        let (alive, details) = match &state {
            NodeState::Alive(v) => (true, v.details().clone()),
            NodeState::Dead(v) => (false, v.details().clone()),
            _ => return CallbackProgression::Continue,
        };
        if let Some(d) = details {
            let name = d.name().to_string();
            if let Some(role) = name.strip_suffix(&suffix) {
                // `<process>.<thread>`: a second node of a process (the
                // controller's live-configuration thread), alive with it;
                // only a dead one is worth a line.
                if !(alive && role.contains('.')) {
                    processes.push((role.to_string(), alive));
                }
            }
        }
        CallbackProgression::Continue
    })?;
    processes.sort();
    let mut services = Vec::new();
    for info in service::all(&ns) {
        let name = ServiceName::new(&info.name)?;
        let exists =
            Service::does_exist(&name, &cfg, MessagingPattern::PublishSubscribe).unwrap_or(false);
        services.push((info.name, exists));
    }
    Ok(Listing {
        ns,
        processes,
        services,
    })
}

/// The newest state of the namespace's hand (`pliant gripper serve`),
/// `None` when the namespace has no gripper service or none comes within
/// `timeout`.
pub fn gripper_state(target: &TargetArgs, timeout: Duration) -> Result<Option<GripperState>> {
    let ns = target.namespace()?;
    let spec = service::gripper(&ns);
    let name = ServiceName::new(&spec.name)?;
    let cfg = target.iceoryx2()?;
    // Opening a subscriber would create the service: look first.
    if !Service::does_exist(&name, &cfg, MessagingPattern::PublishSubscribe).unwrap_or(false) {
        return Ok(None);
    }
    let client = target.connect("pliant-status")?;
    let rx = Receiver::<GripperState>::create(&client.node, &spec, Buffer::Latest)?;
    Ok(rx.recv_timeout(timeout)?)
}

/// The controller's newest status in `target`'s namespace, `None` when
/// none comes within `timeout`.
pub fn controller_status(target: &TargetArgs, timeout: Duration) -> Result<Option<Status>> {
    let client = target.connect("pliant-status")?;
    let rx =
        Receiver::<Status>::create(&client.node, &service::status(&client.ns), Buffer::Latest)?;
    Ok(rx.recv_timeout(timeout)?)
}
