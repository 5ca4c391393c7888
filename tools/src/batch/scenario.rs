//! The batch's scenario: the phases of `pliant demo` (hold, joint step,
//! task move, push and release, the observer's joint step), with every
//! input given to the processes as a schedule at a fixed device time
//! ([`wire::schedule`]) and every figure read at a fixed device time, so a
//! run is a function of its configuration and seed alone.
//!
//! `pliant demo` sends its goals when the tool gets to them and reads the
//! state at whatever period its polling lands on; that is fine for a demo
//! and a lottery for a sweep (two runs of the demo differ in the fourth
//! digit). Here the goals are computed before the system starts, from the
//! robot package's home pose and `[demo]` table:
//!
//! | device time, s | input | figure read |
//! |---|---|---|
//! | 0.2 .. 2.2 | none: the controller holds its start pose | `hold_drift` |
//! | 2.2 | joint goal home + `demo.joint_step` | `step_err`, `step_ratio` at 6.2 |
//! | 6.2 | pose goal: the end frame at that joint goal, moved by `demo.task_move` | `task_pos_err`, `task_rot_err` at 10.2 |
//! | 10.2 | push `demo.push_force` N along world x on the end frame, 2 s | `push_dx`, `push_k_ratio` at 12.0 |
//! | 17.2 | joint goal: the joint step ± `demo.observer_step` (+ even, − odd joints) | `release_err` at 17.2; `obs_err`, `obs_ratio` at 21.2 |
//!
//! The bounds are the demo's: the friction observer's static bound
//! F_s / (K_r K_l K_lp) plus five encoder quanta per joint, carried to the
//! end frame through the Jacobian for task figures; the apparent push
//! stiffness within 0.7..1.3 of the configured K_tp,x. With K_l = 0 (the
//! observer off) the static bound is infinite, and so are those bounds.
//! The demo's observer off/on comparison is two variants here
//! (`--variant off:kl=0`).

use anyhow::{Context, Result, bail};
use model::math::{Jacobian, JointVector, UnitQuaternion, Vector3};
use model::{Data, Model, ReferenceFrame, forward_kinematics, frame_jacobian, frame_placement};
use wire::schedule::{ScheduledSetpoint, ScheduledWrench};
use wire::{Setpoint, Status, Truth, Wrench};

use crate::demo::observer_bound;
use system::config::SystemConfig;

const MS: u64 = 1_000_000;
/// Start of the hold window, ns of device time.
pub const HOLD_FROM_NS: u64 = 200 * MS;
/// The joint step, ns.
pub const STEP_AT_NS: u64 = 2_200 * MS;
/// The task move, ns.
pub const TASK_AT_NS: u64 = 6_200 * MS;
/// The push, ns.
pub const PUSH_AT_NS: u64 = 10_200 * MS;
/// How long the push lasts, ns.
pub const PUSH_FOR_NS: u64 = 2_000 * MS;
/// Where the pushed pose is read, ns.
pub const PUSHED_AT_NS: u64 = 12_000 * MS;
/// The release check and the observer's step, ns.
pub const OBS_AT_NS: u64 = 17_200 * MS;
/// The end of the scenario (the observer figures), ns.
pub const END_NS: u64 = 21_200 * MS;
/// Spacing of the rows of a run's CSV, ns of device time.
pub const TRACE_EVERY_NS: u64 = 5 * MS;

/// The scenario's inputs for one robot, the same for every variant.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The controller's schedule (`controller --setpoints`).
    pub setpoints: Vec<ScheduledSetpoint>,
    /// The plant's schedule (`sim-plant --wrenches`).
    pub wrenches: Vec<ScheduledWrench>,
    /// Joint goal per setpoint seq (NaN: a pose goal), rad; seq 0 = none.
    pub goals: Vec<Vec<f64>>,
    q_step: Vec<f64>,
    p_d: Vector3,
    r_d: UnitQuaternion,
    force: f64,
}

