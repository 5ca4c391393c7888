//! The [`Hal`] contract as checks any backend can run: read/write, the
//! rejection rules, hold, safe state, stop and arm ownership (see the
//! lifecycle on [`Hal`]).
//!
//! A backend's test supplies a [`Rig`]: how to open a fresh backend on its
//! device, and how to see, in order, what the device was sent. The checks
//! then drive the backend as the HAL loop does, behind the loop's own
//! checks and counters ([`Checked`]: read, then exactly one of write/hold/
//! safe state), and compare what the device got with what the contract
//! says. [`check_all`] runs every check and returns the failures, each
//! naming the check, what was expected and what happened.
//!
//! The command checks (instance id, mode, joint count, finiteness, limits)
//! are the loop's, made once for every backend: [`check_rejections`] shows
//! them refusing each bad command by cause, counted, before the backend is
//! called, so that the device gets nothing and the next hold re-sends the
//! last valid command.
//!
//! For a backend whose device is the simulated plant's readings/currents
//! services, [`StandInPlant`] is the device side: it publishes readings and
//! answers each currents sample with the next one.
//!
//! What the checks do not cover: the loop's period rules (stale commands,
//! one command per period, the watchdog) belong to `hal::runner` and are
//! checked there; per-cycle allocation is checked with a counting allocator
//! (each backend's `no_alloc` test).

mod plant;

pub use plant::StandInPlant;

use core::time::Duration;
use std::time::Instant;

use crate::backend::Hal;
use crate::owner::ArmOwnership;
use crate::registry::OpenError;
use crate::runner::Checked;
use wire::ipc::IpcNode;
use wire::service::Namespace;
use wire::{BackendKind, ControlMode, Sensors, Torques};

/// Bound on every wait for the device (a hang guard, not a timing goal).
pub const HANG_GUARD: Duration = Duration::from_secs(10);

/// What the device was sent by one write, hold or safe state.
#[derive(Debug, Clone, PartialEq)]
pub struct Applied {
    /// Joint torque the device was asked for, Nm, one per joint (a current
    /// command: current × k_t).
    pub tau: Vec<f64>,
    /// The device was put in its safe state (brakes, or its own position
    /// hold) by this command.
    pub safe: bool,
}

/// A backend's device as the checks see it.
pub trait Rig {
    /// The backend under test.
    type Hal: Hal;

    /// Opens a fresh backend (a new instance id each call) on the device,
    /// not started. Fails while another instance holds a one-owner device
    /// port, if the backend has one.
    fn open(&mut self) -> Result<Self::Hal, OpenError>;

    /// The next thing the device was sent since the previous call, in the
    /// order sent, waiting up to `timeout`; `None` if nothing came. Makes
    /// the device produce its next measurement, if it needs prompting.
    fn next_applied(&mut self, timeout: Duration) -> Option<Applied>;

    /// The category the backend must stamp.
    fn kind(&self) -> BackendKind;

    /// The iceoryx2 node and robot on which the arm's ownership token lives.
    fn ipc(&self) -> (&IpcNode, &Namespace);

    /// Called right after [`Hal::start`]: what start itself sent the device
    /// (a Kortex backend's first position-holding refresh) is not one of
    /// the commands the checks look at, so forget it. Default: nothing.
    fn started(&mut self) {}

    /// After [`Hal::stop`]: checks the device was let go (e.g. a Kortex arm
    /// back in position mode); `Err` says what is wrong. Default: nothing
    /// to observe.
    fn check_released(&mut self) -> Result<(), String> {
        Ok(())
    }
}

/// One failed check.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Failure {
    /// The check's name.
    pub check: &'static str,
    /// What was expected and what happened.
    pub what: String,
}

impl core::fmt::Display for Failure {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.check, self.what)
    }
}

/// The result of one check.
pub type Outcome = Result<(), String>;

macro_rules! ensure {
    ($cond:expr, $($fmt:tt)+) => {
        if !$cond {
            return Err(format!($($fmt)+));
        }
    };
}

// After the macro: the checks use it.
mod checks;

pub use checks::{
    check_hold, check_identity, check_ownership, check_read_write, check_rejections,
    check_safe_state, check_stop,
};

