//! Issue "Streaming targets", through the processes: a 30 Hz stream of goals
//! on joint 4 (a 0.2 rad, 0.5 Hz cosine: 0.4 rad peak to peak, from rest),
//! each goal with the stream's velocity and `reach_in = 1/30 s`, taken at
//! fixed device times (`controller --setpoints`, so the run is exact), over
//! real iceoryx2 in lockstep: with the trajectory on (the default) joint 4
//! moves through its range, no goal is refused and τ_c changes smoothly;
//! with it off the same goals are steps. The Setpoint v2 fields travel the
//! wire and the schedule file. (The matrix of rates, spaces and streams is
//! `controller/tests/streaming.rs`, on the plant in one process.)

use tests::{Extra, args};
use wire::schedule::{ScheduledSetpoint, to_lines};
use wire::service::{self, Buffer};
use wire::{Setpoint, Status, Truth};

const J4: usize = 3;
const RATE: f64 = 30.0;
const HOLD_S: f64 = 0.5;
const STREAM_S: f64 = 4.5;

/// The schedule: goals every 1/30 s of device time from `HOLD_S`, q0 the
/// home pose.
fn schedule(q0: &[f64]) -> String {
    let at = |k: usize| HOLD_S + k as f64 / RATE;
    let goal = |k: usize| {
        let mut q = q0.to_vec();
        q[J4] += 0.2 * (1.0 - (std::f64::consts::TAU * 0.5 * (at(k) - HOLD_S)).cos());
        q
    };
    let n = (STREAM_S * RATE) as usize;
    let entries: Vec<ScheduledSetpoint> = (0..=n)
        .map(|k| {
            let q = goal(k);
            let qd: Vec<f64> = if k == 0 {
                vec![0.0; q.len()]
            } else {
                q.iter()
                    .zip(goal(k - 1))
                    .map(|(a, b)| (a - b) * RATE)
                    .collect()
            };
            let mut sp = Setpoint::joint(&q, Some(&qd)).unwrap();
            sp.seq = k as u64 + 1;
            sp.reach_in = 1.0 / RATE;
            ScheduledSetpoint::from_setpoint((at(k) * 1e9).round() as u64, &sp).unwrap()
        })
        .collect();
    to_lines(&entries)
}

/// What a run measured: joint 4's peak to peak over the stream, the largest
/// |Δτ_c| of joint 4 per period holding still and while streaming, Nm, and
/// the controller's counts at the end.
struct Run {
    range: f64,
    hold: f64,
    moving: f64,
    last: Status,
}

fn run(tag: &str, config: Option<&str>) -> Run {
    let dir = tempfile::tempdir().unwrap();
    let home = robots::Package::gen3().robot.home.clone();
    let file = dir.path().join("setpoints.jsonl");
    std::fs::write(&file, schedule(&home)).unwrap();
    let mut controller = args(&["--setpoints", file.to_str().unwrap()]);
    if let Some(toml) = config {
        let cfg = dir.path().join("controller.toml");
        std::fs::write(&cfg, toml).unwrap();
        controller.extend(args(&["--config", cfg.to_str().unwrap()]));
    }
    let mut s = tests::start(
        tag,
        &Extra {
            controller,
            ..Default::default()
        },
    );
    s.wait_running(tests::STARTUP).unwrap();
    let status = wire::ipc::Receiver::<Status>::create(
        &s.client.node,
        &service::status(&s.client.ns),
        Buffer::All,
    )
    .unwrap();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut hold, mut moving) = (0.0f64, 0.0f64);
    let mut prev: Option<Status> = None;
    s.advance_with(HOLD_S + STREAM_S + 1.0, |t: &Truth| {
        let ts = t.device_time_ns as f64 * 1e-9;
        if ts > HOLD_S && ts <= HOLD_S + STREAM_S {
            lo = lo.min(t.q[J4]);
            hi = hi.max(t.q[J4]);
        }
        while let Ok(Some(st)) = status.take_next() {
            if let Some(p) = &prev
                && st.seq == p.seq + 1
            {
                let d = (st.tau_c[J4] - p.tau_c[J4]).abs();
                let at = st.device_time_ns as f64 * 1e-9;
                if at > 0.1 && at < HOLD_S {
                    hold = hold.max(d);
                } else if at >= HOLD_S {
                    moving = moving.max(d);
                }
            }
            prev = Some(st);
        }
    })
    .unwrap();
    let last = s.status();
    drop(status);
    s.into_processes().stop_and_check_clean();
    Run {
        range: hi - lo,
        hold,
        moving,
        last,
    }
}

#[test]
fn a_scheduled_30_hz_stream_is_followed_smoothly_and_is_steps_without_the_trajectory() {
    let _machine = tests::shared();
    let on = run("stream_on", None);
    let off = run("stream_off", Some("[trajectory]\nenabled = false\n"));
    println!(
        "30 Hz stream through the processes: trajectory on: joint 4 peak to peak {:.4} rad, max |Δτ_c| {:.4} Nm (holding {:.4}); off: {:.4} rad, {:.4} Nm",
        on.range, on.moving, on.hold, off.range, off.moving
    );
    let goals = (STREAM_S * RATE) as u64 + 1;
    for (r, what) in [(&on, "on"), (&off, "off")] {
        assert_eq!(r.last.setpoints_rejected, 0, "trajectory {what}");
        assert_eq!(
            r.last.setpoint_seq, goals,
            "trajectory {what}: every goal taken"
        );
        assert!(r.range > 0.9 * 0.4, "trajectory {what}: range {}", r.range);
    }
    // The bound of controller/tests/streaming.rs for this stream on joint
    // 4: 2 × holding still + 1.1 × what the motion needs at the generator's
    // limits (0.19 Nm there, measured on the same plant).
    let bound = 2.0 * on.hold + 1.1 * 0.2;
    assert!(on.moving <= bound, "{} against {bound}", on.moving);
    // Without the trajectory every goal is a step of K_p Δq on top.
    assert!(
        off.moving > 1.5 * on.moving,
        "{} vs {}",
        off.moving,
        on.moving
    );
}
