//! The formulation's compliant law, [`Controller`]: validated parameters,
//! nominal state, setpoint and a preallocated workspace;
//! [`Controller::step`] composes the equations ([`crate::equations`]) and
//! the extensions. Joint and task space in one, the setpoint's kind
//! choosing; the [`Law`] the `controller` binary runs by default.

use crate::checks::{check_joint, check_reading, check_task};
use crate::config::{ControllerConfig, HoldMode};
use crate::equations;
use crate::extensions;
use crate::io::{
    Goal, MAX_REACH_IN, Mode, NominalState, Reading, Setpoint, SetpointError, StepError, StepOutput,
};
use crate::law::{Law, LawStatus};
use crate::params::{ConfigError, Params};
use crate::trajectory::{JointTrajectory, TaskTrajectory};
use model::math::{Isometry3, Jacobian, JointVector, Real, Vector3, Vector6};
use model::{Data, FrameId, Model, gravity};
use nalgebra::Quaternion;

/// A task goal's velocity must be finite.
fn check_finite(field: &'static str, x: &Vector3) -> Result<(), SetpointError> {
    match (0..3).find(|&k| !x[k].is_finite()) {
        Some(index) => Err(SetpointError::NonFinite {
            field,
            index,
            value: x[index],
        }),
        None => Ok(()),
    }
}

/// Preallocated buffers of one step.
#[derive(Debug, Clone)]
struct Workspace {
    q_s: JointVector,
    qd_s: JointVector,
    tau_s: JointVector,
    e1: JointVector,
    e2: JointVector,
    j_n: Jacobian,
    /// τ_c of the previous step, for the rate limit, Nm.
    tau_prev: JointVector,
}

/// The joint- and task-space compliant controller for one robot: the
/// formulation's [`crate::JointSpaceLaw`] and [`crate::TaskSpaceLaw`] in
/// one, the setpoint's kind choosing the law (as the running system
/// switches), and the [`crate::Law`] the `controller` binary runs.
///
/// Lifecycle: [`Controller::new`] validates and allocates; [`Controller::start`]
/// initialises the nominal state from a reading and holds; [`Controller::step`]
/// runs once per Δt and allocates nothing; [`Controller::set_setpoint`]
/// changes the target (and the law); [`Controller::stop`].
#[derive(Debug, Clone)]
pub struct Controller {
    model: Model,
    params: Params,
    /// Kinematics and gravity at q_s.
    data_s: Data,
    /// Kinematics at q_n (task space).
    data_n: Data,
    running: bool,
    state: NominalState,
    mode: Mode,
    /// q_d and q̇_d as given, rad and rad/s.
    q_d: JointVector,
    qd_d: JointVector,
    /// x_d as given.
    x_d: Isometry3,
    /// The targets the law tracks: filtered (setpoint filter), interpolated
    /// (trajectory), else equal to the setpoint. rad, rad/s.
    q_f: JointVector,
    qd_f: JointVector,
    x_f: Isometry3,
    /// Trajectory extension: the joint and the task generator (both or
    /// neither).
    traj_q: Option<JointTrajectory>,
    traj_x: Option<TaskTrajectory>,
    /// Whether the targets follow the generators: set by the first goal
    /// after a start (until then the law holds where it started).
    traj_active: bool,
    /// Null-space posture, rad.
    posture: JointVector,
    ws: Workspace,
    out: StepOutput,
}

impl Controller {
    /// Validate `config` against `model` and allocate every buffer.
    pub fn new(config: &ControllerConfig, model: Model) -> Result<Self, ConfigError> {
        let params = config.validate(&model)?;
        let n = model.nq();
        let traj_q = params
            .trajectory
            .as_ref()
            .map(|t| JointTrajectory::new(&t.joint, params.dt, t.stream_timeout));
        let traj_x = params
            .trajectory
            .as_ref()
            .map(|t| TaskTrajectory::new(t.task, params.dt, t.stream_timeout));
        let z = || JointVector::zeros(n);
        Ok(Self {
            data_s: Data::new(&model),
            data_n: Data::new(&model),
            running: false,
            state: NominalState {
                q_n: z(),
                qd_n: z(),
                tau_s_f: z(),
            },
            mode: Mode::Joint,
            q_d: z(),
            qd_d: z(),
            x_d: Isometry3::identity(),
            q_f: z(),
            qd_f: z(),
            x_f: Isometry3::identity(),
            traj_active: false,
            traj_q,
            traj_x,
            posture: z(),
            ws: Workspace {
                q_s: z(),
                qd_s: z(),
                tau_s: z(),
                e1: z(),
                e2: z(),
                j_n: Jacobian::zeros(n),
                tau_prev: z(),
            },
            out: StepOutput::zeros(n),
            params,
            model,
        })
    }

