//! `pliant compare`: one scenario on the same seeded plant under each law,
//! in lockstep, so the laws differ in nothing but the law.
//!
//! The scenario ([`phases`], run by the scenario engine,
//! [`system::scenario`]; sizes from the robot package's `[demo]` table,
//! every input at a fixed device time, every goal computed from the home
//! pose before the run; the joint goals come while a joint goal is in
//! force, so each starts where the last one left the arm):
//! 1. **hold** 0.2..1.2 s at the home pose;
//! 2. **joint step** at 1.2 s to home + `demo.joint_step` (laws that take
//!    joint goals; the others hold), 4 s;
//! 3. **stiction** at 5.2 s: the joint step ± the demo's observer step
//!    (`demo.observer_step`, + on even and − on odd joints; 0.15 rad on the
//!    Gen3) for joint laws, the home pose + 2 cm along x for pose laws, 4 s:
//!    a step whose spring torque K_p Δ just exceeds the breakaway torque,
//!    so where the arm stops is decided by static friction: the static
//!    error a law leaves against stiction;
//! 4. **task move** at 9.2 s: the end frame at the stiction goal, moved by
//!    `demo.task_move` (laws that take pose goals), 4 s;
//! 5. **push** at 13.2 s: `demo.push_force` along world x on the end frame
//!    for 2 s (read at 15.0 s), then **release** until 18.2 s;
//! 6. **contact** at 18.2 s (laws that take pose goals): the contact phase
//!    of [`crate::contact_phase`] from the task move's goal, pressing with
//!    `demo.push_force` on a table under it, 11 s: the impact's peak force,
//!    the press's force error, the slide's normal-force ripple.
//!
//! Which goals a law takes is asked of the law before the run. Static
//! errors are the mean over the last 0.5 s of a phase of the true link
//! position against the goal; overshoot is the largest excursion past the
//! goal as a share of the step; settling time the last time after the step
//! that the error left a band of 5 % of the step (plus the static error);
//! torques are |τ_c| over the phase (peak and RMS over joints and samples),
//! all from a trace of one point per 5 ms of device time.

use anyhow::Result;
use controller::{AnyLaw, Law, Reading, SetpointError};
use model::Model;
use model::math::Vector3;

use system::TargetArgs;
use system::config::SystemConfig;
use system::scenario::{self, Input, MS, Phase, Reader, Scenario, Target};
use system::session::Trace;

const HOLD_FROM_NS: u64 = 200 * MS;
const STEP_AT_NS: u64 = 1_200 * MS;
const STICTION_AT_NS: u64 = 5_200 * MS;
const TASK_AT_NS: u64 = 9_200 * MS;
const PUSH_AT_NS: u64 = 13_200 * MS;
const PUSH_FOR_NS: u64 = 2_000 * MS;
const PUSHED_AT_NS: u64 = 15_000 * MS;
const END_NS: u64 = 18_200 * MS;
/// The pose laws' stiction step along world x, m.
const STICTION_MOVE: f64 = 0.02;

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
    /// Whether the stiction phase was a joint step (else a 2 cm task move).
    pub stiction_joint: bool,
    /// The contact phase's figures (None: the law takes no pose goal).
    pub contact: Option<crate::contact_phase::Figures>,
    /// The table's force along z over the contact phase, (s, N), one point
    /// per 5 ms.
    pub contact_trace: Vec<(f64, f64)>,
    /// The trace of the whole run (5 ms points).
    pub trace: Vec<Trace>,
    /// Simulated seconds, wall seconds.
    pub times: (f64, f64),
}

/// Which kinds of goal `law` takes (joint, pose), asked of the law itself:
/// started at `q`, given a joint goal `q_d` and the pose it has at `q`.
fn takes(
    law: &AnyLaw,
    q: &[f64],
    q_d: &[f64],
    pose: &model::math::Isometry3,
) -> Result<(bool, bool)> {
    let mut law = law.clone();
    let zero = vec![0.0; q.len()];
    law.start(&Reading {
        q_s: q,
        qd_s: &zero,
        tau_s: &zero,
    })?;
    let kind = |r: std::result::Result<(), SetpointError>| {
        !matches!(r, Err(SetpointError::NotSupported { .. }))
    };
    let joint = kind(law.set_setpoint(&controller::Setpoint::Joint { q_d, qd_d: None }));
    let task = kind(law.set_setpoint(&controller::Setpoint::Task {
        position: pose.translation.vector,
        orientation: pose.rotation.into_inner(),
    }));
    Ok((joint, task))
}

