//! `pliant compare`: one scenario on the same seeded plant under each law,
//! in lockstep, so the laws differ in nothing but the law.
//!
//! The scenario (sizes from the robot package's `[demo]` table):
//! 1. **hold** 1 s at the home pose;
//! 2. **joint step** `demo.joint_step` (laws that take joint goals), 4 s;
//! 3. **task move** `demo.task_move` (laws that take pose goals), 4 s;
//! 4. **push** `demo.push_force` along world x on the end frame for 2 s,
//!    then **release** 3 s;
//! 5. **stiction**: the demo's observer step (`demo.observer_step`, + on
//!    even and − on odd joints; 0.15 rad on the Gen3) for joint laws, 2 cm
//!    along x for pose laws, 4 s: a step whose spring torque K_p Δ just
//!    exceeds the breakaway torque, so where the arm stops is decided by
//!    static friction: the static error a law leaves against stiction.
//!
//! Static errors are the mean over the last 0.5 s of a phase of the true
//! link position against the goal; overshoot is the largest excursion past
//! the goal as a share of the step; settling time the last time after the
//! step that the error left a band of 5 % of the step (plus the static
//! error); torques are |τ_c| over the phase (peak and RMS over joints and
//! samples).

use std::time::Instant;

use anyhow::Result;
use model::math::{Isometry3, JointVector, Vector3};
use model::{Data, Model, forward_kinematics, frame_placement};
use node::TimingMode;
use wire::{Setpoint, Wrench};

use system::SystemOptions;
use system::TargetArgs as RobotArgs;
use system::session::{Session, Trace};

/// One phase's figures. `None`: the law does not take that kind of goal.
#[derive(Debug, Clone, Default)]
pub struct PhaseResult {
    /// Static error per joint, rad (joint phases).
    pub static_joint: Vec<f64>,
    /// Static position error of the end frame, m.
    pub static_pos: f64,
    /// Overshoot, share of the step (0 = none).
    pub overshoot: f64,
    /// Settling time, s (NaN: never settled).
    pub settling: f64,
    /// Peak |τ_c|, Nm.
    pub tau_peak: f64,
    /// RMS τ_c, Nm.
    pub tau_rms: f64,
}

/// One law's results.
#[derive(Debug, Clone)]
pub struct LawResult {
    /// The law's name.
    pub law: String,
    /// Largest link drift while holding 1 s, rad.
    pub hold_drift: f64,
    /// Joint step (None: refused by the law).
    pub joint_step: Option<PhaseResult>,
    /// Task move (None: refused by the law).
    pub task_move: Option<PhaseResult>,
    /// Push: apparent stiffness along x, N/m.
    pub k_apparent: f64,
    /// Push: the stiffness the law is configured with along x, N/m.
    pub k_configured: f64,
    /// Release: end-frame distance from where it was before the push, m.
    pub release_error: f64,
    /// Stiction phase.
    pub stiction: PhaseResult,
    /// Whether the stiction phase was a joint step (else a 5 mm task move).
    pub stiction_joint: bool,
    /// The trace of the whole run (5 ms points).
    pub trace: Vec<Trace>,
    /// Simulated seconds, wall seconds.
    pub times: (f64, f64),
}

/// The end frame's pose at `q`.
fn pose(model: &Model, data: &mut Data, q: &[f64]) -> Isometry3 {
    forward_kinematics(model, data, &JointVector::from_column_slice(q));
    frame_placement(model, data, model.end_frame())
}

/// Figures of the trace points from `from` on (the phase), for a joint
/// goal `goal` from `start`.
fn joint_phase(trace: &[Trace], start: &[f64], goal: &[f64], t0: f64, t_end: f64) -> PhaseResult {
    let pts: Vec<&Trace> = trace.iter().filter(|p| p.t >= t0 && p.t <= t_end).collect();
    let n = goal.len();
    let tail: Vec<&&Trace> = pts.iter().filter(|p| p.t >= t_end - 0.5).collect();
    let static_joint: Vec<f64> = (0..n)
        .map(|i| {
            tail.iter().map(|p| (p.q[i] - goal[i]).abs()).sum::<f64>() / tail.len().max(1) as f64
        })
        .collect();
    let mut overshoot: f64 = 0.0;
    let mut settling: f64 = 0.0;
    for i in 0..n {
        let d = goal[i] - start[i];
        if d.abs() < 1e-9 {
            continue;
        }
        for p in &pts {
            overshoot = overshoot.max((p.q[i] - start[i]) / d - 1.0);
            if (p.q[i] - goal[i]).abs() > 0.05 * d.abs() + static_joint[i] {
                settling = settling.max(p.t - t0);
            }
        }
    }
    let (peak, rms) = torques(&pts);
    PhaseResult {
        static_joint,
        static_pos: f64::NAN,
        overshoot,
        settling,
        tau_peak: peak,
        tau_rms: rms,
    }
}

