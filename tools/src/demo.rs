//! `pliant demo`: the whole system as separate processes, in lockstep,
//! through its phases, each checked against a bound it prints.
//!
//! Phases ([`scenario()`], run by the scenario engine, [`system::scenario`]):
//! hold under gravity → joint-space step → a joint step with the friction
//! observer on → the same size of step with it off → task-space move →
//! push and release. Every input is scheduled at a fixed device time and
//! every figure read at one, so two runs print the same figures to the
//! last digit. The goals come from the robot package's home pose and its
//! `[demo]` table (computed before the run: the joint steps come while a
//! joint goal is in force, so each starts where the last one left the
//! arm), the bounds from its gains and plant, so the same demo runs on any
//! arm. At 1 kHz:
//!
//! | device time, s | input | figures read |
//! |---|---|---|
//! | 0.2 .. 2.2 | none: the controller holds its start pose | `hold_drift` |
//! | 2.2 | joint goal home + `demo.joint_step` | `step_err`, `step_ratio` at 6.2 |
//! | 6.2 | joint goal: that ± `demo.observer_step` (+ even, − odd joints) | `obs_err`, `obs_ratio` at 10.2 |
//! | 10.2 | the friction observer off (`[gains] kl = 0.0`, a scheduled change) | |
//! | 12.7 | joint goal: the joint step's again | `obs_off_err` against `obs_on_err` at 16.7 |
//! | 16.7 | the observer on again (the start configuration) | |
//! | 19.2 | pose goal: the end frame at the joint step's goal, moved by `demo.task_move` | `task_pos_err`, `task_rot_err` at 23.2 |
//! | 23.2 | push `demo.push_force` N along world x on the end frame, 2 s | `push_dx`, `push_k_ratio` at 25.0; `release_err` at 30.2 |
//!
//! A change's step waits out the change's longest blend (2.01 s at
//! 1 kHz). `pliant sim batch` runs the first three phases and then the
//! task move and the push at once ([`phases`]). The bounds: the friction
//! observer's static bound F_s / (K_r K_l K_lp) plus five encoder quanta
//! per joint, carried to the end frame through the Jacobian for task
//! figures; the apparent push stiffness within 0.7..1.3 of the configured
//! K_tp,x (of what an arm of fewer than 6 joints realises of it,
//! [`push_stiffness`]); with the observer off, a larger motor-side static
//! error than with it on.

use anyhow::{Result, bail};
use controller_node::{MAX_BLEND_PERIODS, MIN_BLEND_PERIODS};
use model::Model;
use model::math::{Isometry3, Vector3};

use system::TargetArgs;
use system::scenario::{self, Input, MS, Metric, Phase, Reader, Scenario, Target};

pub use system::scenario::observer_bound;
pub use system::session::Trace;

/// Start of the hold window, ns of device time.
pub const HOLD_FROM_NS: u64 = 200 * MS;
/// The joint step, ns.
pub const STEP_AT_NS: u64 = 2_200 * MS;
/// The observer's step (observer on), ns.
pub const OBS_AT_NS: u64 = 6_200 * MS;
/// How long a step is given to settle before its figures, ns.
pub const SETTLE_NS: u64 = 4_000 * MS;
/// The end of the observer-on step: the batch's task move, the demo's
/// observer off, ns.
pub const OBS_END_NS: u64 = OBS_AT_NS + SETTLE_NS;
/// The batch's push, ns.
pub const BATCH_PUSH_AT_NS: u64 = OBS_END_NS + SETTLE_NS;
/// How long the push lasts, ns.
pub const PUSH_FOR_NS: u64 = 2_000 * MS;
/// Where the pushed pose is read, after the push began, ns.
pub const PUSHED_AFTER_NS: u64 = 1_800 * MS;
/// Where the release is read, after the push began (5 s after it ends), ns.
pub const RELEASED_AFTER_NS: u64 = 7_000 * MS;
/// The batch's end, ns.
pub const BATCH_END_NS: u64 = BATCH_PUSH_AT_NS + RELEASED_AFTER_NS;
/// Spacing of a trace's points, ns of device time.
pub const TRACE_EVERY_NS: u64 = 5 * MS;

