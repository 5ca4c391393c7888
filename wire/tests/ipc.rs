//! Real iceoryx2 tests, in-process: type-name/layout mismatch refused,
//! publish/subscribe with event wake-up, single-publisher services, clean-up.

use std::sync::mpsc;
use std::time::Duration;

use test_support::TestNamespace;
use wire::iceoryx2::prelude::ZeroCopySend;
use wire::ipc::{self, PortError, Receiver, Sender};
use wire::service::{self, Buffer, ServiceSpec};
use wire::{BackendKind, Sensors, Torques, WireError, WireSample};

/// Two stand-ins of one sample in two builds: equal size and alignment,
/// different layout version in the type name.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("pliant/Probe/v1")]
struct ProbeV1 {
    seq: u64,
    stamp_ns: u64,
    value: f64,
}

#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("pliant/Probe/v2")]
struct ProbeV2 {
    seq: u64,
    stamp_ns: u64,
    // Same size as v1's `value`, different meaning: exactly the case iceoryx2
    // cannot see without the version in the name.
    count: u64,
}

macro_rules! probe {
    ($ty:ty, $name:literal) => {
        impl WireSample for $ty {
            const TYPE_NAME: &'static str = $name;
            fn seq(&self) -> u64 {
                self.seq
            }
            fn stamp_ns(&self) -> u64 {
                self.stamp_ns
            }
            fn check(&self) -> Result<(), WireError> {
                Ok(())
            }
        }
    };
}
probe!(ProbeV1, "pliant/Probe/v1");
probe!(ProbeV2, "pliant/Probe/v2");

/// The sensor sample of the builds before the latency stamps (v1, 480
/// bytes): what an old process would bring to the sensors service.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("pliant/Sensors/v1")]
struct SensorsV1 {
    seq: u64,
    stamp_ns: u64,
    rest: [u64; 58],
}
probe!(SensorsV1, "pliant/Sensors/v1");

/// A spec for a probe service under the test's robot namespace, with the
/// settings of the sensors service.
fn probe_spec<T: WireSample>(env: &TestNamespace) -> ServiceSpec<T> {
    service::sensors(&env.namespace())
        .with_name_and_type(format!("pliant/{}/test/probe", env.namespace()))
}

#[test]
fn layout_version_mismatch_is_refused() {
    let env = TestNamespace::new("mismatch");
    {
        assert_eq!(size_of::<ProbeV1>(), size_of::<ProbeV2>());
        let node_a = ipc::open_node("builder-a", &env.config).unwrap();
        let node_b = ipc::open_node("builder-b", &env.config).unwrap();
        let _tx = Sender::create(&node_a, &probe_spec::<ProbeV1>(&env)).unwrap();
        // The same build opens it fine.
        let _rx = Receiver::create(&node_b, &probe_spec::<ProbeV1>(&env), Buffer::Latest).unwrap();
        // Another layout version of the same size does not.
        let err = Receiver::create(&node_b, &probe_spec::<ProbeV2>(&env), Buffer::Latest)
            .expect_err("a v2 reader must not attach to a v1 service");
        match &err {
            PortError::IncompatibleType {
                service, type_name, ..
            } => {
                assert!(service.ends_with("/test/probe"));
                assert_eq!(*type_name, "pliant/Probe/v2");
            }
            other => panic!("expected IncompatibleType, got {other:?}"),
        }
        let msg = err.to_string();
        assert!(msg.contains("pliant/Probe/v2"), "{msg}");
        // A writer of the other version is refused as well.
        assert!(matches!(
            Sender::create(&node_b, &probe_spec::<ProbeV2>(&env)),
            Err(PortError::IncompatibleType { .. })
        ));
    }
    env.assert_used_and_clean();
}

