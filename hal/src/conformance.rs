//! The [`Hal`] contract as checks any backend can run: read/write, the
//! rejection rules, hold, safe state, stop and arm ownership (see the
//! lifecycle on [`Hal`]).
//!
//! A backend's test supplies a [`Rig`]: how to open a fresh backend on its
//! device, and how to see, in order, what the device was sent. The checks
//! then drive the backend as the HAL loop would (read, then exactly one of
//! write/hold/safe state) and compare what the device got with what the
//! contract says. [`check_all`] runs every check and returns the failures,
//! each naming the check, what was expected and what happened.
//!
//! For a backend whose device is the simulated plant's readings/currents
//! services, [`StandInPlant`] is the device side: it publishes readings and
//! answers each currents sample with the next one.
//!
//! What the checks do not cover: the loop's rules (stale commands, one
//! command per period, the watchdog) belong to `hal::runner` and are
//! checked there; per-cycle allocation is checked with a counting allocator
//! (each backend's `no_alloc` test).

use core::time::Duration;
use std::time::Instant;

use crate::actuator::CommandRejected;
use crate::backend::{CommandError, Hal, HalIdentity};
use crate::owner::ArmOwnership;
use crate::registry::OpenError;
use wire::ipc::{IpcNode, Receiver, Sender};
use wire::service::{self, Buffer, Namespace};
use wire::{BackendKind, ControlMode, Currents, Readings, Sensors, Torques};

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

/// Opens, takes the arm, starts and reads the first measurement.
fn started<R: Rig>(rig: &mut R) -> Result<(R::Hal, ArmOwnership, Sensors), String> {
    let mut hal = open(rig)?;
    let (node, robot) = rig.ipc();
    let owner = ArmOwnership::acquire(node, robot, hal.identity(), Duration::ZERO)
        .map_err(|e| format!("the arm's ownership token was refused to the only HAL: {e}"))?;
    hal.start().map_err(|e| format!("start failed: {e}"))?;
    rig.started();
    let s = read(&mut hal)?;
    Ok((hal, owner, s))
}

