//! The controller configuration as written in TOML, with embedded Gen3 defaults.
//!
//! A [`ControllerConfig`] is plain data: it is checked against a robot model
//! only when a [`crate::Controller`] is built ([`ControllerConfig::validate`]).
//!
//! TOML layout (every field but the gains shown in `config/defaults.toml`,
//! embedded as [`DEFAULTS_TOML`]; a robot package's `[controller]` table is
//! merged over it and gives the gains, [`ControllerConfig::for_package`]):
//!
//! ```toml
//! dt = 0.001            # s
//! alpha = 0.8414        # eq. (1), 0 <= alpha < 1
//! hold = "joint"        # or "task"
//! # end_frame = "end_effector_link"
//!
//! [gains]               # n×n: kp kd ks kr kl klp; 6×6: ktp ktd
//! kp = [20.0, 20.0, 20.0, 20.0, 10.0, 10.0, 10.0]   # diagonal
//! kd = 2.0                                           # same on the diagonal
//! # ks = [[4000.0, 0.0], [0.0, 4000.0]]              # full, list of rows
//!
//! [torque_limit]        # extensions: see crate::extensions
//! [torque_rate_limit]
//! [null_space]
//! [setpoint_filter]
//! [setpoint_step]       # largest step of one setpoint while filter and trajectory are off
//! [trajectory]          # the online trajectory generator behind every goal (on by default)
//! [shortest_path]
//! [joint_limit_push]
//! ```

use model::math::Real;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The robot-neutral defaults (`controller/config/defaults.toml`):
/// everything but `[gains]`, which a robot package gives.
pub const DEFAULTS_TOML: &str = include_str!("../config/defaults.toml");

/// A matrix as written in TOML: a scalar `s` (meaning `s I`), a vector (the
/// diagonal) or a list of rows (the full matrix). Units are those of the field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum MatrixSpec {
    /// `s I`.
    Scalar(Real),
    /// `diag(v)`.
    Diagonal(Vec<Real>),
    /// Full matrix, row-major: `rows[i][j]` is entry (i, j).
    Full(Vec<Vec<Real>>),
}

/// A per-joint vector as written in TOML: one value for every joint, or one
/// value per joint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum VectorSpec {
    /// The same value for every joint.
    Scalar(Real),
    /// One value per joint, in joint-vector order.
    PerJoint(Vec<Real>),
}

/// What the controller holds after (re)start until a setpoint arrives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HoldMode {
    /// Joint space, q_d = q_s, q̇_d = 0.
    Joint,
    /// Task space, x_d = FK(q_s) at the task frame.
    Task,
}

/// The gain matrices of the formulation (`[gains]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainsConfig {
    /// K_p, joint compliance proportional gain, n×n, Nm/rad; positive semi-definite.
    pub kp: MatrixSpec,
    /// K_d, joint compliance derivative gain, n×n, Nm·s/rad; positive semi-definite.
    pub kd: MatrixSpec,
    /// K_s, joint stiffness, n×n, Nm/rad; positive definite.
    pub ks: MatrixSpec,
    /// K_r, rotor inertia, n×n, kg·m²; positive definite.
    pub kr: MatrixSpec,
    /// K_l, friction observer gain 1, n×n, 1/s.
    pub kl: MatrixSpec,
    /// K_lp, friction observer gain 2, n×n, 1/s.
    pub klp: MatrixSpec,
    /// K_tp, task compliance proportional gain, 6×6 (x, y, z, then rotation
    /// about x, y, z in world axes): N/m and Nm/rad; positive semi-definite.
    pub ktp: MatrixSpec,
    /// K_td, task compliance derivative gain, 6×6: N·s/m and Nm·s/rad;
    /// positive semi-definite.
    pub ktd: MatrixSpec,
}

/// Extension: per-joint torque limit on τ_c (`[torque_limit]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TorqueLimitConfig {
    /// Apply the limit. Gen3 default: `true` (the HAL refuses commands beyond
    /// the URDF effort, which would brake the arm).
    pub enabled: bool,
    /// |τ_c,i| bound, Nm (N for prismatic joints), > 0; omitted = the URDF
    /// effort limit of each joint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<VectorSpec>,
}

