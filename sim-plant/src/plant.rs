//! The plant: construction, commands, brakes, wrenches, readings.
//!
//! The integration itself is in [`crate::integrate`]; the errors in
//! `error.rs`.

use crate::error::{PlantError, StateError, StepError, WrenchError};
use crate::friction::FrictionParams;
use crate::params::PlantParams;
use crate::stability::max_natural_frequency;
use crate::touch::{ActiveContact, ContactSet};
use model::math::{Jacobian, JointMatrix, JointVector, Vector6};
use model::{Data, FrameId, Model, forward_kinematics, gravity};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Largest accepted ω_max · h of the fastest mode for the semi-implicit Euler
/// integrator (its undamped stability limit is 2; the margin covers the
/// explicit joint damping and the configuration dependence of M(q)).
pub const MAX_OMEGA_H: f64 = 0.5;

/// One current command: what arrives from the HAL each control period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command<'a> {
    /// Motor current per joint, A (saturated by the plant at `current_limit`).
    pub current: &'a [f64],
    /// Brake request: true engages the brakes, false releases them.
    pub brake: bool,
}

/// The true physical state, for evaluation (not what a controller sees).
#[derive(Debug, Clone, PartialEq)]
pub struct TrueState {
    /// Simulated time since construction or the last reset, s.
    pub t: f64,
    /// Link position q, rad.
    pub q: JointVector,
    /// Link velocity q̇, rad/s.
    pub qd: JointVector,
    /// Motor position θ (reflected to the output), rad.
    pub theta: JointVector,
    /// Motor velocity θ̇ (reflected to the output), rad/s.
    pub theta_dot: JointVector,
    /// Joint (spring) torque τ_J, Nm; elastic: Ks (θ − q) + Ds (θ̇ − q̇).
    pub tau_j: JointVector,
}

/// What the plant's devices report at the end of a control period.
#[derive(Debug, Clone, PartialEq)]
pub struct Readings {
    /// Simulated time, s.
    pub t: f64,
    /// Motor-side position θ, quantised to `position_resolution`, rad.
    pub theta: JointVector,
    /// Motor-side velocity θ̇, quantised to `velocity_resolution`, rad/s.
    pub theta_dot: JointVector,
    /// Torque sensor τ_s = sign (τ_J + bias) + noise, Nm.
    pub tau_s: JointVector,
    /// Motor current actually flowing (saturated; 0 while braked), A.
    pub current: JointVector,
    /// Per joint: the last command exceeded `current_limit` and was saturated.
    pub saturated: Vec<bool>,
    /// Brakes engaged during this period.
    pub brake_engaged: bool,
}

/// An external wrench being applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct ActiveWrench {
    pub frame: FrameId,
    /// Force (N) then torque (Nm), world axes, at the frame origin.
    pub wrench: Vector6,
    /// Substeps it still acts for.
    pub substeps_left: u64,
}

/// Preallocated scratch of the integrator.
#[derive(Debug, Clone)]
pub(crate) struct Workspace {
    /// Torque on the link side, Nm.
    pub tau_link: JointVector,
    /// Motor torque τ_m, Nm.
    pub tau_m: JointVector,
    /// Jᵀ F_ext, Nm.
    pub jt_f: JointVector,
    /// Frame Jacobian, 6×n.
    pub jac: Jacobian,
    /// (M + B), overwritten by its Cholesky factor (rigid mode).
    pub mass: JointMatrix,
    /// Right-hand side / accelerations (rigid mode), rad/s².
    pub rhs: JointVector,
    /// Friction torque of the last substep, Nm.
    pub tau_f: JointVector,
    /// Link acceleration of the last substep, rad/s².
    pub qdd: JointVector,
    /// Per joint: stuck in the last substep (rigid mode).
    pub stuck: Vec<bool>,
    /// Multi-rate: M(q_m)⁻¹ of the chunk, 1/(kg·m²).
    pub m_inv: JointMatrix,
    /// Multi-rate: L⁻¹ of M(q_m) = L Lᵀ (scratch).
    pub l_inv: JointMatrix,
    /// Multi-rate: C(q, q̇) q̇ + g(q) at the predicted mid-period state, Nm.
    pub bias: JointVector,
    /// Multi-rate: Jᵀ F_ext at the predicted mid-period state, Nm.
    pub jt_f_period: JointVector,
    /// Multi-rate: predicted mid-period link position, rad.
    pub q_mid: JointVector,
    /// Multi-rate: predicted mid-period link velocity, rad/s.
    pub qd_mid: JointVector,
    /// Multi-rate: link velocity at the start of the chunk, rad/s.
    pub qd_chunk: JointVector,
    /// Multi-rate: mean link acceleration over the last chunk, rad/s² (0
    /// after a reset).
    pub qdd_mean: JointVector,
    /// Σ Jᵀ F of the contacts of the last substep, Nm.
    pub tau_contact: JointVector,
}

