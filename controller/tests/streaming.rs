//! Streams of goals (issue 25): the Gen3 controller on the Gen3 plant
//! (sim-plant: elastic joints, motor friction, sensor noise; seeded), in
//! lockstep in one process, goals taken at fixed periods, so every run is
//! exact. Sinusoids and random walks at 10, 30 and 100 Hz in joint and task
//! space, with the trajectory on and with the plain law (trajectory off); a
//! stream that stops, a far goal inside a stream, a goal that jumps back.
//!
//! The smoothness bound, per joint i: the largest period-to-period change
//! of τ_c,i while streaming is at most
//!
//!   2 · max |Δτ_c,i| holding still (same plant, same seed, same length)
//!   + 1.1 × what the motion itself needs: max |Δτ_c,i| when the streamed
//!     signal is the law's target in every period (the same signal sent at
//!     1 kHz with its velocity, the trajectory off: no shaping at all).
//!
//! What the motion needs is about the inertia × the signal's jerk × Δt
//! (0.5 kg m² · 6.2 rad/s³ · 1 ms = 3 mNm for joint 4's sinusoid), plus
//! the change of gravity along the motion (∂g/∂q · q̇ · Δt, of the same
//! size) and of friction where the motion reverses; measuring it covers
//! all three. Where the generator has to join goals itself (a far goal, a
//! jump back, goals without a velocity, a stream that stops, a coarse
//! stream it re-plans between) it moves at its own limits, so the motion it
//! needs is that of a far goal from rest at those limits (`limits_need`,
//! `task_limits_need`: a joint and a pose goal), and the bound takes the
//! largest of the three. Measured, both are far above
//! the inertia × jerk estimate (0.14 and 0.19 Nm on joint 4 against 3 mNm):
//! friction where the motor starts or reverses, through the observer.
//! The plain law (trajectory off) steps its target at every goal (K_p Δq);
//! its figures are printed beside the trajectory's, and only "it follows,
//! no goal refused" is asserted of it.
//!
//! `cargo test -p controller --test it streaming -- --nocapture` prints the
//! table.

use controller::{Controller, ControllerConfig, Goal, Law, Reading, Setpoint};
use model::math::{Isometry3, JointVector, Vector3};
use model::{Data, Model, forward_kinematics, frame_placement};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim_plant::{Command, Plant, PlantParams};
use std::f64::consts::TAU;
use std::sync::OnceLock;

const DT: f64 = 0.001;
/// Joint 4 (index 3), the joint.
const J4: usize = 3;
/// The sinusoid: 0.2 rad (joint) or 0.05 m (task, along y), 0.5 Hz.
const AMP_Q: f64 = 0.2;
const AMP_X: f64 = 0.05;
const FREQ: f64 = 0.5;
/// Hold 0.5 s, stream 4.5 s (the run), then 1.5 s more.
const HOLD_S: f64 = 0.5;
const STREAM_S: f64 = 4.5;
const AFTER_S: f64 = 1.5;

fn home() -> Vec<f64> {
    static HOME: OnceLock<Vec<f64>> = OnceLock::new();
    HOME.get_or_init(|| robots::Package::gen3().robot.home.clone())
        .clone()
}

fn config(trajectory: bool) -> ControllerConfig {
    ControllerConfig::gen3_default()
        .merged_with_toml(&format!("[trajectory]\nenabled = {trajectory}\n"))
        .unwrap()
}

fn fk(model: &Model, q: &[f64]) -> Isometry3 {
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &JointVector::from_column_slice(q));
    frame_placement(model, &data, model.end_frame())
}

/// A goal of a stream, as a client sends it.
#[derive(Clone)]
enum Sent {
    Joint { q: Vec<f64>, qd: Option<Vec<f64>> },
    Task { x: Isometry3, v: Option<Vector3> },
}

