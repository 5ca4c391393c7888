//! `pliant push`: a wrench on the simulated plant, sent until a plant takes
//! it and kept published until the plant's truth shows it acting.

use std::time::{Duration, Instant};

use anyhow::{Result, bail};
use wire::ipc::{Receiver, Sender};
use wire::service::{self, Buffer};
use wire::{Truth, Wrench};

use super::{Connect, TargetArgs};

/// How long `pliant push` waits to see its wrench act.
const CONFIRM_TIMEOUT: Duration = Duration::from_secs(5);

/// Sends `w` (stamped now) to the plant of `target` and waits until its
/// truth shows the wrench acting; the number of plants that took it. The
/// publisher must outlive the sample: iceoryx2 drops what a subscriber has
/// not taken yet once the publisher is gone, so returning right after the
/// send could lose the push on a busy machine.
pub fn push_wrench(target: &TargetArgs, mut w: Wrench) -> Result<usize> {
    let client = target.connect("pliant-push")?;
    let truth =
        Receiver::<Truth>::create(&client.node, &service::truth(&client.ns), Buffer::Latest)?;
    let tx = Sender::<Wrench>::create(&client.node, &service::wrench(&client.ns))?;
    w.seq = wire::monotonic_ns();
    w.stamp_ns = w.seq;
    // Give the plant's subscriber a moment to be connected to this new publisher.
    for _ in 0..50 {
        tx.update_connections()?;
        let n = tx.send(&w)?;
        if n > 0 {
            confirm(&truth, &w, client.ns.as_str())?;
            return Ok(n);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    bail!(
        "no simulated plant is listening for wrenches on robot '{}'",
        target.robot
    )
}

/// Waits until the plant's truth shows the wrench acting (an external joint
/// torque; for an all-zero wrench, any period after the send).
fn confirm(truth: &Receiver<Truth>, w: &Wrench, ns: &str) -> Result<()> {
    let zero = w.force.iter().chain(&w.torque).all(|v| *v == 0.0);
    let end = Instant::now() + CONFIRM_TIMEOUT;
    while Instant::now() < end {
        if let Some(t) = truth.recv_timeout(Duration::from_millis(20))?
            && t.stamp_ns > w.stamp_ns
            && (zero || t.tau_ext().iter().any(|v| *v != 0.0))
        {
            return Ok(());
        }
    }
    bail!(
        "the simulated plant of robot '{ns}' took the wrench but shows no external torque within {CONFIRM_TIMEOUT:?} (is it running, in lockstep without a controller?)"
    )
}
