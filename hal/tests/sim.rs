//! The `sim` backend against a stand-in plant over real iceoryx2 services,
//! driven as the HAL loop drives it (behind [`hal::Checked`]). The command
//! checks themselves (each rejection by cause, counted, never reaching the
//! backend) are the loop's, tested once in `hal/src/runner/checked.rs` and
//! for every backend by `hal::conformance`.

use std::time::Duration;

use hal::sim::{SimHal, SimHalError};
use hal::{Actuators, Checked, Hal};
use test_support::TestNamespace;
use wire::ipc::{self, PortError, Receiver, Sender};
use wire::service::{self, Buffer};
use wire::{BackendKind, ControlMode, Currents, Readings, Sensors, Torques};

const WATCHDOG: Duration = Duration::from_secs(10);

fn readings(seq: u64) -> Readings {
    let mut r = Readings::new(7).unwrap();
    r.seq = seq;
    r.stamp_ns = wire::monotonic_ns();
    r.device_time_ns = seq * 1_000_000;
    r.flags = Readings::BRAKES_ENGAGED;
    r.position_mut()
        .copy_from_slice(&[0.0, 0.26, 3.0, -2.27, 0.0, 0.96, 1.5]);
    r.torque_mut()[1] = -12.5;
    r
}

fn command(hal: &Checked<SimHal>, sensor_seq: u64, tau: [f64; 7]) -> Torques {
    let mut t = Torques::new(7, ControlMode::Joint).unwrap();
    t.seq = sensor_seq;
    t.stamp_ns = wire::monotonic_ns();
    t.sensor_seq = sensor_seq;
    t.hal_instance_id = hal.identity().instance_id;
    t.tau_c_mut().copy_from_slice(&tau);
    t
}

#[test]
fn sim_backend_reads_sends_currents_holds_and_brakes() {
    let env = TestNamespace::new("simhal");
    {
        let node = ipc::open_node("hal-under-test", &env.config).unwrap();
        let plant = ipc::open_node("plant", &env.config).unwrap();
        let mut hal = Checked::new(
            SimHal::with_instance_id(&node, &env.namespace(), Actuators::gen3(), 42).unwrap(),
        );
        let readings_tx = Sender::create(&plant, &service::readings(&env.namespace())).unwrap();
        let currents_rx =
            Receiver::<Currents>::create(&plant, &service::currents(&env.namespace()), Buffer::All)
                .unwrap();

        // Nothing published yet: a read times out without touching `out`.
        let mut s = Sensors::new(7, BackendKind::Sim).unwrap();
        let untouched = s;
        assert!(!hal.read_sensors(Duration::from_millis(1), &mut s).unwrap());
        assert_eq!(s, untouched);

        // A reading becomes a sensor sample stamped with the HAL identity.
        let r = readings(1);
        readings_tx.send(&r).unwrap();
        assert!(hal.read_sensors(WATCHDOG, &mut s).unwrap());
        assert_eq!(s.hal_instance_id, 42);
        assert_eq!(s.backend().unwrap(), BackendKind::Sim);
        assert_eq!(s.q_s(), r.position());
        assert_eq!(s.tau_s()[1], -12.5);
        assert_eq!(
            (s.device_time_ns, s.source_stamp_ns),
            (r.device_time_ns, r.stamp_ns)
        );
        assert!(s.has(Sensors::BRAKES_ENGAGED) && !s.has(Sensors::SAFE_STATE));

        // A valid command: current = tau / k_t, answering readings 1.
        let tau = [11.0, -22.0, 0.0, 5.5, 7.6, 0.0, -3.8];
        hal.write_command(&command(&hal, 1, tau), 123).unwrap();
        let c = currents_rx
            .recv_timeout(WATCHDOG)
            .unwrap()
            .expect("currents sent");
        assert_eq!(c.current(), &[1.0, -2.0, 0.0, 0.5, 1.0, 0.0, -0.5]);
        assert_eq!(
            (c.seq, c.readings_seq, c.hal_instance_id, c.flags),
            (1, 1, 42, 0)
        );

        // Hold repeats the last valid current, flagged and counted.
        hal.hold().unwrap();
        let held = currents_rx.recv_timeout(WATCHDOG).unwrap().unwrap();
        assert_eq!(held.current(), c.current());
        assert!(held.has(Currents::HELD) && !held.has(Currents::BRAKE));
        assert_eq!(held.seq, 2);

        // Safe state: brakes, zero current; the next sensor sample says so
        // and carries the HAL's counters (no rejection here: one miss).
        hal.safe_state().unwrap();
        let safe = currents_rx.recv_timeout(WATCHDOG).unwrap().unwrap();
        assert!(safe.has(Currents::BRAKE));
        assert!(safe.current().iter().all(|&i| i == 0.0));
        readings_tx.send(&readings(2)).unwrap();
        assert!(hal.read_sensors(WATCHDOG, &mut s).unwrap());
        assert!(s.has(Sensors::SAFE_STATE));
        assert_eq!((s.commands_rejected, s.deadline_misses), (0, 1));
        assert_eq!(
            (s.last_command_sensor_seq, s.last_command_arrival_ns),
            (1, 123)
        );

        // A valid command leaves the safe state.
        hal.write_command(&command(&hal, 2, tau), 456).unwrap();
        let again = currents_rx.recv_timeout(WATCHDOG).unwrap().unwrap();
        assert_eq!((again.flags, again.readings_seq), (0, 2));

        // A second HAL cannot take the currents service while this one holds it.
        let other = ipc::open_node("second-hal", &env.config).unwrap();
        match SimHal::new(&other, &env.namespace(), Actuators::gen3()) {
            Err(SimHalError::Port(PortError::PublisherTaken { service, .. })) => {
                assert!(service.ends_with("/hal/currents"));
            }
            other => panic!("expected PublisherTaken, got {other:?}"),
        }
    }
    env.assert_used_and_clean();
}

#[test]
fn device_with_other_joint_count_is_reported() {
    let env = TestNamespace::new("simcount");
    {
        let node = ipc::open_node("hal", &env.config).unwrap();
        let three = Actuators::new(&[1.0; 3], &[1.0; 3]).unwrap();
        let mut hal = SimHal::with_instance_id(&node, &env.namespace(), three, 1).unwrap();
        assert_eq!(hal.n_joints(), 3);
        let tx = Sender::create(&node, &service::readings(&env.namespace())).unwrap();
        tx.send(&readings(1)).unwrap();
        let err = hal
            .read_sensors(WATCHDOG, &mut Sensors::default())
            .unwrap_err();
        assert!(
            matches!(
                err,
                hal::DeviceError::JointCount {
                    expected: 3,
                    got: 7
                }
            ),
            "{err:?}"
        );
    }
    env.assert_used_and_clean();
}
