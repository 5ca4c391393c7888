//! Two baseline laws beside the formulation's, on the MEASURED state (no
//! nominal plant, no friction observer), for comparison at the same gains:
//!
//! - [`JointImpedanceLaw`] (`joint-impedance`): PD on q_s plus gravity,
//!   τ_task = K_p (q_d − q_s) − K_d (q̇_s − q̇_d) + g(q_s), with K_p, K_d from
//!   `[gains]` (the formulation's eq. (2) gains). Joint setpoints only.
//! - [`CartesianImpedanceLaw`] (`cartesian-impedance`): the task-space
//!   impedance of franka_ros's `cartesian_impedance_example_controller` and
//!   CRISP, τ_task = Jᵀ (−K_tp x_e − K_td J q̇_s) + Nᵀ τ_0 + g(q_s) with x_e
//!   and J at q_s, K_tp, K_td from `[gains]`. Task setpoints only.
//!
//! # Configuration sections they honour
//!
//! | section | joint-impedance | cartesian-impedance |
//! |---|---|---|
//! | `[gains]` | kp, kd | ktp, ktd |
//! | `[torque_limit]` | as the formulation: last, on τ_c | same |
//! | `[torque_rate_limit]` | as the formulation, when enabled | always on: max_rate Δt when enabled, else [`DEFAULT_MAX_TORQUE_RATE`] Δt (1 Nm per 1 ms step, as franka_ros) |
//! | `[null_space]` | — | when enabled: Nᵀ (−stiffness (q_s − posture) − damping q̇_s), N = I − J⁺J, damped J⁺ ([`extensions::null_space_torque`]); posture omitted = q_s at start |
//! | `[setpoint_filter]` | filters q_d | filters x_d |
//! | `[setpoint_step]` | step measured from q_s | step measured from FK(q_s) |
//! | `[shortest_path]` | continuous joints aim within π of q_s | null-space posture error |
//! | `end_frame` | — | the task frame |
//!
//! `dt` sets the rate limit's step; `alpha`, `hold`, K_s, K_r, K_l, K_lp and
//! `[joint_limit_push]` are not used (they belong to the nominal plant and
//! the friction observer). Without `[null_space]` a redundant arm's
//! self-motion is undamped by the law, as in the formulation's task-space law.
//!
//! The task error x_e is the formulation's ([`equations::x_e`]: position
//! difference and rotation vector, world axes), so K_tp means the same
//! stiffness in both laws (franka_ros's quaternion-vector error would halve
//! the rotational one; see [`crate::equations`]).
//!
//! Setpoint checks are the formulation's ([`crate::Controller::set_setpoint`]):
//! length, finite, joint limits, velocity limits, unit quaternion, reach and,
//! while the filter is off, the `[setpoint_step]` bound, here measured from
//! the measured state of the last reading. Nothing here allocates after
//! `new` except a refused setpoint's error message.

use crate::checks::{check_joint, check_reading, check_task, setpoint_kind};
use crate::config::ControllerConfig;
use crate::equations;
use crate::extensions;
use crate::io::{Mode, Reading, Setpoint, SetpointError, StepError};
use crate::law::{Law, LawStatus};
use crate::params::{ConfigError, Params};
use model::math::{Isometry3, Jacobian, JointVector, Real};
use model::{Data, FrameId, Model, gravity};

/// The cartesian-impedance law's torque-rate bound while `[torque_rate_limit]`
/// is off, Nm/s: 1 Nm per 1 ms step, franka_ros's `delta_tau_max`.
pub const DEFAULT_MAX_TORQUE_RATE: Real = 1000.0;

/// The joint-impedance law's name (`--law`, logs).
pub const JOINT_IMPEDANCE: &str = "joint-impedance";

/// The cartesian-impedance law's name (`--law`, logs).
pub const CARTESIAN_IMPEDANCE: &str = "cartesian-impedance";

/// Check a reading ([`check_reading`]) and copy q_s, q̇_s into the buffers.
fn load(
    n: usize,
    r: &Reading<'_>,
    q_s: &mut JointVector,
    qd_s: &mut JointVector,
) -> Result<(), StepError> {
    check_reading(n, r)?;
    q_s.copy_from_slice(r.q_s);
    qd_s.copy_from_slice(r.qd_s);
    Ok(())
}

