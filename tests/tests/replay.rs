//! `pliant replay`: a lockstep system recorded while a setpoint and a push
//! arrive, replayed in a namespace of its own; the replay's recording must
//! equal the original on every loop channel, checked by the tool and here
//! with the `mcap` crate's reader.

use std::time::{Duration, Instant};

use serde_json::Value;
use tests::{ChildGuard, Extra, TestNamespace, args, bin};
use wire::ipc::Sender;

/// Messages of `topic` in `bytes`: (log time, JSON).
fn messages(bytes: &[u8], topic: &str) -> Vec<(u64, Value)> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == topic)
        .map(|m| (m.log_time, serde_json::from_slice(&m.data).unwrap()))
        .collect()
}

#[test]
// Long because it is one system run checked step by step: each check
// reads the state the previous step left, and a system per check would
// multiply the test's time.
fn a_replay_equals_its_recording_bit_for_bit() {
    // Real time, or a recorder that must keep up: the machine alone.
    let _machine = tests::exclusive();
    // The processes sleep for their inputs (`--spin-us 0`): a lockstep
    // system then runs at about 13 000 rather than 40 000 periods per
    // second, so the 4 s recorded last about 0.3 s of wall time and the
    // push and setpoint sent once the recorder is attached are taken well
    // inside its window (at full speed the window could close within the
    // setpoint's round trip, leaving a setpoint taken but not recorded).
    let slow = || args(&["--spin-us", "0"]);
    let extra = Extra {
        plant: slow(),
        hal: slow(),
        controller: slow(),
    };
    // Outlives the systems' own directories.
    let work = tempfile::tempdir().unwrap();
    let out = work.path().join("run.mcap");
    // A recorder descheduled for longer than its queue lasts (256 samples,
    // some 20 ms of this system) loses samples and says so (exit 1): that
    // run cannot be replayed whole, so the test starts a new system and
    // records again (at most 3 times; seen once in many fresh-clone runs).
    // A new system, because the replay starts from the system's start and
    // feeds the recorded inputs only: the earlier attempt's would be
    // missing. What is checked, the replay's equality, is the same.
    let mut attempts = 0;
    let (mut s, wrench, q0) = loop {
        attempts += 1;
        let mut s = tests::start("replay", &extra);
        s.wait_running(tests::STARTUP).unwrap();
        // 4 s of device time (a fraction of a wall second in lockstep):
        // long enough for the setpoint and the push sent once the recorder
        // is attached, short enough that the recorder keeps up on a loaded
        // machine.
        let a = args(&[
            "record",
            "--ns",
            &s.processes.ns.ns,
            "--iceoryx2-prefix",
            &s.processes.ns.prefix,
            "--duration",
            "4",
            "--out",
            out.to_str().unwrap(),
        ]);
        let wrench = Sender::create(&s.client.node, &wire::service::wrench(&s.client.ns)).unwrap();
        let (ok, stderr, q0) = record_with_inputs(&mut s, &a, &wrench);
        if ok {
            break (s, wrench, q0);
        }
        assert!(
            stderr.contains("were not taken") && attempts < 3,
            "pliant record failed (attempt {attempts}): {stderr}"
        );
        eprintln!(
            "attempt {attempts}: the recorder fell behind; a new system records again: {stderr}"
        );
        drop(wrench);
        s.into_processes().stop_and_check_clean();
    };
    s.pump().unwrap();
    let topic_ns = s.processes.ns.ns.clone();
    drop(wrench);
    s.into_processes().stop_and_check_clean();

    // The replay, under a prefix and namespace of its own.
    let ns2 = TestNamespace::new("replayed");
    let replayed = out.with_file_name("replayed.mcap");
    let r = tests::run_with_timeout(
        &bin("pliant"),
        &args(&[
            "replay",
            out.to_str().unwrap(),
            "--out",
            replayed.to_str().unwrap(),
            "--ns",
            &ns2.ns,
            "--iceoryx2-prefix",
            &ns2.prefix,
        ]),
        Duration::from_secs(300),
    );
    let stdout = String::from_utf8_lossy(&r.stdout).to_string();
    let stderr = String::from_utf8_lossy(&r.stderr).to_string();
    println!("{stdout}{stderr}");
    assert!(
        r.status.success(),
        "pliant replay failed:\n{stdout}\n{stderr}"
    );
    let line = stdout
        .lines()
        .find(|l| l.starts_with("replay: "))
        .expect("the summary line");
    assert_eq!(tests::field(line, "identical"), "true", "{line}");
    assert_eq!(tests::field(line, "setpoints"), "1", "{line}");
    assert_eq!(tests::field(line, "wrenches"), "1", "{line}");
    // `pliant replay` gives its prefix back itself, global segment included.
    let left = ns2.leftovers();
    assert!(left.is_empty(), "the replay left {left:?}");

    // Independently: the truth of both files, message by message, with the
    // `mcap` crate's reader; the setpoint and the push really acted.
    let a = std::fs::read(&out).unwrap();
    let b = std::fs::read(&replayed).unwrap();
    let ta = messages(&a, &format!("pliant/{topic_ns}/plant/truth"));
    let tb = messages(&b, &format!("pliant/{}/plant/truth", ns2.ns));
    assert!(ta.len() >= 3_900, "{} truth messages", ta.len());
    let n = ta.len().min(tb.len());
    assert!(
        n + 2 >= ta.len(),
        "{} vs {} truth messages",
        ta.len(),
        tb.len()
    );
    let mut moved: f64 = 0.0;
    let mut pushed = false;
    for ((la, ma), (lb, mb)) in ta[..n].iter().zip(&tb[..n]) {
        assert_eq!(la, lb, "log times");
        for field in ["q", "qd", "theta", "tau_f", "tau_ext"] {
            assert_eq!(ma[field], mb[field], "{field} at {la} ns");
        }
        moved = moved.max((ma["q"]["joint_4"].as_f64().unwrap() - q0[3]).abs());
        pushed |= ma["tau_ext"]["joint_1"].as_f64().unwrap() != 0.0;
    }
    println!("joint 4 moved {moved:.3} rad; push seen: {pushed}");
    assert!(moved > 0.1, "the setpoint did not act in the recording");
    assert!(pushed, "the push did not act in the recording");
}

