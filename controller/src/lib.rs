//! The compliant control laws of Pliant: joint- and task-space control with
//! a nominal motor plant and a friction observer, as formulated in the
//! design's "The control law" (eqs. (1)–(7), (2'), (2.1')), IPC-free and
//! allocation-free per step.
//!
//! ```
//! use controller::{Controller, ControllerConfig, Reading, Setpoint};
//! use model::Model;
//!
//! let model = Model::gen3();
//! let n = model.nq();
//! // Gen3 defaults with one gain overridden by a partial TOML.
//! let config = ControllerConfig::gen3_default().merged_with_toml("[gains]\nkd = 3.0\n")?;
//! let mut ctl = Controller::new(&config, model)?;
//!
//! let (q_s, qd_s, tau_s) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
//! let reading = Reading { q_s: &q_s, qd_s: &qd_s, tau_s: &tau_s };
//! ctl.start(&reading)?; // q_n = q_s, q̇_n = 0, τ_s^f = τ_s; hold q_d = q_s
//!
//! let q_d = vec![0.1; n];
//! ctl.set_setpoint(&Setpoint::Joint { q_d: &q_d, qd_d: None })?;
//! let out = ctl.step(&reading)?; // one Δt = 1 ms
//! assert_eq!(out.tau_c.len(), n);
//! assert!(out.tau_c.iter().all(|t| t.is_finite()));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Where things are:
//! - [`equations`]: the equations, one small pure function each, named for its
//!   quantity, and the task-space error (rotation vector, documented there).
//! - [`Controller`]: state (q_n, q̇_n, τ_s^f), setpoint, preallocated
//!   workspace; [`Controller::step`] composes the law. Start and restart
//!   initialise from the reading and hold where the robot is.
//! - [`Law`] ([`law`]): what a law provides to run as the
//!   controller process; [`JointSpaceLaw`], [`TaskSpaceLaw`] and
//!   [`Controller`] (both, switched by the setpoint's kind) implement it.
//! - [`impedance`]: two baseline laws on the measured state for comparison,
//!   [`JointImpedanceLaw`] (PD plus gravity) and [`CartesianImpedanceLaw`]
//!   (franka_ros-style task-space impedance); [`AnyLaw`] picks one of the
//!   built-in laws by name ([`LAW_NAMES`]).
//! - [`config`]: [`ControllerConfig`] in TOML (serde), with the embedded Gen3
//!   defaults [`config::DEFAULTS_TOML`] under a robot package's `[controller]`; [`ControllerConfig::validate`] checks it
//!   against a model ([`ConfigError`] names field, value and accepted range).
//! - [`extensions`]: torque limit (on by default), torque-rate limit,
//!   null-space term, setpoint filter, shortest path for continuous joints
//!   (on by default), joint-limit push; each documented with its default.
//! - [`trajectory`]: minimum-jerk setpoint trajectories (`[trajectory]`,
//!   off by default; the node turns it on for real hardware).
//!
//! Units are SI: rad, rad/s, Nm (m, N for prismatic joints), s. Cartesian
//! quantities are in the world frame (the URDF root).

#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod checks;
pub mod config;
pub mod equations;
pub mod extensions;
mod io;
pub mod law;
pub mod laws;
mod params;
mod registry;
pub mod trajectory;

pub use config::{
    ConfigParseError, ControllerConfig, HoldMode, MatrixSpec, SetpointStepConfig, TrajectoryConfig,
    TrajectorySwitch, VectorSpec,
};
pub use io::{
    Mode, NominalState, QUATERNION_NORM_TOLERANCE, Reading, Setpoint, SetpointError, StepError,
    StepOutput,
};
pub use law::{Law, LawStatus};
pub use laws::impedance::{
    CARTESIAN_IMPEDANCE, CartesianImpedanceLaw, DEFAULT_MAX_TORQUE_RATE, JOINT_IMPEDANCE,
    JointImpedanceLaw,
};
pub use laws::{Controller, JointSpaceLaw, TaskSpaceLaw};
pub use params::{
    ConfigError, LimitPushParams, NullSpaceParams, Params, Reach, SetpointStepParams,
    TrajectoryParams,
};
pub use registry::{AnyLaw, AnyLawError, COMPLIANT, LAW_NAMES};