/// A process built before `pliant/Sensors/v2` and one of this build refuse
/// each other's sensors service, whichever created it.
#[test]
fn the_previous_sensors_layout_is_refused_both_ways() {
    let env = TestNamespace::new("sensorsv1");
    {
        assert_eq!(size_of::<SensorsV1>(), 480);
        assert_ne!(size_of::<Sensors>(), 480);
        let node = ipc::open_node("v1-v2", &env.config).unwrap();
        let sensors = service::sensors(&env.namespace());
        let _tx = Sender::create(&node, &sensors).unwrap();
        let old: ServiceSpec<SensorsV1> = sensors.with_name_and_type(sensors.name.clone());
        match Receiver::create(&node, &old, Buffer::Latest).err() {
            Some(PortError::IncompatibleType { type_name, .. }) => {
                assert_eq!(type_name, "pliant/Sensors/v1")
            }
            other => panic!("expected IncompatibleType, got {other:?}"),
        }
        let old_first: ServiceSpec<SensorsV1> =
            sensors.with_name_and_type(format!("{}_old", sensors.name));
        let _old_tx = Sender::create(&node, &old_first).unwrap();
        let new: ServiceSpec<Sensors> = old_first.with_name_and_type(old_first.name.clone());
        match Receiver::create(&node, &new, Buffer::Latest).err() {
            Some(PortError::IncompatibleType { type_name, .. }) => {
                assert_eq!(type_name, "pliant/Sensors/v2")
            }
            other => panic!("expected IncompatibleType, got {other:?}"),
        }
    }
    env.assert_used_and_clean();
}

#[test]
fn sample_of_other_size_under_same_name_is_refused() {
    let env = TestNamespace::new("othersize");
    {
        let node = ipc::open_node("sizes", &env.config).unwrap();
        let sensors = service::sensors(&env.namespace());
        let _tx = Sender::create(&node, &sensors).unwrap();
        // A Torques reader pointed at the sensors service name.
        let wrong: ServiceSpec<Torques> = sensors.with_name_and_type(sensors.name.clone());
        assert!(matches!(
            Receiver::create(&node, &wrong, Buffer::Latest),
            Err(PortError::IncompatibleType { .. })
        ));
    }
    env.assert_used_and_clean();
}

#[test]
fn publish_subscribe_round_trip_wakes_the_reader() {
    let env = TestNamespace::new("roundtrip");
    {
        let (ready_tx, ready_rx) = mpsc::channel();
        let config = env.config.clone();
        let robot = env.namespace();
        // The reader lives on its own thread with its own node: ports stay on
        // the thread that made them.
        let reader = std::thread::spawn(move || {
            let node = ipc::open_node("reader", &config).unwrap();
            let rx = Receiver::create(&node, &service::sensors(&robot), Buffer::Latest).unwrap();
            ready_tx.send(()).unwrap();
            // Blocks on the event; the generous timeout is a watchdog only.
            let wake = loop {
                let w = rx.wait_event(Duration::from_secs(10)).unwrap();
                assert!(!w.is_empty(), "timed out waiting for the sample event");
                if w.data > 0 {
                    break w;
                }
            };
            let sample = rx.take_latest().unwrap().expect("event without sample");
            (
                wake,
                sample,
                rx.recv_timeout(Duration::from_millis(1)).unwrap(),
            )
        });
        let node = ipc::open_node("writer", &env.config).unwrap();
        let tx = Sender::create(&node, &service::sensors(&env.namespace())).unwrap();
        ready_rx.recv().unwrap();
        let mut s = Sensors::new(7, BackendKind::Sim).unwrap();
        s.seq = 1;
        s.stamp_ns = wire::monotonic_ns();
        s.hal_instance_id = 0xABCD;
        s.q_s_mut()
            .copy_from_slice(&[0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]);
        s.tau_s[6] = -2.5;
        assert_eq!(tx.send(&s).unwrap(), 1, "one subscriber connected");
        let (wake, got, nothing_more) = reader.join().unwrap();
        assert_eq!(wake.data, 1);
        assert_eq!(got, s);
        assert_eq!(got.q_s(), &[0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]);
        assert_eq!(got.backend().unwrap(), BackendKind::Sim);
        assert!(nothing_more.is_none(), "a single sample was sent");
    }
    env.assert_used_and_clean();
}

