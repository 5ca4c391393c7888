//! `pliant demo`: the whole system as separate processes, in lockstep,
//! through five phases, each checked against a bound it prints.
//!
//! Phases: hold under gravity → joint-space step → task-space move → push
//! and release → friction observer off vs on. Time in the phases is the
//! plant's simulated time (from the truth samples), so the bounds do not
//! depend on how fast the machine runs the loop. The phases' sizes come from
//! the robot package's `[demo]` table and its home pose; the bounds from its
//! gains and plant (the friction observer's static bound), so the same demo
//! runs on any arm.

use std::time::{Duration, Instant};

use anyhow::Result;
use controller::ControllerConfig;
use model::math::{Jacobian, JointVector, Vector3};
use model::{Data, Model, ReferenceFrame, forward_kinematics, frame_jacobian, frame_placement};
use node::TimingMode;
use sim_plant::PlantParams;
use wire::{Setpoint, Wrench};

use system::SystemOptions;
use system::TargetArgs as RobotArgs;
use system::session::Session;

pub use system::session::Trace;

/// One line of the summary table.
#[derive(Debug, Clone)]
pub struct Check {
    /// Phase name.
    pub phase: String,
    /// What was measured.
    pub what: String,
    /// Measured value.
    pub value: f64,
    /// Bound it must meet.
    pub bound: f64,
    /// `true`: value <= bound; `false`: value >= bound.
    pub at_most: bool,
    /// Unit.
    pub unit: &'static str,
}

impl Check {
    /// Whether the bound is met.
    pub fn ok(&self) -> bool {
        if self.at_most {
            self.value <= self.bound
        } else {
            self.value >= self.bound
        }
    }
}

/// What the demo printed and decided.
pub struct DemoResult {
    /// Every check.
    pub checks: Vec<Check>,
    /// Recorded trace.
    pub trace: Vec<Trace>,
    /// Controller compute time per cycle, ns.
    pub compute_ns: Vec<u64>,
    /// Simulated seconds run.
    pub sim_time: f64,
    /// Wall-clock seconds.
    pub wall_time: f64,
    /// Where each phase begins: simulated time (s) and name, for the plot.
    pub phases: Vec<(f64, String)>,
}

/// Static friction bound of the observer per joint: F_s / (K_r K_l K_lp), rad.
pub fn observer_bound(
    cfg: &ControllerConfig,
    model: &Model,
    plant: &PlantParams,
) -> Result<Vec<f64>> {
    let p = cfg.validate(model)?;
    Ok((0..model.nq())
        .map(|i| plant.joint[i].breakaway / (p.kr[(i, i)] * p.kl[(i, i)] * p.klp[(i, i)]))
        .collect())
}