/// The simulated elastic-joint arm. See the crate docs for the model.
#[derive(Debug, Clone)]
pub struct Plant {
    pub(crate) model: Model,
    pub(crate) params: PlantParams,
    pub(crate) data: Data,
    pub(crate) friction: Vec<FrictionParams>,
    /// End-stop positions (lower, upper), rad; ±inf where none.
    pub(crate) stops: Vec<(f64, f64)>,
    /// Rotor inertia in use (0 with `no_rotor_inertia`), kg·m².
    pub(crate) b: JointVector,
    /// Per joint, for the substeps' hot loops (contiguous, no struct
    /// strides): Ks (Nm/rad), Ds (Nm·s/rad).
    pub(crate) ks: Vec<f64>,
    pub(crate) ds: Vec<f64>,
    pub(crate) h: f64,
    pub(crate) timeout_periods: u64,
    pub(crate) rng: ChaCha8Rng,
    pub(crate) state: TrueState,
    pub(crate) readings: Readings,
    pub(crate) ws: Workspace,
    /// Last current command (held until the next one), A.
    pub(crate) current_cmd: JointVector,
    pub(crate) brake_request: bool,
    pub(crate) missed_periods: u64,
    /// Control periods since construction or the last reset (t = periods · dt,
    /// so that t does not accumulate rounding).
    pub(crate) periods: u64,
    pub(crate) wrench: Option<ActiveWrench>,
    /// Evaluations of the link dynamics by the multi-rate scheme since
    /// construction (not reset).
    pub(crate) link_evaluations: u64,
    /// The links' spheres against the scene; `None` when nothing can touch.
    pub(crate) contacts: Option<ContactSet>,
}

impl TrueState {
    /// At rest at q = θ = 0, t = 0, for `n` joints.
    fn at_rest(n: usize) -> Self {
        let z = || JointVector::zeros(n);
        Self {
            t: 0.0,
            q: z(),
            qd: z(),
            theta: z(),
            theta_dot: z(),
            tau_j: z(),
        }
    }
}

impl Readings {
    /// All zero, brakes released, for `n` joints.
    fn zeros(n: usize) -> Self {
        let z = || JointVector::zeros(n);
        Self {
            t: 0.0,
            theta: z(),
            theta_dot: z(),
            tau_s: z(),
            current: z(),
            saturated: vec![false; n],
            brake_engaged: false,
        }
    }
}

impl Workspace {
    /// Zeroed scratch for `n` joints.
    fn new(n: usize) -> Self {
        let z = || JointVector::zeros(n);
        Self {
            tau_link: z(),
            tau_m: z(),
            jt_f: z(),
            jac: Jacobian::zeros(n),
            mass: JointMatrix::zeros(n, n),
            rhs: z(),
            tau_f: z(),
            qdd: z(),
            stuck: vec![false; n],
            m_inv: JointMatrix::zeros(n, n),
            l_inv: JointMatrix::zeros(n, n),
            bias: z(),
            jt_f_period: z(),
            q_mid: z(),
            qd_mid: z(),
            qd_chunk: z(),
            qdd_mean: z(),
            tau_contact: z(),
        }
    }
}

/// The end-stop positions (lower, upper) of each joint, rad: `limits.margin`
/// beyond its finite URDF limits; ±inf for a continuous joint or with
/// `switches.no_limits`.
fn end_stops(model: &Model, params: &PlantParams) -> Vec<(f64, f64)> {
    model
        .joints()
        .iter()
        .map(|j| {
            if params.switches.no_limits || !j.lower.is_finite() || !j.upper.is_finite() {
                (f64::NEG_INFINITY, f64::INFINITY)
            } else {
                (
                    j.lower - params.limits.margin,
                    j.upper + params.limits.margin,
                )
            }
        })
        .collect()
}