/// The goals of a law's run, from the home pose and `[demo]` table.
pub struct Goals {
    takes_joint: bool,
    takes_pose: bool,
    q_step: Vec<f64>,
    q_stiction: Vec<f64>,
    p_d: Vector3,
    p_stiction: Vector3,
    /// The task move's orientation (w, x, y, z).
    r_d: [f64; 4],
    /// The pose laws' stiction step's orientation (w, x, y, z).
    r_stiction: [f64; 4],
}

/// The goals for the law `system` names, on `model`: which kinds it
/// takes, asked of the law.
pub fn goals(
    model: &Model,
    system: &SystemConfig,
    home: &[f64],
    spec: &robots::DemoSection,
) -> Result<Goals> {
    let n = model.nq();
    let law = AnyLaw::new(&system.controller.law, &system.controller, model.clone())?;
    let q_step: Vec<f64> = (0..n).map(|i| home[i] + spec.joint_step[i]).collect();
    let mut data = model::Data::new(model);
    let mut pose = |q: &[f64]| {
        model::forward_kinematics(
            model,
            &mut data,
            &model::math::JointVector::from_column_slice(q),
        );
        model::frame_placement(model, &data, model.end_frame())
    };
    let (takes_joint, takes_pose) = takes(&law, home, &q_step, &pose(home))?;
    let q_stiction: Vec<f64> = (0..n)
        .map(|i| {
            q_step[i]
                + if i % 2 == 0 {
                    spec.observer_step
                } else {
                    -spec.observer_step
                }
        })
        .collect();
    // The task move starts where the stiction step's goal put the end
    // frame; same orientation (an arm of fewer than 6 joints: the pose it
    // can take nearest to that, as in the demo).
    let [mx, my, mz] = spec.task_move;
    let (stiction, task) = if takes_joint {
        let x = pose(&q_stiction);
        (x, crate::demo::moved(model, &q_stiction, spec.task_move))
    } else {
        (
            crate::demo::moved(model, home, [STICTION_MOVE, 0.0, 0.0]),
            crate::demo::moved(model, home, [STICTION_MOVE + mx, my, mz]),
        )
    };
    let (p_stiction, r_stiction) = (stiction.translation.vector, stiction.rotation);
    let (p_d, r) = (task.translation.vector, task.rotation);
    let quat = |r: model::math::UnitQuaternion| {
        let q = r.quaternion();
        [q.w, q.i, q.j, q.k]
    };
    Ok(Goals {
        takes_joint,
        takes_pose,
        q_step,
        q_stiction,
        p_d,
        p_stiction,
        r_d: quat(r),
        r_stiction: quat(r_stiction),
    })
}

/// The contact phase's plan for a law that takes pose goals: the table
/// under the task move's goal, pressing with `push_force` N, clear of the
/// run's earlier joint goals.
pub fn contact_plan(
    model: &Model,
    system: &SystemConfig,
    home: &[f64],
    g: &Goals,
    push_force: f64,
) -> Result<Option<crate::contact_phase::Plan>> {
    if !g.takes_pose {
        return Ok(None);
    }
    let [w, i, j, k] = g.r_d;
    let start = model::math::Isometry3::from_parts(
        g.p_d.into(),
        model::math::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, i, j, k)),
    );
    let mut before = vec![home.to_vec()];
    if g.takes_joint {
        before.push(g.q_step.clone());
        before.push(g.q_stiction.clone());
    }
    let near = if g.takes_joint {
        &g.q_stiction
    } else {
        &before[0]
    };
    Ok(Some(crate::contact_phase::Plan::new(
        model, system, &start, push_force, &before, near,
    )?))
}