/// One recording of 4 s of device time with a push and a setpoint sent
/// once the recorder is attached: whether `pliant record` succeeded, its
/// stderr, and the link position before the setpoint, rad.
fn record_with_inputs(
    s: &mut tests::TestSession,
    a: &[String],
    wrench: &Sender<wire::Wrench>,
) -> (bool, String, Vec<f64>) {
    let mut rec = ChildGuard::spawn("pliant-record", &bin("pliant"), a, s.processes.dir.path());
    let end = Instant::now() + Duration::from_secs(60);
    while !rec.stderr_text().contains("recording from device time") {
        assert!(Instant::now() < end, "the recorder never started");
        assert!(
            rec.is_running() || rec.stderr_text().contains("recording from"),
            "pliant record exited ({:?}): {}\n{}",
            rec.try_wait(),
            rec.stdout_text(),
            rec.stderr_text()
        );
        s.pump().unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    s.pump().unwrap();
    // The push first (it is one send); the setpoint waits for its reply.
    let mut w =
        wire::Wrench::new("end_effector_link", [0.0, 15.0, 0.0], [0.0; 3], 300_000_000).unwrap();
    w.seq = wire::monotonic_ns();
    w.stamp_ns = w.seq;
    wrench.send(&w).unwrap();
    let q0 = s.truth().q;
    let mut q_d = q0[..7].to_vec();
    q_d[3] += 0.2;
    assert_eq!(
        s.send_setpoint(wire::Setpoint::joint(&q_d, None).unwrap(), tests::ANSWER)
            .unwrap(),
        system::SetpointAnswer::Accepted
    );
    while rec.is_running() {
        assert!(Instant::now() < end, "pliant record did not finish");
        s.pump().unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    let (status, stderr) = rec.wait_exit(Duration::from_secs(5));
    (status.success(), stderr, q0[..7].to_vec())
}