/// Reads until a measurement comes (a hang guard bounds it).
fn read<H: Hal>(hal: &mut H) -> Result<Sensors, String> {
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
fn torques_within<H: Hal>(hal: &H, fraction: f64) -> Vec<f64> {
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
fn write_applied<R: Rig>(rig: &mut R, hal: &mut R::Hal, sensor_seq: u64, tau: &[f64]) -> Outcome {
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

/// Identity: non-zero, distinct per instance, the rig's kind, stamped on
/// every sample with the joint count.
pub fn check_identity<R: Rig>(rig: &mut R) -> Outcome {
    let (mut hal, owner, s) = started(rig)?;
    let id = hal.identity();
    ensure!(id.instance_id != 0, "instance id is 0");
    ensure!(
        id.backend == rig.kind(),
        "backend kind {:?}, expected {:?}",
        id.backend,
        rig.kind()
    );
    ensure!(
        hal.n_joints() == hal.actuators().n_joints(),
        "n_joints() = {} but the actuators have {}",
        hal.n_joints(),
        hal.actuators().n_joints()
    );
    ensure!(
        s.hal_instance_id == id.instance_id
            && s.backend_kind == id.backend.code()
            && s.n_joints as usize == hal.n_joints(),
        "sample stamped id {:#x} kind {} joints {}, the HAL is {:#x} kind {} joints {}",
        s.hal_instance_id,
        s.backend_kind,
        s.n_joints,
        id.instance_id,
        id.backend.code(),
        hal.n_joints()
    );
    ensure!(
        s.q_s()
            .iter()
            .chain(s.qd_s())
            .chain(s.tau_s())
            .all(|x| x.is_finite()),
        "non-finite measurement {s:?}"
    );
    ensure!(hal.device_seq().is_some(), "no device_seq after a read");
    let _ = hal.stop();
    drop(hal);
    drop(owner);
    let other = open(rig)?;
    ensure!(
        other.identity().instance_id != id.instance_id,
        "two opens share instance id {:#x}",
        id.instance_id
    );
    Ok(())
}

/// Read/write: a valid command is converted and sent, counted, and stamped
/// on the next sample; the device then measures anew.
pub fn check_read_write<R: Rig>(rig: &mut R) -> Outcome {
    let (mut hal, _owner, _) = started(rig)?;
    let before = hal.device_seq();
    let tau = torques_within(&hal, 0.1);
    write_applied(rig, &mut hal, 11, &tau)?;
    let st = hal.stats();
    ensure!(
        st.commands == 1 && st.commands_rejected == 0,
        "after one valid command: {st:?}"
    );
    ensure!(
        st.last_command_sensor_seq == 11 && st.last_command_arrival_ns == 7,
        "the applied command's sensor_seq 11 / arrival 7 ns not recorded: {st:?}"
    );
    let s = read(&mut hal)?;
    ensure!(
        hal.device_seq() != before,
        "no new measurement after a command (device_seq stays {before:?})"
    );
    ensure!(
        s.last_command_sensor_seq == 11 && s.last_command_arrival_ns == 7,
        "the next sample does not report the applied command: last_command_sensor_seq {} arrival {}",
        s.last_command_sensor_seq,
        s.last_command_arrival_ns
    );
    ensure!(
        !s.has(Sensors::SAFE_STATE),
        "SAFE_STATE flagged while commanded"
    );
    Ok(())
}

/// Rejections: another instance's, wrong-length, non-finite, over-limit and
/// malformed commands are refused with the right cause, counted by cause,
/// and change nothing (a hold after them re-sends the last valid command).
pub fn check_rejections<R: Rig>(rig: &mut R) -> Outcome {
    let (mut hal, _owner, _) = started(rig)?;
    let n = hal.n_joints();
    let id = hal.identity().instance_id;
    let good = torques_within(&hal, 0.1);
    write_applied(rig, &mut hal, 1, &good)?;
    read(&mut hal)?;

    let limit0 = hal.actuators().torque_limit(0);
    let mut non_finite = good.clone();
    non_finite[n - 1] = f64::NAN;
    let mut over = good.clone();
    over[0] = 1.5 * limit0;
    let short_len = if n > 1 { n - 1 } else { 2 };
    let mut malformed = command(id, 2, &good);
    malformed.mode = 0xdead;
    type Expect = fn(&CommandRejected, u64, usize) -> bool;
    let cases: Vec<(&str, Torques, Expect)> = vec![
        (
            "another instance's",
            command(id ^ 0x5a5a, 2, &good),
            |r, id, _| {
                matches!(r, CommandRejected::OtherInstance { expected, got }
                if *expected == id && *got == id ^ 0x5a5a)
            },
        ),
        (
            "a wrong-length",
            command(id, 2, &vec![0.0; short_len]),
            |r, _, n| {
                let short = if n > 1 { n - 1 } else { 2 };
                matches!(r, CommandRejected::WrongLength { expected, got }
                    if *expected == n && *got == short)
            },
        ),
        ("a non-finite", command(id, 2, &non_finite), |r, _, n| {
            matches!(r, CommandRejected::NonFinite { joint, value }
                if *joint == n - 1 && value.is_nan())
        }),
        ("an over-limit", command(id, 2, &over), |r, _, _| {
            matches!(r, CommandRejected::OutOfLimit { joint: 0, .. })
        }),
        ("a malformed (unknown mode)", malformed, |r, _, _| {
            matches!(r, CommandRejected::Malformed(_))
        }),
    ];
    for (what, cmd, expect) in cases {
        let st0 = hal.stats();
        match hal.write_command(&cmd, 99) {
            Err(CommandError::Rejected(r)) if expect(&r, id, n) => {}
            Err(CommandError::Rejected(r)) => {
                return Err(format!(
                    "{what} command was rejected for the wrong cause: {r}"
                ));
            }
            Err(CommandError::Device(e)) => {
                return Err(format!("{what} command gave a device error: {e}"));
            }
            Ok(()) => return Err(format!("{what} command was accepted")),
        }
        let st = hal.stats();
        let by_cause = [
            st.rejected_non_finite - st0.rejected_non_finite,
            st.rejected_out_of_limit - st0.rejected_out_of_limit,
            st.rejected_wrong_length - st0.rejected_wrong_length,
            st.rejected_other - st0.rejected_other,
        ];
        let want = match what {
            "a non-finite" => [1, 0, 0, 0],
            "an over-limit" => [0, 1, 0, 0],
            "a wrong-length" => [0, 0, 1, 0],
            _ => [0, 0, 0, 1],
        };
        ensure!(
            st.commands_rejected == st0.commands_rejected + 1 && by_cause == want,
            "{what} command counted as {by_cause:?} (non-finite, out-of-limit, wrong-length, other; expected {want:?}), total {} -> {}",
            st0.commands_rejected,
            st.commands_rejected
        );
        ensure!(
            st.commands == st0.commands
                && st.last_command_sensor_seq == st0.last_command_sensor_seq
                && st.last_command_arrival_ns == st0.last_command_arrival_ns,
            "{what} command changed the applied-command counters: {st0:?} -> {st:?}"
        );
        // Changed nothing on the device: the hold that ends the period
        // re-sends the last valid command (a rejected command that had
        // been sent would come first).
        hal.hold().map_err(|e| format!("hold failed: {e}"))?;
        let got = applied(rig, "a hold")?;
        ensure!(
            !got.safe && same_torque(&got.tau, &good),
            "after {what} command the device got {got:?}, expected the last valid {good:?}"
        );
        let s = read(&mut hal)?;
        ensure!(
            s.commands_rejected == st.commands_rejected,
            "the sample reports {} rejections, the HAL counted {}",
            s.commands_rejected,
            st.commands_rejected
        );
    }
    Ok(())
}

/// Hold: zero before the first command, then the previous command; each
/// counted as a deadline miss.
pub fn check_hold<R: Rig>(rig: &mut R) -> Outcome {
    let (mut hal, _owner, _) = started(rig)?;
    hal.hold().map_err(|e| format!("hold failed: {e}"))?;
    let got = applied(rig, "the first hold")?;
    ensure!(
        got.tau.iter().all(|&x| x == 0.0),
        "a hold before any command sent {got:?}, expected zero torque"
    );
    read(&mut hal)?;
    let tau = torques_within(&hal, 0.2);
    write_applied(rig, &mut hal, 1, &tau)?;
    let mut s = read(&mut hal)?;
    for k in 0..3 {
        hal.hold().map_err(|e| format!("hold failed: {e}"))?;
        let got = applied(rig, "a hold")?;
        ensure!(
            !got.safe && same_torque(&got.tau, &tau),
            "hold {k} sent {got:?}, expected the previous {tau:?}"
        );
        s = read(&mut hal)?;
    }
    let st = hal.stats();
    ensure!(
        st.deadline_misses == 4 && st.commands == 1,
        "4 holds and 1 command counted as {st:?}"
    );
    ensure!(
        s.deadline_misses == 4,
        "the sample reports {} deadline misses, expected 4",
        s.deadline_misses
    );
    Ok(())
}

/// Safe state: zero torque with the device's safe flag, counted, flagged on
/// the samples, kept by a hold, left by the next valid command.
pub fn check_safe_state<R: Rig>(rig: &mut R) -> Outcome {
    let (mut hal, _owner, _) = started(rig)?;
    let tau = torques_within(&hal, 0.2);
    write_applied(rig, &mut hal, 1, &tau)?;
    read(&mut hal)?;
    hal.safe_state()
        .map_err(|e| format!("safe_state failed: {e}"))?;
    let got = applied(rig, "safe_state")?;
    ensure!(
        got.safe && got.tau.iter().all(|&x| x == 0.0),
        "safe_state sent {got:?}, expected zero torque in the device's safe state"
    );
    let s = read(&mut hal)?;
    ensure!(
        s.has(Sensors::SAFE_STATE),
        "the sample after safe_state lacks SAFE_STATE (flags {:#x})",
        s.flags
    );
    ensure!(
        hal.stats().safe_states == 1,
        "safe_states = {}",
        hal.stats().safe_states
    );
    hal.hold().map_err(|e| format!("hold failed: {e}"))?;
    let got = applied(rig, "a hold in the safe state")?;
    ensure!(
        got.safe && got.tau.iter().all(|&x| x == 0.0),
        "a hold in the safe state sent {got:?}, expected to stay safe with zero torque"
    );
    read(&mut hal)?;
    write_applied(rig, &mut hal, 2, &tau)?;
    let s = read(&mut hal)?;
    ensure!(
        !s.has(Sensors::SAFE_STATE),
        "SAFE_STATE still flagged after a valid command (flags {:#x})",
        s.flags
    );
    Ok(())
}

/// Stop: succeeds, is idempotent, lets the device go, and leaves the
/// counters readable and unchanged.
pub fn check_stop<R: Rig>(rig: &mut R) -> Outcome {
    let (mut hal, owner, _) = started(rig)?;
    let tau = torques_within(&hal, 0.1);
    write_applied(rig, &mut hal, 1, &tau)?;
    read(&mut hal)?;
    let st = hal.stats();
    hal.stop().map_err(|e| format!("stop failed: {e}"))?;
    hal.stop()
        .map_err(|e| format!("a second stop failed: {e}"))?;
    ensure!(
        hal.stats() == st,
        "stop changed the counters: {st:?} -> {:?}",
        hal.stats()
    );
    rig.check_released()
        .map_err(|e| format!("after stop: {e}"))?;
    drop(hal);
    drop(owner);
    Ok(())
}

/// Ownership: while a HAL owns the arm, a second owner is refused; once it
/// has stopped and handed the token on, a new HAL takes it and drives.
pub fn check_ownership<R: Rig>(rig: &mut R) -> Outcome {
    let (mut first, owner, _) = started(rig)?;
    let kind = first.identity().backend;
    let intruder = HalIdentity {
        instance_id: first.identity().instance_id ^ 1,
        backend: kind,
    };
    {
        let (node, robot) = rig.ipc();
        ensure!(
            ArmOwnership::acquire(node, robot, intruder, Duration::ZERO).is_err(),
            "a second HAL took the arm's ownership token while the first held it"
        );
    }
    // Handover, in the order the `hal` binary keeps: stop driving, drop the
    // backend, then the token.
    first.stop().map_err(|e| format!("stop failed: {e}"))?;
    drop(first);
    drop(owner);
    let (mut second, _owner2, _) = started(rig).map_err(|e| format!("after the handover: {e}"))?;
    let tau = torques_within(&second, 0.1);
    write_applied(rig, &mut second, 1, &tau).map_err(|e| format!("after the handover: {e}"))?;
    Ok(())
}

/// The device side of the readings/currents services for tests: publishes a
/// reading, and answers each currents sample with the next one (the plant
/// standing still at `q`). What it was sent is [`Rig::next_applied`] for a
/// backend whose device these services are.
pub struct StandInPlant {
    node: IpcNode,
    readings_tx: Sender<Readings>,
    currents_rx: Receiver<Currents>,
    reading: Readings,
    torque_constant: Vec<f64>,
}

impl StandInPlant {
    /// Opens the plant's ports for `robot` on its own node of `config` and
    /// publishes the first reading (position `q`, rad; `torque_constant`
    /// per joint, Nm/A, turns currents back into torques).
    pub fn new(
        config: &wire::iceoryx2::config::Config,
        robot: &Namespace,
        q: &[f64],
        torque_constant: &[f64],
    ) -> Result<Self, OpenError> {
        let node = wire::ipc::open_node("stand-in-plant", config)?;
        let readings_tx = Sender::create(&node, &service::readings(robot))?;
        let currents_rx = Receiver::create(&node, &service::currents(robot), Buffer::All)?;
        let mut reading = Readings::new(q.len())?;
        reading.position_mut().copy_from_slice(q);
        let mut p = Self {
            node,
            readings_tx,
            currents_rx,
            reading,
            torque_constant: torque_constant.to_vec(),
        };
        p.publish()?;
        Ok(p)
    }

    /// The plant's node.
    pub fn node(&self) -> &IpcNode {
        &self.node
    }

    /// The reading published next (edit its fields to move the plant).
    pub fn reading_mut(&mut self) -> &mut Readings {
        &mut self.reading
    }

    /// Publishes the reading again with the next sequence number.
    pub fn publish(&mut self) -> Result<(), wire::ipc::SendError> {
        self.reading.seq += 1;
        self.reading.device_time_ns = self.reading.seq * 1_000_000;
        self.reading.stamp_ns = wire::monotonic_ns();
        self.readings_tx.send(&self.reading).map(|_| ())
    }

    /// The next currents sample as torques, answered with a new reading;
    /// waits up to `timeout`.
    pub fn next_applied(&mut self, timeout: Duration) -> Option<Applied> {
        let c = self.currents_rx.recv_timeout(timeout).ok()??;
        let tau = c
            .current()
            .iter()
            .zip(&self.torque_constant)
            .map(|(i, k)| i * k)
            .collect();
        let brake = c.flags & Currents::BRAKE != 0;
        if brake {
            self.reading.flags |= Readings::BRAKES_ENGAGED;
        } else {
            self.reading.flags &= !Readings::BRAKES_ENGAGED;
        }
        self.publish().ok()?;
        Some(Applied { tau, safe: brake })
    }
}