impl Plant {
    /// Validate `params` against `model`, check the substep against the
    /// stiffest mode at q = 0, and allocate everything. The plant starts at
    /// rest at q = θ = 0, brakes released.
    pub fn new(model: Model, params: PlantParams) -> Result<Self, PlantError> {
        params.validate(&model)?;
        let n = model.nq();
        let h = params.substep();
        let sw = params.switches;
        let stops = end_stops(&model, &params);
        let b = JointVector::from_iterator(
            n,
            params.joint.iter().map(|j| {
                if sw.no_rotor_inertia {
                    0.0
                } else {
                    j.rotor_inertia
                }
            }),
        );
        let mut contacts =
            ContactSet::new(&model, &params.contact_sphere, params.scene.obstacles());
        // What contact can add to the link stiffness, at q = 0 like the
        // rest of the check: the stiffest obstacle's k on every sphere.
        let k_contact = contacts.as_mut().map(|c| {
            let k = c
                .obstacles()
                .iter()
                .fold(0.0_f64, |k, o| k.max(o.params.stiffness));
            let mut data = Data::new(&model);
            forward_kinematics(&model, &mut data, &JointVector::zeros(n));
            c.jt_j(&model, &data) * k
        });
        let omega_max = max_natural_frequency(
            &model,
            &params,
            &stops,
            &b,
            &JointVector::zeros(n),
            k_contact.as_ref(),
        );
        if omega_max * h > MAX_OMEGA_H {
            let min_substeps = (omega_max * params.control_period / MAX_OMEGA_H).ceil() as u64;
            return Err(PlantError::SubstepTooLong {
                substep: h,
                omega_max,
                min_substeps,
            });
        }
        let friction = params
            .joint
            .iter()
            .map(|j| FrictionParams {
                coulomb: j.coulomb,
                breakaway: j.breakaway,
                viscous: j.viscous,
                stribeck_velocity: j.stribeck_velocity,
                stick_velocity: j.stick_velocity,
            })
            .collect();
        // Whole periods without a command before the brakes engage; the small
        // tolerance keeps 0.010 / 0.001 at 10, not 11, after rounding.
        let timeout_periods = ((params.brake.timeout / params.control_period) - 1e-9)
            .ceil()
            .max(1.0) as u64;
        let rng = ChaCha8Rng::seed_from_u64(params.seed);
        let data = Data::new(&model);
        let ks = params.joint.iter().map(|j| j.stiffness).collect();
        let ds = params.joint.iter().map(|j| j.damping).collect();
        let mut plant = Self {
            ks,
            ds,
            model,
            params,
            data,
            friction,
            stops,
            b,
            h,
            timeout_periods,
            rng,
            state: TrueState::at_rest(n),
            readings: Readings::zeros(n),
            ws: Workspace::new(n),
            current_cmd: JointVector::zeros(n),
            brake_request: false,
            missed_periods: 0,
            periods: 0,
            wrench: None,
            link_evaluations: 0,
            contacts,
        };
        plant.update_readings();
        Ok(plant)
    }

    /// The robot model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The parameters in use.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// Number of joints.
    pub fn nq(&self) -> usize {
        self.model.nq()
    }

    /// The true state (q, q̇, θ, θ̇, τ_J), for evaluation.
    pub fn true_state(&self) -> &TrueState {
        &self.state
    }

    /// The readings of the last period (what the HAL sees).
    pub fn readings(&self) -> &Readings {
        &self.readings
    }

    /// True while the brakes hold the motors.
    pub fn brakes_engaged(&self) -> bool {
        self.readings.brake_engaged
    }