/// τ_c from τ_task: the rate limit (when `max_step` is given, Nm per
/// period, from `tau_prev`), then `[torque_limit]`; refuses a non-finite
/// result. Returns (rate-limited, torque-limited) joint counts.
fn limit(
    p: &Params,
    max_step: Option<&JointVector>,
    tau_prev: &JointVector,
    tau_task: &JointVector,
    tau_c: &mut JointVector,
) -> Result<(usize, usize), StepError> {
    tau_c.copy_from(tau_task);
    let rate = match max_step {
        Some(max_step) => extensions::torque_rate_limit(max_step, tau_prev, tau_c),
        None => 0,
    };
    let torque = match &p.torque_limit {
        Some(max) => extensions::torque_limit(max, tau_c),
        None => 0,
    };
    match tau_c.iter().position(|x| !x.is_finite()) {
        Some(index) => Err(StepError::NonFiniteCommand {
            index,
            value: tau_c[index],
        }),
        None => Ok((rate, torque)),
    }
}

/// Joint impedance on the measured state, the usual baseline:
/// τ_c = K_p (q_d − q_s) − K_d (q̇_s − q̇_d) + g(q_s) (Nm), then
/// `[torque_rate_limit]` (when enabled) and `[torque_limit]`, as the
/// formulation's [`crate::Controller`] applies them. K_p (Nm/rad) and K_d
/// (Nm·s/rad) are `[gains]` kp and kd, the formulation's, so a comparison is
/// at the same stiffness. No friction observer: [`Law::status`] reports no f.
///
/// Holds q_d = q_s, q̇_d = 0 after a start; takes joint setpoints only (a
/// task pose is refused with [`SetpointError::NotSupported`]). See the
/// [module docs](self) for the sections it honours.
#[derive(Debug, Clone)]
pub struct JointImpedanceLaw {
    model: Model,
    params: Params,
    /// Gravity at q_s.
    data: Data,
    running: bool,
    /// q_d as given, rad; q̇_d, rad/s.
    q_d: JointVector,
    qd_d: JointVector,
    /// Filtered q_d (setpoint filter), else q_d, rad.
    q_f: JointVector,
    /// The target the PD used: q_f the shortest way from q_s, rad.
    q_t: JointVector,
    /// The last reading, rad and rad/s.
    q_s: JointVector,
    qd_s: JointVector,
    /// Scratch, length n.
    e: JointVector,
    /// g(q_s), Nm.
    g: JointVector,
    /// The PD plus gravity before the limits, Nm.
    tau_task: JointVector,
    /// After the limits, Nm.
    tau_c: JointVector,
    /// τ_c of the previous step, Nm.
    tau_prev: JointVector,
    rate_limited: usize,
    torque_limited: usize,
}

impl JointImpedanceLaw {
    /// Validate `config` against `model` ([`ControllerConfig::validate`],
    /// the formulation's checks) and allocate every buffer.
    pub fn new(config: &ControllerConfig, model: Model) -> Result<Self, ConfigError> {
        let params = config.validate(&model)?;
        let n = model.nq();
        let z = || JointVector::zeros(n);
        Ok(Self {
            data: Data::new(&model),
            running: false,
            q_d: z(),
            qd_d: z(),
            q_f: z(),
            q_t: z(),
            q_s: z(),
            qd_s: z(),
            e: z(),
            g: z(),
            tau_task: z(),
            tau_c: z(),
            tau_prev: z(),
            rate_limited: 0,
            torque_limited: 0,
            params,
            model,
        })
    }

    /// The validated parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Whether `start` has run (and no `stop` or failure since).
    pub fn is_running(&self) -> bool {
        self.running
    }

    /// The joint target of the last step (after filter and shortest path), rad.
    pub fn q_target(&self) -> &JointVector {
        &self.q_t
    }

    /// Joints the torque-rate limit clamped in the last step.
    pub fn rate_limited(&self) -> usize {
        self.rate_limited
    }