/// Extension: torque-rate limit on τ_c (`[torque_rate_limit]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TorqueRateLimitConfig {
    /// Apply the limit. Default `false`.
    pub enabled: bool,
    /// Largest |dτ_c/dt| per joint, Nm/s, > 0 (per cycle: `max_rate * dt`).
    pub max_rate: VectorSpec,
}

/// Extension: null-space posture and damping term in task space (`[null_space]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NullSpaceConfig {
    /// Apply the term. Default `false`.
    pub enabled: bool,
    /// Posture stiffness per joint, Nm/rad, >= 0.
    pub stiffness: VectorSpec,
    /// Null-space damping per joint, Nm·s/rad, >= 0.
    pub damping: VectorSpec,
    /// Damping λ of the pseudo-inverse J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹, in the
    /// Jacobian's units (m or rad per rad), > 0 (keeps the inverse defined at
    /// singularities).
    pub lambda: Real,
    /// Posture, rad; omitted = q_s at (re)start.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub posture: Option<Vec<Real>>,
}

/// Extension: first-order setpoint filter (`[setpoint_filter]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetpointFilterConfig {
    /// Apply the filter. Default `false`.
    pub enabled: bool,
    /// Time constant T, s, > 0: each cycle the filtered target moves
    /// `1 - exp(-dt / T)` of the way to the setpoint.
    pub time_constant: Real,
}

/// Largest step one setpoint may ask from the nominal state while
/// `[setpoint_filter]` and `[trajectory]` are off (`[setpoint_step]`): without interpolation a
/// step is a jump of the law's target, which a real arm cannot follow.
/// Steps are measured from q_n (joint) or from x_n = FK(q_n) (task); a
/// continuous joint with `[shortest_path]` on counts its shortest way.
/// Omitted: the Gen3 defaults below (see `config/defaults.toml` for why).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetpointStepConfig {
    /// Apply the bounds. Default `true`.
    pub enabled: bool,
    /// Largest |q_d,i - q_n,i| per joint, rad (m for prismatic joints), > 0.
    /// Default 0.5.
    pub max_joint: Real,
    /// Largest |p_d - p_n| of the task frame's origin, m, > 0. Default 0.2.
    pub max_position: Real,
    /// Largest rotation angle from the nominal to the desired task-frame
    /// orientation, rad, > 0 (at most π is ever measured). Default 0.5.
    pub max_rotation: Real,
}

impl Default for SetpointStepConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            max_joint: 0.5,
            max_position: 0.2,
            max_rotation: 0.5,
        }
    }
}

/// Extension: the online trajectory generator behind every goal
/// (`[trajectory]`, see [`crate::trajectory`]). A goal is reached along the
/// time-optimal motion from the target's current position, velocity and
/// acceleration within these per-axis limits. Exclusive with
/// `[setpoint_filter]`. Omitted: the defaults below (see
/// `config/defaults.toml` for why).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectoryConfig {
    /// Shape goals with the generator. Default `true`, on real hardware and
    /// in simulation alike; `false` hands each goal to the law as a step
    /// (what the demo's and `pliant compare`'s step phases measure).
    pub enabled: bool,
    /// Peak joint velocity, rad/s (m/s for prismatic joints), > 0, scalar
    /// or per joint. Default 1.0.
    pub max_joint_velocity: VectorSpec,
    /// Peak joint acceleration, rad/s² (m/s²), > 0, scalar or per joint.
    /// Default 3.0.
    pub max_joint_acceleration: VectorSpec,
    /// Peak joint jerk, rad/s³ (m/s³), > 0, scalar or per joint. Default 30.
    pub max_joint_jerk: VectorSpec,
    /// Peak speed of the task frame's origin along each world axis, m/s,
    /// > 0. Default 0.25.
    pub max_linear_velocity: Real,
    /// Peak acceleration of the origin along each world axis, m/s², > 0.
    /// Default 1.0.
    pub max_linear_acceleration: Real,
    /// Peak jerk of the origin along each world axis, m/s³, > 0. Default 10.
    pub max_linear_jerk: Real,
    /// Peak angular speed of the frame about each world axis, rad/s, > 0.
    /// Default 1.0.
    pub max_angular_velocity: Real,
    /// Peak angular acceleration about each world axis, rad/s², > 0.
    /// Default 3.0.
    pub max_angular_acceleration: Real,
    /// Peak angular jerk about each world axis, rad/s³, > 0. Default 30.
    pub max_angular_jerk: Real,
    /// A target moving at a goal's velocity with no new goal for this long
    /// comes to rest at the last goal, s, > 0. Default 0.2 (two periods of
    /// a 10 Hz stream).
    pub stream_timeout: Real,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            max_joint_velocity: VectorSpec::Scalar(1.0),
            max_joint_acceleration: VectorSpec::Scalar(3.0),
            max_joint_jerk: VectorSpec::Scalar(30.0),
            max_linear_velocity: 0.25,
            max_linear_acceleration: 1.0,
            max_linear_jerk: 10.0,
            max_angular_velocity: 1.0,
            max_angular_acceleration: 3.0,
            max_angular_jerk: 30.0,
            stream_timeout: 0.2,
        }
    }
}