    /// The robot model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The validated parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The nominal state (q_n, q̇_n, τ_s^f) after the last step or start.
    pub fn state(&self) -> &NominalState {
        &self.state
    }

    /// The output of the last step.
    pub fn output(&self) -> &StepOutput {
        &self.out
    }

    /// Whether `start` has run (and no `stop` or failure since).
    pub fn is_running(&self) -> bool {
        self.running
    }

    /// The law the current setpoint selects.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Start or restart from `reading`: q_n = q_s, q̇_n = 0, τ_s^f = τ_s, and
    /// hold where the robot is (q_d = q_s, q̇_d = 0, or x_d = FK(q_s), as the
    /// `hold` setting says) until [`Controller::set_setpoint`]. Call it on the
    /// first reading and whenever the sensor stream restarts. Allocates nothing.
    pub fn start(&mut self, reading: &Reading<'_>) -> Result<(), StepError> {
        self.start_holding(reading, self.params.hold)
    }

    /// [`Controller::start`], holding in the law `hold` says whatever the
    /// configuration's `hold` (the single-mode laws hold in their own).
    pub(crate) fn start_holding(
        &mut self,
        reading: &Reading<'_>,
        hold: HoldMode,
    ) -> Result<(), StepError> {
        self.load(reading)?;
        let ws = &mut self.ws;
        self.state.q_n.copy_from(&ws.q_s);
        self.state.qd_n.fill(0.0);
        self.state.tau_s_f.copy_from(&ws.tau_s);
        self.q_d.copy_from(&ws.q_s);
        self.qd_d.fill(0.0);
        self.q_f.copy_from(&ws.q_s);
        self.qd_f.fill(0.0);
        if let Some(t) = &mut self.traj_q {
            t.hold(&ws.q_s, None);
        }
        self.traj_active = false;
        // The rate limit starts from the gravity-compensated hold.
        ws.tau_prev
            .copy_from(gravity(&self.model, &mut self.data_s, &ws.q_s));
        let x_s = equations::x_n(
            &self.model,
            &mut self.data_n,
            self.params.frame,
            &ws.q_s,
            &mut ws.j_n,
        );
        self.x_d = x_s;
        self.x_f = x_s;
        if let Some(t) = &mut self.traj_x {
            t.hold(&x_s);
        }
        self.mode = match hold {
            HoldMode::Joint => Mode::Joint,
            HoldMode::Task => Mode::Task,
        };
        match self
            .params
            .null_space
            .as_ref()
            .and_then(|ns| ns.posture.as_ref())
        {
            Some(p) => self.posture.copy_from(p),
            None => self.posture.copy_from(&ws.q_s),
        }
        self.running = true;
        Ok(())
    }

    /// Stop: `step` and `set_setpoint` refuse until the next `start`.
    pub fn stop(&mut self) {
        self.running = false;
    }

    /// Whether goals go through the trajectory generator (`[trajectory]`
    /// on).
    pub fn interpolates(&self) -> bool {
        self.traj_q.is_some()
    }

    /// [`Controller::start`] from `reading`, then take over `previous`'s
    /// nominal state (q_n, q̇_n, τ_s^f) and its last command (the rate
    /// limit's reference), so that a law rebuilt with new gains continues
    /// where the running one is instead of restarting the friction
    /// observer from zero. Both must be built for the same model.
    pub fn take_over(
        &mut self,
        previous: &Controller,
        reading: &Reading<'_>,
    ) -> Result<(), StepError> {
        self.start(reading)?;
        if previous.running && previous.model.nq() == self.model.nq() {
            self.state.q_n.copy_from(&previous.state.q_n);
            self.state.qd_n.copy_from(&previous.state.qd_n);
            self.state.tau_s_f.copy_from(&previous.state.tau_s_f);
            self.ws.tau_prev.copy_from(&previous.ws.tau_prev);
        }
        Ok(())
    }

    /// Validate and take a new setpoint (it also selects the law), as soon
    /// as the limits allow: [`Controller::set_goal`] of [`Goal::now`].
    pub fn set_setpoint(&mut self, setpoint: &Setpoint<'_>) -> Result<(), SetpointError> {
        self.set_goal(&Goal::now(*setpoint))
    }