/// What a run measured.
#[derive(Debug, Default, Clone)]
struct Figures {
    /// Largest |Δτ_c,i| per period, per joint, from the first goal on, Nm.
    dtau: Vec<f64>,
    /// Peak-to-peak of the link position of joint 4 (joint runs) or of the
    /// end frame's y (task runs), over the stream, rad or m.
    range: f64,
    /// RMS of |followed − streamed signal| over the stream's last 3 s, rad
    /// or m, at the best time shift; that shift, s (the lag).
    rms: f64,
    lag: f64,
    /// Goals refused.
    refused: usize,
    /// When joint 4's largest |Δτ_c| happened, s.
    worst_at: f64,
    /// Link position at the end, rad.
    q_end: Vec<f64>,
    /// The end frame at the end.
    x_end: Isometry3,
}

/// Run the Gen3 controller on the Gen3 plant from home: hold `HOLD_S`,
/// then the goals of `goals` (period index → goal) as they come, until
/// `total_s`; `signal(t)` is the streamed quantity at time t (joint 4's
/// angle or the frame's y) for the tracking figures.
fn run(
    config: &ControllerConfig,
    total_s: f64,
    goals: &dyn Fn(usize) -> Option<(Sent, f64)>,
    signal: &dyn Fn(f64) -> f64,
    task: bool,
) -> Figures {
    let model = Model::gen3();
    let mut ctl = Controller::new(config, model.clone()).unwrap();
    let mut plant = Plant::new(model.clone(), PlantParams::gen3()).unwrap();
    plant.reset_at_rest(&home()).unwrap();
    let n = plant.nq();
    let k_t: Vec<f64> = plant
        .params()
        .joint
        .iter()
        .map(|j| j.torque_constant)
        .collect();
    let (mut tau_c, mut prev, mut current) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let reading = |p: &Plant| {
        let r = p.readings();
        (r.theta.clone(), r.theta_dot.clone(), r.tau_s.clone())
    };
    let (q, qd, ts) = reading(&plant);
    ctl.start(&Reading {
        q_s: q.as_slice(),
        qd_s: qd.as_slice(),
        tau_s: ts.as_slice(),
    })
    .unwrap();
    let mut f = Figures {
        dtau: vec![0.0; n],
        ..Figures::default()
    };
    let first = (HOLD_S / DT) as usize;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut trace = Vec::new();
    let mut data = Data::new(&model);
    let steps = (total_s / DT) as usize;
    for k in 0..steps {
        if let Some((sent, reach_in)) = goals(k) {
            let taken = match &sent {
                Sent::Joint { q, qd } => ctl.set_goal(&Goal {
                    reach_in,
                    ..Goal::now(Setpoint::Joint {
                        q_d: q,
                        qd_d: qd.as_deref(),
                    })
                }),
                Sent::Task { x, v } => ctl.set_goal(&Goal {
                    task_velocity: v.map(|v| (v, Vector3::zeros())),
                    reach_in,
                    ..Goal::now(Setpoint::Task {
                        position: x.translation.vector,
                        orientation: *x.rotation.quaternion(),
                    })
                }),
            };
            if let Err(e) = taken {
                if f.refused == 0 {
                    eprintln!("refused at {} s: {e}", k as f64 * DT);
                }
                f.refused += 1;
            }
        }
        let (q, qd, ts) = reading(&plant);
        Law::step(
            &mut ctl,
            &Reading {
                q_s: q.as_slice(),
                qd_s: qd.as_slice(),
                tau_s: ts.as_slice(),
            },
            &mut tau_c,
        )
        .unwrap();
        if k > first {
            for i in 0..n {
                let d = (tau_c[i] - prev[i]).abs();
                if i == J4 && d > f.dtau[i] {
                    f.worst_at = k as f64 * DT;
                }
                f.dtau[i] = f.dtau[i].max(d);
            }
        }
        prev.copy_from_slice(&tau_c);
        for i in 0..n {
            current[i] = tau_c[i] / k_t[i];
        }
        plant
            .step(Some(&Command {
                current: &current,
                brake: false,
            }))
            .unwrap();
        let t = (k + 1) as f64 * DT;
        let link = &plant.true_state().q;
        let y = if task {
            forward_kinematics(&model, &mut data, link);
            frame_placement(&model, &data, model.end_frame())
                .translation
                .y
        } else {
            link[J4]
        };
        if t > HOLD_S && t <= HOLD_S + STREAM_S {
            lo = lo.min(y);
            hi = hi.max(y);
            trace.push((t, y));
        }
    }
    f.range = hi - lo;
    // The lag: the shift (0 ..= 1 s, in 5 ms) that minimises the RMS error of the
    // last 3 s of the stream against the streamed signal.
    let tail: Vec<_> = trace
        .iter()
        .filter(|(t, _)| *t > HOLD_S + STREAM_S - 3.0)
        .collect();
    let rms_at = |shift: f64| {
        (tail
            .iter()
            .map(|(t, y)| (y - signal(t - shift)).powi(2))
            .sum::<f64>()
            / tail.len() as f64)
            .sqrt()
    };
    (f.rms, f.lag) = (0..=200)
        .map(|k| {
            let s = k as f64 * 5e-3;
            (rms_at(s), s)
        })
        .fold((f64::INFINITY, 0.0), |a, b| if b.0 < a.0 { b } else { a });
    let link = plant.true_state().q.clone();
    f.q_end = link.as_slice().to_vec();
    f.x_end = fk(&model, &f.q_end);
    f
}