    /// Set the full true state (rad, rad/s; elastic mode keeps θ, θ̇ as
    /// given, rigid mode uses θ = q, θ̇ = q̇). Time, the held command and the
    /// brake timer are reset; the RNG is not.
    pub fn set_state(
        &mut self,
        q: &[f64],
        qd: &[f64],
        theta: &[f64],
        theta_dot: &[f64],
    ) -> Result<(), StateError> {
        for (name, v) in [
            ("q", q),
            ("qd", qd),
            ("theta", theta),
            ("theta_dot", theta_dot),
        ] {
            self.model.check_vector(name, v)?;
        }
        let s = &mut self.state;
        s.q.copy_from_slice(q);
        s.qd.copy_from_slice(qd);
        if self.params.switches.rigid {
            s.theta.copy_from_slice(q);
            s.theta_dot.copy_from_slice(qd);
        } else {
            s.theta.copy_from_slice(theta);
            s.theta_dot.copy_from_slice(theta_dot);
        }
        s.t = 0.0;
        self.periods = 0;
        self.current_cmd.fill(0.0);
        self.missed_periods = 0;
        self.brake_request = false;
        self.wrench = None;
        self.ws.tau_f.fill(0.0);
        self.ws.qdd.fill(0.0);
        self.ws.qdd_mean.fill(0.0);
        self.ws.tau_contact.fill(0.0);
        if let Some(c) = &mut self.contacts {
            c.clear();
        }
        self.update_tau_j();
        self.update_readings();
        Ok(())
    }

    /// Rest at link position `q0` (rad) with the springs already deflected to
    /// carry gravity, θ = q0 + Ks⁻¹ g(q0), as if the arm had been holding
    /// still. Rigid mode: θ = q0.
    pub fn reset_at_rest(&mut self, q0: &[f64]) -> Result<(), StateError> {
        self.model.check_vector("q0", q0)?;
        let n = self.nq();
        self.ws.rhs.copy_from_slice(q0);
        let g = gravity(&self.model, &mut self.data, &self.ws.rhs);
        let mut theta = vec![0.0; n];
        for i in 0..n {
            theta[i] = q0[i] + g[i] / self.params.joint[i].stiffness;
        }
        self.set_state(q0, &vec![0.0; n], &theta, &vec![0.0; n])
    }

    /// Apply `wrench` (force N then torque Nm, world axes, at the origin of
    /// frame `frame`) for `duration` s, rounded to whole substeps (at least
    /// one). Replaces any wrench still acting. Enters the link dynamics as
    /// Jᵀ F_ext with the frame's world-aligned Jacobian.
    pub fn apply_wrench(
        &mut self,
        frame: &str,
        wrench: Vector6,
        duration: f64,
    ) -> Result<(), WrenchError> {
        let id = self.model.frame_id(frame)?;
        self.apply_wrench_id(id, wrench, duration)
    }