    /// Validate and take a goal: the setpoint, the velocity to arrive with
    /// and the time to reach it in (followed with the trajectory on; with
    /// it off the target steps to the setpoint). On error the previous
    /// goal and motion stay. Allocates nothing on success.
    pub fn set_goal(&mut self, goal: &Goal<'_>) -> Result<(), SetpointError> {
        if !self.running {
            return Err(SetpointError::NotRunning);
        }
        if !(goal.reach_in.is_finite() && (0.0..=MAX_REACH_IN).contains(&goal.reach_in)) {
            return Err(SetpointError::ReachIn {
                value: goal.reach_in,
                max: MAX_REACH_IN,
            });
        }
        match goal.setpoint {
            Setpoint::Joint { q_d, qd_d } => self.set_joint_setpoint(q_d, qd_d, goal.reach_in),
            Setpoint::Task {
                position,
                orientation,
            } => self.set_task_setpoint(position, orientation, goal.task_velocity, goal.reach_in),
        }
    }

    /// [`Controller::set_goal`] for q_d (rad) and q̇_d (rad/s; `None`:
    /// zero): the joint-space law from now on.
    fn set_joint_setpoint(
        &mut self,
        q_d: &[Real],
        qd_d: Option<&[Real]>,
        reach_in: Real,
    ) -> Result<(), SetpointError> {
        let p = &self.params;
        let bound = p.setpoint_step.as_ref().filter(|_| self.traj_q.is_none());
        check_joint(&self.model, p, bound, &self.state.q_n, q_d, qd_d)?;
        if let (Some(t), Some(v)) = (&p.trajectory, qd_d)
            && let Some(i) = (0..v.len()).find(|&i| v[i].abs() > t.joint.velocity[i])
        {
            return Err(SetpointError::OverTrajectoryLimit {
                field: "qd_d",
                index: i,
                value: v[i],
                key: "trajectory.max_joint_velocity",
                limit: t.joint.velocity[i],
            });
        }
        if let Some(t) = &mut self.traj_q {
            if self.mode != Mode::Joint {
                // From task space: the generator starts from where the
                // nominal arm is and how it moves.
                t.hold(&self.state.q_n, Some(&self.state.qd_n));
            } else if !self.traj_active {
                // From the hold: from the target the law holds (q_n has
                // moved from it by the law's static error since the start,
                // a step of K_p times that).
                t.hold(&self.q_f, Some(&self.qd_f));
            }
            t.retarget(q_d, qd_d, reach_in, &p.shortest_path)?;
            self.traj_active = true;
        } else if self.mode != Mode::Joint {
            // The filter restarts from where the nominal arm is.
            self.q_f.copy_from(&self.state.q_n);
        }
        self.q_d.copy_from_slice(q_d);
        match qd_d {
            Some(v) => self.qd_d.copy_from_slice(v),
            None => self.qd_d.fill(0.0),
        }
        self.mode = Mode::Joint;
        Ok(())
    }

    /// [`Controller::set_goal`] for x_d (position, m; orientation, a unit
    /// quaternion; world frame) and the velocity to arrive with: the
    /// task-space law from now on.
    fn set_task_setpoint(
        &mut self,
        position: Vector3,
        orientation: Quaternion<Real>,
        velocity: Option<(Vector3, Vector3)>,
        reach_in: Real,
    ) -> Result<(), SetpointError> {
        let p = &self.params;
        let bound = p.setpoint_step.as_ref().filter(|_| self.traj_x.is_none());
        let x_d = check_task(
            p,
            bound,
            || {
                equations::x_n(
                    &self.model,
                    &mut self.data_n,
                    p.frame,
                    &self.state.q_n,
                    &mut self.ws.j_n,
                )
            },
            position,
            orientation,
        )?;
        if let Some((v, w)) = velocity {
            check_finite("linear_velocity", &v)?;
            check_finite("angular_velocity", &w)?;
            if let Some(t) = &p.trajectory {
                let over = |field, key, x: &Vector3, limit: Real| match (0..3)
                    .find(|&k| x[k].abs() > limit)
                {
                    Some(k) => Err(SetpointError::OverTrajectoryLimit {
                        field,
                        index: k,
                        value: x[k],
                        key,
                        limit,
                    }),
                    None => Ok(()),
                };
                over(
                    "linear_velocity",
                    "trajectory.max_linear_velocity",
                    &v,
                    t.task.linear_velocity,
                )?;
                over(
                    "angular_velocity",
                    "trajectory.max_angular_velocity",
                    &w,
                    t.task.angular_velocity,
                )?;
            }
        }
        let x_n = if self.mode != Mode::Task {
            Some(equations::x_n(
                &self.model,
                &mut self.data_n,
                p.frame,
                &self.state.q_n,
                &mut self.ws.j_n,
            ))
        } else {
            None
        };
        if let Some(t) = &mut self.traj_x {
            match &x_n {
                // From joint space: from where the nominal arm is.
                Some(x_n) => t.hold(x_n),
                // From the task hold: from the pose the law holds.
                None if !self.traj_active => t.hold(&self.x_f),
                None => {}
            }
            t.retarget(&x_d, velocity, reach_in)?;
            self.traj_active = true;
        } else if self.mode != Mode::Task
            && let Some(x_n) = x_n
        {
            self.x_f = x_n;
        }
        self.x_d = x_d;
        self.mode = Mode::Task;
        Ok(())
    }