/// Run the demo for the robot and namespace `robot` names.
pub fn run(robot: &RobotArgs) -> Result<DemoResult> {
    let pkg = robot.package()?;
    let model = system::config::package_model(&pkg)?;
    let n = model.nq();
    let system = system::config::package_config(&pkg, &model)?;
    let cfg = system.controller;
    let plant_params = system.plant;
    let spec = pkg.demo.clone();
    let bound = observer_bound(&cfg, &model, &plant_params)?;
    // Sensor noise on θ: encoder quantum; add a margin of a few quanta.
    let noise: Vec<f64> = plant_params
        .joint
        .iter()
        .map(|j| 5.0 * j.position_resolution)
        .collect();

    let opts = SystemOptions {
        robot: robot.clone(),
        timing: TimingMode::Lockstep,
        config: None,
        law: None,
        pin: None,
        fifo: None,
        mlock: false,
        extra: system::session::lockstep_patience(),
        controller_cmd: None,
    };
    let scratch = tempfile::tempdir()?;
    let wall = Instant::now();
    let mut r = Session::start(&opts, robot, n, scratch.path())?;
    let mut checks = Vec::new();
    let mut check =
        |phase: &str, what: &str, value: f64, bound: f64, at_most: bool, unit: &'static str| {
            checks.push(Check {
                phase: phase.into(),
                what: what.into(),
                value,
                bound,
                at_most,
                unit,
            });
        };

    let mut phases: Vec<(f64, String)> = Vec::new();
    // 1. Hold under gravity.
    phases.push((r.t(), "hold".into()));
    r.advance(0.2)?;
    let q0: Vec<f64> = r.truth().q[..n].to_vec();
    r.goal = q0.clone();
    let t_hold = r.t();
    let mut drift: f64 = 0.0;
    while r.t() < t_hold + 2.0 {
        r.advance(0.01)?;
        let q = r.truth().q;
        drift = drift.max((0..n).map(|i| (q[i] - q0[i]).abs()).fold(0.0, f64::max));
    }
    check("hold", "max link drift over 2 s", drift, 1e-3, true, "rad");

    // 2. Joint-space step.
    phases.push((r.t(), "joint step".into()));
    let q_d: Vec<f64> = (0..n).map(|i| q0[i] + spec.joint_step[i]).collect();
    r.set(Setpoint::joint(&q_d, None)?, q_d.clone())?;
    r.advance(4.0)?;
    let q = r.truth().q;
    let (worst, ratio) = (0..n)
        .map(|i| {
            (
                (q[i] - q_d[i]).abs(),
                (q[i] - q_d[i]).abs() / (bound[i] + noise[i]),
            )
        })
        .fold((0.0, 0.0), |a: (f64, f64), b| (a.0.max(b.0), a.1.max(b.1)));
    check(
        "joint step",
        "max |q - q_d| / (F_s/(Kr Kl Klp) + noise)",
        ratio,
        1.0,
        true,
        "",
    );
    check(
        "joint step",
        "max |q - q_d|",
        worst,
        bound
            .iter()
            .zip(&noise)
            .map(|(a, b)| a + b)
            .fold(0.0, f64::max),
        true,
        "rad",
    );

    // 3. Task-space move from where the tool is, same orientation.
    phases.push((r.t(), "task move".into()));
    let frame = model.end_frame();
    let mut data = Data::new(&model);
    let tool_pose = |q: &[f64], data: &mut Data| {
        forward_kinematics(&model, data, &JointVector::from_column_slice(q));
        frame_placement(&model, data, frame)
    };
    let x0 = tool_pose(&r.truth().q[..n], &mut data);
    let [mx, my, mz] = spec.task_move;
    let p_d = x0.translation.vector + Vector3::new(mx, my, mz);
    let rq = x0.rotation.quaternion();
    r.set(
        Setpoint::pose([p_d.x, p_d.y, p_d.z], [rq.w, rq.i, rq.j, rq.k])?,
        vec![f64::NAN; n],
    )?;
    r.advance(4.0)?;
    let q_now = r.truth().q[..n].to_vec();
    let x = tool_pose(&q_now, &mut data);
    let mut jac = Jacobian::zeros(n);
    frame_jacobian(
        &model,
        &data,
        frame,
        ReferenceFrame::LocalWorldAligned,
        &mut jac,
    );
    // Friction bound carried to the tool: Σ_j |J_j| (bound_j + noise_j).
    let (mut b_lin, mut b_ang) = (0.0, 0.0);
    for j in 0..n {
        let c = jac.column(j);
        b_lin += Vector3::new(c[0], c[1], c[2]).norm() * (bound[j] + noise[j]);
        b_ang += Vector3::new(c[3], c[4], c[5]).norm() * (bound[j] + noise[j]);
    }
    let e_pos = (x.translation.vector - p_d).norm();
    let e_rot = (x.rotation * x0.rotation.inverse()).angle();
    check("task move", "|p - p_d|", e_pos, b_lin, true, "m");
    check("task move", "orientation error", e_rot, b_ang, true, "rad");

    // 4. Push along world x for 2 s, then release.
    phases.push((r.t(), "push".into()));
    let before = tool_pose(&r.truth().q[..n], &mut data).translation.vector;
    let force = spec.push_force;
    let frame_name = model.frames()[frame.0].name.clone();
    let w = Wrench::new(&frame_name, [force, 0.0, 0.0], [0.0; 3], 2_000_000_000)?;
    r.push(w)?;
    r.advance(1.8)?;
    let pushed = tool_pose(&r.truth().q[..n], &mut data).translation.vector;
    let dx = pushed.x - before.x;
    let k_app = force / dx;
    let k_cfg = cfg.validate(&model)?.ktp[(0, 0)];
    check(
        "push",
        "apparent stiffness / configured Ktp_x",
        k_app / k_cfg,
        0.7,
        false,
        "",
    );
    check(
        "push",
        "apparent stiffness / configured Ktp_x",
        k_app / k_cfg,
        1.3,
        true,
        "",
    );
    r.advance(2.2 + 3.0)?;
    let back = tool_pose(&r.truth().q[..n], &mut data).translation.vector;
    check(
        "release",
        "|p - p_before| after release",
        (back - before).norm(),
        b_lin,
        true,
        "m",
    );

    // 5. Friction observer off vs on: the same joint step, static motor-side error |θ_n - θ|.
    phases.push((r.t(), "observer off/on".into()));
    let mut static_err = Vec::new();
    for (label, extra) in [
        ("off", ["--friction-observer", "off"]),
        ("on", ["--friction-observer", "on"]),
    ] {
        r.restart_controller(&extra)?;
        r.last_status = None;
        r.wait_status(
            &format!("the restarted controller (observer {label})"),
            Duration::from_secs(30),
        )?;
        r.advance(0.5)?;
        let here = r.truth().q[..n].to_vec();
        let target: Vec<f64> = (0..n)
            .map(|i| {
                here[i]
                    + if i % 2 == 0 {
                        spec.observer_step
                    } else {
                        -spec.observer_step
                    }
            })
            .collect();
        r.set(Setpoint::joint(&target, None)?, target.clone())?;
        r.advance(4.0)?;
        let (th, st) = (r.truth(), r.last_status.expect("status"));
        let ratio = (0..n)
            .map(|i| (st.q_n[i] - th.theta[i]).abs() / (bound[i] + noise[i]))
            .fold(0.0, f64::max);
        let abs = (0..n)
            .map(|i| (st.q_n[i] - th.theta[i]).abs())
            .fold(0.0, f64::max);
        static_err.push((label, ratio, abs));
    }
    let (_, on_ratio, on_abs) = static_err[1];
    let (_, _, off_abs) = static_err[0];
    check(
        "observer",
        "observer off: max |θ_n - θ|",
        off_abs,
        on_abs,
        false,
        "rad",
    );
    check(
        "observer",
        "observer on: max |θ_n - θ|",
        on_abs,
        off_abs,
        true,
        "rad",
    );
    check(
        "observer",
        "observer on: max |θ_n - θ| / (F_s/(Kr Kl Klp) + noise)",
        on_ratio,
        1.0,
        true,
        "",
    );

    let sim_time = r.t();
    r.stop();
    Ok(DemoResult {
        checks,
        trace: std::mem::take(&mut r.trace),
        compute_ns: std::mem::take(&mut r.compute_ns),
        sim_time,
        wall_time: wall.elapsed().as_secs_f64(),
        phases,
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

/// Context for errors of the demo's own checks.
pub fn describe(c: &Check) -> String {
    format!(
        "{} {} {:.4e} {} {:.4e} {}",
        c.phase,
        c.what,
        c.value,
        if c.at_most { "<=" } else { ">=" },
        c.bound,
        c.unit
    )
}
