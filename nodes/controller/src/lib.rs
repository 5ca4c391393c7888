//! The controller process's per-cycle logic, without IPC: the state machine
//! of issue 6 around any [`controller::Law`] (the `controller` binary runs
//! the formulation's [`Controller`]), the conversion between the wire
//! samples of [`wire`] and the law's types, and the command and status
//! samples it answers with. [`run_process`] is the whole controller
//! process (command line, ports, loop) for a law: the `controller` binary
//! and a custom law's binary are each one call of it. Tests drive a
//! [`ControlNode`] directly (no shared memory, deterministic clock).
//!
//! ```
//! use controller::{Controller, ControllerConfig};
//! use controller_node::{Cycle, ControlNode};
//! use wire::{BackendKind, ControllerState, Sensors};
//! use model::Model;
//!
//! let ctl = Controller::new(&ControllerConfig::gen3_default(), Model::gen3())?;
//! let mut node = ControlNode::new(ctl, 50)?; // sensors lost after 50 periods
//! assert_eq!(node.state(), ControllerState::WaitingForSensors);
//!
//! let mut s = Sensors::new(7, BackendKind::Sim)?;
//! s.seq = 1;
//! s.hal_instance_id = 42;
//! let now_ns = 1_000_000;
//! assert_eq!(node.on_sensors(&s, now_ns)?, Cycle::Command);
//! assert_eq!(node.torques().sensor_seq, 1); // answers that sample
//! assert_eq!(node.state(), ControllerState::Running);
//! // 51 ms without sensors (dt = 1 ms): stop commanding.
//! assert!(node.on_idle(now_ns + 51_000_000));
//! assert_eq!(node.state(), ControllerState::SensorsLost);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! State machine ([`ControllerState`]):
//! - `WaitingForSensors` → `Running` on the first valid sensor sample:
//!   [`Law::start`] from it (q_n = q_s, q̇_n = 0, τ_s^f = τ_s), then the
//!   goal (below), then one step answering that sample.
//! - `Running`: one [`Law::step`] and one [`Torques`] per new sensor
//!   sample (`seq` greater than the last one of the followed HAL instance;
//!   older ones are stale and ignored). A sample from another HAL instance
//!   while the stream never broke is a hot swap of the same arm: the node
//!   follows the new instance and the law keeps its nominal state (no
//!   re-initialisation, so no torque step); the instance it left is
//!   *retired* and its samples are ignored
//!   while running, so two HALs overlapping during a hot swap cannot make it
//!   flip back and forth.
//! - `Running` → `SensorsLost` when no accepted sample arrived for
//!   `sensor_timeout_periods × dt`: the law stops and nothing is commanded.
//!   Samples flagged [`wire::Sensors::DEVICE_LOST`] (the HAL has no fresh device
//!   readings) are not accepted: a stale measurement is no measurement.
//! - `SensorsLost` → `Running` on a sample from any instance (retired ones
//!   included): start again from the measurement.
//! - `Fault` when the law produced a non-finite command from a finite
//!   reading (unstable gains) or failed otherwise: terminal, the binary
//!   exits with code 3. The node checks τ_c itself, so no law can send a
//!   non-finite command.
//!
//! The goal across restarts: the last accepted setpoint is re-applied after
//! every start, so a hot swap or a sensor outage never changes what the arm
//! is asked to do; with no setpoint ever accepted the arm holds where the
//! measurement says it is. A setpoint that arrives while not running is kept
//! and validated at the next start (the joint limits need the law).
//!
//! Every setpoint applied (at once, or at the start that takes a kept one)
//! is answered: [`ControlNode::take_reply`] gives a [`SetpointReply`],
//! accepted or refused with the [`SetpointRejected`] text (the bound broken,
//! its value and accepted range), which the binary publishes for the tool
//! that sent it. A refused setpoint changes nothing: the goal stays.
//!
//! Live changes ([`ControlNode::offer_law`]): a law built elsewhere (the
//! running one with new gains, or another law) is taken at a period
//! boundary, started from the measurement and the running law
//! ([`Law::take_over`]), given the goal, and blended in so that the
//! command's period-to-period step stays within the normal one; the old
//! law comes back in a [`LawOutcome`] with the [`HandoverReport`]. The
//! process's live-configuration thread builds the laws (`live`).
//!
//! Where things are: `state_machine.rs` (which sample is answered, starts,
//! hot swap, sensors lost, the step), `setpoint.rs` (the goal, setpoints
//! kept for the next start, replies), `status.rs` (the torque and status
//! samples), `handover.rs` (live law handover and its blend), `live.rs`
//! (the live-configuration thread), `process.rs` ([`run_process`]: command
//! line, set-up, exit), `run.rs` (the loop between the ports and the node),
//! `wait.rs` (waiting for sensors).

