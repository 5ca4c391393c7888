//! Figures of a run: [`Metric`] (a value and its bounds) and the
//! [`Reader`] that phases measure a run's [`Log`] with: samples at fixed
//! device times, the end frame's pose, the friction observer's static
//! bound per joint and carried to the end frame, a trace for plots.

use std::cell::RefCell;

use anyhow::{Result, bail};
use controller::ControllerConfig;
use model::math::{Isometry3, Jacobian, JointVector, Vector3};
use model::{Data, Model, ReferenceFrame, forward_kinematics, frame_jacobian, frame_placement};
use sim_plant::PlantParams;

use super::log::Log;
use super::run::Outcome;
use crate::config::SystemConfig;
use crate::session::Trace;

/// One figure of a run and its bounds.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Metric {
    /// Column name (`sim batch`'s CSV and JSON).
    pub name: &'static str,
    /// Unit ("" for a ratio).
    pub unit: &'static str,
    /// Measured value.
    pub value: f64,
    /// Lower bound, if any.
    pub min: Option<f64>,
    /// Upper bound, if any (may be infinite: no bound exists).
    pub max: Option<f64>,
    /// The phase it belongs to, as a table shows it.
    #[serde(skip)]
    pub phase: &'static str,
    /// What was measured, as a table says it.
    #[serde(skip)]
    pub what: &'static str,
}

impl Metric {
    /// `value` of figure `name` in `unit`, without bounds.
    pub fn new(
        phase: &'static str,
        name: &'static str,
        what: &'static str,
        unit: &'static str,
        value: f64,
    ) -> Metric {
        Metric {
            name,
            unit,
            value,
            min: None,
            max: None,
            phase,
            what,
        }
    }

    /// With a lower bound.
    pub fn at_least(mut self, min: f64) -> Metric {
        self.min = Some(min);
        self
    }

    /// With an upper bound.
    pub fn at_most(mut self, max: f64) -> Metric {
        self.max = Some(max);
        self
    }

    /// Whether the value meets its bounds (a NaN never does).
    pub fn ok(&self) -> bool {
        !self.value.is_nan()
            && self.min.is_none_or(|m| self.value >= m)
            && self.max.is_none_or(|m| self.value <= m)
    }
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

/// A finished run as its phases read it.
pub struct Reader<'a> {
    /// The robot's model.
    pub model: &'a Model,
    /// The configuration the run had.
    pub system: &'a SystemConfig,
    /// Its samples.
    pub log: &'a Log,
    outcome: &'a Outcome,
    data: RefCell<Data>,
    probe: RefCell<sim_plant::ContactProbe>,
}