/// The largest |Δτ_c,i| holding still for `seconds`, per joint, Nm.
fn holding(seconds: f64) -> Vec<f64> {
    run(&config(true), seconds, &|_| None, &|_| 0.0, false).dtau
}

/// What the motion of `at` itself needs: max |Δτ_c,i| with the signal the
/// law's target every period (sent at 1 kHz, trajectory off), Nm.
fn needs(at: &dyn Fn(f64) -> Sent, task: bool) -> Vec<f64> {
    let total = HOLD_S + STREAM_S + AFTER_S;
    run(
        &config(false),
        total,
        &|k| stream(1000.0, k, at),
        &|_| 0.0,
        task,
    )
    .dtau
}

/// What the generator's own motion at its limits needs: max |Δτ_c,i| of a
/// far goal from rest (every joint by 0.6 rad), trajectory on, Nm.
fn limits_need() -> Vec<f64> {
    let first = (HOLD_S / DT) as usize;
    let mut far = home();
    for q in &mut far {
        *q += 0.6;
    }
    let goals = move |k: usize| {
        (k == first).then(|| {
            (
                Sent::Joint {
                    q: far.clone(),
                    qd: None,
                },
                0.0,
            )
        })
    };
    run(&config(true), HOLD_S + 4.0, &goals, &|_| 0.0, false).dtau
}

/// The same for the task-space generator: a far pose goal from rest (the
/// end frame by 0.1 m along each world axis), trajectory on, Nm.
fn task_limits_need() -> Vec<f64> {
    let first = (HOLD_S / DT) as usize;
    let mut x = x_home();
    x.translation.vector += Vector3::new(0.1, 0.1, 0.1);
    let goals = move |k: usize| (k == first).then_some((Sent::Task { x, v: None }, 0.0));
    run(&config(true), HOLD_S + 4.0, &goals, &|_| 0.0, true).dtau
}

/// The bound per joint: 2 · hold + 1.1 × the largest of the needs, Nm
/// (the tenth for "about": the generator's target lags the signal, so the
/// law moves the arm along a slightly different path).
fn bound(hold: &[f64], needs: &[&[f64]]) -> Vec<f64> {
    (0..hold.len())
        .map(|i| 2.0 * hold[i] + 1.1 * needs.iter().map(|n| n[i]).fold(0.0, f64::max))
        .collect()
}