/// What the demo printed and decided.
pub struct DemoResult {
    /// Every figure, in phase order.
    pub metrics: Vec<Metric>,
    /// One point per [`TRACE_EVERY_NS`] of device time.
    pub trace: Vec<Trace>,
    /// Controller compute time per period, ns (wall-clock: differs per run).
    pub compute_ns: Vec<u64>,
    /// Where each phase begins: simulated time (s) and name, for the plot.
    pub phases: Vec<(f64, String)>,
    /// The scenario's end, s of device time.
    pub sim_time: f64,
    /// The run's wall-clock seconds (start to stop).
    pub wall_time: f64,
    /// Periods the HAL gave up waiting for the controller (0: the figures
    /// are those of every other run).
    pub hal_misses: u64,
    /// A real-time run's HAL clock less the plant's, ms (the log reads the
    /// truth on the HAL's clock); 0 in lockstep.
    pub clock_offset_ms: f64,
}

/// The demo's joint goals, from the home pose and `[demo]` table.
struct Goals {
    q_step: Vec<f64>,
    q_obs: Vec<f64>,
}

fn goals(model: &Model, home: &[f64], spec: &robots::DemoSection) -> Result<Goals> {
    let n = model.nq();
    if home.len() != n || spec.joint_step.len() != n {
        bail!(
            "the package's home ({}) and demo.joint_step ({}) need one value per joint ({n})",
            home.len(),
            spec.joint_step.len()
        );
    }
    let q_step: Vec<f64> = (0..n).map(|i| home[i] + spec.joint_step[i]).collect();
    let q_obs: Vec<f64> = (0..n)
        .map(|i| {
            let s = if i % 2 == 0 { 1.0 } else { -1.0 };
            q_step[i] + s * spec.observer_step
        })
        .collect();
    Ok(Goals { q_step, q_obs })
}

/// The end frame's pose at `q`.
fn pose(model: &Model, q: &[f64]) -> Isometry3 {
    let mut data = model::Data::new(model);
    model::forward_kinematics(
        model,
        &mut data,
        &model::math::JointVector::from_column_slice(q),
    );
    model::frame_placement(model, &data, model.end_frame())
}

fn max(v: impl IntoIterator<Item = f64>) -> f64 {
    v.into_iter().fold(0.0, f64::max)
}

/// The hold, the joint step and the observer's step with the observer on:
/// the phases the batch and the demo share, ending at [`OBS_END_NS`].
fn joint_phases(g: &Goals) -> Result<Vec<Phase>> {
    Ok(vec![hold(), joint_step(g)?, observer(g)?])
}

/// `pliant sim batch`'s phases for `model` from its package's home pose
/// and `[demo]` table: hold, joint step, observer step, then the task
/// move from the observer step's goal at [`OBS_END_NS`] and the push at
/// [`BATCH_PUSH_AT_NS`]; the run ends at [`BATCH_END_NS`].
pub fn phases(model: &Model, home: &[f64], spec: &robots::DemoSection) -> Result<Vec<Phase>> {
    let g = goals(model, home, spec)?;
    let mut all = joint_phases(&g)?;
    all.push(task_move(model, spec.task_move, &g.q_obs, OBS_END_NS)?);
    all.push(push(model, spec.push_force, BATCH_PUSH_AT_NS)?);
    Ok(all)
}

/// The demo's scenario: hold, joint step, observer step; the friction
/// observer off (K_l = 0 from [`OBS_END_NS`]) and, once the change's
/// longest blend at control
/// period `dt` (s) is over, the step back to the joint step's goal,
/// settled [`SETTLE_NS`]: its motor-side static error against the
/// observer-on step's; the observer on again, and after its blend the task
/// move from the joint step's goal and the push; with `contact`, once the
/// release is read, the contact phase ([`crate::contact_phase`]) from the
/// task move's goal, where the release left the arm.
pub fn scenario(
    model: &Model,
    home: &[f64],
    spec: &robots::DemoSection,
    dt: f64,
    contact: Option<&crate::contact_phase::Plan>,
) -> Result<Scenario> {
    let g = goals(model, home, spec)?;
    let blend_ns = (f64::from(MAX_BLEND_PERIODS + MIN_BLEND_PERIODS) * dt * 1e9) as u64;
    // The longest blend and 0.4 s, in whole tenths of a second.
    let wait = (blend_ns + 400 * MS).div_ceil(100 * MS) * 100 * MS;
    let off_end = OBS_END_NS + wait + SETTLE_NS;
    let task_at = off_end + wait;
    let push_at = task_at + SETTLE_NS;
    let mut all = joint_phases(&g)?;
    all.push(observer_off(&g, OBS_END_NS + wait, off_end)?);
    all.push(Phase::new("observer on", off_end).with(Input::change(off_end, "")));
    all.push(task_move(model, spec.task_move, &g.q_step, task_at)?);
    all.push(push(model, spec.push_force, push_at)?);
    let released = push_at + RELEASED_AFTER_NS;
    match contact {
        None => Scenario::new(all, released),
        Some(plan) => {
            all.push(plan.phase(released, model.nq())?);
            Scenario::new(all, released + plan.length_ns())
        }
    }
}

