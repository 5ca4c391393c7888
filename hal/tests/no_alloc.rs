//! What the per-cycle path allocates, counted by a global allocator after
//! set-up: receiving, waking, reading sensors, and checking and converting
//! a command (the loop's checks in front of the backend) allocate nothing; sending allocates only what iceoryx2 0.10 itself does
//! per loaned sample (one 48-byte `Rc` for the sample's shared state in
//! `SampleMutUninit::new`, freed on send), nothing on top from Pliant.

use std::cell::Cell;
use std::time::Duration;

use hal::sim::SimHal;
use hal::{Actuators, Checked};
use test_support::TestNamespace;
use wire::ipc::{self, Receiver, Sender};
use wire::service::{self, Buffer};
use wire::{ControlMode, Currents, Readings, Sensors, Torques};

thread_local! {
    /// Allocations counted since the last `take_count`.
    static PENDING: Cell<u64> = const { Cell::new(0) };
}

/// Runs `f` with counting on; its allocations add up until `take_count`.
fn counted<R, F: FnOnce() -> R>(f: F) -> R {
    let (n, r) = alloc_count::count(f);
    PENDING.with(|p| p.set(p.get() + n as u64));
    r
}

/// Allocations counted so far, and reset.
fn take_count() -> u64 {
    PENDING.with(|p| p.replace(0))
}

#[test]
fn loop_cycle_allocates_only_iceoryx2s_loan_per_send() {
    let env = TestNamespace::new("noalloc");
    {
        let node = ipc::open_node("loop", &env.config).unwrap();
        let mut hal = Checked::new(
            SimHal::with_instance_id(&node, &env.namespace(), Actuators::gen3(), 9).unwrap(),
        );
        let readings_tx = Sender::create(&node, &service::readings(&env.namespace())).unwrap();
        let currents_rx = Receiver::<Currents>::create(
            &node,
            &service::currents(&env.namespace()),
            Buffer::Latest,
        )
        .unwrap();
        let sensors_tx = Sender::create(&node, &service::sensors(&env.namespace())).unwrap();
        let sensors_rx =
            Receiver::<Sensors>::create(&node, &service::sensors(&env.namespace()), Buffer::Latest)
                .unwrap();
        let mut readings = Readings::new(7).unwrap();
        let mut sensors = Sensors::default();
        let mut torques = Torques::new(7, ControlMode::Joint).unwrap();
        torques.hal_instance_id = 9;

        let mut send_allocs = 0;
        let mut sends = 0;
        let mut cycle = |k: u64, measure: bool| {
            // plant → HAL → controller → HAL → plant, all on one thread; the
            // sends are counted apart from everything else.
            readings.seq = k;
            readings.stamp_ns = wire::monotonic_ns();
            readings_tx.send(&readings).unwrap();
            let rest = take_count();
            let got = counted(|| {
                hal.read_sensors(Duration::from_secs(10), &mut sensors)
                    .unwrap()
            });
            assert!(got);
            sensors.seq = k;
            sensors.stamp_ns = wire::monotonic_ns();
            let mut rest = rest + take_count();
            counted(|| sensors_tx.send(&sensors).unwrap());
            let mut sent = take_count();
            let s = counted(|| {
                sensors_rx
                    .recv_timeout(Duration::from_secs(10))
                    .unwrap()
                    .unwrap()
            });
            torques.sensor_seq = s.seq;
            torques.tau_c[0] = (k % 10) as f64;
            rest += take_count();
            // write_command checks and converts (no allocation) and sends
            // one sample.
            counted(|| hal.write_command(&torques, wire::monotonic_ns()).unwrap());
            sent += take_count();
            let c = counted(|| {
                currents_rx
                    .recv_timeout(Duration::from_secs(10))
                    .unwrap()
                    .unwrap()
            });
            rest += take_count();
            assert_eq!(c.readings_seq, k);
            if measure {
                assert_eq!(rest, 0, "receive / wake / convert allocated in cycle {k}");
                send_allocs += sent;
                sends += 2;
            }
        };
        // Warm-up: the first sends set up connections (allowed to allocate).
        for k in 1..=20 {
            cycle(k, false);
        }
        for k in 21..=2020 {
            cycle(k, true);
        }
        assert!(
            send_allocs <= sends,
            "{send_allocs} allocations in {sends} sends: more than iceoryx2's one per loan"
        );
    }
    env.assert_used_and_clean();
}