/// Goals every `1000 / rate` periods from `HOLD_S` for `STREAM_S`: `at(t)`
/// the goal at time t, as the Python client's `Stream` sends it (velocity
/// the difference to the previous goal times the rate; reach_in 1/rate).
fn stream(rate: f64, k: usize, at: &dyn Fn(f64) -> Sent) -> Option<(Sent, f64)> {
    let every = (1000.0 / rate).round() as usize;
    let first = (HOLD_S / DT) as usize;
    let last = ((HOLD_S + STREAM_S) / DT) as usize;
    if k < first || k > last || !(k - first).is_multiple_of(every) {
        return None;
    }
    let t = k as f64 * DT;
    let now = at(t);
    let before = (k > first).then(|| at(t - every as f64 * DT));
    let sent = match (now, before) {
        (Sent::Joint { q, .. }, b) => {
            let qd = match b {
                Some(Sent::Joint { q: q0, .. }) => {
                    q.iter().zip(&q0).map(|(a, b)| (a - b) * rate).collect()
                }
                _ => vec![0.0; q.len()],
            };
            Sent::Joint { q, qd: Some(qd) }
        }
        (Sent::Task { x, .. }, b) => {
            let v = match b {
                Some(Sent::Task { x: x0, .. }) => {
                    (x.translation.vector - x0.translation.vector) * rate
                }
                _ => Vector3::zeros(),
            };
            Sent::Task { x, v: Some(v) }
        }
    };
    Some((sent, 1.0 / rate))
}

/// Joint 4 from home through 2 A and back, A (1 − cos ω t): the 0.4 rad
/// peak to peak of the sinusoid, starting at rest (a sine would
/// start with a velocity step of A ω that no law can follow smoothly).
fn sinusoid_q(t: f64) -> f64 {
    let h = home();
    h[J4] + AMP_Q * (1.0 - (TAU * FREQ * (t - HOLD_S).max(0.0)).cos())
}

fn sinusoid_joint(t: f64) -> Sent {
    let mut q = home();
    q[J4] = sinusoid_q(t);
    Sent::Joint { q, qd: None }
}

fn x_home() -> Isometry3 {
    static X: OnceLock<Isometry3> = OnceLock::new();
    *X.get_or_init(|| fk(&Model::gen3(), &home()))
}

fn sinusoid_y(t: f64) -> f64 {
    x_home().translation.y + AMP_X * (1.0 - (TAU * FREQ * (t - HOLD_S).max(0.0)).cos())
}

fn sinusoid_task(t: f64) -> Sent {
    let mut x = x_home();
    x.translation.y = sinusoid_y(t);
    Sent::Task { x, v: None }
}

/// A random walk of joint 4 (and joint 2 at half the size): a velocity
/// that wanders (seeded), integrated; positions at `t`, rad.
fn walk(t: f64) -> (f64, f64) {
    // One step each 10 ms from HOLD_S, drawn once.
    static WALK: OnceLock<Vec<f64>> = OnceLock::new();
    let w = WALK.get_or_init(|| {
        let mut rng = ChaCha8Rng::seed_from_u64(25);
        let (mut q, mut v) = (0.0, 0.0);
        let mut out = vec![0.0];
        for _ in 0..1000 {
            // At most 2 rad/s² (0.5 m/s² in task space, a quarter of
            // it): within the generator's acceleration limits.
            v = (v + rng.random_range(-0.02..0.02f64)).clamp(-0.4, 0.4);
            // Turned back at ±0.25 rad: within every joint's range.
            if (q + v * 0.01).abs() > 0.25 {
                v = -v;
            }
            q += v * 0.01;
            out.push(q);
        }
        out
    });
    // Linear between the steps: the walk's velocity wanders, its position
    // is continuous.
    let x = ((t - HOLD_S) / 0.01).clamp(0.0, (w.len() - 1) as f64);
    let k = (x.floor() as usize).min(w.len() - 2);
    let q = w[k] + (x - k as f64) * (w[k + 1] - w[k]);
    (q, 0.5 * q)
}

fn walk_joint(t: f64) -> Sent {
    let mut q = home();
    let (a, b) = walk(t);
    // Away from joint 4's lower limit (-2.57 rad; home is -2.27).
    q[J4] -= a;
    q[1] += b;
    Sent::Joint { q, qd: None }
}

fn walk_task(t: f64) -> Sent {
    let mut x = x_home();
    let (a, b) = walk(t);
    x.translation.y += 0.25 * a;
    x.translation.z += 0.25 * b;
    Sent::Task { x, v: None }
}

fn within(f: &Figures, b: &[f64]) -> bool {
    f.dtau.iter().zip(b).all(|(d, b)| d <= b)
}

fn worst(f: &Figures, b: &[f64]) -> (usize, f64, f64) {
    let i = (0..f.dtau.len())
        .max_by(|&i, &j| (f.dtau[i] / b[i]).total_cmp(&(f.dtau[j] / b[j])))
        .unwrap();
    (i, f.dtau[i], b[i])
}

