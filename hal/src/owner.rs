//! Arm ownership: the one-publisher [`service::hal_owner`] token that every
//! HAL holds while it may drive the device, whatever the backend.
//!
//! Why a token besides the plant's one-publisher currents service: a HAL of
//! the `kortex` backend drives its arm over sockets, not over `currents`,
//! and two Kortex clients (or a sim HAL and a Kortex HAL in front of the same
//! emulated arm) must never drive it at once. A hot-swapped HAL opens its
//! sensor publisher first (so that the swap tool sees it join and releases
//! the old HAL), then waits here; the old HAL drops the token only after it
//! has stopped driving (a Kortex arm back in position mode, the currents
//! publisher gone). Between the two owners the device is on its own: the
//! plant runs on with the last current and brakes after its timeout, a real
//! arm holds in its own position loop.

use core::time::Duration;
use std::time::Instant;

use crate::backend::HalIdentity;
use wire::ipc::{self, IpcNode, PortError, SendError, Sender};
use wire::service::{self, Namespace};
use wire::{HalOwner, monotonic_ns};

/// Pause between attempts while another HAL holds the token.
const RETRY: Duration = Duration::from_millis(1);

/// Why ownership was not taken.
#[derive(Debug, thiserror::Error)]
pub enum OwnershipError {
    /// Another HAL still owns the arm after the whole wait (or the service
    /// could not be opened).
    #[error("arm ownership: {0}")]
    Port(#[from] PortError),
    /// The token was taken but the owner sample could not be published.
    #[error("arm ownership: {0}")]
    Send(#[from] SendError),
}

/// Held by the HAL that drives the arm; dropping it hands the arm on.
#[derive(Debug)]
pub struct ArmOwnership {
    _token: Sender<HalOwner>,
    waited: Duration,
}

impl ArmOwnership {
    /// Takes the token for `identity`, retrying every millisecond for up to
    /// `wait` while another HAL holds it (dead nodes are cleaned up between
    /// tries, so a killed owner's token is freed too); then publishes the
    /// one [`HalOwner`] sample.
    pub fn acquire(
        node: &IpcNode,
        robot: &Namespace,
        identity: HalIdentity,
        wait: Duration,
    ) -> Result<Self, OwnershipError> {
        let started = Instant::now();
        let give_up = started + wait;
        let token = loop {
            match Sender::create(node, &service::hal_owner(robot)) {
                Ok(tx) => break tx,
                Err(PortError::PublisherTaken { .. }) if Instant::now() < give_up => {
                    ipc::cleanup_dead_nodes(node);
                    std::thread::sleep(RETRY);
                }
                Err(e) => return Err(e.into()),
            }
        };
        let now = monotonic_ns();
        token.send(&HalOwner {
            seq: 1,
            stamp_ns: now,
            instance_id: identity.instance_id,
            pid: std::process::id(),
            backend_kind: identity.backend.code(),
        })?;
        Ok(Self {
            _token: token,
            waited: started.elapsed(),
        })
    }

    /// How long [`ArmOwnership::acquire`] waited for the previous owner.
    pub fn waited(&self) -> Duration {
        self.waited
    }
}
