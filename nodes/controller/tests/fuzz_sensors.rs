//! Bad-input campaign, sensor samples into the controller (issue 12,
//! deliverable 5): random field values and random bytes in the `Sensors`
//! samples a running [`ControlNode`] receives. Every sample is answered,
//! ignored with a reason, or ends in a fault that names the value; an
//! ignored sample changes nothing but its counter.
//!
//! Property-based (proptest), seeded and bounded.

use std::cell::RefCell;

use controller::{Controller, ControllerConfig};
use controller_node::{ControlNode, Cycle, NodeStats};
use model::Model;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use wire::{BackendKind, ControllerState, MAX_JOINTS, Sensors, WireSample};

const Q0: [f64; 7] = [0.0, 0.26, 3.0, -2.27, 0.0, 0.96, 1.57];
const MS: u64 = 1_000_000;
const ID: u64 = 9;

fn node() -> ControlNode {
    let ctl = Controller::new(&ControllerConfig::gen3_default(), Model::gen3()).unwrap();
    let mut n = ControlNode::new(ctl, 50).unwrap();
    assert_eq!(n.on_sensors(&sample(1), MS).unwrap(), Cycle::Command);
    n
}

fn sample(seq: u64) -> Sensors {
    let mut s = Sensors::new(7, BackendKind::Sim).unwrap();
    s.hal_instance_id = ID;
    s.seq = seq;
    s.q_s_mut().copy_from_slice(&Q0);
    s
}

fn special_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::MAX),
        Just(1e300),
        Just(-0.0),
        -4.0..4.0,
        any::<f64>(),
    ]
}

/// One field change: a joint value (q_s, qd_s or tau_s) of any joint
/// slot, the joint count, the HAL id, the sequence number or the flags.
#[derive(Debug, Clone)]
enum Change {
    Q(usize, f64),
    Qd(usize, f64),
    Tau(usize, f64),
    Joints(u32),
    Id(u64),
    Seq(u64),
    Flags(u64),
}

fn change() -> impl Strategy<Value = Change> {
    let j = 0..MAX_JOINTS;
    prop_oneof![
        (j.clone(), special_f64()).prop_map(|(i, v)| Change::Q(i, v)),
        (j.clone(), special_f64()).prop_map(|(i, v)| Change::Qd(i, v)),
        (j, special_f64()).prop_map(|(i, v)| Change::Tau(i, v)),
        prop_oneof![0u32..20, any::<u32>()].prop_map(Change::Joints),
        prop_oneof![Just(ID), Just(0u64), Just(10u64), any::<u64>()].prop_map(Change::Id),
        prop_oneof![Just(0u64), Just(1u64), Just(u64::MAX), any::<u64>()].prop_map(Change::Seq),
        any::<u64>().prop_map(Change::Flags),
    ]
}

fn changed(mut s: Sensors, changes: &[Change]) -> Sensors {
    for c in changes {
        match *c {
            Change::Q(i, v) => s.q_s[i] = v,
            Change::Qd(i, v) => s.qd_s[i] = v,
            Change::Tau(i, v) => s.tau_s[i] = v,
            Change::Joints(n) => s.n_joints = n,
            Change::Id(id) => s.hal_instance_id = id,
            Change::Seq(q) => s.seq = q,
            Change::Flags(f) => s.flags = f,
        }
    }
    s
}

/// Everything a sample can change in a node, but the counters: the law's
/// whole state (its `Debug` form lists every field, workspace included),
/// the state machine, the HAL followed, the deadline, the last command and
/// status.
fn snapshot(n: &ControlNode) -> String {
    format!(
        "{:?}|{:?}|{}|{:?}|{:?}|{:?}|{:?}",
        n.controller(),
        n.state(),
        n.hal_instance_id(),
        n.sensor_deadline_ns(),
        n.torques(),
        n.status(),
        n.goal()
    )
}

fn ignored_counters(s: &NodeStats) -> u64 {
    s.invalid_sensors + s.stale_sensors + s.retired_sensors + s.device_lost_sensors
}

#[derive(Default, Debug)]
struct Seen {
    commands: u32,
    ignored: u32,
    faults: u32,
}

