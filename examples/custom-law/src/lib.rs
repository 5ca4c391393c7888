//! A custom control law for Pliant: a joint-space PD with gravity
//! compensation on the measured state, with no nominal plant and no
//! friction observer,
//!
//! τ_c = g(q_s) + K_p (q_d − q_s) + K_d (q̇_d − q̇_s),
//!
//! clamped to the torque limit. It implements [`controller::Law`], so the
//! whole controller process around it (ports, state machine, hot swap,
//! setpoint replies, status) is [`controller_node::run_process`]; see
//! `src/main.rs` and the README for running it under `pliant up`.
//!
//! Compared with the formulation's law it has no friction compensation:
//! Coulomb friction τ_F leaves a steady-state error of up to |τ_F| / K_p
//! per joint, which is the point of the example's comparison, not a bug.
//!
//! ```
//! use controller::{ControllerConfig, Law, Reading, Setpoint};
//! use custom_law::PdGravity;
//! use model::Model;
//!
//! let mut law = PdGravity::new(&ControllerConfig::gen3_default(), Model::gen3())?;
//! let (q, qd, tau) = ([0.0; 7], [0.0; 7], [0.0; 7]);
//! let reading = Reading { q_s: &q, qd_s: &qd, tau_s: &tau };
//! law.start(&reading)?;
//! law.set_setpoint(&Setpoint::Joint { q_d: &[0.1; 7], qd_d: None })?;
//! let mut tau_c = [0.0; 7];
//! law.step(&reading, &mut tau_c)?;
//! assert!(tau_c[0] > 0.0); // pulls joint 1 towards 0.1 rad
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![forbid(unsafe_code)]
#![warn(missing_docs)]

use controller::extensions::{shortest_path, torque_limit, wrap_to_pi};
use controller::{
    ConfigError, ControllerConfig, Law, Params, Reading, Setpoint, SetpointError, StepError,
};
use model::math::{JointVector, Real};
use model::{Data, FrameId, Model, gravity};

/// The joint PD with gravity compensation. Gains: K_p and K_d of the
/// configuration's `[gains]` (Nm/rad, Nm·s/rad), so `--config` tunes it
/// as it tunes the formulation's law; Δt, the torque limit, the joint and
/// velocity limits and the setpoint step bound come from the same
/// configuration.
#[derive(Debug, Clone)]
pub struct PdGravity {
    model: Model,
    params: Params,
    /// Kinematics and gravity at q_s.
    data: Data,
    running: bool,
    /// q_s(t), rad; q̇_s(t), rad/s: the last reading.
    q_s: JointVector,
    qd_s: JointVector,
    /// q_d, rad, and q̇_d, rad/s, as given.
    q_d: JointVector,
    qd_d: JointVector,
    /// The target after the shortest path for continuous joints, rad.
    q_t: JointVector,
    /// Error workspace, rad or rad/s.
    e: JointVector,
    /// τ_c(t+1), Nm.
    tau_c: JointVector,
}

impl PdGravity {
    /// Validate `config` against `model` (as the formulation's law does)
    /// and allocate every buffer.
    pub fn new(config: &ControllerConfig, model: Model) -> Result<Self, ConfigError> {
        let params = config.validate(&model)?;
        let n = model.nq();
        let z = || JointVector::zeros(n);
        Ok(Self {
            data: Data::new(&model),
            running: false,
            q_s: z(),
            qd_s: z(),
            q_d: z(),
            qd_d: z(),
            q_t: z(),
            e: z(),
            tau_c: z(),
            params,
            model,
        })
    }

    /// The target q_d, rad.
    pub fn q_d(&self) -> &JointVector {
        &self.q_d
    }

    fn load(&mut self, r: &Reading<'_>) -> Result<(), StepError> {
        let n = self.model.nq();
        for (field, v) in [("q_s", r.q_s), ("qd_s", r.qd_s), ("tau_s", r.tau_s)] {
            if v.len() != n {
                return Err(StepError::WrongLength {
                    field,
                    got: v.len(),
                    expected: n,
                });
            }
            if let Some(index) = v.iter().position(|x| !x.is_finite()) {
                return Err(StepError::NonFinite {
                    field,
                    index,
                    value: v[index],
                });
            }
        }
        self.q_s.copy_from_slice(r.q_s);
        self.qd_s.copy_from_slice(r.qd_s);
        Ok(())
    }