/// Where the demo's task move puts the end frame, and with it where its
/// contact phase begins: the joint step's pose moved by `demo.task_move`,
/// same orientation (for an arm of fewer than 6 joints, the pose it can
/// take nearest to that).
pub fn task_goal(model: &Model, home: &[f64], spec: &robots::DemoSection) -> Result<Isometry3> {
    let g = goals(model, home, spec)?;
    Ok(moved(model, &g.q_step, spec.task_move))
}

/// The end frame at joint positions `from` (rad) moved by `by` (m, world
/// axes), same orientation. An arm of fewer than 6 joints cannot, in
/// general, move its end frame and keep its orientation: for it, the
/// pose it can take nearest to that
/// ([`crate::contact_phase::reachable`]), as in the contact phase.
pub(crate) fn moved(model: &Model, from: &[f64], by: [f64; 3]) -> Isometry3 {
    let x = pose(model, from);
    let p = x.translation.vector + Vector3::new(by[0], by[1], by[2]);
    let r = if model.nq() < 6 {
        crate::contact_phase::reachable(model, from, p, &x.rotation).1
    } else {
        x.rotation
    };
    Isometry3::from_parts(p.into(), r)
}

/// The contact phase's plan for the package's demo (a table under the task
/// move's goal, pressing with `demo.push_force`), and the system with its
/// table in the scene.
pub fn contact_plan(
    model: &Model,
    system: &system::config::SystemConfig,
    home: &[f64],
    spec: &robots::DemoSection,
) -> Result<(crate::contact_phase::Plan, system::config::SystemConfig)> {
    let start = task_goal(model, home, spec)?;
    let g = goals(model, home, spec)?;
    // In the order the arm takes them: the observer-off phase steps back.
    let before = [home.to_vec(), g.q_step.clone(), g.q_obs, g.q_step.clone()];
    let plan = crate::contact_phase::Plan::new(
        model,
        system,
        &start,
        spec.push_force,
        &before,
        &g.q_step,
    )?;
    let with_table = system::config::load_str_over(&plan.scene, "the demo's table", model, system)?;
    Ok((plan, with_table))
}

fn hold() -> Phase {
    Phase::new("hold", 0).measuring(|r| {
        let drift = r.drift(HOLD_FROM_NS, STEP_AT_NS)?;
        Ok(vec![
            Metric::new(
                "hold",
                "hold_drift",
                "max link drift over 2 s",
                "rad",
                drift,
            )
            .at_most(1e-3),
        ])
    })
}

fn joint_step(g: &Goals) -> Result<Phase> {
    let q_d = g.q_step.clone();
    Ok(Phase::new("joint step", STEP_AT_NS)
        .with(Input::joint(STEP_AT_NS, &q_d)?)
        .measuring(move |r| {
            let b = r.static_bound()?;
            let q = r.q_at(STEP_AT_NS + SETTLE_NS)?;
            let err: Vec<f64> = (0..r.n()).map(|i| (q[i] - q_d[i]).abs()).collect();
            Ok(vec![
                Metric::new(
                    "joint step",
                    "step_err",
                    "max |q - q_d|",
                    "rad",
                    max(err.clone()),
                )
                .at_most(max(b.clone())),
                Metric::new(
                    "joint step",
                    "step_ratio",
                    "max |q - q_d| / (F_s/(Kr Kl Klp) + noise)",
                    "",
                    max(err.iter().zip(&b).map(|(e, b)| e / b)),
                )
                .at_most(1.0),
            ])
        }))
}

