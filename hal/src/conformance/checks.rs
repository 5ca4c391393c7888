//! The checks of the suite, one function each (see the module docs of
//! [`super`]).

use core::time::Duration;

use super::{
    Outcome, Rig, applied, command, open, read, same_torque, started, torques_within, write_applied,
};
use crate::actuator::CommandRejected;
use crate::backend::{CommandError, Hal, HalIdentity, HalStats};
use crate::owner::ArmOwnership;
use crate::runner::Checked;
use wire::{Sensors, Torques};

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

/// What a rejection of one case must be.
type Expect = fn(&CommandRejected, u64, usize) -> bool;

/// The bad commands of [`check_rejections`], each with the cause it must
/// be refused for: answering another instance, a wrong length, a
/// non-finite and an over-limit torque, an unknown mode; `good` is the
/// last valid command's torque, `id` the HAL's, `n` its joints.
fn bad_commands(
    good: &[f64],
    id: u64,
    n: usize,
    limit0: f64,
) -> Vec<(&'static str, Torques, Expect)> {
    let mut non_finite = good.to_vec();
    non_finite[n - 1] = f64::NAN;
    let mut over = good.to_vec();
    over[0] = 1.5 * limit0;
    let short_len = if n > 1 { n - 1 } else { 2 };
    let mut malformed = command(id, 2, good);
    malformed.mode = 0xdead;
    vec![
        (
            "another instance's",
            command(id ^ 0x5a5a, 2, good),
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
    ]
}

/// Rejections: another instance's, wrong-length, non-finite, over-limit and
/// malformed commands are refused by the loop's checks with the right
/// cause, counted by cause, and change nothing (a hold after them re-sends
/// the last valid command).
pub fn check_rejections<R: Rig>(rig: &mut R) -> Outcome {
    let (mut hal, _owner, _) = started(rig)?;
    let n = hal.n_joints();
    let id = hal.identity().instance_id;
    let good = torques_within(&hal, 0.1);
    write_applied(rig, &mut hal, 1, &good)?;
    read(&mut hal)?;
    let limit0 = hal.actuators().torque_limit(0);
    for (what, cmd, expect) in bad_commands(&good, id, n, limit0) {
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
        counted_as_rejected(&hal, what, st0)?;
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
        let st = hal.stats();
        ensure!(
            s.commands_rejected == st.commands_rejected,
            "the sample reports {} rejections, the HAL counted {}",
            s.commands_rejected,
            st.commands_rejected
        );
    }
    Ok(())
}

/// The `what` command was counted once, by its cause, and left the
/// applied-command counters as they were (`st0`).
fn counted_as_rejected<H: Hal>(hal: &Checked<H>, what: &str, st0: HalStats) -> Outcome {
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

/// How long [`check_stop`] watches the device for a command sent by stop.
/// A backend that drives in stop sends before stop returns; the look is
/// only bounded, and a pass never depends on it.
const AFTER_STOP: Duration = Duration::from_millis(100);

/// Stop: succeeds, is idempotent, sends the device no command, lets it go,
/// and leaves the counters readable and unchanged.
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
    if let Some(got) = rig.next_applied(AFTER_STOP) {
        return Err(format!("stop sent the device a command: {got:?}"));
    }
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
