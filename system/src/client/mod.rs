//! A tool's connection to a running system: the target arguments that name
//! it ([`TargetArgs`], shared with the processes), its node in the
//! namespace, and the setpoint, wrench and status ports the commands use.

mod push;

pub use push::push_wrench;

use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use wire::ipc::{self, IpcNode, Receiver, Sender};
use wire::service::{self, Buffer, Namespace};
use wire::{Setpoint, SetpointReply, Status};

pub use node::TargetArgs;

/// A tool connects to the running system its [`TargetArgs`] name.
pub trait Connect {
    /// A node for tool `role` in the namespace.
    fn connect(&self, role: &str) -> Result<Client>;
}

impl Connect for TargetArgs {
    fn connect(&self, role: &str) -> Result<Client> {
        let ns = self.namespace()?;
        let node = ipc::open_node(role, &self.iceoryx2()?)?;
        Ok(Client { node, ns })
    }
}

/// A tool's node in one namespace.
pub struct Client {
    /// The node.
    pub node: IpcNode,
    /// The namespace.
    pub ns: Namespace,
}

/// How a controller answered a setpoint.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SetpointAnswer {
    /// The controller took it: it is the new goal.
    Accepted,
    /// The controller refused it and keeps its previous goal; the
    /// controller's reason (the bound broken: name, value, accepted range).
    Refused(String),
}

impl Client {
    /// A status reader that keeps every sample (for recording).
    pub fn status(&self) -> Result<Receiver<Status>> {
        Ok(Receiver::create(
            &self.node,
            &service::status(&self.ns),
            Buffer::All,
        )?)
    }

    /// Publish `sp` and keep the publisher until the controller answers on
    /// its setpoint-reply service (the reply naming this setpoint's seq), or
    /// `timeout` passes. iceoryx2 delivers history only from a live
    /// publisher, so a fire-and-forget publish could be lost.
    pub fn send_setpoint(&self, mut sp: Setpoint, timeout: Duration) -> Result<SetpointAnswer> {
        let status =
            Receiver::<Status>::create(&self.node, &service::status(&self.ns), Buffer::Latest)?;
        // Subscribed before publishing: the answer cannot be missed.
        let replies = Receiver::<SetpointReply>::create(
            &self.node,
            &service::setpoint_reply(&self.ns),
            Buffer::All,
        )?;
        let tx = Sender::<Setpoint>::create(&self.node, &service::setpoint(&self.ns))?;
        // A status tells that a controller runs.
        status.recv_timeout(timeout)?.with_context(|| {
            format!(
                "no controller is running for robot '{}' (no status within {timeout:?})",
                self.ns.as_str()
            )
        })?;
        // Unique across tools and runs: the monotonic clock.
        sp.seq = wire::monotonic_ns();
        sp.stamp_ns = sp.seq;
        tx.send(&sp)?;
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            tx.update_connections()?;
            // Every reply in order (another tool's may come first).
            while let Some(r) = replies.take_next()? {
                if r.setpoint_seq == sp.seq {
                    return Ok(if r.accepted() {
                        SetpointAnswer::Accepted
                    } else {
                        SetpointAnswer::Refused(r.text()?.to_owned())
                    });
                }
            }
            replies.wait_event(Duration::from_millis(20))?;
        }
        bail!(
            "the controller of robot '{}' did not answer the setpoint within {timeout:?}",
            self.ns.as_str()
        )
    }
}