impl<'a> Reader<'a> {
    /// `outcome` of a run of `model` under `system`.
    pub fn new(model: &'a Model, system: &'a SystemConfig, outcome: &'a Outcome) -> Reader<'a> {
        Reader {
            model,
            system,
            log: &outcome.log,
            outcome,
            data: RefCell::new(Data::new(model)),
            probe: RefCell::new(sim_plant::ContactProbe::new(model, &system.plant)),
        }
    }

    /// The summed force of the run's scene on the arm at device time
    /// `at_ns`, world axes, N: the plant's contact law at the logged link
    /// state (q, q̇); zero without a scene or contact.
    pub fn contact_force_at(&self, at_ns: u64) -> Result<Vector3> {
        let t = self.log.truth_at(at_ns)?;
        Ok(self.contact_force(t))
    }

    /// (device time s, summed contact force N) of every logged period from
    /// `from_ns` to `to_ns`.
    pub fn contact_forces(&self, from_ns: u64, to_ns: u64) -> Vec<(f64, Vector3)> {
        self.log
            .window(from_ns, to_ns)
            .map(|t| (t.device_time_ns as f64 * 1e-9, self.contact_force(t)))
            .collect()
    }

    fn contact_force(&self, t: &wire::Truth) -> Vector3 {
        let n = self.n();
        let mut probe = self.probe.borrow_mut();
        probe
            .at(self.model, &t.q[..n], &t.qd[..n])
            .iter()
            .map(|c| c.force)
            .sum()
    }

    /// Joints.
    pub fn n(&self) -> usize {
        self.model.nq()
    }

    /// True link positions at device time `at_ns`, rad.
    pub fn q_at(&self, at_ns: u64) -> Result<Vec<f64>> {
        Ok(self.log.truth_at(at_ns)?.q[..self.n()].to_vec())
    }

    /// The end frame's pose at joint positions `q`.
    pub fn pose(&self, q: &[f64]) -> Isometry3 {
        let data = &mut self.data.borrow_mut();
        forward_kinematics(self.model, data, &JointVector::from_column_slice(q));
        frame_placement(self.model, data, self.model.end_frame())
    }

    /// The end frame's pose at device time `at_ns`.
    pub fn pose_at(&self, at_ns: u64) -> Result<Isometry3> {
        Ok(self.pose(&self.q_at(at_ns)?))
    }

    /// The friction observer's static bound plus five encoder quanta (the
    /// sensor noise on θ, with a margin) per joint, rad: how far from its
    /// goal a joint may rest. Infinite with K_l = 0 (no observer).
    pub fn static_bound(&self) -> Result<Vec<f64>> {
        let cfg = self.system;
        let bound = observer_bound(&cfg.controller, self.model, &cfg.plant)?;
        Ok(bound
            .iter()
            .zip(&cfg.plant.joint)
            .map(|(b, j)| b + 5.0 * j.position_resolution)
            .collect())
    }

    /// Per-joint bounds `b` carried to the end frame at `q`: Σ_j |J_j| b_j
    /// of the translation (m) and rotation (rad) rows of the frame
    /// Jacobian (world-aligned).
    pub fn frame_bound(&self, q: &[f64], b: &[f64]) -> (f64, f64) {
        let n = self.n();
        let data = &mut self.data.borrow_mut();
        forward_kinematics(self.model, data, &JointVector::from_column_slice(q));
        let mut jac = Jacobian::zeros(n);
        frame_jacobian(
            self.model,
            data,
            self.model.end_frame(),
            ReferenceFrame::LocalWorldAligned,
            &mut jac,
        );
        let (mut lin, mut ang) = (0.0, 0.0);
        for (j, bj) in b.iter().enumerate() {
            let c = jac.column(j);
            lin += Vector3::new(c[0], c[1], c[2]).norm() * bj;
            ang += Vector3::new(c[3], c[4], c[5]).norm() * bj;
        }
        (lin, ang)
    }

    /// Largest |q_i(t) − q_i(from)| of any joint over device times
    /// `from_ns..=to_ns`, every period, rad.
    pub fn drift(&self, from_ns: u64, to_ns: u64) -> Result<f64> {
        let n = self.n();
        let q0 = self.log.truth_at(from_ns)?.q;
        Ok(self
            .log
            .window(from_ns, to_ns)
            .map(|s| (0..n).map(|i| (s.q[i] - q0[i]).abs()).fold(0.0, f64::max))
            .fold(0.0, f64::max))
    }

    /// Motor-side |θ_n,i − θ_i| per joint at `at_ns`: the controller's
    /// nominal motor position against the true one, rad.
    pub fn motor_error(&self, at_ns: u64) -> Result<Vec<f64>> {
        let th = self.log.truth_at(at_ns)?;
        let st = self.log.status_at(at_ns)?;
        Ok((0..self.n())
            .map(|i| (st.q_n[i] - th.theta[i]).abs())
            .collect())
    }

    /// Checks that the controller took every scheduled goal (a status
    /// reports it as the goal in force).
    pub fn check_goals(&self) -> Result<()> {
        let goals = self.outcome.schedules.setpoints.len() as u64;
        let mut seen = vec![false; goals as usize + 1];
        for s in self.log.status.values() {
            if let Some(v) = seen.get_mut(s.setpoint_seq as usize) {
                *v = true;
            }
        }
        for seq in 1..=goals {
            if !seen[seq as usize] {
                let sp = &self.outcome.schedules.setpoints[seq as usize - 1];
                bail!(
                    "the controller refused the {} phase's goal (setpoint seq {seq}) at device time {} s: its output says why",
                    self.outcome.schedules.goal_phases[seq as usize],
                    sp.at_device_time_ns as f64 * 1e-9
                );
            }
        }
        Ok(())
    }

    /// One point per `every_ns` of device time up to the run's end, where
    /// the controller answered: true link positions, the joint goal in
    /// force (NaN: none or a pose goal), the commanded torque.
    pub fn trace(&self, every_ns: u64) -> Vec<Trace> {
        let n = self.n();
        let nan = vec![f64::NAN; n];
        let goals = &self.outcome.schedules.goals;
        self.log
            .truth
            .iter()
            // The run goes on a little past its end while it is stopped:
            // how far is the wall clock's business, not the scenario's.
            .filter(|t| t.device_time_ns % every_ns == 0 && t.device_time_ns <= self.outcome.end_ns)
            .filter_map(|t| {
                let st = self.log.status.get(&t.device_time_ns)?;
                let goal = goals.get(st.setpoint_seq as usize).unwrap_or(&nan);
                Some(Trace {
                    t: t.device_time_ns as f64 * 1e-9,
                    q: t.q[..n].to_vec(),
                    q_d: goal[..n].to_vec(),
                    tau_c: st.tau_c[..n].to_vec(),
                })
            })
            .collect()
    }

    /// The controller's compute time of every period up to the end, ns
    /// (wall-clock figures: they differ from run to run).
    pub fn compute_ns(&self) -> Vec<u64> {
        self.log
            .status
            .range(..=self.outcome.end_ns)
            .map(|(_, s)| s.compute_ns)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metric_bounds_and_nan() {
        let m = |value, min, max| Metric {
            min,
            max,
            ..Metric::new("p", "x", "x", "", value)
        };
        assert!(m(0.5, Some(0.0), Some(1.0)).ok());
        assert!(!m(1.5, None, Some(1.0)).ok());
        assert!(!m(-0.5, Some(0.0), None).ok());
        assert!(m(3.0, None, Some(f64::INFINITY)).ok());
        assert!(!m(f64::NAN, None, None).ok());
        let both = Metric::new("p", "x", "x", "", 1.0)
            .at_least(0.7)
            .at_most(1.3);
        assert_eq!((both.min, both.max), (Some(0.7), Some(1.3)));
    }

    #[test]
    fn the_json_of_a_metric_has_the_batch_fields_only() {
        let m = Metric::new("hold", "hold_drift", "max link drift", "rad", 0.5).at_most(1.0);
        let j = serde_json::to_string(&m).unwrap();
        assert_eq!(
            j,
            r#"{"name":"hold_drift","unit":"rad","value":0.5,"min":null,"max":1.0}"#
        );
    }
}