/// One figure of a run and its bounds.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Metric {
    /// Column name.
    pub name: &'static str,
    /// Unit ("" for a ratio).
    pub unit: &'static str,
    /// Measured value.
    pub value: f64,
    /// Lower bound, if any.
    pub min: Option<f64>,
    /// Upper bound, if any (may be infinite: no bound exists).
    pub max: Option<f64>,
}

impl Metric {
    /// Whether the value meets its bounds (a NaN never does).
    pub fn ok(&self) -> bool {
        !self.value.is_nan()
            && self.min.is_none_or(|m| self.value >= m)
            && self.max.is_none_or(|m| self.value <= m)
    }
}

/// The metrics' names, units and meanings, in column order (for the help
/// text and the header of `summary.csv`).
pub const METRICS: [(&str, &str, &str); 10] = [
    (
        "hold_drift",
        "rad",
        "largest |q - q(0.2 s)| of any joint, 0.2..2.2 s; <= 1e-3",
    ),
    (
        "step_err",
        "rad",
        "largest |q - q_d| 4 s after the joint step; <= largest static bound",
    ),
    (
        "step_ratio",
        "",
        "largest |q_i - q_d,i| / static bound_i; <= 1",
    ),
    (
        "task_pos_err",
        "m",
        "|p - p_d| of the end frame 4 s after the task move; <= bound at the frame",
    ),
    (
        "task_rot_err",
        "rad",
        "orientation error 4 s after the task move; <= bound at the frame",
    ),
    (
        "push_dx",
        "m",
        "end frame's x displacement after 1.8 s of the push; no bound",
    ),
    (
        "push_k_ratio",
        "",
        "push force / push_dx / configured ktp_x; 0.7..1.3",
    ),
    (
        "release_err",
        "m",
        "|p - p before the push| 5 s after the release; <= bound at the frame",
    ),
    (
        "obs_err",
        "rad",
        "largest motor-side |theta_n - theta| 4 s after the observer step; no bound",
    ),
    (
        "obs_ratio",
        "",
        "largest |theta_n,i - theta_i| / static bound_i; <= 1",
    ),
];

fn tool(model: &Model, data: &mut Data, q: &[f64]) -> model::math::Isometry3 {
    forward_kinematics(model, data, &JointVector::from_column_slice(q));
    frame_placement(model, data, model.end_frame())
}

impl Scenario {
    /// The inputs for `model` from its package's home pose and `[demo]` table.
    pub fn new(model: &Model, home: &[f64], spec: &robots::DemoSection) -> Result<Scenario> {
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
        let mut data = Data::new(model);
        let x = tool(model, &mut data, &q_step);
        let [mx, my, mz] = spec.task_move;
        let p_d = x.translation.vector + Vector3::new(mx, my, mz);
        let r_d = x.rotation;
        let q = r_d.quaternion();
        let sp = |at: u64, seq: u64, s: Setpoint| -> Result<ScheduledSetpoint> {
            let mut s = s;
            s.seq = seq;
            ScheduledSetpoint::from_setpoint(at, &s).map_err(|e| anyhow::anyhow!(e))
        };
        let setpoints = vec![
            sp(STEP_AT_NS, 1, Setpoint::joint(&q_step, None)?)?,
            sp(
                TASK_AT_NS,
                2,
                Setpoint::pose([p_d.x, p_d.y, p_d.z], [q.w, q.i, q.j, q.k])?,
            )?,
            sp(OBS_AT_NS, 3, Setpoint::joint(&q_obs, None)?)?,
        ];
        let frame = &model.frames()[model.end_frame().0].name;
        let mut w = Wrench::new(frame, [spec.push_force, 0.0, 0.0], [0.0; 3], PUSH_FOR_NS)?;
        w.seq = 1;
        let wrenches =
            vec![ScheduledWrench::from_wrench(PUSH_AT_NS, &w).map_err(|e| anyhow::anyhow!(e))?];
        Ok(Scenario {
            setpoints,
            wrenches,
            goals: vec![vec![f64::NAN; n], q_step.clone(), vec![f64::NAN; n], q_obs],
            q_step,
            p_d,
            r_d,
            force: spec.push_force,
        })
    }
}