/// A stream: its name, whether in task space, its goal at t, the signal
/// followed (joint 4's angle or the frame's y) at t.
type Case<'a> = (
    &'a str,
    bool,
    &'a dyn Fn(f64) -> Sent,
    &'a dyn Fn(f64) -> f64,
);

#[test]
fn streams_are_followed_smoothly_with_the_trajectory_and_as_steps_without() {
    let total = HOLD_S + STREAM_S + AFTER_S;
    let hold = holding(total);
    let cases: [Case; 4] = [
        ("joint sinusoid", false, &sinusoid_joint, &sinusoid_q),
        ("task sinusoid", true, &sinusoid_task, &sinusoid_y),
        ("joint random walk", false, &walk_joint, &|t| {
            home()[J4] - walk(t).0
        }),
        ("task random walk", true, &walk_task, &|t| {
            x_home().translation.y + 0.25 * walk(t).0
        }),
    ];
    let fmt = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.4}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    eprintln!("hold still: max |Δτ_c| per joint [{}] Nm", fmt(&hold));
    eprintln!(
        "{:<18} {:>4} {:<10} {:>8} {:>9} {:>6} {:>16} {:>8} {:>7}",
        "stream", "Hz", "law", "range", "rms err", "lag s", "max |Δτ_c| Nm", "bound", "refused"
    );
    let limits = limits_need();
    let task_limits = task_limits_need();
    eprintln!(
        "the joint generator at its limits needs [{}] Nm",
        fmt(&limits)
    );
    eprintln!(
        "the task generator at its limits needs [{}] Nm",
        fmt(&task_limits)
    );
    for (name, task, at, signal) in cases {
        let need = needs(at, task);
        let b = bound(&hold, &[&need, &limits, &task_limits]);
        eprintln!("{name:<18} needs [{}] Nm", fmt(&need));
        for rate in [10.0, 30.0, 100.0] {
            for trajectory in [true, false] {
                let f = run(
                    &config(trajectory),
                    total,
                    &|k| stream(rate, k, at),
                    signal,
                    task,
                );
                let (i, d, bi) = worst(&f, &b);
                eprintln!(
                    "{name:<18} {rate:>4} {:<10} {:>8.4} {:>9.4} {:>6.3} {:>10.4} (j{}) {:>8.4} {:>7} j4 worst at {:.3} s",
                    if trajectory { "trajectory" } else { "plain" },
                    f.range,
                    f.rms,
                    f.lag,
                    d,
                    i + 1,
                    bi,
                    f.refused,
                    f.worst_at
                );
                let what = format!("{name} at {rate} Hz, trajectory {trajectory}");
                assert_eq!(f.refused, 0, "{what}: goals refused");
                // It follows: the streamed signal's range is reached within
                // 25 % (the soft laws filter a random walk's fast wiggles:
                // the task law, K_tp = 200 N/m, lags 0.35–0.4 s with or
                // without the trajectory; the joint law, K_p = 20 Nm/rad,
                // rings near 0.7 Hz on joint 4 and may exceed it), and the
                // error at the lag is a fraction of it.
                let (lo, hi) = (0..=4500)
                    .map(|ms| signal(HOLD_S + ms as f64 * 1e-3))
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| {
                        (lo.min(y), hi.max(y))
                    });
                let want = hi - lo;
                assert!(f.range > 0.75 * want, "{what}: range {} of {want}", f.range);
                assert!(f.rms < 0.25 * want, "{what}: rms error {} of {want}", f.rms);
                if trajectory {
                    assert!(within(&f, &b), "{what}: |Δτ_c| {:?} against {b:?}", f.dtau);
                }
            }
        }
    }
}