    /// [`Plant::apply_wrench`] with a frame id from `model().frame_id`.
    pub fn apply_wrench_id(
        &mut self,
        frame: FrameId,
        wrench: Vector6,
        duration: f64,
    ) -> Result<(), WrenchError> {
        if let Some((index, value)) = wrench.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(WrenchError::NonFinite {
                index,
                value: *value,
            });
        }
        if !(duration.is_finite() && duration > 0.0) {
            return Err(WrenchError::BadDuration(duration));
        }
        let substeps_left = ((duration / self.h).round() as u64).max(1);
        self.wrench = Some(ActiveWrench {
            frame,
            wrench,
            substeps_left,
        });
        Ok(())
    }

    /// True while an external wrench acts.
    pub fn wrench_active(&self) -> bool {
        self.wrench.is_some()
    }

    /// End any external wrench now (a push released early).
    pub fn release_wrench(&mut self) {
        self.wrench = None;
    }

    /// Request the brakes as a command with `brake: true` would, without
    /// stepping: a process starts its plant braked and holding still until
    /// the first command releases them. The readings report it at once.
    pub fn engage_brakes(&mut self) {
        self.brake_request = true;
        self.readings.brake_engaged = true;
    }

    /// True when the brakes are engaged only because no command arrived for
    /// `brake.timeout` (the device watchdog), not because one asked for them.
    pub fn command_timed_out(&self) -> bool {
        !self.brake_request && self.missed_periods >= self.timeout_periods
    }

    /// Control periods stepped since construction or the last reset;
    /// simulated time is `periods() * control_period` s.
    pub fn periods(&self) -> u64 {
        self.periods
    }

    /// How many times the multi-rate scheme has evaluated the link dynamics
    /// (M(q) and C(q, q̇) q̇ + g(q)) since construction: one per control
    /// period while the fastest joint moves less than
    /// `multi_rate_max_motion` per period, more when it moves faster. Zero
    /// for the other schemes.
    pub fn link_evaluations(&self) -> u64 {
        self.link_evaluations
    }

    /// Motor-side friction torque τ_f of the last substep, Nm (0 while braked).
    pub fn friction_torque(&self) -> &JointVector {
        &self.ws.tau_f
    }

    /// Joint torque of the external wrench, Jᵀ F_ext, of the last substep, Nm
    /// (0 once the wrench has ended and another substep ran).
    pub fn external_joint_torque(&self) -> &JointVector {
        &self.ws.jt_f
    }

    /// The contacts of the last substep: each touching sphere–obstacle
    /// pair's point, normal, depth and force (empty without a scene).
    pub fn contacts(&self) -> &[ActiveContact] {
        self.contacts.as_ref().map_or(&[], |c| c.active())
    }

    /// Joint torque of the contacts of the last substep, Σ Jᵀ F, Nm.
    pub fn contact_joint_torque(&self) -> &JointVector {
        &self.ws.tau_contact
    }

    /// Advance one control period.
    ///
    /// `command` is the current command that arrived this period, or `None`
    /// when none did: the previous current is then held, and after
    /// `brake.timeout` without a command the brakes engage. A command with
    /// `brake: false` releases them. Allocates nothing.
    pub fn step(&mut self, command: Option<&Command>) -> Result<&Readings, StepError> {
        let n = self.nq();
        if let Some(c) = command {
            if c.current.len() != n {
                return Err(StepError::WrongLength {
                    given: c.current.len(),
                    expected: n,
                });
            }
            if let Some((joint, value)) = c.current.iter().enumerate().find(|(_, v)| !v.is_finite())
            {
                return Err(StepError::NonFiniteCurrent {
                    joint,
                    value: *value,
                });
            }
            self.current_cmd.copy_from_slice(c.current);
            self.brake_request = c.brake;
            self.missed_periods = 0;
        } else {
            self.missed_periods = self.missed_periods.saturating_add(1);
        }
        let braked = self.brake_request || self.missed_periods >= self.timeout_periods;
        self.readings.brake_engaged = braked;
        for i in 0..n {
            let j = &self.params.joint[i];
            let c = self.current_cmd[i];
            let sat = c.abs() > j.current_limit;
            let flowing = if braked {
                0.0
            } else {
                c.clamp(-j.current_limit, j.current_limit)
            };
            self.readings.saturated[i] = sat;
            self.readings.current[i] = flowing;
            self.ws.tau_m[i] = j.torque_constant * flowing;
        }
        self.integrate_period(braked);
        self.periods += 1;
        self.state.t = self.periods as f64 * self.params.control_period;
        self.update_tau_j();
        self.update_readings();
        Ok(&self.readings)
    }

    /// τ_J of the current state into `state.tau_j`.
    pub(crate) fn update_tau_j(&mut self) {
        let s = &mut self.state;
        if self.params.switches.rigid {
            // The torque the joint transmits: what the motor side gives the
            // link, τ_m − τ_f − B q̈ (θ = q).
            for i in 0..s.q.len() {
                s.tau_j[i] = self.ws.tau_m[i] - self.ws.tau_f[i] - self.b[i] * self.ws.qdd[i];
            }
        } else {
            for (i, j) in self.params.joint.iter().enumerate() {
                s.tau_j[i] =
                    j.stiffness * (s.theta[i] - s.q[i]) + j.damping * (s.theta_dot[i] - s.qd[i]);
            }
        }
    }

    fn update_readings(&mut self) {
        let s = &self.state;
        let r = &mut self.readings;
        r.t = s.t;
        let sign = self.params.sensor.torque_sign;
        for (i, j) in self.params.joint.iter().enumerate() {
            r.theta[i] = quantise(s.theta[i], j.position_resolution);
            r.theta_dot[i] = quantise(s.theta_dot[i], j.velocity_resolution);
            // Always draw, so the noise sequence does not depend on which
            // joints have noise.
            let z: f64 = rand::RngExt::sample(&mut self.rng, rand_distr::StandardNormal);
            r.tau_s[i] = sign * (s.tau_j[i] + j.torque_bias) + j.torque_noise * z;
        }
    }
}

/// `x` rounded to the nearest multiple of `quantum` (`quantum` 0: unchanged).
#[inline]
pub fn quantise(x: f64, quantum: f64) -> f64 {
    if quantum > 0.0 {
        (x / quantum).round() * quantum
    } else {
        x
    }
}
