//! The `Hal` trait: the two jobs the formulation gives the hardware (read
//! the sensors; write the joint command through the current loop), plus the
//! safe state. Backends: [`crate::sim::SimHal`] (the simulated plant); a real
//! robot's protocol implements the same trait.
//!
//! A backend only talks to its device: what every backend would otherwise
//! repeat (the command's instance id, control mode, joint count, finiteness
//! and limits; the counters and the identity stamped on each sample) is the
//! HAL loop's, made once in [`crate::runner::Checked`] before a backend sees
//! a command. A backend receives only a [`ValidCommand`].

use core::time::Duration;

use crate::actuator::{Actuators, CommandRejected};
use crate::runner::ValidCommand;
use wire::{BackendKind, Sensors};

/// Who a HAL instance is: stamped on every sensor sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HalIdentity {
    /// Unique per HAL process start ([`new_instance_id`]); never 0.
    pub instance_id: u64,
    /// The backend behind it.
    pub backend: BackendKind,
}

/// Counters of one HAL instance since it started, kept by the HAL loop
/// ([`crate::runner::Checked`]) for whichever backend. Copied into each
/// sensor sample (`commands_rejected`, `deadline_misses`, the last applied
/// command) so the controller and the tools see them without another
/// service.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HalStats {
    /// Device measurements read.
    pub readings: u64,
    /// Valid commands turned into currents and sent.
    pub commands: u64,
    /// Commands rejected, all causes.
    pub commands_rejected: u64,
    /// … of which a non-finite torque.
    pub rejected_non_finite: u64,
    /// … of which a torque beyond the joint's limit.
    pub rejected_out_of_limit: u64,
    /// … of which a wrong joint count.
    pub rejected_wrong_length: u64,
    /// … of which an answer to another HAL instance's sample, or malformed.
    pub rejected_other: u64,
    /// Periods ended by re-sending the previous current ([`Hal::hold`]).
    pub deadline_misses: u64,
    /// Times the safe state was commanded ([`Hal::safe_state`]).
    pub safe_states: u64,
    /// [`wire::Torques::sensor_seq`] of the last applied command (0 = none).
    pub last_command_sensor_seq: u64,
    /// CLOCK_MONOTONIC arrival time of that command, ns (0 = none).
    pub last_command_arrival_ns: u64,
}

impl HalStats {
    /// Counts a rejection by cause.
    pub fn count_rejection(&mut self, why: &CommandRejected) {
        self.commands_rejected += 1;
        match why {
            CommandRejected::NonFinite { .. } => self.rejected_non_finite += 1,
            CommandRejected::OutOfLimit { .. } => self.rejected_out_of_limit += 1,
            CommandRejected::WrongLength { .. } => self.rejected_wrong_length += 1,
            CommandRejected::OtherInstance { .. } | CommandRejected::Malformed(_) => {
                self.rejected_other += 1
            }
        }
    }
}