    fn check_joint(&self, q_d: &[Real], qd_d: Option<&[Real]>) -> Result<(), SetpointError> {
        let n = self.model.nq();
        let p = &self.params;
        for (field, v) in [("q_d", Some(q_d)), ("qd_d", qd_d)] {
            let Some(v) = v else { continue };
            if v.len() != n {
                return Err(SetpointError::WrongLength {
                    field,
                    got: v.len(),
                    expected: n,
                });
            }
            if let Some(index) = v.iter().position(|x| !x.is_finite()) {
                return Err(SetpointError::NonFinite {
                    field,
                    index,
                    value: v[index],
                });
            }
        }
        let outside = |field, index: usize, value, lower, upper| SetpointError::OutsideLimits {
            field,
            index,
            joint: self.model.joints()[index].name.clone(),
            value,
            lower,
            upper,
        };
        for (i, &v) in q_d.iter().enumerate() {
            if v < p.lower[i] || v > p.upper[i] {
                return Err(outside("q_d", i, v, p.lower[i], p.upper[i]));
            }
        }
        for (i, &v) in qd_d.unwrap_or(&[]).iter().enumerate() {
            let vmax = p.velocity[i];
            // A URDF without a velocity limit gives 0: no bound.
            if vmax > 0.0 && v.abs() > vmax {
                return Err(outside("qd_d", i, v, -vmax, vmax));
            }
        }
        // Without a nominal plant the step is measured from q_s: a PD
        // answers a far target with a torque step K_p·|step|.
        if let Some(bound) = &p.setpoint_step {
            for (i, &v) in q_d.iter().enumerate() {
                let from = self.q_s[i];
                let step = if p.shortest_path[i] {
                    wrap_to_pi(v - from)
                } else {
                    v - from
                };
                if step.abs() > bound.max_joint {
                    return Err(SetpointError::JointStep {
                        index: i,
                        value: v,
                        from,
                        step,
                        max: bound.max_joint,
                    });
                }
            }
        }
        Ok(())
    }
}

impl Law for PdGravity {
    fn name(&self) -> &str {
        "joint PD with gravity compensation (examples/custom-law)"
    }

    fn model(&self) -> &Model {
        &self.model
    }

    fn dt(&self) -> Real {
        self.params.dt
    }

    fn task_frame(&self) -> FrameId {
        self.params.frame
    }

    /// Hold: q_d = q_s, q̇_d = 0.
    fn start(&mut self, reading: &Reading<'_>) -> Result<(), StepError> {
        self.load(reading)?;
        self.q_d.copy_from(&self.q_s);
        self.qd_d.fill(0.0);
        self.running = true;
        Ok(())
    }

    /// Joint setpoints within the joint, velocity and step limits; task
    /// setpoints are refused ([`SetpointError::NotSupported`]).
    fn set_setpoint(&mut self, setpoint: &Setpoint<'_>) -> Result<(), SetpointError> {
        if !self.running {
            return Err(SetpointError::NotRunning);
        }
        match *setpoint {
            Setpoint::Joint { q_d, qd_d } => {
                self.check_joint(q_d, qd_d)?;
                self.q_d.copy_from_slice(q_d);
                match qd_d {
                    Some(v) => self.qd_d.copy_from_slice(v),
                    None => self.qd_d.fill(0.0),
                }
                Ok(())
            }
            Setpoint::Task { .. } => Err(SetpointError::NotSupported {
                kind: "task",
                law: "joint PD",
                accepted: "joint",
            }),
        }
    }

    fn step(&mut self, reading: &Reading<'_>, tau_c: &mut [Real]) -> Result<(), StepError> {
        if !self.running {
            return Err(StepError::NotRunning);
        }
        self.load(reading)?;
        let p = &self.params;
        shortest_path(&p.shortest_path, &self.q_s, &self.q_d, &mut self.q_t);
        self.tau_c
            .copy_from(gravity(&self.model, &mut self.data, &self.q_s));
        // + K_p (q_t − q_s)
        self.e.copy_from(&self.q_t);
        self.e -= &self.q_s;
        self.tau_c.gemv(1.0, &p.kp, &self.e, 1.0);
        // + K_d (q̇_d − q̇_s)
        self.e.copy_from(&self.qd_d);
        self.e -= &self.qd_s;
        self.tau_c.gemv(1.0, &p.kd, &self.e, 1.0);
        if let Some(max) = &p.torque_limit {
            torque_limit(max, &mut self.tau_c);
        }
        tau_c.copy_from_slice(self.tau_c.as_slice());
        Ok(())
    }

    fn stop(&mut self) {
        self.running = false;
    }
}