fn torques(pts: &[&Trace]) -> (f64, f64) {
    let mut peak: f64 = 0.0;
    let (mut sum, mut count) = (0.0, 0usize);
    for p in pts {
        for t in &p.tau_c {
            peak = peak.max(t.abs());
            sum += t * t;
            count += 1;
        }
    }
    (peak, (sum / count.max(1) as f64).sqrt())
}

/// Figures of a task move from `p0` to `p_d` (end frame positions).
fn task_phase(
    model: &Model,
    trace: &[Trace],
    p0: Vector3,
    p_d: Vector3,
    t0: f64,
    t_end: f64,
) -> PhaseResult {
    let mut data = Data::new(model);
    let pts: Vec<&Trace> = trace.iter().filter(|p| p.t >= t0 && p.t <= t_end).collect();
    let pos: Vec<(f64, Vector3)> = pts
        .iter()
        .map(|p| (p.t, pose(model, &mut data, &p.q).translation.vector))
        .collect();
    let tail: Vec<f64> = pos
        .iter()
        .filter(|(t, _)| *t >= t_end - 0.5)
        .map(|(_, p)| (p - p_d).norm())
        .collect();
    let static_pos = tail.iter().sum::<f64>() / tail.len().max(1) as f64;
    let d = p_d - p0;
    let dn = d.norm();
    let mut overshoot: f64 = 0.0;
    let mut settling: f64 = 0.0;
    if dn > 1e-12 {
        for (t, p) in &pos {
            overshoot = overshoot.max((p - p0).dot(&d) / (dn * dn) - 1.0);
            if (p - p_d).norm() > 0.05 * dn + static_pos {
                settling = settling.max(t - t0);
            }
        }
    }
    let (peak, rms) = torques(&pts);
    PhaseResult {
        static_joint: Vec::new(),
        static_pos,
        overshoot,
        settling,
        tau_peak: peak,
        tau_rms: rms,
    }
}

