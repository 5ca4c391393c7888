//! The black box on the loop's path allocates nothing: a counting global
//! allocator (this test binary only, counting per thread) around pushes
//! that wrap the ring and around triggers (the hand-over to the writer
//! thread, and a second one, handed over or dropped and counted while the
//! writer still holds the spare ring). The files the writer thread writes
//! meanwhile are read back.

use alloc_count::count;
use recording::black_box::{BlackBox, Context, FaultKind, Period};
use wire::service::Namespace;
use wire::{BackendKind, Sensors, Status, Torques};

const PERIODS: usize = 300;

fn period(k: u64) -> Period {
    let mut s = Sensors::new(7, BackendKind::Sim).unwrap();
    s.seq = k + 1;
    s.device_time_ns = k * 1_000_000;
    s.period_ns = 1_000_000;
    let t = Torques {
        n_joints: 7,
        sensor_seq: s.seq,
        ..Default::default()
    };
    Period {
        sensors: s,
        torques: Some(t),
        status: Some(Status::default()),
    }
}

#[test]
fn pushes_and_triggers_allocate_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let joints: Vec<String> = (1..=7).map(|i| format!("joint_{i}")).collect();
    let ctx = Context {
        role: "test".into(),
        robot: "gen3".into(),
        ns: Namespace::new("bb-alloc").unwrap(),
        joints: joints.clone(),
        period_ns: 1_000_000,
        timing: "lockstep".into(),
        dir: dir.path().to_path_buf(),
    };
    let mut bb = BlackBox::new(PERIODS, ctx).unwrap();
    assert_eq!(bb.capacity(), PERIODS);
    let periods: Vec<Period> = (0..2000).map(period).collect();
    let (n, handed) = count(|| {
        for p in &periods[..1000] {
            bb.push(p);
        }
        let first = bb.trigger(FaultKind::CommandRejected, 999_000_000, "test");
        for p in &periods[1000..] {
            bb.push(p);
        }
        // The writer may still hold the spare: handed over or counted.
        let second = bb.trigger(FaultKind::Watchdog, 1_999_000_000, "test");
        (first, second)
    });
    assert_eq!(n, 0, "allocations on the black box's loop path");
    assert!(handed.0, "the first trigger hands the ring over");
    assert_eq!(
        u64::from(!handed.1),
        bb.skipped(),
        "a trigger not handed over is counted"
    );
    bb.close();
    let files: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), 1 + usize::from(handed.1), "{files:?}");
    let seqs = |kind: &str| -> Vec<u64> {
        let f = files
            .iter()
            .find(|f| f.to_string_lossy().contains(kind))
            .expect("the file of the fault");
        let bytes = std::fs::read(f).unwrap();
        mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .filter(|m| m.channel.topic.ends_with("hal/sensors"))
            .map(|m| {
                let s: Sensors = recording::schema::decode(&m.data, &joints).unwrap();
                s.seq
            })
            .collect()
    };
    // The last PERIODS before each trigger, oldest first.
    let want: Vec<u64> = (1000 - PERIODS as u64 + 1..=1000).collect();
    assert_eq!(seqs("command_rejected"), want);
    if handed.1 {
        let want: Vec<u64> = (2000 - PERIODS as u64 + 1..=2000).collect();
        assert_eq!(seqs("watchdog"), want);
    }
}