    /// Copy a reading into the workspace after checking it.
    fn load(&mut self, r: &Reading<'_>) -> Result<(), StepError> {
        check_reading(self.model.nq(), r)?;
        self.ws.q_s.copy_from_slice(r.q_s);
        self.ws.qd_s.copy_from_slice(r.qd_s);
        self.ws.tau_s.copy_from_slice(r.tau_s);
        Ok(())
    }

    /// One control period: read (q_s, q̇_s, τ_s)(t), run eqs. (1)–(7) (with
    /// (2') and (2.1') in task mode) and the enabled extensions, and return
    /// τ_c(t+1) with its parts. Allocates nothing.
    pub fn step(&mut self, reading: &Reading<'_>) -> Result<&StepOutput, StepError> {
        if !self.running {
            return Err(StepError::NotRunning);
        }
        self.load(reading)?;

        // (1)
        equations::tau_s_f(self.params.alpha, &self.ws.tau_s, &mut self.state.tau_s_f);
        self.out
            .g
            .copy_from(gravity(&self.model, &mut self.data_s, &self.ws.q_s));

        // (2) or (2') and (2.1'), from q_n(t), q̇_n(t).
        self.out.tau_ext.fill(0.0);
        match self.mode {
            Mode::Joint => self.tau_task_in_joint_space(),
            Mode::Task => self.tau_task_in_task_space(),
        }
        let p = &self.params;
        let (st, ws, out) = (&mut self.state, &mut self.ws, &mut self.out);
        if let Some(lp) = &p.joint_limit_push {
            extensions::joint_limit_push(
                lp.margin,
                lp.stiffness,
                &p.lower,
                &p.upper,
                &st.q_n,
                &mut out.tau_ext,
            );
        }
        out.tau_task += &out.tau_ext;

        // (3)–(5)
        equations::qdd_n(
            &p.kr_inv,
            &out.tau_task,
            &st.tau_s_f,
            &mut ws.e1,
            &mut out.qdd_n,
        );
        equations::qd_n(p.dt, &out.qdd_n, &mut st.qd_n);
        equations::q_n(p.dt, &st.qd_n, &mut st.q_n);
        // (6), (7)
        equations::f(
            &p.kr, &p.kl, &p.klp, &st.qd_n, &ws.qd_s, &st.q_n, &ws.q_s, &mut ws.e1, &mut ws.e2,
            &mut out.f,
        );
        equations::tau_c(&out.tau_task, &out.f, &mut out.tau_c);

        out.rate_limited = match &p.torque_step_limit {
            Some(max_step) => extensions::torque_rate_limit(max_step, &ws.tau_prev, &mut out.tau_c),
            None => 0,
        };
        out.torque_limited = match &p.torque_limit {
            Some(max) => extensions::torque_limit(max, &mut out.tau_c),
            None => 0,
        };
        if let Some(index) = out.tau_c.iter().position(|x| !x.is_finite()) {
            self.running = false;
            return Err(StepError::NonFiniteCommand {
                index,
                value: out.tau_c[index],
            });
        }
        ws.tau_prev.copy_from(&out.tau_c);
        out.q_n.copy_from(&st.q_n);
        out.qd_n.copy_from(&st.qd_n);
        out.tau_s_f.copy_from(&st.tau_s_f);
        out.mode = self.mode;
        Ok(&self.out)
    }