#[test]
fn take_latest_keeps_newest_and_counts_skipped() {
    let env = TestNamespace::new("latest");
    {
        let node = ipc::open_node("both", &env.config).unwrap();
        let spec = service::torques(&env.namespace());
        let rx = Receiver::create(&node, &spec, Buffer::Exactly(8)).unwrap();
        let tx = Sender::create(&node, &spec).unwrap();
        for seq in 1..=3 {
            let mut t = Torques::new(7, wire::ControlMode::Joint).unwrap();
            t.seq = seq;
            tx.send(&t).unwrap();
        }
        let wake = rx.drain_events().unwrap();
        assert_eq!(wake.data, 3);
        assert_eq!(rx.take_latest().unwrap().unwrap().seq, 3);
        assert_eq!(rx.skipped(), 2);
        assert!(rx.take_next().unwrap().is_none());
        // Nothing pending now: a short wait times out with no sample.
        assert!(rx.recv_timeout(Duration::from_millis(2)).unwrap().is_none());
    }
    env.assert_used_and_clean();
}

#[test]
fn second_publisher_on_a_command_service_is_refused() {
    let env = TestNamespace::new("onepub");
    {
        let first = ipc::open_node("controller-1", &env.config).unwrap();
        let second = ipc::open_node("controller-2", &env.config).unwrap();
        let spec = service::torques(&env.namespace());
        let _tx = Sender::create(&first, &spec).unwrap();
        let err = Sender::create(&second, &spec).expect_err("second controller must be refused");
        assert!(
            matches!(err, PortError::PublisherTaken { max: 1, .. }),
            "{err:?}"
        );
        let msg = err.to_string();
        assert!(
            msg.contains("controller/torques") && msg.contains("another controller"),
            "{msg}"
        );
        // Sensors admit two publishers (hot swap overlap), not three.
        let s = service::sensors(&env.namespace());
        let _a = Sender::create(&first, &s).unwrap();
        let _b = Sender::create(&second, &s).unwrap();
        assert!(matches!(
            Sender::create(&second, &s),
            Err(PortError::PublisherTaken { max: 2, .. })
        ));
    }
    env.assert_used_and_clean();
}

#[test]
fn publisher_leaving_wakes_the_reader() {
    let env = TestNamespace::new("leave");
    {
        let node = ipc::open_node("both", &env.config).unwrap();
        let spec = service::sensors(&env.namespace());
        let rx = Receiver::create(&node, &spec, Buffer::Latest).unwrap();
        let tx = Sender::create(&node, &spec).unwrap();
        let joined = rx.drain_events().unwrap();
        assert_eq!(joined.joined, 1, "{joined:?}");
        drop(tx);
        let left = rx.wait_event(Duration::from_secs(10)).unwrap();
        assert_eq!(left.left, 1, "{left:?}");
    }
    env.assert_used_and_clean();
}

#[test]
fn explicit_config_and_dead_node_cleanup_run() {
    let env = TestNamespace::new("cleanup");
    {
        let node = ipc::open_node("cleaner", &env.config).unwrap();
        // No process of this test's prefix died: nothing to clean, nothing failed.
        let state = ipc::cleanup_dead_nodes(&node);
        assert_eq!((state.cleanups, state.failed_cleanups), (0, 0));
        assert!(
            !env.leftovers().is_empty(),
            "a live node has files under its prefix"
        );
        assert!(ipc::config(Some(std::path::Path::new("/nonexistent/iceoryx2.toml"))).is_err());
    }
    env.assert_used_and_clean();
}