#[test]
fn a_running_node_ignores_bad_sensor_samples_without_changing_state() {
    let config = Config {
        cases: 1500,
        failure_persistence: None,
        ..Config::default()
    };
    let mut runner =
        TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &[41; 32]));
    let state = RefCell::new((node(), 2u64, Seen::default()));
    let samples = (
        prop::collection::vec(change(), 1..5),
        prop::collection::vec(any::<u8>(), size_of::<Sensors>()),
        0..8u8,
    );
    runner
        .run(&samples, |(changes, bytes, pick)| {
            let mut st = state.borrow_mut();
            let (n, seq, seen) = &mut *st;
            *seq += 1;
            let now = *seq * MS;
            let s = if pick == 0 {
                // Nothing but random bytes, as a corrupted peer may write.
                // SAFETY: Sensors is repr(C) of u64, u32 and f64 fields only,
                // so every bit pattern is a valid value.
                unsafe { std::ptr::read_unaligned(bytes.as_ptr().cast::<Sensors>()) }
            } else {
                changed(sample(*seq), &changes)
            };
            // The receiver's wire check comes first in the process; the
            // node must cope with what passes it.
            if s.check().is_err() {
                return Ok(());
            }
            let (before, stats) = (snapshot(n), *n.stats());
            match n.on_sensors(&s, now) {
                Ok(Cycle::Command) => {
                    assert_eq!(n.torques().sensor_seq, s.seq);
                    assert!(n.torques().tau_c().iter().all(|t| t.is_finite()));
                    assert!(s.q_s().iter().chain(s.qd_s()).all(|v| v.is_finite()));
                    seen.commands += 1;
                    // A new HAL id or a far-ahead seq was accepted: later
                    // samples of the walk would all be retired or stale, so
                    // start over from a fresh node.
                    if n.hal_instance_id() != ID || s.seq > *seq {
                        *n = node();
                        *seq = 2;
                    }
                }
                Ok(Cycle::Ignored(why)) => {
                    assert_eq!(snapshot(n), before, "{why:?} changed the node: {s:?}");
                    assert_eq!(
                        ignored_counters(n.stats()),
                        ignored_counters(&stats) + 1,
                        "{why:?} is counted"
                    );
                    seen.ignored += 1;
                }
                Err(fault) => {
                    // A finite but absurd measurement drives the law out of
                    // range: the fault names the sample and the value.
                    let msg = fault.to_string();
                    assert!(msg.contains(&s.seq.to_string()), "{msg}");
                    assert_eq!(n.state(), ControllerState::Fault);
                    seen.faults += 1;
                    *n = node();
                    *seq = 2;
                }
            }
            Ok(())
        })
        .unwrap();
    let st = state.borrow();
    let seen = &st.2;
    eprintln!("sensor campaign: {seen:?}");
    assert!(seen.commands > 50 && seen.ignored > 50, "{seen:?}");
}

/// Regression found by the campaign: a non-finite sample used to pass the
/// state machine before the law refused it, so a NaN sample of another HAL
/// id retired the live HAL (whose samples were then ignored), and NaN
/// samples of the live HAL kept the sensor deadline alive without a command.
#[test]
fn a_non_finite_sample_neither_switches_the_hal_nor_extends_the_deadline() {
    let mut n = node();
    let deadline = n.sensor_deadline_ns();
    let mut other = sample(5);
    other.hal_instance_id = ID + 1;
    other.qd_s[3] = f64::NAN;
    assert!(matches!(
        n.on_sensors(&other, 2 * MS).unwrap(),
        Cycle::Ignored(_)
    ));
    let mut same = sample(u64::MAX);
    same.tau_s[0] = f64::INFINITY;
    assert!(matches!(
        n.on_sensors(&same, 3 * MS).unwrap(),
        Cycle::Ignored(_)
    ));
    assert_eq!(
        (n.hal_instance_id(), n.sensor_deadline_ns()),
        (ID, deadline)
    );
    assert_eq!(n.stats().invalid_sensors, 2);
    // The live HAL's next sample is answered.
    assert_eq!(n.on_sensors(&sample(2), 4 * MS).unwrap(), Cycle::Command);
}