/// The batch read a run's truth or status samples too slowly (the
/// subscriber's queue, 256 periods, overflowed while its thread waited for
/// a CPU): the log has a hole, the run is incomplete. The run is deterministic, so running it
/// again gives the same result.
#[derive(Debug, Clone, thiserror::Error)]
#[error(
    "truth or status samples lost between device times {from_ns} and {to_ns} ns (the batch read them too slowly): the run is incomplete"
)]
pub struct SamplesLost {
    /// The last sample before the hole, ns of device time.
    pub from_ns: u64,
    /// The first sample after it, ns.
    pub to_ns: u64,
}

/// The samples of one run by device time: truth every period, status where
/// the controller answered.
pub struct Log {
    /// Control period, ns.
    pub dt_ns: u64,
    /// Truth samples, one per period from the first, in order.
    pub truth: Vec<Truth>,
    /// Status samples by device time.
    pub status: std::collections::BTreeMap<u64, Status>,
}

impl Log {
    /// Orders `truth` and `status` as received (re-publications of a
    /// period dropped); an error when a period is missing (the session lost
    /// samples) or the log does not reach `END_NS`.
    pub fn new(dt_ns: u64, truth: &[Truth], status: &[Status]) -> Result<Log> {
        let mut t: Vec<Truth> = Vec::with_capacity(truth.len());
        for s in truth {
            match t.last() {
                Some(l) if s.device_time_ns <= l.device_time_ns => continue,
                Some(l) if s.device_time_ns != l.device_time_ns + dt_ns => {
                    return Err(SamplesLost {
                        from_ns: l.device_time_ns,
                        to_ns: s.device_time_ns,
                    }
                    .into());
                }
                _ => t.push(*s),
            }
        }
        let first = t.first().map(|s| s.device_time_ns).unwrap_or(u64::MAX);
        let last = t.last().map(|s| s.device_time_ns).unwrap_or(0);
        if first > 0 && first != u64::MAX {
            // The plant's first period is at device time 0.
            return Err(SamplesLost {
                from_ns: 0,
                to_ns: first,
            }
            .into());
        }
        if first > HOLD_FROM_NS || last < END_NS {
            bail!(
                "the truth samples cover device times {first}..{last} ns: accepted a run covering {HOLD_FROM_NS}..{END_NS}"
            );
        }
        // The controller numbers its status samples: a gap in `seq` is a
        // sample the session lost (its queue overflowed), which would drop
        // that period's row from the CSV.
        let mut st = std::collections::BTreeMap::new();
        let mut prev: Option<&Status> = None;
        for s in status {
            if let Some(p) = prev
                && s.seq > p.seq + 1
            {
                return Err(SamplesLost {
                    from_ns: p.device_time_ns,
                    to_ns: s.device_time_ns,
                }
                .into());
            }
            prev = Some(s);
            st.entry(s.device_time_ns).or_insert(*s);
        }
        Ok(Log {
            dt_ns,
            truth: t,
            status: st,
        })
    }

    /// The truth of the period at device time `at_ns`.
    pub fn truth_at(&self, at_ns: u64) -> Result<&Truth> {
        let first = self.truth[0].device_time_ns;
        let k = at_ns
            .checked_sub(first)
            .map(|d| (d / self.dt_ns) as usize)
            .context("before the first truth sample")?;
        let s = self.truth.get(k).context("after the last truth sample")?;
        if s.device_time_ns != at_ns {
            bail!("no truth sample at device time {at_ns} ns (period grid)");
        }
        Ok(s)
    }
}