/// The device (plant or robot) could not be reached.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// Receiving from the device failed.
    #[error("device read failed: {0}")]
    Receive(#[from] wire::ipc::RecvError),
    /// Sending to the device failed.
    #[error("device write failed: {0}")]
    Send(#[from] wire::ipc::SendError),
    /// The device sent a sample of another joint count.
    #[error("device reports {got} joints, this HAL is configured for {expected}")]
    JointCount {
        /// Configured joints.
        expected: usize,
        /// Joints reported.
        got: usize,
    },
    /// The device stopped answering: no valid reply for the backend's device
    /// timeout. The backend has stopped (a real robot's backend has put the
    /// arm back in its own position control first, where it could).
    #[error("device lost: no valid reply for {silent_ms} ms (device timeout {timeout_ms} ms)")]
    Lost {
        /// Silence when detected, ms.
        silent_ms: u64,
        /// The configured timeout, ms.
        timeout_ms: u64,
    },
    /// The device stopped on a fault of its own (a Franka arm's reflex:
    /// a late command, a limit, a collision): `name` is the device's own
    /// name for it. The backend has stopped driving.
    #[error("device fault: {name}: {detail}")]
    Fault {
        /// The device's names of the fault(s), e.g.
        /// `communication_constraints_violation`.
        name: String,
        /// What the device reported besides, in words.
        detail: String,
    },
    /// A network backend's link failed (socket, protocol, or the device
    /// refused a call); the source says which.
    #[error("device link failed: {0}")]
    Link(Box<dyn std::error::Error + Send + Sync>),
}

/// Why the HAL loop did not drive a command
/// ([`crate::runner::Checked::write_command`]).
#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    /// The command was invalid and was counted; the previous current stays.
    #[error(transparent)]
    Rejected(#[from] CommandRejected),
    /// The command was valid but the device could not be reached.
    #[error(transparent)]
    Device(#[from] DeviceError),
}

/// A hardware abstraction: one arm, one current loop.
///
/// # Lifecycle
///
/// 1. **open**: the backend's constructor (for the `hal` binary: its
///    [`crate::registry::Backend::open`]) validates the configuration,
///    reaches the device and allocates everything the loop needs. It does
///    not drive the arm: a hot-swapped HAL opens while the old one still
///    drives.
/// 2. **start** ([`Hal::start`]): called once the HAL owns the arm
///    ([`crate::owner::ArmOwnership`]); the backend may now command the
///    device (a Kortex arm enters low-level servoing here).
/// 3. **per period**: [`Hal::read_sensors`], then exactly one of
///    [`Hal::write_command`] (a valid answer), [`Hal::hold`] (no valid
///    answer in time) or [`Hal::safe_state`] (watchdog, before the first
///    command). These, and [`Hal::identity`] and [`Hal::device_seq`],
///    allocate nothing, take no locks and log nothing.
/// 4. **stop** ([`Hal::stop`]): the backend lets go of the device (a Kortex
///    arm back in its own position loop); afterwards only the read-only
///    methods may be called. Dropping the backend must also let go, so that
///    an error path that never reaches `stop` is safe.
///
/// The loop around it ([`crate::runner`]) owns the clock (lockstep or
/// real-time ticks), publishes the sensor samples (it sets `seq`,
/// `stamp_ns` and `period_ns`), receives the commands and checks them
/// ([`crate::runner::Checked`]): a rejected command never reaches the
/// backend. It also keeps the counters ([`HalStats`]) and stamps the
/// sample's identity, counters and [`Sensors::SAFE_STATE`] flag.
/// [`crate::conformance`] checks a backend against this contract.
pub trait Hal {
    /// Id and backend kind stamped on every sensor sample.
    fn identity(&self) -> HalIdentity;

    /// The arm's actuator constants (its joint count is `n_joints()`): the
    /// loop checks every command against their limits.
    fn actuators(&self) -> &Actuators;

    /// Joint count of the arm.
    fn n_joints(&self) -> usize {
        self.actuators().n_joints()
    }

    /// Starts driving the device; called once, after open and once the arm
    /// is owned, before the first period. Default: nothing to do (the
    /// backend drives from its first command).
    fn start(&mut self) -> Result<(), DeviceError> {
        Ok(())
    }

    /// Waits up to `timeout` for a new device measurement. `out` comes with
    /// `n_joints` set; on `Ok(true)` the backend has written the device's
    /// part: `device_time_ns`, `source_stamp_ns`, the device's `flags`
    /// ([`Sensors::DEVICE_FAULT`], [`Sensors::BRAKES_ENGAGED`]), `q_s`,
    /// `qd_s` and `tau_s` (the loop stamps the identity and the counters).
    /// `Ok(false)`: nothing new in time (`out` untouched). A device may
    /// repeat its latest measurement (sim-plant re-publishes it while no
    /// command comes, so a late HAL gets it): a repeat also returns
    /// `Ok(true)` (the device is alive) with the same [`Hal::device_seq`],
    /// and the loop forwards only a new one.
    fn read_sensors(&mut self, timeout: Duration, out: &mut Sensors) -> Result<bool, DeviceError>;

    /// The device's sequence number of the measurement the last successful
    /// [`Hal::read_sensors`] delivered (`None` before the first): equal
    /// numbers are the same measurement.
    fn device_seq(&self) -> Option<u64>;

    /// Sends the command (its motor currents, or its joint torques to a
    /// device with its own torque loop) to the device. The loop has checked
    /// it (answering this instance, known mode, one finite value per joint
    /// within the limits of [`Hal::actuators`]) and counts it; a backend
    /// only drives it, and keeps it for [`Hal::hold`].
    fn write_command(&mut self, command: &ValidCommand) -> Result<(), DeviceError>;

    /// Re-sends the previous command (zero before the first) because no
    /// valid command came this period (the loop counts a deadline miss).
    fn hold(&mut self) -> Result<(), DeviceError>;

    /// The safe state: brakes engaged (or the device's own position hold),
    /// zero current (the loop counts it and flags the samples). The next
    /// command leaves it.
    fn safe_state(&mut self) -> Result<(), DeviceError>;

    /// Lets go of the device at the end of the run (see the lifecycle).
    /// Default: nothing to do (the device is let go when the backend is
    /// dropped).
    fn stop(&mut self) -> Result<(), DeviceError> {
        Ok(())
    }

    /// The device keeps the clock: it sends a measurement every period on
    /// its own and takes the answer only within the period after it (a
    /// Franka arm). In real time the loop's period then begins at each
    /// measurement, not on a grid of its own: two clocks at one rate keep
    /// a fixed phase, and a measurement that arrives just after the loop's
    /// tick would wait most of a period before it is read. Default: false
    /// (the loop's tick paces the device).
    fn paced_by_device(&self) -> bool {
        false
    }
}

/// A borrowed backend is a backend: the loop may borrow the HAL, so that
/// its owner calls [`Hal::stop`] and reads its own counters after the loop.
impl<T: Hal + ?Sized> Hal for &mut T {
    fn identity(&self) -> HalIdentity {
        (**self).identity()
    }
    fn actuators(&self) -> &Actuators {
        (**self).actuators()
    }
    fn n_joints(&self) -> usize {
        (**self).n_joints()
    }
    fn start(&mut self) -> Result<(), DeviceError> {
        (**self).start()
    }
    fn read_sensors(&mut self, timeout: Duration, out: &mut Sensors) -> Result<bool, DeviceError> {
        (**self).read_sensors(timeout, out)
    }
    fn paced_by_device(&self) -> bool {
        (**self).paced_by_device()
    }
    fn device_seq(&self) -> Option<u64> {
        (**self).device_seq()
    }
    fn write_command(&mut self, command: &ValidCommand) -> Result<(), DeviceError> {
        (**self).write_command(command)
    }
    fn hold(&mut self) -> Result<(), DeviceError> {
        (**self).hold()
    }
    fn safe_state(&mut self) -> Result<(), DeviceError> {
        (**self).safe_state()
    }
    fn stop(&mut self) -> Result<(), DeviceError> {
        (**self).stop()
    }
}

/// A fresh HAL instance id: a hash of the process id and both clocks, so two
/// starts (even of the same pid after a reboot) differ. Never 0.
pub fn new_instance_id() -> u64 {
    // A clock before 1970 is no error here: any value seeds the hash.
    let realtime = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let seed = realtime ^ wire::monotonic_ns().rotate_left(17) ^ (std::process::id() as u64) << 40;
    // splitmix64 finaliser: spreads the bits so ids look unrelated.
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)).max(1)
}