/// Extension: shortest-path targets for continuous joints (`[shortest_path]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShortestPathConfig {
    /// Apply it. Default `true`: `q_d + 2πk` are one pose of a continuous joint.
    pub enabled: bool,
}

/// Extension: spring pushing q_n away from finite joint limits (`[joint_limit_push]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointLimitPushConfig {
    /// Apply the push. Default `false`.
    pub enabled: bool,
    /// Distance from a limit where the push starts, rad (or m), >= 0.
    pub margin: Real,
    /// Spring rate of the push, Nm/rad (or N/m), >= 0.
    pub stiffness: Real,
}

fn default_law() -> String {
    "compliant".to_string()
}

/// Everything the controller is configured with. Build it from
/// [`ControllerConfig::gen3_default`], [`ControllerConfig::from_toml_str`]
/// (a complete document) or [`ControllerConfig::merged_with_toml`] (a partial
/// document over a base).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// The control law the `controller` binary runs: `compliant` (the
    /// formulation, joint and task space), `joint-impedance` or
    /// `cartesian-impedance` (`crate::LAW_NAMES`). A custom law's binary
    /// ignores it.
    #[serde(default = "default_law")]
    pub law: String,
    /// Control period Δt, s, > 0.
    pub dt: Real,
    /// Low-pass coefficient α of eq. (1), 0 <= α < 1.
    pub alpha: Real,
    /// What to hold after (re)start until a setpoint arrives.
    pub hold: HoldMode,
    /// Name of the task-space frame; `None` = [`model::Model::end_frame`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_frame: Option<String>,
    /// The formulation's gain matrices.
    pub gains: GainsConfig,
    /// Extension: torque limit.
    pub torque_limit: TorqueLimitConfig,
    /// Extension: torque-rate limit.
    pub torque_rate_limit: TorqueRateLimitConfig,
    /// Extension: null-space term (task space).
    pub null_space: NullSpaceConfig,
    /// Extension: setpoint filter.
    pub setpoint_filter: SetpointFilterConfig,
    /// Largest setpoint step while the filter and the trajectory are off.
    #[serde(default)]
    pub setpoint_step: SetpointStepConfig,
    /// Extension: minimum-jerk setpoint trajectories.
    #[serde(default)]
    pub trajectory: TrajectoryConfig,
    /// Extension: shortest path for continuous joints.
    pub shortest_path: ShortestPathConfig,
    /// Extension: joint-limit push.
    pub joint_limit_push: JointLimitPushConfig,
}