    /// Joints the torque limit clamped in the last step.
    pub fn torque_limited(&self) -> usize {
        self.torque_limited
    }
}

impl Law for JointImpedanceLaw {
    fn name(&self) -> &str {
        JOINT_IMPEDANCE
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

    /// Hold q_d = q_s, q̇_d = 0; the rate limit starts from g(q_s).
    fn start(&mut self, reading: &Reading<'_>) -> Result<(), StepError> {
        load(self.model.nq(), reading, &mut self.q_s, &mut self.qd_s)?;
        self.q_d.copy_from(&self.q_s);
        self.qd_d.fill(0.0);
        self.q_f.copy_from(&self.q_s);
        self.q_t.copy_from(&self.q_s);
        self.g
            .copy_from(gravity(&self.model, &mut self.data, &self.q_s));
        self.tau_prev.copy_from(&self.g);
        self.tau_task.copy_from(&self.g);
        self.tau_c.copy_from(&self.g);
        self.running = true;
        Ok(())
    }

    /// Refuses task poses ([`SetpointError::NotSupported`]); checks a joint
    /// setpoint as the formulation does, the step measured from q_s.
    fn set_setpoint(&mut self, setpoint: &Setpoint<'_>) -> Result<(), SetpointError> {
        let Setpoint::Joint { q_d, qd_d } = *setpoint else {
            return Err(SetpointError::NotSupported {
                kind: setpoint_kind(setpoint),
                law: JOINT_IMPEDANCE,
                accepted: "joint",
            });
        };
        if !self.running {
            return Err(SetpointError::NotRunning);
        }
        check_joint(
            &self.model,
            &self.params,
            self.params.setpoint_step.as_ref(),
            &self.q_s,
            q_d,
            qd_d,
        )?;
        self.q_d.copy_from_slice(q_d);
        match qd_d {
            Some(v) => self.qd_d.copy_from_slice(v),
            None => self.qd_d.fill(0.0),
        }
        Ok(())
    }

    fn step(&mut self, reading: &Reading<'_>, tau_c: &mut [Real]) -> Result<(), StepError> {
        if !self.running {
            return Err(StepError::NotRunning);
        }
        load(self.model.nq(), reading, &mut self.q_s, &mut self.qd_s)?;
        let p = &self.params;
        self.g
            .copy_from(gravity(&self.model, &mut self.data, &self.q_s));
        match p.setpoint_filter_beta {
            Some(beta) => extensions::filter_q_d(beta, &p.shortest_path, &self.q_d, &mut self.q_f),
            None => self.q_f.copy_from(&self.q_d),
        }
        extensions::shortest_path(&p.shortest_path, &self.q_s, &self.q_f, &mut self.q_t);
        // τ = g + K_p (q_d − q_s) − K_d (q̇_s − q̇_d)
        self.tau_task.copy_from(&self.g);
        self.e.copy_from(&self.q_t);
        self.e.axpy(-1.0, &self.q_s, 1.0);
        self.tau_task.gemv(1.0, &p.kp, &self.e, 1.0);
        self.e.copy_from(&self.qd_s);
        self.e.axpy(-1.0, &self.qd_d, 1.0);
        self.tau_task.gemv(-1.0, &p.kd, &self.e, 1.0);
        let limited = limit(
            p,
            p.torque_step_limit.as_ref(),
            &self.tau_prev,
            &self.tau_task,
            &mut self.tau_c,
        );
        let (rate, torque) = limited.inspect_err(|_| self.running = false)?;
        self.rate_limited = rate;
        self.torque_limited = torque;
        self.tau_prev.copy_from(&self.tau_c);
        tau_c.copy_from_slice(self.tau_c.as_slice());
        Ok(())
    }

    fn stop(&mut self) {
        self.running = false;
    }

    /// The measurement for the nominal state, τ_task = the PD plus gravity
    /// before the limits, no friction estimate.
    fn status(&self) -> LawStatus<'_> {
        LawStatus {
            tau_task: Some(self.tau_task.as_slice()),
            ..LawStatus::JOINT
        }
    }
}

