//! The run loop drives a test node through every kind of wait without
//! allocating, ends on the node's stop or on a stop signal, and always calls
//! `Node::stop`.

use core::cell::Cell;
use core::time::Duration;

use node::{Event, Exit, Input, Next, Node, RunOptions, StopSignal, Woke, run};
use wire::ipc::RecvError;
use wire::monotonic_ns;

/// An event that fires on every other wait.
struct Flicker(Cell<u64>);

impl Event for Flicker {
    fn wait_event(&self, _timeout: Duration) -> Result<bool, RecvError> {
        self.0.set(self.0.get() + 1);
        Ok(self.0.get().is_multiple_of(2))
    }
}

/// Cycles through Again, Poll, a deadline wait, an event wait, a poll
/// window and an own-input wait; stops after `cycles` rounds.
struct TestNode {
    cycles: u64,
    step: u64,
    woke: [u64; 4],
    event: Flicker,
    own_waits: u64,
    started: bool,
    stopped: bool,
}

impl TestNode {
    fn new(cycles: u64) -> Self {
        Self {
            cycles,
            step: 0,
            woke: [0; 4],
            event: Flicker(Cell::new(0)),
            own_waits: 0,
            started: false,
            stopped: false,
        }
    }
}

impl Node for TestNode {
    type End = u64;
    type Fault = RecvError;
    type Stats = u64;

    fn start(&mut self, _now_ns: u64) -> Result<(), RecvError> {
        self.started = true;
        Ok(())
    }

    fn step(&mut self, woke: Woke) -> Result<Next<'_, u64>, RecvError> {
        self.woke[woke as usize] += 1;
        self.step += 1;
        if self.step > 6 * self.cycles {
            return Ok(Next::Stop(self.step));
        }
        let now = monotonic_ns();
        Ok(match self.step % 6 {
            0 => Next::Again,
            1 => Next::Poll,
            2 => Next::wait(Input::Deadline, Some(now + 20_000)),
            3 => Next::wait(Input::Event(&self.event), Some(now + 50_000)),
            4 => Next::Wait {
                on: Input::Event(&self.event),
                until_ns: Some(now + 200_000),
                poll: Some((now + 30_000, now + 60_000)),
            },
            _ => Next::wait(Input::Own, Some(now + 10_000)),
        })
    }

    fn wait_input(&mut self, _timeout: Duration) -> Result<bool, RecvError> {
        self.own_waits += 1;
        Ok(self.own_waits.is_multiple_of(2))
    }

    fn wait_failed(&mut self, error: RecvError) -> Result<(), RecvError> {
        Err(error)
    }

    fn stop(&mut self) {
        self.stopped = true;
    }

    fn stats(&self) -> u64 {
        self.step
    }
}

/// Asks for a stop at the `after`-th look.
struct StopAfter {
    looks: Cell<u64>,
    after: u64,
}

impl StopSignal for StopAfter {
    fn stop_requested(&self) -> bool {
        self.looks.set(self.looks.get() + 1);
        self.looks.get() >= self.after
    }
}

#[test]
fn the_run_loop_allocates_nothing_and_ends_on_the_nodes_stop() {
    let (seen, _) = alloc_count::count(|| std::hint::black_box(vec![1u8; 8]));
    assert!(seen > 0, "the counting allocator is not active");
    for busy_poll in [false, true] {
        let mut n = TestNode::new(200);
        let never = StopAfter {
            looks: Cell::new(0),
            after: u64::MAX,
        };
        let (allocations, summary) =
            alloc_count::count(|| run(&mut n, &never, &RunOptions::new(busy_poll)));
        assert_eq!(
            allocations, 0,
            "busy_poll {busy_poll}: the run loop allocated"
        );
        assert!(matches!(summary.outcome, Ok(Exit::Node(1201))));
        assert!(n.started && n.stopped);
        assert_eq!(summary.cycles.steps, 1201);
        assert_eq!(summary.cycles.busy_steps, 200);
        assert_eq!(n.stats(), 1201);
        // Every kind of wake-up happened.
        assert!(n.woke.iter().all(|&k| k > 0), "{busy_poll}: {:?}", n.woke);
        if busy_poll {
            assert_eq!(summary.cycles.waits, 0, "busy-poll never sleeps");
        } else {
            // Every step that did no work either slept or, when its window
            // was too close to sleep into, polled: which of the two is the
            // wall clock's (a loaded machine turned one of 800 sleeps into
            // a poll), the sum is the steps'.
            let c = &summary.cycles;
            assert!(c.waits > 0, "spin-then-block sleeps: {c:?}");
            assert_eq!(c.waits + c.polls, c.steps - c.busy_steps - 1, "{c:?}");
        }
        assert!(summary.cycles.step_ns_max >= summary.cycles.step_ns_sum / 1201);
    }
}

