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
//! Where things are (one file each):
//! - [`equations`] (`equations.rs`): the formulation's equations (1)–(7),
//!   (2') and (2.1'), one small pure function each, named for its quantity,
//!   and the task-space error (rotation vector, documented there).
//! - [`Law`] ([`law`], `law.rs`): the trait a law implements to run as the
//!   controller process, and [`LawStatus`], what its status sample shows.
//! - [`laws`] (`laws/`): the built-in laws. [`Controller`]
//!   (`laws/compliant.rs`): the formulation's law, state (q_n, q̇_n, τ_s^f),
//!   setpoint, preallocated workspace, [`Controller::step`] composing the
//!   equations, joint and task space switched by the setpoint's kind;
//!   [`JointSpaceLaw`] and [`TaskSpaceLaw`] (`laws/single_space.rs`): the
//!   same law held to one space; [`JointImpedanceLaw`] (PD plus gravity) and
//!   [`CartesianImpedanceLaw`] (franka_ros-style task-space impedance)
//!   (`laws/impedance.rs`): baselines on the measured state for comparison.
//! - [`AnyLaw`] (`registry.rs`): the built-in laws by name ([`LAW_NAMES`],
//!   the controller binary's `controller.law`).
//! - `checks.rs`: the checks of readings and setpoints every law makes
//!   (errors name the field, the value and the accepted range).
//! - [`config`] (`config.rs`): [`ControllerConfig`] as written in TOML
//!   (serde), with the embedded defaults [`config::DEFAULTS_TOML`] under a
//!   robot package's `[controller]`.
//! - [`Params`] (`params.rs`): the configuration validated against a
//!   model, the matrices the law uses; `validate.rs`:
//!   [`ControllerConfig::validate`], table by table ([`ConfigError`] names
//!   field, value and accepted range).
//! - [`Reading`], [`Setpoint`], [`StepOutput`] and the step's errors
//!   (`io.rs`): what goes in and out of a step.
//! - [`extensions`] (`extensions.rs`): torque limit (on by default),
//!   torque-rate limit, null-space term, setpoint filter, shortest path for
//!   continuous joints (on by default), joint-limit push; each documented
//!   with its default.
//! - [`trajectory`] (`trajectory.rs`): the online trajectory generator
//!   (Ruckig) behind every goal (`[trajectory]`, on by default).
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
mod validate;

pub use config::{
    ConfigParseError, ControllerConfig, HoldMode, MatrixSpec, SetpointStepConfig, TrajectoryConfig,
    VectorSpec,
};
pub use io::{
    Goal, MAX_REACH_IN, Mode, NominalState, QUATERNION_NORM_TOLERANCE, Reading, Setpoint,
    SetpointError, StepError, StepOutput,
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