/// The scenario of goals `g` on `model` (push: `push_force` N), ending
/// with the contact phase of `contact` at 18.2 s when given.
pub fn phases(
    model: &Model,
    g: &Goals,
    push_force: f64,
    contact: Option<&crate::contact_phase::Plan>,
) -> Result<Scenario> {
    let n = model.nq();
    let frame = &model.frames()[model.end_frame().0].name;
    let p = |v: Vector3| [v.x, v.y, v.z];
    let mut step = Phase::new("joint step", STEP_AT_NS);
    let mut task = Phase::new("task move", TASK_AT_NS);
    if g.takes_joint {
        step = step.with(Input::joint(STEP_AT_NS, &g.q_step)?);
    }
    if g.takes_pose {
        task = task.with(Input::pose(TASK_AT_NS, p(g.p_d), g.r_d, n)?);
    }
    let push = Phase::new("push", PUSH_AT_NS).with(Input::push(
        PUSH_AT_NS,
        frame,
        [push_force, 0.0, 0.0],
        PUSH_FOR_NS,
    )?);
    let stiction = Phase::new("stiction", STICTION_AT_NS).with(if g.takes_joint {
        Input::joint(STICTION_AT_NS, &g.q_stiction)?
    } else {
        Input::pose(STICTION_AT_NS, p(g.p_stiction), g.r_stiction, n)?
    });
    let mut all = vec![Phase::new("hold", 0), step, stiction, task, push];
    let end = match contact {
        None => END_NS,
        Some(plan) => {
            all.push(plan.phase(END_NS, n)?);
            END_NS + plan.length_ns()
        }
    };
    Scenario::new(all, end)
}