/// A named check.
pub type Check<R> = (&'static str, fn(&mut R) -> Outcome);

/// Every check, by name, in the order [`check_all`] runs them.
pub fn checks<R: Rig>() -> Vec<Check<R>> {
    vec![
        ("identity", check_identity::<R>),
        ("read_write", check_read_write::<R>),
        ("rejections", check_rejections::<R>),
        ("hold", check_hold::<R>),
        ("safe_state", check_safe_state::<R>),
        ("stop", check_stop::<R>),
        ("ownership", check_ownership::<R>),
    ]
}

/// Runs every check on `rig` (each on fresh backends); returns the failures.
pub fn check_all<R: Rig>(rig: &mut R) -> Vec<Failure> {
    checks::<R>()
        .into_iter()
        .filter_map(|(check, f)| f(rig).err().map(|what| Failure { check, what }))
        .collect()
}

fn open<R: Rig>(rig: &mut R) -> Result<R::Hal, String> {
    rig.open().map_err(|e| format!("open failed: {e}"))
}

/// Opens (behind the loop's checks), takes the arm, starts and reads the
/// first measurement.
fn started<R: Rig>(rig: &mut R) -> Result<(Checked<R::Hal>, ArmOwnership, Sensors), String> {
    let mut hal = Checked::new(open(rig)?);
    let (node, robot) = rig.ipc();
    let owner = ArmOwnership::acquire(node, robot, hal.identity(), Duration::ZERO)
        .map_err(|e| format!("the arm's ownership token was refused to the only HAL: {e}"))?;
    hal.start().map_err(|e| format!("start failed: {e}"))?;
    rig.started();
    let s = read(&mut hal)?;
    Ok((hal, owner, s))
}

/// Reads until a measurement comes (a hang guard bounds it).
fn read<H: Hal>(hal: &mut Checked<H>) -> Result<Sensors, String> {
    let mut s = Sensors::default();
    let give_up = Instant::now() + HANG_GUARD;
    loop {
        match hal.read_sensors(Duration::from_millis(50), &mut s) {
            Ok(true) => return Ok(s),
            Ok(false) if Instant::now() < give_up => {}
            Ok(false) => return Err(format!("no measurement within {HANG_GUARD:?}")),
            Err(e) => return Err(format!("read_sensors failed: {e}")),
        }
    }
}

fn applied<R: Rig>(rig: &mut R, after: &str) -> Result<Applied, String> {
    rig.next_applied(HANG_GUARD)
        .ok_or_else(|| format!("the device was sent nothing after {after}"))
}

/// A valid torque per joint: ±`fraction` of the joint's limit, alternating.
fn torques_within<H: Hal>(hal: &Checked<H>, fraction: f64) -> Vec<f64> {
    let a = hal.actuators();
    (0..a.n_joints())
        .map(|j| {
            let sign = if j % 2 == 0 { 1.0 } else { -1.0 };
            sign * fraction * a.torque_limit(j)
        })
        .collect()
}

/// A command of `tau` answering sample `sensor_seq` of `id`.
pub fn command(id: u64, sensor_seq: u64, tau: &[f64]) -> Torques {
    let mut t = Torques::new(tau.len(), ControlMode::Joint).expect("1..=MAX_JOINTS joints");
    t.seq = sensor_seq;
    t.stamp_ns = wire::monotonic_ns();
    t.sensor_seq = sensor_seq;
    t.hal_instance_id = id;
    t.tau_c_mut().copy_from_slice(tau);
    t
}

/// Equal within the device's resolution (f32 on some protocols).
fn same_torque(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(x, y)| (x - y).abs() <= 1e-5 * x.abs().max(y.abs()).max(1.0))
}

/// Writes `tau` and checks the device got it as an active command.
fn write_applied<R: Rig>(
    rig: &mut R,
    hal: &mut Checked<R::Hal>,
    sensor_seq: u64,
    tau: &[f64],
) -> Outcome {
    let id = hal.identity().instance_id;
    hal.write_command(&command(id, sensor_seq, tau), 7)
        .map_err(|e| format!("a valid command ({tau:?} Nm) was not driven: {e}"))?;
    let got = applied(rig, "a valid command")?;
    ensure!(
        !got.safe && same_torque(&got.tau, tau),
        "a valid command of {tau:?} Nm reached the device as {got:?}"
    );
    Ok(())
}