fn observer(g: &Goals) -> Result<Phase> {
    Ok(Phase::new("observer", OBS_AT_NS)
        .with(Input::joint(OBS_AT_NS, &g.q_obs)?)
        .measuring(|r| {
            let b = r.static_bound()?;
            let e = r.motor_error(OBS_END_NS)?;
            Ok(vec![
                Metric::new(
                    "observer",
                    "obs_err",
                    "observer on: max |θ_n - θ|",
                    "rad",
                    max(e.clone()),
                ),
                Metric::new(
                    "observer",
                    "obs_ratio",
                    "observer on: max |θ_n - θ| / (F_s/(Kr Kl Klp) + noise)",
                    "",
                    max(e.iter().zip(&b).map(|(e, b)| e / b)),
                )
                .at_most(1.0),
            ])
        }))
}

/// K_l = 0 at the phase's start, the step back to the joint step's goal
/// at `step_at`, its motor-side error at `end` against the observer-on
/// step's at [`OBS_END_NS`].
fn observer_off(g: &Goals, step_at: u64, end: u64) -> Result<Phase> {
    Ok(Phase::new("observer off", OBS_END_NS)
        .with(Input::change(OBS_END_NS, "[gains]\nkl = 0.0\n"))
        .with(Input::joint(step_at, &g.q_step)?)
        .measuring(move |r| {
            let on = max(r.motor_error(OBS_END_NS)?);
            let off = max(r.motor_error(end)?);
            Ok(vec![
                Metric::new(
                    "observer",
                    "obs_off_err",
                    "observer off: max |θ_n - θ|",
                    "rad",
                    off,
                )
                .at_least(on),
                Metric::new(
                    "observer",
                    "obs_on_err",
                    "observer on: max |θ_n - θ|",
                    "rad",
                    on,
                )
                .at_most(off),
            ])
        }))
}

/// A pose goal at `at`: [`moved`] from joint goal `from` by `by`; its
/// error after [`SETTLE_NS`].
fn task_move(model: &Model, by: [f64; 3], from: &[f64], at: u64) -> Result<Phase> {
    let x_d = moved(model, from, by);
    let (p_d, r_d) = (x_d.translation.vector, x_d.rotation);
    let q = r_d.quaternion();
    let n = model.nq();
    let goal = Input::pose(at, [p_d.x, p_d.y, p_d.z], [q.w, q.i, q.j, q.k], n)?;
    Ok(Phase::new("task move", at).with(goal).measuring(move |r| {
        let q = r.q_at(at + SETTLE_NS)?;
        let x = r.pose(&q);
        // The friction bound carried to the frame: Σ_j |J_j| b_j.
        let (b_lin, b_ang) = r.frame_bound(&q, &r.static_bound()?);
        let e_pos = (x.translation.vector - p_d).norm();
        let e_rot = (x.rotation * r_d.inverse()).angle();
        Ok(vec![
            Metric::new("task move", "task_pos_err", "|p - p_d|", "m", e_pos).at_most(b_lin),
            Metric::new(
                "task move",
                "task_rot_err",
                "orientation error",
                "rad",
                e_rot,
            )
            .at_most(b_ang),
        ])
    }))
}

/// `force` N along world x on the end frame from `at` for [`PUSH_FOR_NS`];
/// the apparent stiffness [`PUSHED_AFTER_NS`] in, the return
/// [`RELEASED_AFTER_NS`] after `at`.
fn push(model: &Model, force: f64, at: u64) -> Result<Phase> {
    let frame = &model.frames()[model.end_frame().0].name;
    Ok(Phase::new("push", at)
        .with(Input::push(at, frame, [force, 0.0, 0.0], PUSH_FOR_NS)?)
        .measuring(move |r| {
            let q = r.q_at(at)?;
            let before = r.pose(&q).translation.vector;
            let (b_lin, _) = r.frame_bound(&q, &r.static_bound()?);
            let dx = r.pose_at(at + PUSHED_AFTER_NS)?.translation.vector.x - before.x;
            let ktp = r.system.controller.validate(r.model)?.ktp;
            let k_cfg = push_stiffness(r.model, &q, &ktp);
            let back = r.pose_at(at + RELEASED_AFTER_NS)?.translation.vector;
            let what = "apparent stiffness / configured Ktp_x";
            Ok(vec![
                Metric::new("push", "push_dx", "x displacement after 1.8 s", "m", dx),
                Metric::new("push", "push_k_ratio", what, "", force / dx / k_cfg)
                    .at_least(0.7)
                    .at_most(1.3),
                Metric::new(
                    "release",
                    "release_err",
                    "|p - p_before| after release",
                    "m",
                    (back - before).norm(),
                )
                .at_most(b_lin),
            ])
        }))
}

