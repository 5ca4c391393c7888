//! The [`Law`] trait: what a control law provides to run as the controller
//! process (`controller_node::ControlNode` drives it; one per robot).
//!
//! The node calls, in this order: [`Law::start`] on the first valid sensor
//! sample (and again after a lost sensor stream), [`Law::set_setpoint`]
//! whenever a setpoint arrives (and to re-apply the goal after a start),
//! [`Law::step`] once per sensor sample, [`Law::stop`] when the stream is
//! lost. Every vector is in joint-vector order (the model's joints), length
//! [`Model::nq`], SI units (rad, rad/s, Nm; m, m/s, N for prismatic joints);
//! poses are in the world frame (the URDF root).
//!
//! The formulation's laws are the first implementations:
//! [`crate::JointSpaceLaw`] (eqs. (1)–(7)), [`crate::TaskSpaceLaw`] (eqs.
//! (1), (2'), (2.1'), (3)–(7)) and [`crate::Controller`], both in one,
//! switched by the setpoint's kind: the law the `controller` binary runs.
//!
//! A law with no nominal plant (a plain PD, say) implements the required
//! methods only: the status sample then shows the measurement where the
//! nominal state would be ([`LawStatus`]'s defaults).

use crate::io::{Goal, Mode, Reading, Setpoint, SetpointError, StepError};
use model::math::{Isometry3, Real};
use model::{FrameId, Model};

/// What the status sample shows of the last step. `None` fields take the
/// documented default, so a law reports only what it has.
#[derive(Debug, Clone, Copy)]
pub struct LawStatus<'a> {
    /// The law of the last step (joint or task space).
    pub mode: Mode,
    /// q_n(t+1), nominal joint positions, rad. `None`: the law has no
    /// nominal plant; the status shows the measured q_s(t).
    pub q_n: Option<&'a [Real]>,
    /// q̇_n(t+1), nominal joint velocities, rad/s. `None`: the measured q̇_s(t).
    pub qd_n: Option<&'a [Real]>,
    /// τ_task(t+1), the torque the law asks of the arm before friction
    /// compensation, Nm. `None`: τ_c.
    pub tau_task: Option<&'a [Real]>,
    /// f(t+1), the friction estimate, Nm. `None`: zero (no observer).
    pub f: Option<&'a [Real]>,
    /// x_n, the task frame's pose, world from frame. `None`: FK of the
    /// joint positions shown (q_n or q_s) at [`Law::task_frame`].
    pub x_n: Option<Isometry3>,
}

impl LawStatus<'_> {
    /// A joint-space law with nothing to report but τ_c: every field defaults.
    pub const JOINT: LawStatus<'static> = LawStatus {
        mode: Mode::Joint,
        q_n: None,
        qd_n: None,
        tau_task: None,
        f: None,
        x_n: None,
    };
}

/// A control law that can run as the controller process.
///
/// Contract:
/// - [`Law::step`] and [`Law::set_setpoint`] (when it accepts) allocate
///   nothing, take no locks and do no I/O: they run in the 1 kHz loop.
/// - A refused setpoint changes nothing: the previous target stays.
/// - After [`Law::start`] and before any setpoint the law holds the arm
///   where the reading says it is.
/// - A reading is finite and of length n when the node hands it over; a
///   law may still check it (an error of kind [`StepError::WrongLength`] or
///   [`StepError::NonFinite`] makes the node ignore the sample).
/// - Any other step error, and a non-finite τ_c, is a fault: the node stops
///   commanding for good.
pub trait Law {
    /// Short name for logs (`controller: ... law <name>`).
    fn name(&self) -> &str;

    /// The robot model; its joint count [`Model::nq`] is the length of
    /// every vector in and out.
    fn model(&self) -> &Model;

    /// Δt, the control period the law is designed for, s (the sensor
    /// timeout counts in these periods).
    fn dt(&self) -> Real;

    /// The frame whose pose the status sample reports (x_n). Default: the
    /// model's end frame (the last link).
    fn task_frame(&self) -> FrameId {
        self.model().end_frame()
    }

    /// Start or restart from `reading`: initialise the law's state from the
    /// measurement and hold where the arm is until a setpoint arrives.
    /// Called on the first reading and after every lost sensor stream.
    fn start(&mut self, reading: &Reading<'_>) -> Result<(), StepError>;

    /// Validate and take a setpoint (joint q_d, q̇_d or task x_d). Refuse it
    /// with an error naming the bound broken (e.g.
    /// [`SetpointError::NotSupported`] for a kind the law does not take);
    /// on error the previous target stays.
    fn set_setpoint(&mut self, setpoint: &Setpoint<'_>) -> Result<(), SetpointError>;

    /// Validate and take a goal: a setpoint with the velocity to arrive
    /// with and the time to reach it in ([`Goal`]), what the node hands
    /// over for every setpoint sample. Default: [`Law::set_setpoint`] of
    /// `goal.setpoint` (its q̇_d included); a law without a trajectory
    /// generator reaches every goal as a step, so it has no use for
    /// `reach_in` and `task_velocity`.
    fn set_goal(&mut self, goal: &Goal<'_>) -> Result<(), SetpointError> {
        self.set_setpoint(&goal.setpoint)
    }

    /// One control period: the reading (q_s, q̇_s, τ_s)(t) in, the joint
    /// torque command τ_c(t+1), Nm, written into `tau_c` (length n,
    /// preallocated by the caller: the wire sample itself).
    fn step(&mut self, reading: &Reading<'_>, tau_c: &mut [Real]) -> Result<(), StepError>;

    /// Stop: no step until the next [`Law::start`].
    fn stop(&mut self);

    /// Start from `reading` in place of `previous`, the law running until
    /// now (a live change of gains or of the law: the node blends the two
    /// commands, see `controller_node`). A law that can continue
    /// `previous`'s internal state (a nominal plant, a filter) takes it over
    /// here; the default starts afresh from the measurement.
    fn take_over(&mut self, previous: &Self, reading: &Reading<'_>) -> Result<(), StepError>
    where
        Self: Sized,
    {
        let _ = previous;
        self.start(reading)
    }

    /// Whether the HAL followed drives real hardware (`true`) or a
    /// simulation, told on every start and hot swap. Default: ignored (the
    /// built-in laws behave the same on both; a lab's law may want to
    /// know). Allocates nothing.
    fn set_real_hardware(&mut self, real: bool) {
        let _ = real;
    }

    /// What the status sample shows of the last step. Default:
    /// [`LawStatus::JOINT`] (measurement for the nominal state, τ_c for
    /// τ_task, no friction estimate).
    fn status(&self) -> LawStatus<'_> {
        LawStatus::JOINT
    }
}
