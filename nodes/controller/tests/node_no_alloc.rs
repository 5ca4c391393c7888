//! The controller process's per-cycle path allocates nothing: a counting
//! global allocator (this test binary only, counting per thread) around
//! 1. [`ControlNode`] alone over 10 000 cycles with setpoints in joint and
//!    task space, refused setpoints, a HAL switch, a lost and regained
//!    stream, stale and retired samples: zero allocations;
//! 2. the same cycle with the binary's real iceoryx2 ports (receive sensors
//!    and setpoint, step, send torques and status): at most iceoryx2's own
//!    one allocation per send, once the first cycles have connected the
//!    ports (the first send to a new subscriber allocates ~190 times); the
//!    period kept in the black box, and a trigger of it, allocate nothing.

use std::time::Duration;

use controller::{AnyLaw, Controller, ControllerConfig};
use controller_node::{ControlNode, Cycle, Ignored};
use model::Model;
use wire::iceoryx2::prelude::SignalHandlingMode;
use wire::ipc::{self, Receiver, Sender};
use wire::service::{self, Buffer, Namespace};
use wire::{BackendKind, ControllerState, Sensors, Setpoint, Status, Torques};

use alloc_count::count;

const Q0: [f64; 7] = [0.0, 0.26, 3.0, -2.27, 0.0, 0.96, 1.57];
const MS: u64 = 1_000_000;

fn sensors(id: u64) -> Sensors {
    let mut s = Sensors::new(7, BackendKind::Sim).unwrap();
    s.hal_instance_id = id;
    s.q_s_mut().copy_from_slice(&Q0);
    s
}

fn node() -> ControlNode {
    let ctl = Controller::new(&ControllerConfig::gen3_default(), Model::gen3()).unwrap();
    ControlNode::new(ctl, 20).unwrap()
}

#[test]
fn counter_sees_allocations() {
    let (n, v) = count(|| std::hint::black_box(Vec::<u8>::with_capacity(64)));
    assert!(
        n >= 1 && v.capacity() >= 64,
        "the counter must see allocations"
    );
}

#[test]
// Long because it is one counted run: the set-up outside the count and
// every cycle inside it; split, allocations would move between them.
fn ten_thousand_node_cycles_allocate_nothing() {
    let mut node = node();
    let mut s = sensors(1);
    let mut goal = Q0;
    // Setpoints prepared outside the counted region.
    let joint: Vec<Setpoint> = (0..10)
        .map(|k| {
            goal[1] = 0.26 + 0.01 * k as f64;
            let mut sp = Setpoint::joint(&goal, None).unwrap();
            sp.seq = k + 1;
            sp
        })
        .collect();
    // Task setpoints, filled at k = 2500 from the nominal pose then (5 cm
    // from it, within the setpoint step bounds); copies, no allocation.
    let mut task = Setpoint::pose([0.0; 3], [1.0, 0.0, 0.0, 0.0]).unwrap();
    task.seq = 100;
    // Refused by the law: beyond the reach.
    let mut out_of_reach = Setpoint::pose([5.0, 0.0, 0.4], [1.0, 0.0, 0.0, 0.0]).unwrap();
    out_of_reach.seq = 102;
    let mut replies = 0u64;
    let mut refusals = 0u64;

    // Warm-up outside the count (first start).
    s.seq = 1;
    assert_eq!(node.on_sensors(&s, MS).unwrap(), Cycle::Command);

    let mut now = MS;
    let (allocations, ()) = count(|| {
        for k in 2..10_000u64 {
            now += MS;
            if k % 1000 == 0 {
                node.on_setpoint(&joint[(k / 1000) as usize]);
            }
            if k == 2500 {
                let st = node.status();
                let p = st.x_n_position;
                task.x_d_position = [p[0] + 0.05, p[1], p[2]];
                task.x_d_orientation = st.x_n_orientation;
                let mut not_unit = task;
                not_unit.x_d_orientation = [0.5, 0.0, 0.0, 0.0];
                not_unit.seq = 101;
                // Refused by the law: a step beyond max_position.
                let mut big_step = task;
                big_step.x_d_position[2] += 0.5;
                big_step.seq = 103;
                node.on_setpoint(&task);
                node.on_setpoint(&not_unit); // refused by the wire check
                node.on_setpoint(&out_of_reach);
                node.on_setpoint(&big_step);
            }
            if k == 3000 {
                s.hal_instance_id = 2; // HAL switch while running
                s.seq = 0;
            }
            if k == 3001 {
                // The retired HAL's late sample is ignored.
                let mut old = s;
                old.hal_instance_id = 1;
                old.seq = 50_000;
                assert_eq!(
                    node.on_sensors(&old, now).unwrap(),
                    Cycle::Ignored(Ignored::Retired)
                );
            }
            if k == 5000 {
                // 30 ms without sensors: lost, then regained.
                now += 30 * MS;
                assert!(node.on_idle(now));
                assert_eq!(node.state(), ControllerState::SensorsLost);
                node.on_setpoint(&joint[3]); // kept for the restart
            }
            s.seq += 1;
            assert_eq!(node.on_sensors(&s, now).unwrap(), Cycle::Command);
            // The answer to the last setpoint handled (the binary sends it).
            if let Some(r) = node.take_reply() {
                replies += 1;
                refusals += u64::from(!r.accepted());
            }
            // A repeated sample is stale.
            assert_eq!(
                node.on_sensors(&s, now).unwrap(),
                Cycle::Ignored(Ignored::Stale)
            );
            // Feed a little back so the numbers change.
            let st = *node.status();
            for i in 0..7 {
                s.tau_s[i] = 0.9 * st.tau_c[i];
                s.qd_s[i] = st.qd_n[i];
                s.q_s[i] = st.q_n[i];
            }
        }
    });
    let st = node.stats();
    assert_eq!(allocations, 0, "allocations on the node's per-cycle path");
    // The scenario really ran.
    assert_eq!(st.hal_switches, 1);
    assert_eq!(st.sensor_losses, 1);
    // First start and the restart after the loss; the HAL switch keeps the state.
    assert_eq!(st.starts, 2);
    assert_eq!(st.setpoints_rejected, 3, "{:?}", node.last_rejection());
    // One reply per cycle with setpoints (for the last one handled): the 9
    // joint cycles (at 5000 the one kept for the restart answers last) and
    // the cycle of the four task ones (big_step, refused, last).
    assert_eq!((replies, refusals), (10, 1));
    assert_eq!(st.retired_sensors, 1);
    assert_eq!(node.status().setpoint_seq, 10, "the last joint setpoint");
}