/// The stiffness along world x the task law's `ktp` (6×6, translation
/// then rotation) gives the end frame at `q`, N/m
/// ([`realized_stiffness`] along x).
pub fn push_stiffness(model: &Model, q: &[f64], ktp: &model::math::Matrix6) -> f64 {
    realized_stiffness(model, q, ktp, 0)
}

/// The stiffness along task axis `axis` (0..3: world x, y, z) the task
/// law's `ktp` (6×6, translation then rotation) gives the end frame at
/// `q`, N/m: K_tp's own entry for an arm of 6 joints or more, which can
/// move its end frame along every task axis; for fewer, what the arm can
/// realise of it. A static force f on the end frame moves the joints by
/// δq = (Jᵀ K J)⁻¹ Jᵀ f (Jᵀ K J is n×n and invertible for a J of full
/// rank n < 6), so the frame moves δx = J δq: the stiffness is
/// 1 / (e_aᵀ J (Jᵀ K J)⁻¹ Jᵀ e_a), what the arm's other axes leave of
/// K_tp,aa once they give way.
pub fn realized_stiffness(
    model: &Model,
    q: &[f64],
    ktp: &model::math::Matrix6,
    axis: usize,
) -> f64 {
    let n = model.nq();
    if n >= 6 {
        return ktp[(axis, axis)];
    }
    let (_, j) = crate::contact_phase::end_frame_at(
        model,
        &mut model::Data::new(model),
        &model::math::JointVector::from_column_slice(q),
    );
    let jkj = j.transpose() * ktp * &j;
    let Some(inv) = jkj.try_inverse() else {
        return ktp[(axis, axis)];
    };
    let c = &j * inv * j.transpose();
    1.0 / c[(axis, axis)]
}

/// Whether the demo behind `hal` runs without its observer-off phases
/// ([`phases`], as `pliant sim batch`): behind a Franka arm, which adds its
/// own friction compensation to every torque. K_l = 0 takes away the law's
/// only feedback of the motor's position (the friction observer), and
/// with the arm's friction compensated nothing else holds the motor: in
/// the emulated Panda's runs joint 2 drifted past its limit (a
/// `joint_reflex`) or the task move's goal lay 0.22 m from the nominal
/// pose. What the comparison shows, the friction the observer takes, the
/// robot has already taken. Not a phase to run on an arm.
pub fn real_arm_phases(hal: system::HalChoice) -> bool {
    hal == system::HalChoice::FrankaEmulated
}

/// Runs the demo for the robot and namespace `robot` names, through the
/// HAL `hal` names: [`system::HalChoice::Sim`] in lockstep, an emulated
/// vendor arm in real time through its backend.
/// `fifo`, `mlock`: SCHED_FIFO priority and mlockall of its processes in
/// real time.
pub fn run(
    robot: &TargetArgs,
    hal: system::HalChoice,
    fifo: Option<u8>,
    mlock: bool,
) -> Result<DemoResult> {
    let pkg = robot.package()?;
    let model = system::config::package_model(&pkg)?;
    let mut system = system::config::package_config(&pkg, &model)?;
    // The phases measure the law's answer to a step (static error, the
    // observer's effect, the push's stiffness): goals go to the law as
    // steps, not through the trajectory generator.
    system.controller.trajectory.enabled = false;
    let sc = if real_arm_phases(hal) {
        Scenario::new(phases(&model, &pkg.robot.home, &pkg.demo)?, BATCH_END_NS)?
    } else {
        let (plan, with_table) = contact_plan(&model, &system, &pkg.robot.home, &pkg.demo)?;
        system = with_table;
        scenario(
            &model,
            &pkg.robot.home,
            &pkg.demo,
            system.plant.control_period,
            Some(&plan),
        )?
    };
    let target = Target {
        robot,
        system: &system,
        output: None,
        hal,
        fifo,
        mlock,
    };
    let out = scenario::run(&model, &sc, &target, &mut 0)?;
    let r = Reader::new(&model, &system, &out);
    Ok(DemoResult {
        metrics: sc.measure(&r)?,
        trace: r.trace(TRACE_EVERY_NS),
        compute_ns: r.compute_ns(),
        phases: sc.marks(),
        sim_time: sc.end_ns as f64 * 1e-9,
        wall_time: out.wall_s,
        hal_misses: out.hal_misses,
        clock_offset_ms: out.log.clock_offset_ns() as f64 * 1e-6,
    })
}