/// Cartesian impedance on the measured state, as franka_ros's
/// `cartesian_impedance_example_controller` and CRISP:
/// τ_c = Jᵀ (−K_tp x_e − K_td J q̇_s) + Nᵀ (−k_ns (q_s − q_posture) − d_ns q̇_s) + g(q_s)
/// (Nm), x_e = (p − p_d, log(R R_dᵀ)) of the task frame at q_s (m, rad,
/// world axes; [`equations::x_e`]), J its world-aligned Jacobian at q_s, the null-
/// space term only with `[null_space]` enabled; then the torque-rate limit
/// |τ_c(t) − τ_c(t−1)| ≤ Δτ_max (`[torque_rate_limit] max_rate` Δt when
/// enabled, else [`DEFAULT_MAX_TORQUE_RATE`] Δt) and `[torque_limit]`.
/// K_tp (N/m, Nm/rad) and K_td (N·s/m, Nm·s/rad) are `[gains]` ktp and ktd.
///
/// Holds x_d = FK(q_s) after a start; takes task poses only (a joint
/// setpoint is refused with [`SetpointError::NotSupported`]). See the
/// [module docs](self) for the sections it honours.
#[derive(Debug, Clone)]
pub struct CartesianImpedanceLaw {
    model: Model,
    params: Params,
    /// Kinematics and gravity at q_s.
    data: Data,
    running: bool,
    /// Δτ_max per period, Nm.
    max_step: JointVector,
    /// x_d as given; the filtered target (else x_d).
    x_d: Isometry3,
    x_f: Isometry3,
    /// FK(q_s) of the last reading.
    x_s: Isometry3,
    /// Null-space posture, rad.
    posture: JointVector,
    /// J at q_s, 6×n.
    j: Jacobian,
    q_s: JointVector,
    qd_s: JointVector,
    /// Scratch, length n.
    e: JointVector,
    g: JointVector,
    /// The law's torque before the limits (null space included), Nm.
    tau_task: JointVector,
    tau_c: JointVector,
    tau_prev: JointVector,
    rate_limited: usize,
    torque_limited: usize,
}

impl CartesianImpedanceLaw {
    /// Validate `config` against `model` ([`ControllerConfig::validate`],
    /// the formulation's checks) and allocate every buffer.
    pub fn new(config: &ControllerConfig, model: Model) -> Result<Self, ConfigError> {
        let params = config.validate(&model)?;
        let n = model.nq();
        let z = || JointVector::zeros(n);
        let max_step = match &params.torque_step_limit {
            Some(s) => s.clone(),
            None => JointVector::from_element(n, DEFAULT_MAX_TORQUE_RATE * params.dt),
        };
        Ok(Self {
            data: Data::new(&model),
            running: false,
            max_step,
            x_d: Isometry3::identity(),
            x_f: Isometry3::identity(),
            x_s: Isometry3::identity(),
            posture: z(),
            j: Jacobian::zeros(n),
            q_s: z(),
            qd_s: z(),
            e: z(),
            g: z(),
            tau_task: z(),
            tau_c: z(),
            tau_prev: z(),
            rate_limited: 0,
            torque_limited: 0,
            params,
            model,
        })
    }

    /// The validated parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Whether `start` has run (and no `stop` or failure since).
    pub fn is_running(&self) -> bool {
        self.running
    }

    /// Δτ_max, the largest change of τ_c per period per joint, Nm.
    pub fn max_torque_step(&self) -> &JointVector {
        &self.max_step
    }

    /// The pose target of the last step (after the filter), world from task frame.
    pub fn x_target(&self) -> &Isometry3 {
        &self.x_f
    }

    /// FK(q_s) of the task frame at the last reading, world from frame.
    pub fn x_s(&self) -> &Isometry3 {
        &self.x_s
    }

    /// Joints the torque-rate limit clamped in the last step.
    pub fn rate_limited(&self) -> usize {
        self.rate_limited
    }

    /// Joints the torque limit clamped in the last step.
    pub fn torque_limited(&self) -> usize {
        self.torque_limited
    }