/// The figures of a run of `sc` under `cfg`.
pub fn metrics(model: &Model, cfg: &SystemConfig, sc: &Scenario, log: &Log) -> Result<Vec<Metric>> {
    let n = model.nq();
    let bound = observer_bound(&cfg.controller, model, &cfg.plant)?;
    let noise: Vec<f64> = cfg
        .plant
        .joint
        .iter()
        .map(|j| 5.0 * j.position_resolution)
        .collect();
    let b: Vec<f64> = (0..n).map(|i| bound[i] + noise[i]).collect();
    let b_max = b.iter().copied().fold(0.0, f64::max);
    let mut data = Data::new(model);
    let mut out = Vec::new();
    let mut m = |name: &'static str, unit, value, min, max| {
        out.push(Metric {
            name,
            unit,
            value,
            min,
            max,
        })
    };

    // Hold.
    let q0 = log.truth_at(HOLD_FROM_NS)?.q;
    let drift = log
        .truth
        .iter()
        .filter(|s| (HOLD_FROM_NS..=STEP_AT_NS).contains(&s.device_time_ns))
        .map(|s| (0..n).map(|i| (s.q[i] - q0[i]).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    m("hold_drift", "rad", drift, None, Some(1e-3));

    // Joint step.
    let q = log.truth_at(TASK_AT_NS)?.q;
    let err = |i: usize| (q[i] - sc.q_step[i]).abs();
    let worst = (0..n).map(err).fold(0.0, f64::max);
    let ratio = (0..n).map(|i| err(i) / b[i]).fold(0.0, f64::max);
    m("step_err", "rad", worst, None, Some(b_max));
    m("step_ratio", "", ratio, None, Some(1.0));

    // Task move, the friction bound carried to the frame: Σ_j |J_j| b_j.
    let q_now = log.truth_at(PUSH_AT_NS)?.q;
    let x = tool(model, &mut data, &q_now[..n]);
    let mut jac = Jacobian::zeros(n);
    frame_jacobian(
        model,
        &data,
        model.end_frame(),
        ReferenceFrame::LocalWorldAligned,
        &mut jac,
    );
    let (mut b_lin, mut b_ang) = (0.0, 0.0);
    for (j, bj) in b.iter().enumerate() {
        let c = jac.column(j);
        b_lin += Vector3::new(c[0], c[1], c[2]).norm() * bj;
        b_ang += Vector3::new(c[3], c[4], c[5]).norm() * bj;
    }
    let e_pos = (x.translation.vector - sc.p_d).norm();
    let e_rot = (x.rotation * sc.r_d.inverse()).angle();
    m("task_pos_err", "m", e_pos, None, Some(b_lin));
    m("task_rot_err", "rad", e_rot, None, Some(b_ang));

    // Push and release.
    let before = x.translation.vector;
    let pushed = tool(model, &mut data, &log.truth_at(PUSHED_AT_NS)?.q[..n])
        .translation
        .vector;
    let dx = pushed.x - before.x;
    let k_cfg = cfg.controller.validate(model)?.ktp[(0, 0)];
    m("push_dx", "m", dx, None, None);
    m(
        "push_k_ratio",
        "",
        sc.force / dx / k_cfg,
        Some(0.7),
        Some(1.3),
    );
    let back = tool(model, &mut data, &log.truth_at(OBS_AT_NS)?.q[..n])
        .translation
        .vector;
    m(
        "release_err",
        "m",
        (back - before).norm(),
        None,
        Some(b_lin),
    );

    // The observer's step: motor-side static error of the controller's
    // nominal motor position.
    let th = log.truth_at(END_NS)?;
    let st = log
        .status
        .get(&END_NS)
        .with_context(|| format!("no controller status at device time {END_NS} ns"))?;
    let e = |i: usize| (st.q_n[i] - th.theta[i]).abs();
    m(
        "obs_err",
        "rad",
        (0..n).map(e).fold(0.0, f64::max),
        None,
        None,
    );
    m(
        "obs_ratio",
        "",
        (0..n).map(|i| e(i) / b[i]).fold(0.0, f64::max),
        None,
        Some(1.0),
    );
    Ok(out)
}

/// A run's trace as CSV: one row per [`TRACE_EVERY_NS`] of device time
/// up to [`END_NS`] where the controller answered: `t_s`, `q_<i>_rad` (true link
/// positions), `q_d_<i>_rad` (the joint goal in force, NaN: none or a pose
/// goal), `tau_c_<i>_Nm` (commanded joint torque), i = 1..n. Floats in
/// shortest round-trip form, so equal runs give equal files.
pub fn trace_csv(n: usize, sc: &Scenario, log: &Log) -> String {
    use std::fmt::Write as _;
    let mut s = String::from("t_s");
    for name in ["q", "q_d"] {
        for i in 1..=n {
            let _ = write!(s, ",{name}_{i}_rad");
        }
    }
    for i in 1..=n {
        let _ = write!(s, ",tau_c_{i}_Nm");
    }
    s.push('\n');
    let nan = vec![f64::NAN; n];
    for t in log
        .truth
        .iter()
        // The run goes on a little past its end while it is stopped: how
        // far is the wall clock's business, not the scenario's.
        .filter(|t| t.device_time_ns % TRACE_EVERY_NS == 0 && t.device_time_ns <= END_NS)
    {
        let Some(st) = log.status.get(&t.device_time_ns) else {
            continue;
        };
        let goal = sc.goals.get(st.setpoint_seq as usize).unwrap_or(&nan);
        let _ = write!(s, "{}", t.device_time_ns as f64 * 1e-9);
        for v in t.q[..n].iter().chain(&goal[..n]).chain(&st.tau_c[..n]) {
            let _ = write!(s, ",{v:e}");
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truths(times_ms: impl Iterator<Item = u64>) -> Vec<Truth> {
        times_ms
            .map(|t| {
                let mut s = Truth::new(7).unwrap();
                s.device_time_ns = t * MS;
                s
            })
            .collect()
    }

    #[test]
    fn a_whole_log_is_taken_and_re_publications_dropped() {
        let end = END_NS / MS;
        let mut t = truths(0..=end);
        // The plant re-publishes a period while it waits: the same time again.
        t.insert(1, t[0]);
        let log = Log::new(MS, &t, &[]).unwrap();
        assert_eq!(log.truth.len() as u64, end + 1);
        assert_eq!(log.truth_at(STEP_AT_NS).unwrap().device_time_ns, STEP_AT_NS);
        assert!(log.truth_at(END_NS + MS).is_err());
        assert!(log.truth_at(STEP_AT_NS + 1).is_err());
    }

    #[test]
    fn a_gap_in_the_status_numbers_is_samples_lost() {
        let end = END_NS / MS;
        let t = truths(0..=end);
        let status = |seqs: &[u64]| -> Vec<Status> {
            seqs.iter()
                .map(|&k| {
                    let mut s =
                        Status::new(7, wire::ControllerState::Running, wire::ControlMode::Joint)
                            .unwrap();
                    s.seq = k;
                    s.device_time_ns = k * MS;
                    s
                })
                .collect()
        };
        assert!(Log::new(MS, &t, &status(&[1, 2, 3, 4])).is_ok());
        let e = Log::new(MS, &t, &status(&[1, 2, 5, 6])).err().unwrap();
        let lost = e.downcast_ref::<SamplesLost>().expect("SamplesLost");
        assert_eq!((lost.from_ns, lost.to_ns), (2 * MS, 5 * MS));
    }

    #[test]
    fn a_hole_or_a_late_start_is_samples_lost() {
        let end = END_NS / MS;
        let holed = truths((0..=end).filter(|t| !(500..800).contains(t)));
        let e = Log::new(MS, &holed, &[]).err().unwrap();
        let lost = e.downcast_ref::<SamplesLost>().expect("SamplesLost");
        assert_eq!((lost.from_ns, lost.to_ns), (499 * MS, 800 * MS));
        let late = truths(300..=end);
        let e = Log::new(MS, &late, &[]).err().unwrap();
        assert!(e.is::<SamplesLost>(), "{e}");
        let short = truths(0..end);
        let e = Log::new(MS, &short, &[]).err().unwrap();
        assert!(!e.is::<SamplesLost>() && e.to_string().contains("accepted a run covering"));
    }

    #[test]
    fn metric_bounds_and_nan() {
        let m = |value, min, max| Metric {
            name: "x",
            unit: "",
            value,
            min,
            max,
        };
        assert!(m(0.5, Some(0.0), Some(1.0)).ok());
        assert!(!m(1.5, None, Some(1.0)).ok());
        assert!(!m(-0.5, Some(0.0), None).ok());
        assert!(m(3.0, None, Some(f64::INFINITY)).ok());
        assert!(!m(f64::NAN, None, None).ok());
    }
}