/// Run the scenario under `law` for the robot `robot` names.
pub fn run_law(robot: &RobotArgs, law: &str) -> Result<LawResult> {
    let pkg = robot.package()?;
    let model = system::config::package_model(&pkg)?;
    let n = model.nq();
    let system = system::config::package_config(&pkg, &model)?;
    let spec = pkg.demo.clone();
    let opts = SystemOptions {
        robot: robot.clone(),
        timing: TimingMode::Lockstep,
        config: None,
        law: Some(law.to_string()),
        pin: None,
        fifo: None,
        mlock: false,
        extra: system::session::lockstep_patience(),
        controller_cmd: None,
    };
    let scratch = tempfile::tempdir()?;
    let wall = Instant::now();
    let mut s = Session::start(&opts, robot, n, scratch.path())?;
    let mut data = Data::new(&model);

    // 1. Hold.
    s.advance(0.2)?;
    let q0 = s.truth().q[..n].to_vec();
    let t_hold = s.t();
    let mut hold_drift: f64 = 0.0;
    while s.t() < t_hold + 1.0 {
        s.advance(0.01)?;
        let q = s.truth().q;
        hold_drift = hold_drift.max((0..n).map(|i| (q[i] - q0[i]).abs()).fold(0.0, f64::max));
    }

    // 2. Joint step.
    let here = s.truth().q[..n].to_vec();
    let q_d: Vec<f64> = (0..n).map(|i| here[i] + spec.joint_step[i]).collect();
    let joint_step = if s.try_set(Setpoint::joint(&q_d, None)?, q_d.clone())? {
        let t0 = s.t();
        s.advance(4.0)?;
        Some(joint_phase(&s.trace, &here, &q_d, t0, s.t()))
    } else {
        None
    };

    // 3. Task move.
    let here = s.truth().q[..n].to_vec();
    let x0 = pose(&model, &mut data, &here);
    let [mx, my, mz] = spec.task_move;
    let p_d = x0.translation.vector + Vector3::new(mx, my, mz);
    let rq = x0.rotation.quaternion();
    let task_move = if s.try_set(
        Setpoint::pose([p_d.x, p_d.y, p_d.z], [rq.w, rq.i, rq.j, rq.k])?,
        vec![f64::NAN; n],
    )? {
        let t0 = s.t();
        s.advance(4.0)?;
        Some(task_phase(
            &model,
            &s.trace,
            x0.translation.vector,
            p_d,
            t0,
            s.t(),
        ))
    } else {
        None
    };

    // 4. Push along world x, release.
    let before = pose(&model, &mut data, &s.truth().q[..n])
        .translation
        .vector;
    let frame_name = model.frames()[model.end_frame().0].name.clone();
    let force = spec.push_force;
    s.push(Wrench::new(
        &frame_name,
        [force, 0.0, 0.0],
        [0.0; 3],
        2_000_000_000,
    )?)?;
    s.advance(1.8)?;
    let q_push = s.truth().q[..n].to_vec();
    let pushed = pose(&model, &mut data, &q_push).translation.vector;
    let k_apparent = force / (pushed.x - before.x);
    s.advance(0.2 + 3.0)?;
    let back = pose(&model, &mut data, &s.truth().q[..n])
        .translation
        .vector;
    let release_error = (back - before).norm();
    // Configured stiffness along x: K_tp,x for a pose law; a joint law's
    // joint stiffness K_p seen at the end frame, 1 / (J K_p⁻¹ Jᵀ)_xx.
    let params = system.controller.validate(&model)?;
    let k_configured = if joint_step.is_some() && task_move.is_none() {
        let mut jac = model::math::Jacobian::zeros(n);
        forward_kinematics(&model, &mut data, &JointVector::from_column_slice(&q_push));
        model::frame_jacobian(
            &model,
            &data,
            model.end_frame(),
            model::ReferenceFrame::LocalWorldAligned,
            &mut jac,
        );
        let kp_inv = params
            .kp
            .clone()
            .try_inverse()
            .unwrap_or_else(|| params.kp.clone());
        let c = &jac * kp_inv * jac.transpose();
        1.0 / c[(0, 0)]
    } else {
        params.ktp[(0, 0)]
    };

    // 5. Stiction: the observer step from where the arm rests.
    let here = s.truth().q[..n].to_vec();
    let small: Vec<f64> = (0..n)
        .map(|i| {
            here[i]
                + if i % 2 == 0 {
                    spec.observer_step
                } else {
                    -spec.observer_step
                }
        })
        .collect();
    let (stiction, stiction_joint) = if s.try_set(Setpoint::joint(&small, None)?, small.clone())? {
        let t0 = s.t();
        s.advance(4.0)?;
        (joint_phase(&s.trace, &here, &small, t0, s.t()), true)
    } else {
        let x = pose(&model, &mut data, &here);
        let p_d = x.translation.vector + Vector3::new(0.02, 0.0, 0.0);
        let r = x.rotation.quaternion();
        s.set(
            Setpoint::pose([p_d.x, p_d.y, p_d.z], [r.w, r.i, r.j, r.k])?,
            vec![f64::NAN; n],
        )?;
        let t0 = s.t();
        s.advance(4.0)?;
        (
            task_phase(&model, &s.trace, x.translation.vector, p_d, t0, s.t()),
            false,
        )
    };
    // The end frame's static error in the stiction phase, for joint laws too.
    let mut stiction = stiction;
    if stiction_joint {
        let goal = pose(&model, &mut data, &small).translation.vector;
        let t_end = s.t();
        let tail: Vec<f64> = s
            .trace
            .iter()
            .filter(|p| p.t >= t_end - 0.5)
            .map(|p| (pose(&model, &mut data, &p.q).translation.vector - goal).norm())
            .collect();
        stiction.static_pos = tail.iter().sum::<f64>() / tail.len().max(1) as f64;
    }
    let sim = s.t();
    s.stop();
    Ok(LawResult {
        law: law.to_string(),
        hold_drift,
        joint_step,
        task_move,
        k_apparent,
        k_configured,
        release_error,
        stiction,
        stiction_joint,
        trace: std::mem::take(&mut s.trace),
        times: (sim, wall.elapsed().as_secs_f64()),
    })
}