    /// FK and J of the task frame, then g, at `self.q_s`.
    fn kinematics(&mut self) {
        self.x_s = equations::x_n(
            &self.model,
            &mut self.data,
            self.params.frame,
            &self.q_s,
            &mut self.j,
        );
        self.g
            .copy_from(gravity(&self.model, &mut self.data, &self.q_s));
    }
}

impl Law for CartesianImpedanceLaw {
    fn name(&self) -> &str {
        CARTESIAN_IMPEDANCE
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

    /// Hold x_d = FK(q_s); posture = `[null_space] posture` or q_s; the rate
    /// limit starts from g(q_s).
    fn start(&mut self, reading: &Reading<'_>) -> Result<(), StepError> {
        load(self.model.nq(), reading, &mut self.q_s, &mut self.qd_s)?;
        self.kinematics();
        self.x_d = self.x_s;
        self.x_f = self.x_s;
        match self
            .params
            .null_space
            .as_ref()
            .and_then(|ns| ns.posture.as_ref())
        {
            Some(p) => self.posture.copy_from(p),
            None => self.posture.copy_from(&self.q_s),
        }
        self.tau_prev.copy_from(&self.g);
        self.tau_task.copy_from(&self.g);
        self.tau_c.copy_from(&self.g);
        self.running = true;
        Ok(())
    }

    /// Refuses joint setpoints ([`SetpointError::NotSupported`]); checks a
    /// pose as the formulation does, the step measured from FK(q_s).
    fn set_setpoint(&mut self, setpoint: &Setpoint<'_>) -> Result<(), SetpointError> {
        let Setpoint::Task {
            position,
            orientation,
        } = *setpoint
        else {
            return Err(SetpointError::NotSupported {
                kind: setpoint_kind(setpoint),
                law: CARTESIAN_IMPEDANCE,
                accepted: "task",
            });
        };
        if !self.running {
            return Err(SetpointError::NotRunning);
        }
        self.x_d = check_task(
            &self.params,
            self.params.setpoint_step.as_ref(),
            || self.x_s,
            position,
            orientation,
        )?;
        Ok(())
    }

    fn step(&mut self, reading: &Reading<'_>, tau_c: &mut [Real]) -> Result<(), StepError> {
        if !self.running {
            return Err(StepError::NotRunning);
        }
        load(self.model.nq(), reading, &mut self.q_s, &mut self.qd_s)?;
        self.kinematics();
        let p = &self.params;
        match p.setpoint_filter_beta {
            Some(beta) => extensions::filter_x_d(beta, &self.x_d, &mut self.x_f),
            None => self.x_f = self.x_d,
        }
        let x_e = equations::x_e(&self.x_s, &self.x_f);
        // The formulation's eq. (2.1') at the measured state.
        equations::tau_task_task(
            &self.j,
            &p.ktp,
            &p.ktd,
            &x_e,
            &self.qd_s,
            &self.g,
            &mut self.tau_task,
        );
        if let Some(ns) = &p.null_space {
            extensions::null_space_torque(
                &self.j,
                ns.lambda,
                &ns.stiffness,
                &ns.damping,
                &p.shortest_path,
                &self.posture,
                &self.q_s,
                &self.qd_s,
                &mut self.e,
                &mut self.tau_task,
            );
        }
        let limited = limit(
            p,
            Some(&self.max_step),
            &self.tau_prev,
            &self.tau_task,
            &mut self.tau_c,
        );
        let (rate, torque) = limited.inspect_err(|_| self.running = false)?;
        self.rate_limited = rate;
        self.torque_limited = torque;
        self.tau_prev.copy_from(&self.tau_c);
        tau_c.copy_from_slice(self.tau_c.as_slice());
        Ok(())
    }

    fn stop(&mut self) {
        self.running = false;
    }

    /// The measurement for the nominal state, τ_task = the law's torque
    /// before the limits, x_n = FK(q_s), no friction estimate.
    fn status(&self) -> LawStatus<'_> {
        LawStatus {
            mode: Mode::Task,
            q_n: None,
            qd_n: None,
            tau_task: Some(self.tau_task.as_slice()),
            f: None,
            x_n: Some(self.x_s),
        }
    }
}