/// Percentile (0..=100) of `v` (sorted in place).
pub fn percentile(v: &mut [u64], p: f64) -> u64 {
    if v.is_empty() {
        return 0;
    }
    v.sort_unstable();
    let idx = ((p / 100.0) * (v.len() - 1) as f64).round() as usize;
    v[idx]
}

/// The lines of a table of `m`: one per bound, (`<=` or `>=`, the bound,
/// met); none for a figure without a bound.
pub fn checks(m: &Metric) -> Vec<(&'static str, f64, bool)> {
    let mut out = Vec::new();
    if let Some(min) = m.min {
        out.push((">=", min, !m.value.is_nan() && m.value >= min));
    }
    if let Some(max) = m.max {
        out.push(("<=", max, !m.value.is_nan() && m.value <= max));
    }
    out
}

/// Context for errors of the demo's own checks.
pub fn describe(m: &Metric, op: &str, bound: f64) -> String {
    format!(
        "{} {} {:.4e} {op} {bound:.4e} {}",
        m.phase, m.what, m.value, m.unit
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_demo_shares_the_batch_joint_phases_and_adds_the_observer_off() {
        let pkg = robots::Package::gen3();
        let model = Model::from_package(&pkg).unwrap();
        let sc = scenario(&model, &pkg.robot.home, &pkg.demo, 0.001, None).unwrap();
        let names: Vec<&str> = sc.phases.iter().map(|p| p.name).collect();
        assert_eq!(
            names,
            [
                "hold",
                "joint step",
                "observer",
                "observer off",
                "observer on",
                "task move",
                "push"
            ]
        );
        let s = sc.schedules(7).unwrap();
        let at = |v: Vec<u64>| v.into_iter().map(|t| t / (100 * MS)).collect::<Vec<_>>();
        // Each change's step waits out the longest blend (2.01 s at 1 kHz).
        let goals: Vec<u64> = s.setpoints.iter().map(|e| e.at_device_time_ns).collect();
        assert_eq!(at(goals), [22, 62, 127, 192]);
        let changes: Vec<u64> = s.changes.iter().map(|e| e.at_device_time_ns).collect();
        assert_eq!(at(changes), [102, 167]);
        assert_eq!(s.changes[1].controller, "");
        assert_eq!(s.wrenches[0].at_device_time_ns, 23_200 * MS);
        assert_eq!(sc.end_ns, 30_200 * MS);
        // At 2 ms the blend is twice as long.
        let slow = scenario(&model, &pkg.robot.home, &pkg.demo, 0.002, None).unwrap();
        let slow: Vec<u64> = slow
            .schedules(7)
            .unwrap()
            .setpoints
            .iter()
            .map(|e| e.at_device_time_ns)
            .collect();
        assert_eq!(at(slow), [22, 62, 147, 232]);
        let batch = Scenario::new(
            phases(&model, &pkg.robot.home, &pkg.demo).unwrap(),
            BATCH_END_NS,
        )
        .unwrap();
        let s = batch.schedules(7).unwrap();
        let goals: Vec<u64> = s.setpoints.iter().map(|e| e.at_device_time_ns).collect();
        assert_eq!(at(goals), [22, 62, 102]);
        assert_eq!(s.wrenches[0].at_device_time_ns, 14_200 * MS);
        assert!(s.changes.is_empty());
        assert_eq!(BATCH_END_NS, 21_200 * MS);
    }

    #[test]
    fn every_phase_measures_a_still_run() {
        let pkg = robots::Package::gen3();
        let model = Model::from_package(&pkg).unwrap();
        let system = system::config::package_config(&pkg, &model).unwrap();
        let sc = scenario(&model, &pkg.robot.home, &pkg.demo, 0.001, None).unwrap();
        let out = system::scenario::still_outcome(&sc, &pkg.robot.home, 100 * MS);
        let r = Reader::new(&model, &system, &out);
        let m = sc.measure(&r).unwrap();
        let names: Vec<&str> = m.iter().map(|m| m.name).collect();
        assert_eq!(
            names,
            [
                "hold_drift",
                "step_err",
                "step_ratio",
                "obs_err",
                "obs_ratio",
                "obs_off_err",
                "obs_on_err",
                "task_pos_err",
                "task_rot_err",
                "push_dx",
                "push_k_ratio",
                "release_err"
            ]
        );
        // The arm never left home: no drift, the joint step's whole size
        // as its error.
        assert_eq!(m[0].value, 0.0);
        assert!(m[0].ok());
        assert!((m[1].value - 0.3).abs() < 1e-12, "{:?}", m[1]);
        assert!(!m[1].ok());
        let trace = r.trace(TRACE_EVERY_NS);
        assert_eq!(trace.len(), 303);
        assert!(trace[0].q_d[0].is_nan());
        assert_eq!(
            trace[22].q_d,
            goals(&model, &pkg.robot.home, &pkg.demo).unwrap().q_step
        );
        assert_eq!(sc.marks().len(), 7);
    }

    /// The contact phase follows the release: a table under the task
    /// move's goal that no earlier pose's sphere comes near, the press's
    /// goal its force's offset below touching, and a still run (the arm at
    /// home, never reaching the table) touches nothing and so fails the
    /// press.
    #[test]
    fn the_contact_phase_follows_the_release_over_a_table_the_arm_has_not_touched() {
        let pkg = robots::Package::gen3();
        let model = Model::from_package(&pkg).unwrap();
        let base = system::config::package_config(&pkg, &model).unwrap();
        let (plan, system) = contact_plan(&model, &base, &pkg.robot.home, &pkg.demo).unwrap();
        assert_eq!(system.plant.scene.obstacle.len(), 1);
        assert_eq!(system.plant.scene.obstacle[0].name, "table");
        assert_eq!(plan.force, pkg.demo.push_force);
        assert!(plan.descent.is_empty(), "{:?}", plan.descent);
        let start = task_goal(&model, &pkg.robot.home, &pkg.demo).unwrap();
        assert!((start.translation.z - plan.z_touch - crate::contact_phase::GAP).abs() < 1e-12);
        let sc = scenario(&model, &pkg.robot.home, &pkg.demo, 0.001, Some(&plan)).unwrap();
        assert_eq!(sc.phases.last().unwrap().name, "contact");
        assert_eq!(sc.end_ns, 30_200 * MS + plan.length_ns());
        let s = sc.schedules(7).unwrap();
        let press = &s.setpoints[4];
        assert_eq!(press.at_device_time_ns, 30_200 * MS);
        let out = system::scenario::still_outcome(&sc, &pkg.robot.home, 100 * MS);
        let r = Reader::new(&model, &system, &out);
        let m = sc.measure(&r).unwrap();
        let get = |n: &str| m.iter().find(|m| m.name == n).unwrap();
        assert_eq!(get("contact_before").value, 0.0);
        assert!(get("contact_before").ok());
        assert_eq!(get("press_force").value, 0.0);
        assert!(!get("press_err").ok());
        assert!(!get("slide_min").ok());
        assert!(get("impact_peak").min.is_none() && get("slide_ripple").max.is_none());
    }

    #[test]
    fn a_figure_prints_a_line_per_bound() {
        let m = Metric::new("push", "k", "k", "", 1.5)
            .at_least(0.7)
            .at_most(1.3);
        assert_eq!(checks(&m), vec![(">=", 0.7, true), ("<=", 1.3, false)]);
        assert!(checks(&Metric::new("push", "dx", "dx", "m", 0.1)).is_empty());
        assert!(!checks(&Metric::new("p", "x", "x", "", f64::NAN).at_most(1.0))[0].2);
    }
}