/// Errors of reading a configuration from TOML.
#[derive(Debug, Error)]
pub enum ConfigParseError {
    /// Not TOML, a missing or unknown field, or a value of the wrong type.
    #[error("controller configuration: {0}")]
    Toml(#[from] toml::de::Error),
    /// The base configuration could not be written as TOML for merging.
    #[error("controller configuration cannot be written as TOML: {0}")]
    Serialize(#[from] toml::ser::Error),
}

impl ControllerConfig {
    /// The built-in Kinova Gen3 7-DOF package's configuration.
    pub fn gen3_default() -> Self {
        Self::for_package(&robots::Package::gen3())
            .expect("the built-in Gen3 package's [controller] is complete (tested)")
    }

    /// A robot package's configuration: its `[controller]` table merged
    /// over [`DEFAULTS_TOML`].
    pub fn for_package(pkg: &robots::Package) -> Result<Self, ConfigParseError> {
        Self::from_package_table(pkg.controller.clone())
    }

    /// `table` (a package's `[controller]`) merged over [`DEFAULTS_TOML`].
    pub fn from_package_table(table: toml::Table) -> Result<Self, ConfigParseError> {
        Ok(Self::defaults_merged(table)?.try_into()?)
    }

    /// [`DEFAULTS_TOML`] with `table` merged over it, untyped (e.g. for a
    /// loader that reports its own key paths).
    pub fn defaults_merged(table: toml::Table) -> Result<toml::Table, ConfigParseError> {
        let mut base: toml::Table = toml::from_str(DEFAULTS_TOML)?;
        model::config::merge_toml(&mut base, table);
        Ok(base)
    }

    /// Parse a complete configuration: every field must be present (except the
    /// optional ones) and no unknown field is accepted.
    pub fn from_toml_str(s: &str) -> Result<Self, ConfigParseError> {
        Ok(toml::from_str(s)?)
    }

    /// This configuration with the fields given in the partial TOML `s`
    /// replaced: tables merge key by key, any other value (scalar, array,
    /// matrix) replaces the base value whole ([`model::config::merge_toml`],
    /// the rule of every Pliant configuration).
    pub fn merged_with_toml(&self, s: &str) -> Result<Self, ConfigParseError> {
        let mut base = toml::Table::try_from(self)?;
        let user: toml::Table = toml::from_str(s)?;
        model::config::merge_toml(&mut base, user);
        Ok(base.try_into()?)
    }

    /// The configuration as TOML, e.g. to write a complete file to edit.
    pub fn to_toml_string(&self) -> Result<String, ConfigParseError> {
        Ok(toml::to_string(self)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gen3_defaults_match_the_issue() {
        let c = ControllerConfig::gen3_default();
        assert_eq!(c.dt, 0.001);
        assert!((c.alpha - 0.8414).abs() < 1e-12);
        assert_eq!(
            c.gains.ks,
            MatrixSpec::Diagonal(vec![4000.0, 4000.0, 4000.0, 4000.0, 3500.0, 3500.0, 3500.0])
        );
        assert_eq!(
            c.gains.ktp,
            MatrixSpec::Diagonal(vec![200.0, 200.0, 200.0, 100.0, 100.0, 100.0])
        );
        assert!(c.torque_limit.enabled && c.shortest_path.enabled);
        assert!(!c.torque_rate_limit.enabled && !c.null_space.enabled);
        assert!(!c.setpoint_filter.enabled && !c.joint_limit_push.enabled);
        assert_eq!(c.trajectory, TrajectoryConfig::default());
        assert!(c.trajectory.enabled);
    }

    #[test]
    fn partial_toml_overrides_only_given_fields() {
        let base = ControllerConfig::gen3_default();
        let c = base
            .merged_with_toml("dt = 0.002\n[gains]\nkd = 3\n[null_space]\nenabled = true\nposture = [0,0,0,0,0,0,0]\n")
            .unwrap();
        assert_eq!(c.dt, 0.002);
        assert_eq!(c.gains.kd, MatrixSpec::Scalar(3.0));
        assert_eq!(c.gains.kp, base.gains.kp);
        assert!(c.null_space.enabled);
        assert_eq!(c.null_space.posture, Some(vec![0.0; 7]));
        assert_eq!(c.null_space.damping, base.null_space.damping);
        assert_eq!(c.alpha, base.alpha);
    }

    #[test]
    fn full_matrix_and_round_trip() {
        let c = ControllerConfig::gen3_default()
            .merged_with_toml("[gains]\nkl = [[1, 2], [3, 4]]\n")
            .unwrap();
        assert_eq!(
            c.gains.kl,
            MatrixSpec::Full(vec![vec![1.0, 2.0], vec![3.0, 4.0]])
        );
        let again = ControllerConfig::from_toml_str(&c.to_toml_string().unwrap()).unwrap();
        assert_eq!(again, c);
    }

    #[test]
    fn unknown_and_missing_fields_are_errors() {
        let e = ControllerConfig::gen3_default()
            .merged_with_toml("[gains]\nkpp = 1\n")
            .unwrap_err();
        assert!(e.to_string().contains("kpp"), "{e}");
        let e = ControllerConfig::from_toml_str("dt = 0.001\n").unwrap_err();
        assert!(
            e.to_string().contains("alpha") || e.to_string().contains("missing"),
            "{e}"
        );
    }
}