#[test]
fn a_stop_signal_ends_the_loop_and_the_node_is_stopped() {
    let mut n = TestNode::new(1_000_000);
    let stop = StopAfter {
        looks: Cell::new(0),
        after: 5,
    };
    let summary = run(&mut n, &stop, &RunOptions::new(false));
    assert!(matches!(summary.outcome, Ok(Exit::Signal)));
    assert!(n.stopped);
    assert!(n.step < 100, "stopped late: {} steps", n.step);
}

/// Takes samples from a real iceoryx2 receiver, alternating event waits and
/// spin-then-block poll windows; stops at `last`.
struct Taker<'a> {
    rx: &'a wire::ipc::Receiver<wire::Sensors>,
    last: u64,
    seen: u64,
    taken: u64,
    round: u64,
    give_up_ns: u64,
}

impl Node for Taker<'_> {
    type End = u64;
    type Fault = RecvError;
    type Stats = u64;

    fn start(&mut self, _now_ns: u64) -> Result<(), RecvError> {
        Ok(())
    }

    fn step(&mut self, _woke: Woke) -> Result<Next<'_, u64>, RecvError> {
        if let Some(s) = self.rx.take_latest()? {
            self.seen = s.seq;
            self.taken += 1;
            self.round += 1;
            return Ok(Next::Again);
        }
        let now = monotonic_ns();
        if self.seen >= self.last || now > self.give_up_ns {
            return Ok(Next::Stop(self.seen));
        }
        Ok(if self.round.is_multiple_of(2) {
            Next::wait(Input::Event(self.rx), Some(now + 2_000_000))
        } else {
            Next::Wait {
                on: Input::Event(self.rx),
                until_ns: Some(now + 2_000_000),
                poll: Some((now + 100_000, now + 400_000)),
            }
        })
    }

    fn wait_failed(&mut self, error: RecvError) -> Result<(), RecvError> {
        Err(error)
    }

    fn stats(&self) -> u64 {
        self.taken
    }
}

fn disabled() -> wire::iceoryx2::prelude::SignalHandlingMode {
    wire::iceoryx2::prelude::SignalHandlingMode::Disabled
}

/// The run loop over a real iceoryx2 event (a publisher thread sends every
/// 300 µs) allocates nothing once warm, in event waits and poll windows.
#[test]
fn the_run_loop_on_a_real_event_allocates_nothing() {
    use wire::ipc::{self, Receiver, Sender};
    use wire::service::{self, Buffer};

    let pid = std::process::id();
    let prefix = format!("pliant_noderun_{pid}_");
    let mut config = ipc::config(None).unwrap();
    ipc::set_prefix(&mut config, &prefix).unwrap();
    let robot = service::Namespace::new(&format!("noderun-{pid}")).unwrap();
    const LAST: u64 = 400;
    {
        let node = ipc::open_node_with("taker", &config, disabled()).unwrap();
        let rx = Receiver::create(&node, &service::sensors(&robot), Buffer::Latest).unwrap();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<()>();
        let (cfg, rb) = (config.clone(), robot.clone());
        let publisher = std::thread::spawn(move || {
            let node = ipc::open_node_with("sender", &cfg, disabled()).unwrap();
            let tx = Sender::create(&node, &service::sensors(&rb)).unwrap();
            ready_tx.send(()).unwrap();
            let mut s = wire::Sensors::new(7, wire::BackendKind::Sim).unwrap();
            for k in 1..=LAST {
                s.seq = k;
                tx.send(&s).unwrap();
                std::thread::sleep(Duration::from_micros(300));
            }
        });
        ready_rx.recv().unwrap();
        let never = StopAfter {
            looks: Cell::new(0),
            after: u64::MAX,
        };
        let give_up_ns = monotonic_ns() + 30_000_000_000;
        // Warm-up: the first samples (iceoryx2 connects lazily).
        let mut warm = Taker {
            rx: &rx,
            last: 20,
            seen: 0,
            taken: 0,
            round: 0,
            give_up_ns,
        };
        let _ = run(&mut warm, &never, &RunOptions::new(false));
        let mut t = Taker { last: LAST, ..warm };
        let (allocations, summary) =
            alloc_count::count(|| run(&mut t, &never, &RunOptions::new(false)));
        publisher.join().unwrap();
        assert!(
            matches!(summary.outcome, Ok(Exit::Node(LAST))),
            "{:?}",
            summary.outcome.map_err(|e| e.to_string())
        );
        assert!(t.taken > 50, "took {} samples", t.taken);
        // Whether a poll window is reached before the event depends on the
        // machine's load (seen 0 polls at load 13): the poll path is proven
        // allocation-free deterministically by the test node above; here
        // the event waits must have happened.
        println!("{:?}", summary.cycles);
        assert!(summary.cycles.waits > 0, "{:?}", summary.cycles);
        assert_eq!(allocations, 0, "the run loop allocated");
    }
    // SAFETY: the prefix is this test's own and its nodes are dropped.
    unsafe { wire::ipc::remove_global_segment(&config) };
}