/// A live change on the loop's side: the law offered (built and boxed
/// beforehand, as the live-configuration thread does), its take-over, the
/// goal re-applied, the blended periods and the outcome handed back
/// allocate nothing; the old law is dropped outside, as the thread does.
#[test]
fn a_law_handover_allocates_nothing() {
    let law = |kp: f64| {
        let c = ControllerConfig::gen3_default()
            .merged_with_toml(&format!("[gains]\nkp = {kp}\n"))
            .unwrap();
        Box::new(AnyLaw::new(&c.law, &c, Model::gen3()).unwrap())
    };
    let c = ControllerConfig::gen3_default();
    let mut node = ControlNode::new(AnyLaw::new(&c.law, &c, Model::gen3()).unwrap(), 20).unwrap();
    let mut s = sensors(1);
    let mut goal = Setpoint::joint(&Q0, None).unwrap();
    goal.seq = 1;
    s.seq = 1;
    node.on_sensors(&s, MS).unwrap();
    node.on_setpoint(&goal);
    let offers = [law(25.0), law(30.0), law(35.0)];
    let mut back = Vec::with_capacity(offers.len());
    let mut offers = offers.into_iter();
    let mut next = offers.next();
    let mut now = MS;
    let (allocations, ()) = count(|| {
        for k in 2..3000u64 {
            now += MS;
            if k % 700 == 0
                && let Some(l) = next.take()
            {
                assert!(node.offer_law(l).is_ok());
                next = offers.next();
            }
            s.seq = k;
            // A measurement that moves a little, so the steps are not zero.
            s.q_s[1] = Q0[1] + 1e-4 * ((k as f64) * 0.01).sin();
            assert_eq!(node.on_sensors(&s, now).unwrap(), Cycle::Command);
            if let Some(o) = node.take_law_outcome() {
                back.push(o); // capacity reserved above
            }
        }
    });
    assert_eq!(allocations, 0, "allocations on a handover");
    assert_eq!(back.len(), 3, "three handovers finished");
    for o in &back {
        assert!(
            matches!(o, controller_node::LawOutcome::Applied { .. }),
            "{o:?}"
        );
    }
    drop(back);
}