#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod changes;
mod handover;
mod live;
pub mod process;
mod run;
mod setpoint;
mod state_machine;
mod status;
mod wait;

pub use handover::{
    HandoverRefusal, HandoverReport, LawOutcome, MAX_BLEND_PERIODS, MIN_BLEND_PERIODS, STEP_WINDOW,
};
pub use process::{run_process, run_process_with_laws};
pub use setpoint::{SetpointRejected, goal_from_wire};
pub use state_machine::{Cycle, IDLE_STATUS_INTERVAL_NS, Ignored, NodeError, NodeFault, NodeStats};

use controller::{Controller, Law};
use model::Data;
use model::math::{JointVector, Real};
use wire::{ControllerState, MAX_JOINTS, SetpointReply, Status, Torques};

use handover::Blend;
use state_machine::RETIRED_CAPACITY;

/// The controller process without its ports: state machine, goal, and the
/// preallocated [`Torques`] and [`Status`] samples it fills, around the law
/// `L` (by default the formulation's [`Controller`]). Nothing here
/// allocates per cycle (a refused setpoint builds its error message).
#[derive(Debug)]
pub struct ControlNode<L: Law = Controller> {
    ctl: L,
    /// Kinematics at q_n for the status in joint mode.
    fk: Data,
    /// The joint positions of the status pose (FK's input), rad.
    q_fk: JointVector,
    n: usize,
    timeout_ns: u64,
    state: ControllerState,
    hal_instance_id: u64,
    retired: [u64; RETIRED_CAPACITY],
    retired_next: usize,
    last_sensor_seq: u64,
    /// Arrival time (caller's monotonic clock) of the last accepted sample, ns.
    last_sensor_ns: u64,
    /// When an idle status was last asked for, ns; `None` = never.
    last_idle_status_ns: Option<u64>,
    /// The last accepted setpoint, re-applied after every start.
    goal: Option<wire::Setpoint>,
    /// A setpoint received while not running, validated at the next start.
    pending: Option<wire::Setpoint>,
    last_rejection: Option<SetpointRejected>,
    /// The answer to the last setpoint taken or refused.
    reply: SetpointReply,
    /// Whether `reply` was filled since [`ControlNode::take_reply`].
    reply_ready: bool,
    torques: Torques,
    status: Status,
    stats: NodeStats,
    /// Whether the HAL followed drives real hardware (told to the law).
    real_hardware: bool,
    /// A law offered while running, taken over at the next period.
    incoming: Option<Box<L>>,
    blend: Option<Blend<L>>,
    outcome: Option<LawOutcome<L>>,
    /// The old law's command during a blend, Nm.
    tau_old: [Real; MAX_JOINTS],
    /// The last command sent, Nm, for the period-to-period step.
    tau_last: [Real; MAX_JOINTS],
    have_last: bool,
    /// Ring of the last [`STEP_WINDOW`] periods' largest τ_c step, Nm.
    steps: [Real; STEP_WINDOW],
    steps_len: usize,
    steps_next: usize,
}
