//! The batch's scenario: the phases of `pliant demo` but its observer
//! off ([`crate::demo::phases`]: hold, joint step, the observer's joint
//! step, task move, push and release), run by the scenario engine
//! ([`system::scenario`]) with every input at a fixed device time and every
//! figure read at one, so a run is a function of its configuration and
//! seed alone:
//!
//! | device time, s | input | figures read |
//! |---|---|---|
//! | 0.2 .. 2.2 | none: the controller holds its start pose | `hold_drift` |
//! | 2.2 | joint goal home + `demo.joint_step` | `step_err`, `step_ratio` at 6.2 |
//! | 6.2 | joint goal: that ± `demo.observer_step` (+ even, − odd joints) | `obs_err`, `obs_ratio` at 10.2 |
//! | 10.2 | pose goal: the end frame at the observer step's goal, moved by `demo.task_move` | `task_pos_err`, `task_rot_err` at 14.2 |
//! | 14.2 | push `demo.push_force` N along world x on the end frame, 2 s | `push_dx`, `push_k_ratio` at 16.0; `release_err` at 21.2 |
//!
//! The demo's observer off/on comparison is two variants here
//! (`--variant off:kl=0`); with K_l = 0 the observer's static bound is
//! infinite, and so are the bounds built on it.

use anyhow::Result;
use model::Model;

use crate::demo::{BATCH_END_NS, TRACE_EVERY_NS};
use system::scenario::{Metric, Reader, Scenario};

/// The end of a run (the observer figures), ns of device time.
pub const END_NS: u64 = BATCH_END_NS;

/// The metrics' names, units and meanings, in column order (for the help
/// text and the header of `summary.csv`); the names are those the
/// scenario's phases measure (a test checks it).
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

/// The scenario for `model` from its package's home pose and `[demo]`
/// table, the same for every variant (the bounds follow each variant's
/// configuration when measured).
pub fn scenario(model: &Model, home: &[f64], spec: &robots::DemoSection) -> Result<Scenario> {
    Scenario::new(crate::demo::phases(model, home, spec)?, END_NS)
}

/// The figures `m` in the summary's column order ([`METRICS`]; the
/// phases measure the observer's step before the task move).
pub fn in_column_order(mut m: Vec<Metric>) -> Vec<Metric> {
    m.sort_by_key(|m| METRICS.iter().position(|c| c.0 == m.name));
    m
}

/// A run's trace as CSV: one row per [`TRACE_EVERY_NS`] of device time
/// up to [`END_NS`] where the controller answered: `t_s`, `q_<i>_rad` (true link
/// positions), `q_d_<i>_rad` (the joint goal in force, NaN: none or a pose
/// goal), `tau_c_<i>_Nm` (commanded joint torque), i = 1..n. Floats in
/// shortest round-trip form, so equal runs give equal files.
pub fn trace_csv(r: &Reader<'_>) -> String {
    use std::fmt::Write as _;
    let n = r.n();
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
    for p in r.trace(TRACE_EVERY_NS) {
        let _ = write!(s, "{}", p.t);
        for v in p.q.iter().chain(&p.q_d).chain(&p.tau_c) {
            let _ = write!(s, ",{v:e}");
        }
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_metrics_are_what_the_phases_measure() {
        let pkg = robots::Package::gen3();
        let model = Model::from_package(&pkg).unwrap();
        let sc = scenario(&model, &pkg.robot.home, &pkg.demo).unwrap();
        assert_eq!(sc.end_ns, 21_200_000_000);
        let s = sc.schedules(7).unwrap();
        let at: Vec<u64> = s
            .setpoints
            .iter()
            .map(|e| e.at_device_time_ns / 100_000_000)
            .collect();
        assert_eq!(at, vec![22, 62, 102]);
        assert_eq!(s.wrenches[0].at_device_time_ns, 14_200_000_000);
        assert!(s.changes.is_empty());
        // What the phases measure are the summary's columns, in order.
        let system = system::config::package_config(&pkg, &model).unwrap();
        let out = system::scenario::still_outcome(&sc, &pkg.robot.home, 100_000_000);
        let r = Reader::new(&model, &system, &out);
        let m = in_column_order(sc.measure(&r).unwrap());
        let names: Vec<(&str, &str)> = m.iter().map(|m| (m.name, m.unit)).collect();
        let columns: Vec<(&str, &str)> = METRICS.iter().map(|m| (m.0, m.1)).collect();
        assert_eq!(names, columns);
        let csv = trace_csv(&r);
        assert_eq!(csv.lines().count(), 1 + 213);
        assert!(csv.starts_with("t_s,q_1_rad,"), "{csv}");
        assert!(csv.lines().nth(2).unwrap().starts_with("0.1,"), "{csv}");
    }
}