#[test]
// Long because it is one counted run: the set-up outside the count and
// every cycle inside it; split, allocations would move between them.
fn cycles_with_real_ports_allocate_at_most_once_per_send() {
    let pid = std::process::id();
    let prefix = format!("pliant_ctl_alloc_{pid}_");
    let mut config = ipc::config(None).unwrap();
    ipc::set_prefix(&mut config, &prefix).unwrap();
    // Gives the prefix back should the test fail (dropped after the nodes).
    let _owned = ipc::PrefixGuard::new(&config);
    let robot = Namespace::new(&format!("ctl-alloc-{pid}")).unwrap();
    const CYCLES: usize = 2000;
    const WARM_UP: u64 = 10;
    let (allocations, sends) = {
        let hal_node = ipc::open_node_with("hal", &config, SignalHandlingMode::Disabled).unwrap();
        let ctl_node =
            ipc::open_node_with("controller", &config, SignalHandlingMode::Disabled).unwrap();
        let sensors_tx = Sender::<Sensors>::create(&hal_node, &service::sensors(&robot)).unwrap();
        let torques_rx =
            Receiver::<Torques>::create(&hal_node, &service::torques(&robot), Buffer::Latest)
                .unwrap();
        let torques_tx = Sender::<Torques>::create(&ctl_node, &service::torques(&robot)).unwrap();
        let status_tx = Sender::<Status>::create(&ctl_node, &service::status(&robot)).unwrap();
        let _status_rx =
            Receiver::<Status>::create(&hal_node, &service::status(&robot), Buffer::Latest)
                .unwrap();
        let sensors_rx =
            Receiver::<Sensors>::create(&ctl_node, &service::sensors(&robot), Buffer::Latest)
                .unwrap();
        let setpoint_rx =
            Receiver::<Setpoint>::create(&ctl_node, &service::setpoint(&robot), Buffer::Latest)
                .unwrap();
        let mut node = node();
        let bb_dir = tempfile::tempdir().unwrap();
        let mut black_box = recording::black_box::BlackBox::new(
            500,
            recording::black_box::Context {
                role: "controller".into(),
                robot: "gen3".into(),
                ns: robot.clone(),
                joints: Model::gen3()
                    .joints()
                    .iter()
                    .map(|j| j.name.clone())
                    .collect(),
                period_ns: MS,
                timing: "lockstep".into(),
                dir: bb_dir.path().to_path_buf(),
            },
        )
        .unwrap();
        let mut s = sensors(7);
        let mut total = 0;
        let mut sends = 0;
        for k in 0..CYCLES as u64 {
            s.seq = k + 1;
            sensors_tx.send(&s).unwrap();
            // The controller's side of one cycle, as the binary runs it.
            let (n, ()) = count(|| {
                sensors_rx.drain_events().unwrap();
                let got = match sensors_rx.take_latest().unwrap() {
                    Some(got) => got,
                    None => {
                        sensors_rx.wait_event(Duration::from_millis(100)).unwrap();
                        sensors_rx.take_latest().unwrap().unwrap()
                    }
                };
                if let Some(sp) = setpoint_rx.take_latest().unwrap() {
                    node.on_setpoint(&sp);
                }
                assert_eq!(node.on_sensors(&got, k * MS).unwrap(), Cycle::Command);
                torques_tx.send(node.torques()).unwrap();
                status_tx.send(node.status()).unwrap();
                black_box.push(&recording::black_box::Period {
                    sensors: got,
                    torques: Some(*node.torques()),
                    status: Some(*node.status()),
                });
                if k == CYCLES as u64 / 2 {
                    // As on a lost stream: the writer thread takes it.
                    assert!(black_box.trigger(
                        recording::black_box::FaultKind::SensorsLost,
                        got.device_time_ns,
                        "test"
                    ));
                }
            });
            // The first cycles connect the ports (iceoryx2 allocates then);
            // the steady state is what runs at 1 kHz.
            if k >= WARM_UP {
                total += n;
                sends += 2;
            }
            let t = torques_rx.take_latest().unwrap().unwrap();
            assert_eq!(t.sensor_seq, k + 1);
        }
        black_box.close();
        let written = std::fs::read_dir(bb_dir.path()).unwrap().count();
        assert_eq!(written, 1, "the triggered black box is written");
        (total, sends)
    };
    // SAFETY: this test's prefix; all its nodes are dropped.
    let removed = unsafe { ipc::remove_global_segment(&config) };
    assert!(
        removed,
        "the global segment of {prefix} exists while nodes live"
    );
    let left: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .map(|e| e.path())
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
    println!(
        "controller cycle with iceoryx2 ports: {allocations} allocations in {} steady cycles ({sends} sends)",
        CYCLES as u64 - WARM_UP
    );
    assert!(
        allocations <= sends,
        "{allocations} allocations for {sends} sends: more than iceoryx2's one per send"
    );
}