    /// Eq. (2) into τ_task: the joint target is the trajectory's point and
    /// velocity, else q_d (filtered, when the setpoint filter is on) and
    /// q̇_d, aimed along the shortest path.
    fn tau_task_in_joint_space(&mut self) {
        let p = &self.params;
        let (st, ws, out) = (&self.state, &mut self.ws, &mut self.out);
        if let Some(t) = self.traj_q.as_mut().filter(|_| self.traj_active) {
            // The trajectory's point and velocity replace q_d, q̇_d.
            t.step(p.dt, &mut self.q_f, &mut self.qd_f);
        } else {
            if let Some(beta) = p.setpoint_filter_beta {
                extensions::filter_q_d(beta, &p.shortest_path, &self.q_d, &mut self.q_f);
            } else {
                self.q_f.copy_from(&self.q_d);
            }
            self.qd_f.copy_from(&self.qd_d);
        }
        extensions::shortest_path(&p.shortest_path, &st.q_n, &self.q_f, &mut out.q_d);
        equations::tau_task_joint(
            &p.kp,
            &p.kd,
            &p.ks_inv,
            &st.q_n,
            &st.qd_n,
            &out.q_d,
            &self.qd_f,
            &out.g,
            &mut ws.e1,
            &mut out.tau_task,
        );
        out.x_n = Isometry3::identity();
        out.x_e = Vector6::zeros();
    }

    /// Eqs. (2') and (2.1') into τ_task: x_n = FK(q_n) and the error to the
    /// task target (the trajectory's pose, else x_d, filtered when the
    /// setpoint filter is on); the null-space term into τ_ext.
    fn tau_task_in_task_space(&mut self) {
        let p = &self.params;
        let (st, ws, out) = (&self.state, &mut self.ws, &mut self.out);
        if let Some(t) = self.traj_x.as_mut().filter(|_| self.traj_active) {
            // (2.1') damps J q̇_n against zero: the trajectory's
            // velocity has no place in it, only its pose.
            t.step(p.dt);
            self.x_f = t.pose();
        } else if let Some(beta) = p.setpoint_filter_beta {
            extensions::filter_x_d(beta, &self.x_d, &mut self.x_f);
        } else {
            self.x_f = self.x_d;
        }
        out.x_d = self.x_f;
        out.x_n = equations::x_n(&self.model, &mut self.data_n, p.frame, &st.q_n, &mut ws.j_n);
        out.x_e = equations::x_e(&out.x_n, &out.x_d);
        equations::tau_task_task(
            &ws.j_n,
            &p.ktp,
            &p.ktd,
            &out.x_e,
            &st.qd_n,
            &out.g,
            &mut out.tau_task,
        );
        if let Some(ns) = &p.null_space {
            extensions::null_space_torque(
                &ws.j_n,
                ns.lambda,
                &ns.stiffness,
                &ns.damping,
                &p.shortest_path,
                &self.posture,
                &st.q_n,
                &st.qd_n,
                &mut ws.e1,
                &mut out.tau_ext,
            );
        }
    }
}

impl Law for Controller {
    fn name(&self) -> &str {
        "compliant (joint and task space)"
    }

    fn model(&self) -> &Model {
        Controller::model(self)
    }

    fn dt(&self) -> Real {
        self.params().dt
    }

    fn task_frame(&self) -> FrameId {
        self.params().frame
    }

    fn start(&mut self, reading: &Reading<'_>) -> Result<(), StepError> {
        Controller::start(self, reading)
    }

    fn set_setpoint(&mut self, setpoint: &Setpoint<'_>) -> Result<(), SetpointError> {
        Controller::set_setpoint(self, setpoint)
    }

    fn set_goal(&mut self, goal: &Goal<'_>) -> Result<(), SetpointError> {
        Controller::set_goal(self, goal)
    }

    /// [`Controller::step`]; τ_c is copied into `tau_c` (length n).
    fn step(&mut self, reading: &Reading<'_>, tau_c: &mut [Real]) -> Result<(), StepError> {
        let out = Controller::step(self, reading)?;
        tau_c.copy_from_slice(out.tau_c.as_slice());
        Ok(())
    }

    fn stop(&mut self) {
        Controller::stop(self);
    }

    /// The nominal state, τ_task and f of the last step; x_n in task mode
    /// (in joint mode the node computes FK(q_n), which the step skips).
    fn status(&self) -> LawStatus<'_> {
        status_of(self.output())
    }
}

/// What the status sample shows of a step of the formulation's law (and of
/// the single-space laws, which run the same step).
pub(crate) fn status_of(out: &StepOutput) -> LawStatus<'_> {
    LawStatus {
        mode: out.mode,
        q_n: Some(out.q_n.as_slice()),
        qd_n: Some(out.qd_n.as_slice()),
        tau_task: Some(out.tau_task.as_slice()),
        f: Some(out.f.as_slice()),
        x_n: (out.mode == Mode::Task).then_some(out.x_n),
    }
}