#[test]
fn waitset_wakes_on_a_sample_and_draining_stops_the_wake() {
    use wire::iceoryx2::prelude::{CallbackProgression, WaitSetBuilder};
    let env = TestNamespace::new("waitset");
    {
        let node = ipc::open_node("both", &env.config).unwrap();
        let spec = service::setpoint(&env.namespace());
        let rx = Receiver::create(&node, &spec, Buffer::Latest).unwrap();
        let tx = Sender::create(&node, &spec).unwrap();
        rx.drain_events().unwrap(); // the "publisher joined" event
        let waitset = WaitSetBuilder::new().create::<ipc::Service>().unwrap();
        let guard = waitset.attach_notification(rx.listener()).unwrap();
        tx.send(&wire::Setpoint::joint(&[0.5; 7], None).unwrap())
            .unwrap();
        let mut got = None;
        let mut woke = 0;
        waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    if id.has_event_from(&guard) {
                        woke += 1;
                        // The WaitSet does not consume the notification: drain it.
                        assert_eq!(rx.drain_events().unwrap().data, 1);
                        got = rx.take_latest().unwrap();
                    }
                    CallbackProgression::Continue
                },
                Duration::from_secs(10),
            )
            .unwrap();
        assert_eq!(woke, 1);
        assert_eq!(got.unwrap().q_d(), &[0.5; 7]);
        // Drained: a second wait times out instead of waking again.
        let mut again = 0;
        waitset
            .wait_and_process_once_with_timeout(
                |_| {
                    again += 1;
                    CallbackProgression::Continue
                },
                Duration::from_millis(5),
            )
            .unwrap();
        assert_eq!(
            again, 0,
            "an undrained listener would wake the WaitSet at once"
        );
    }
    env.assert_used_and_clean();
}

#[test]
fn setpoint_history_reaches_a_late_subscriber() {
    let env = TestNamespace::new("history");
    {
        let tools = ipc::open_node("pliant-set", &env.config).unwrap();
        let spec = service::setpoint(&env.namespace());
        let tx = Sender::create(&tools, &spec).unwrap();
        let mut sp = wire::Setpoint::joint(&[0.1; 7], None).unwrap();
        sp.seq = 1;
        tx.send(&sp).unwrap();
        // The controller starts after the tool published.
        let controller = ipc::open_node("controller", &env.config).unwrap();
        let rx = Receiver::create(&controller, &spec, Buffer::Latest).unwrap();
        // iceoryx2 pushes history from the publisher side: nothing yet ...
        assert!(rx.take_latest().unwrap().is_none());
        // ... until the (still running) publisher updates its connections.
        tx.update_connections().unwrap();
        let got = rx
            .take_latest()
            .unwrap()
            .expect("history of 1 replays the last setpoint");
        assert_eq!(got, sp);
        // Commands keep no history: a late HAL never sees an old command.
        let torques = service::torques(&env.namespace());
        let ctl = Sender::create(&controller, &torques).unwrap();
        ctl.send(&Torques::new(7, wire::ControlMode::Joint).unwrap())
            .unwrap();
        let late = Receiver::create(&tools, &torques, Buffer::Latest).unwrap();
        assert!(late.take_latest().unwrap().is_none());
    }
    env.assert_used_and_clean();
}

fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid timespec pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// `wait_event` sleeps (little CPU) for at least its timeout when nothing
/// comes, returns at once with a pending notification, and then sleeps
/// again. (Lower bounds only: a sleep that ends early is a bug; how late it
/// ends is the latency tool's business.)
#[test]
fn wait_event_sleeps_until_the_timeout_or_a_notification() {
    let env = TestNamespace::new("precise");
    {
        let node = ipc::open_node("precise", &env.config).unwrap();
        let tx = Sender::create(&node, &service::torques(&env.namespace())).unwrap();
        let rx =
            Receiver::<Torques>::create(&node, &service::torques(&env.namespace()), Buffer::Latest)
                .unwrap();
        let _ = rx.drain_events().unwrap();
        let timeout = Duration::from_millis(20);
        let (t0, c0) = (wire::monotonic_ns(), thread_cpu_ns());
        let w = rx.wait_event(timeout).unwrap();
        let (wall, cpu) = (wire::monotonic_ns() - t0, thread_cpu_ns() - c0);
        assert!(w.is_empty(), "nothing was sent: {w:?}");
        assert!(
            wall >= 20_000_000,
            "returned after {wall} ns, before the timeout"
        );
        assert!(
            cpu < wall / 2,
            "spun instead of sleeping: {cpu} ns CPU in {wall} ns"
        );

        tx.send(&Torques::new(7, wire::ControlMode::Joint).unwrap())
            .unwrap();
        let w = rx.wait_event(Duration::from_secs(10)).unwrap();
        assert_eq!(w.data, 1, "the pending notification");
        assert!(rx.take_latest().unwrap().is_some());
        // Drained: the next wait sleeps again.
        let t0 = wire::monotonic_ns();
        assert!(rx.wait_event(timeout).unwrap().is_empty());
        assert!(wire::monotonic_ns() - t0 >= 20_000_000);
    }
    env.assert_used_and_clean();
}

/// A process killed while iceoryx2 removed a service, between its dynamic
/// and its static config, leaves a static config alone; every open then
/// failed with `HangsInCreation` (found by the fault campaign: a HAL killed
/// once released left `hal/owner` so, and no HAL could start again). The
/// state is made here as the kill leaves it: the service's dynamic config
/// removed, its user gone without removing the rest. Opening repairs it.
#[test]
fn a_service_left_half_removed_is_repaired_on_open() {
    let env = TestNamespace::new("halfremoved");
    {
        let spec = probe_spec::<ProbeV1>(&env);
        let killed = ipc::open_node("killed", &env.config).unwrap();
        let before = env.leftovers();
        let name = wire::iceoryx2::prelude::ServiceName::new(&spec.name).unwrap();
        let factory = killed
            .service_builder(&name)
            .publish_subscribe::<ProbeV1>()
            .history_size(spec.history)
            .subscriber_max_buffer_size(spec.max_buffer)
            .max_publishers(spec.max_publishers)
            .max_subscribers(spec.max_subscribers)
            .max_nodes(spec.max_nodes)
            .enable_safe_overflow(true)
            .create()
            .unwrap();
        let dynamic: Vec<_> = env
            .leftovers()
            .into_iter()
            .filter(|f| !before.contains(f) && f.to_string_lossy().ends_with(".dynamic"))
            .collect();
        assert_eq!(dynamic.len(), 1, "{dynamic:?}");
        std::fs::remove_file(&dynamic[0]).unwrap();
        // The user dies here: nothing of its service state runs again.
        std::mem::forget(factory);

        let next = ipc::open_node("next", &env.config).unwrap();
        let tx = Sender::<ProbeV1>::create(&next, &spec).expect("the leftover is repaired");
        let rx = Receiver::<ProbeV1>::create(&next, &spec, Buffer::All).unwrap();
        tx.send(&ProbeV1 {
            seq: 1,
            stamp_ns: 1,
            value: 0.5,
        })
        .unwrap();
        assert_eq!(rx.take_next().unwrap().map(|p| p.seq), Some(1));
    }
    // The simulated death keeps the killed node alive in this process (the
    // forgotten factory holds it), where a real one leaves it to iceoryx2's
    // dead-node clean-up: remove its files, and only node files, here.
    for f in env.leftovers() {
        let path = std::path::Path::new(&f);
        if path.starts_with("/tmp/iceoryx2/nodes") {
            std::fs::remove_file(path).unwrap();
            if let Some(dir) = path
                .parent()
                .filter(|d| *d != std::path::Path::new("/tmp/iceoryx2/nodes"))
            {
                let _ = std::fs::remove_dir(dir);
            }
        }
    }
    env.assert_used_and_clean();
}