/// Figures of the trace points from `t0` to `t_end` (s, the phase), for a
/// joint goal `goal` from `start`.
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
    r: &Reader<'_>,
    trace: &[Trace],
    p0: Vector3,
    p_d: Vector3,
    t0: f64,
    t_end: f64,
) -> PhaseResult {
    let pts: Vec<&Trace> = trace.iter().filter(|p| p.t >= t0 && p.t <= t_end).collect();
    let pos: Vec<(f64, Vector3)> = pts
        .iter()
        .map(|p| (p.t, r.pose(&p.q).translation.vector))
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

fn s(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// Configured stiffness along x at `q`: K_tp,x for a pose law; a joint
/// law's joint stiffness K_p seen at the end frame, 1 / (J K_p⁻¹ Jᵀ)_xx.
fn k_configured(r: &Reader<'_>, q: &[f64], joint_only: bool) -> Result<f64> {
    let params = r.system.controller.validate(r.model)?;
    if !joint_only {
        return Ok(params.ktp[(0, 0)]);
    }
    let (_, jac) = crate::contact_phase::end_frame_at(
        r.model,
        &mut model::Data::new(r.model),
        &model::math::JointVector::from_column_slice(q),
    );
    let kp_inv = params
        .kp
        .clone()
        .try_inverse()
        .unwrap_or_else(|| params.kp.clone());
    let c = &jac * kp_inv * jac.transpose();
    Ok(1.0 / c[(0, 0)])
}

/// The stiction phase's figures: a joint step's, with the end frame's
/// static error too, or a pose step's.
fn stiction(r: &Reader<'_>, trace: &[Trace], g: &Goals) -> Result<PhaseResult> {
    let here = r.q_at(STICTION_AT_NS)?;
    let (t0, t_end) = (s(STICTION_AT_NS), s(TASK_AT_NS));
    if !g.takes_joint {
        let from = r.pose(&here).translation.vector;
        return Ok(task_phase(r, trace, from, g.p_stiction, t0, t_end));
    }
    let mut p = joint_phase(trace, &here, &g.q_stiction, t0, t_end);
    let goal = r.pose(&g.q_stiction).translation.vector;
    let tail: Vec<f64> = trace
        .iter()
        .filter(|p| p.t >= t_end - 0.5 && p.t <= t_end)
        .map(|p| (r.pose(&p.q).translation.vector - goal).norm())
        .collect();
    p.static_pos = tail.iter().sum::<f64>() / tail.len().max(1) as f64;
    Ok(p)
}

/// Runs the scenario under `law` for the robot `robot` names.
pub fn run_law(robot: &TargetArgs, law: &str) -> Result<LawResult> {
    let pkg = robot.package()?;
    let model = system::config::package_model(&pkg)?;
    let base = system::config::package_config(&pkg, &model)?;
    // The laws are compared on their answer to a step: goals go to the law
    // as steps, not through the trajectory generator.
    let over = format!("[controller]\nlaw = {law:?}\n[controller.trajectory]\nenabled = false\n");
    let mut system = system::config::load_str_over(&over, &format!("--laws {law}"), &model, &base)?;
    let g = goals(&model, &system, &pkg.robot.home, &pkg.demo)?;
    let plan = contact_plan(&model, &system, &pkg.robot.home, &g, pkg.demo.push_force)?;
    if let Some(plan) = &plan {
        system =
            system::config::load_str_over(&plan.scene, "the comparison's table", &model, &system)?;
    }
    let sc = phases(&model, &g, pkg.demo.push_force, plan.as_ref())?;
    let target = Target {
        robot,
        system: &system,
        output: None,
        hal: system::HalChoice::Sim,
        fifo: None,
        mlock: false,
    };
    let out = scenario::run(&model, &sc, &target, &mut 0)?;
    let r = Reader::new(&model, &system, &out);
    r.check_goals()?;
    let trace = r.trace(5 * MS);
    let joint_step = match g.takes_joint {
        true => {
            let start = r.q_at(STEP_AT_NS)?;
            let (t0, t1) = (s(STEP_AT_NS), s(STICTION_AT_NS));
            Some(joint_phase(&trace, &start, &g.q_step, t0, t1))
        }
        false => None,
    };
    let task_move = match g.takes_pose {
        true => {
            let p0 = r.pose_at(TASK_AT_NS)?.translation.vector;
            let (t0, t1) = (s(TASK_AT_NS), s(PUSH_AT_NS));
            Some(task_phase(&r, &trace, p0, g.p_d, t0, t1))
        }
        false => None,
    };
    let (contact, contact_trace) = match &plan {
        None => (None, Vec::new()),
        Some(plan) => {
            let f = crate::contact_phase::figures(&r, plan, END_NS)?;
            let trace = r
                .contact_forces(END_NS, END_NS + plan.length_ns())
                .into_iter()
                .step_by(5)
                .map(|(t, f)| (t, f.z))
                .collect();
            (Some(f), trace)
        }
    };
    let before = r.pose_at(PUSH_AT_NS)?.translation.vector;
    let q_push = r.q_at(PUSHED_AT_NS)?;
    let pushed = r.pose(&q_push).translation.vector;
    Ok(LawResult {
        law: law.to_string(),
        hold_drift: r.drift(HOLD_FROM_NS, STEP_AT_NS)?,
        joint_step,
        task_move,
        k_apparent: pkg.demo.push_force / (pushed.x - before.x),
        k_configured: k_configured(&r, &q_push, g.takes_joint && !g.takes_pose)?,
        release_error: (r.pose_at(END_NS)?.translation.vector - before).norm(),
        stiction: stiction(&r, &trace, &g)?,
        stiction_joint: g.takes_joint,
        contact,
        contact_trace,
        trace,
        times: (s(sc.end_ns), out.wall_s),
    })
}

/// The comparison's plot (SVG): per law, the largest joint error against
/// a joint goal and the largest commanded torque, against simulated time.
pub fn plot(rs: &[LawResult]) -> anyhow::Result<String> {
    let mut err = Vec::new();
    let mut tau = Vec::new();
    let mut table = Vec::new();
    for (k, r) in rs.iter().enumerate() {
        if !r.contact_trace.is_empty() {
            table.push(crate::plot::Series {
                label: format!("{} table force F_z", r.law),
                color: crate::plot::color(k),
                points: r.contact_trace.clone(),
                dashed: false,
            });
        }
        // Largest joint error against the joint goal (where there is one).
        err.push(crate::plot::Series {
            label: format!("{} max |q - q_d|", r.law),
            color: crate::plot::color(k),
            points: r
                .trace
                .iter()
                .filter(|p| p.q_d.iter().all(|v| v.is_finite()))
                .map(|p| {
                    (
                        p.t,
                        p.q.iter()
                            .zip(&p.q_d)
                            .map(|(a, b)| (a - b).abs())
                            .fold(0.0, f64::max),
                    )
                })
                .collect(),
            dashed: false,
        });
        tau.push(crate::plot::Series {
            label: format!("{} max |tau_c|", r.law),
            color: crate::plot::color(k),
            points: r
                .trace
                .iter()
                .map(|p| (p.t, p.tau_c.iter().map(|v| v.abs()).fold(0.0, f64::max)))
                .collect(),
            dashed: false,
        });
    }
    let mut panels = vec![
        crate::plot::Panel {
            title: "largest joint error against a joint goal".into(),
            y_label: "rad".into(),
            series: err,
        },
        crate::plot::Panel {
            title: "largest commanded joint torque".into(),
            y_label: "Nm".into(),
            series: tau,
        },
    ];
    if !table.is_empty() {
        panels.push(crate::plot::Panel {
            title: "contact: the table's force along z (approach, press, slide, lift off)".into(),
            y_label: "N".into(),
            series: table,
        });
    }
    crate::plot::svg(
        "pliant compare: hold, joint step, task move, push and release, stiction, contact",
        "simulated time [s]",
        &panels,
        &[],
    )
}