/// The case: `set_joint` (no velocity, no time to reach) 30 times a
/// second along the sinusoid, the trajectory on.
#[test]
fn goals_without_a_velocity_at_30_hz_still_move_joint_4_through_its_range() {
    let total = HOLD_S + STREAM_S + AFTER_S;
    let hold = holding(total);
    let every = (1000.0f64 / 30.0).round() as usize;
    let first = (HOLD_S / DT) as usize;
    let f = run(
        &config(true),
        total,
        &|k| {
            (k >= first && k <= first + 4500 && (k - first).is_multiple_of(every))
                .then(|| (sinusoid_joint(k as f64 * DT), 0.0))
        },
        &sinusoid_q,
        false,
    );
    let b = bound(&hold, &[&needs(&sinusoid_joint, false), &limits_need()]);
    eprintln!(
        "set_joint at 30 Hz, trajectory on: range {:.4} rad, rms {:.4} rad at lag {:.3} s, max |Δτ_c| {:?} (j4 at {} s) against {b:?}",
        f.range, f.rms, f.lag, f.dtau, f.worst_at
    );
    assert_eq!(f.refused, 0);
    assert!(f.range > 0.9 * 2.0 * AMP_Q, "range {}", f.range);
    assert!(within(&f, &b), "{:?} against {b:?}", f.dtau);
}

#[test]
fn a_stream_that_stops_comes_to_rest_at_its_last_goal() {
    // The sinusoid at 30 Hz stops at its steepest point (t = 1 s into it:
    // the velocity is −A ω); the arm then comes to rest at the last goal.
    let every = (1000.0f64 / 30.0).round() as usize;
    let first = (HOLD_S / DT) as usize;
    let stop = first + 1000;
    let last = (first..=stop)
        .rev()
        .find(|k| (k - first).is_multiple_of(every))
        .unwrap();
    let total = HOLD_S + 4.0;
    let hold = holding(total);
    let f = run(
        &config(true),
        total,
        &|k| {
            (k <= stop)
                .then(|| stream(30.0, k, &sinusoid_joint))
                .flatten()
        },
        &sinusoid_q,
        false,
    );
    let goal = sinusoid_q(last as f64 * DT);
    // At rest there within the law's static error (F_s / (K_r K_l K_lp),
    // ≈ 0.05 rad on the Gen3) and smoothly.
    assert!(
        (f.q_end[J4] - goal).abs() < 0.05,
        "{} vs {goal}",
        f.q_end[J4]
    );
    let b = bound(&hold, &[&needs(&sinusoid_joint, false), &limits_need()]);
    assert!(within(&f, &b), "{:?} against {b:?}", f.dtau);
    assert_eq!(f.refused, 0);
}

#[test]
fn a_far_goal_inside_a_stream_and_a_goal_that_jumps_back_are_one_smooth_motion_each() {
    // 30 Hz sinusoid; at 2 s a far goal (joint 1 by 1.2 rad, beyond the
    // 0.5 rad step bound of the plain law) at rest; at 4 s back to home.
    let first = (HOLD_S / DT) as usize;
    let far_at = first + 1500;
    let back_at = first + 3500;
    let total = HOLD_S + 6.0;
    let mut far = home();
    far[0] += 1.2;
    let far2 = far.clone();
    let goals = move |k: usize| {
        if k == far_at {
            return Some((
                Sent::Joint {
                    q: far2.clone(),
                    qd: None,
                },
                0.0,
            ));
        }
        if k == back_at {
            return Some((
                Sent::Joint {
                    q: home(),
                    qd: None,
                },
                0.0,
            ));
        }
        if k < far_at {
            return stream(30.0, k, &sinusoid_joint);
        }
        None
    };
    let hold = holding(total);
    let f = run(&config(true), total, &goals, &sinusoid_q, false);
    assert_eq!(f.refused, 0);
    let b = bound(&hold, &[&needs(&sinusoid_joint, false), &limits_need()]);
    eprintln!(
        "far goal and jump back: max |Δτ_c| {:?} against {b:?}",
        f.dtau
    );
    assert!(within(&f, &b), "{:?} against {b:?}", f.dtau);
    let e = f
        .q_end
        .iter()
        .zip(home())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(e < 0.05, "back home within the static error: {e}");
    // The plain law refuses the far goal (its step bound): the trajectory
    // is what makes it one motion.
    let plain = run(&config(false), total, &goals, &sinusoid_q, false);
    assert_eq!(plain.refused, 1);
}
