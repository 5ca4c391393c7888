//! [`ControllerConfig::validate`]: a configuration checked against a robot
//! model, table by table, and turned into the law's [`Params`]. The checks
//! run in one fixed order (the top-level values, `[gains]`, then the
//! extensions' tables), so a configuration with several mistakes always
//! names the same one first; every error names the field, the value and
//! what is accepted ([`ConfigError`]).

use crate::config::{
    ControllerConfig, GainsConfig, JointLimitPushConfig, MatrixSpec, NullSpaceConfig,
    SetpointFilterConfig, SetpointStepConfig, TorqueLimitConfig, TorqueRateLimitConfig,
    TrajectoryConfig, VectorSpec,
};
use crate::params::{
    ConfigError, LimitPushParams, NullSpaceParams, Params, Reach, SetpointStepParams,
    TrajectoryParams,
};
use crate::trajectory::{AxisLimits, TaskLimits};
use model::math::{JointMatrix, JointVector, Matrix6, Real};
use model::{Joint, JointKind, Model};
use nalgebra::DMatrix;

fn finite(field: &str, value: Real) -> Result<Real, ConfigError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ConfigError::NonFinite {
            field: field.to_string(),
            value,
        })
    }
}

fn check_range(
    field: &str,
    value: Real,
    ok: bool,
    accepted: &'static str,
) -> Result<Real, ConfigError> {
    finite(field, value)?;
    if ok {
        Ok(value)
    } else {
        Err(ConfigError::OutOfRange {
            field: field.to_string(),
            value,
            accepted,
        })
    }
}

/// The n×n matrix a spec describes, every entry finite.
fn matrix(field: &str, spec: &MatrixSpec, n: usize) -> Result<DMatrix<Real>, ConfigError> {
    let expected = || format!("a scalar, {n} values (diagonal) or {n} rows of {n}");
    match spec {
        MatrixSpec::Scalar(s) => Ok(DMatrix::identity(n, n) * finite(field, *s)?),
        MatrixSpec::Diagonal(v) => {
            if v.len() != n {
                return Err(ConfigError::WrongSize {
                    field: field.into(),
                    got: format!("{} values", v.len()),
                    expected: expected(),
                });
            }
            for (i, x) in v.iter().enumerate() {
                finite(&format!("{field}[{i}]"), *x)?;
            }
            Ok(DMatrix::from_diagonal(&JointVector::from_column_slice(v)))
        }
        MatrixSpec::Full(rows) => {
            if rows.len() != n || rows.iter().any(|r| r.len() != n) {
                let widths: Vec<String> = rows.iter().map(|r| r.len().to_string()).collect();
                return Err(ConfigError::WrongSize {
                    field: field.into(),
                    got: format!("{} rows of lengths [{}]", rows.len(), widths.join(", ")),
                    expected: expected(),
                });
            }
            let mut m = DMatrix::zeros(n, n);
            for (i, r) in rows.iter().enumerate() {
                for (j, x) in r.iter().enumerate() {
                    m[(i, j)] = finite(&format!("{field}[{i}][{j}]"), *x)?;
                }
            }
            Ok(m)
        }
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Definite {
    Positive,
    SemiPositive,
}

/// Symmetric and (semi-)definite. Diagonal specs get per-entry messages.
fn check_definite(
    field: &str,
    spec: &MatrixSpec,
    m: &DMatrix<Real>,
    kind: Definite,
) -> Result<(), ConfigError> {
    let (ok, accepted): (fn(Real) -> bool, &'static str) = match kind {
        Definite::Positive => (|x| x > 0.0, "positive definite"),
        Definite::SemiPositive => (|x| x >= 0.0, "positive semi-definite"),
    };
    let entry_accepted = if kind == Definite::Positive {
        "> 0 (positive definite)"
    } else {
        ">= 0 (positive semi-definite)"
    };
    match spec {
        MatrixSpec::Scalar(s) => check_range(field, *s, ok(*s), entry_accepted).map(|_| ()),
        MatrixSpec::Diagonal(v) => {
            for (i, x) in v.iter().enumerate() {
                check_range(&format!("{field}[{i}]"), *x, ok(*x), entry_accepted)?;
            }
            Ok(())
        }
        MatrixSpec::Full(_) => {
            let n = m.nrows();
            let scale = m.amax().max(1.0);
            for i in 0..n {
                for j in i + 1..n {
                    if (m[(i, j)] - m[(j, i)]).abs() > 1e-9 * scale {
                        return Err(ConfigError::NotSymmetric {
                            field: field.into(),
                            row: i,
                            col: j,
                            upper: m[(i, j)],
                            lower: m[(j, i)],
                        });
                    }
                }
            }
            let min = m.symmetric_eigenvalues().min();
            // Semi-definite allows round-off below zero; definite needs a margin
            // so that the inverse is usable.
            let pass = match kind {
                Definite::Positive => min > 1e-12 * scale,
                Definite::SemiPositive => min >= -1e-12 * scale,
            };
            if pass {
                Ok(())
            } else {
                Err(ConfigError::NotDefinite {
                    field: field.into(),
                    min_eigenvalue: min,
                    accepted,
                })
            }
        }
    }
}

fn vector(
    field: &str,
    spec: &VectorSpec,
    n: usize,
    ok: fn(Real) -> bool,
    accepted: &'static str,
) -> Result<JointVector, ConfigError> {
    match spec {
        VectorSpec::Scalar(s) => Ok(JointVector::from_element(
            n,
            check_range(field, *s, ok(*s), accepted)?,
        )),
        VectorSpec::PerJoint(v) => {
            if v.len() != n {
                return Err(ConfigError::WrongSize {
                    field: field.into(),
                    got: format!("{} values", v.len()),
                    expected: format!("a scalar or {n} values"),
                });
            }
            for (i, x) in v.iter().enumerate() {
                check_range(&format!("{field}[{i}]"), *x, ok(*x), accepted)?;
            }
            Ok(JointVector::from_column_slice(v))
        }
    }
}

/// `[gains]`, validated, with the inverses the law needs.
struct Gains {
    kp: JointMatrix,
    kd: JointMatrix,
    ks: JointMatrix,
    ks_inv: JointMatrix,
    kr: JointMatrix,
    kr_inv: JointMatrix,
    kl: JointMatrix,
    klp: JointMatrix,
    ktp: Matrix6,
    ktd: Matrix6,
}

impl ControllerConfig {
    /// Check this configuration against `model` and build the law's
    /// parameters: K_s and K_r symmetric positive definite (their inverses are
    /// computed here), K_p, K_d, K_tp, K_td symmetric positive semi-definite,
    /// 0 <= α < 1, Δt > 0, every value finite, sizes n×n (6×6 for the task
    /// gains), the extension values in their ranges.
    pub fn validate(&self, model: &Model) -> Result<Params, ConfigError> {
        let n = model.nq();
        check_range("dt", self.dt, self.dt > 0.0, "dt > 0 s")?;
        check_range(
            "alpha",
            self.alpha,
            (0.0..1.0).contains(&self.alpha),
            "0 <= alpha < 1",
        )?;
        let frame = match &self.end_frame {
            None => model.end_frame(),
            Some(name) => model.frame_id(name).map_err(ConfigError::UnknownFrame)?,
        };
        let Gains {
            kp,
            kd,
            ks,
            ks_inv,
            kr,
            kr_inv,
            kl,
            klp,
            ktp,
            ktd,
        } = self.gains.validate(n)?;
        let joints = model.joints();
        let torque_limit = self.torque_limit.validate(joints)?;
        let torque_step_limit = self.torque_rate_limit.validate(n, self.dt)?;
        let null_space = self.null_space.validate(n)?;
        let setpoint_filter_beta = self.setpoint_filter.validate(self.dt)?;
        // The filter spreads a step over time: no bound while it is on.
        // The trajectory does too; a law with it (the formulation's) skips
        // the bound, the impedance laws (no trajectory) keep it.
        let trajectory = self
            .trajectory
            .validate(n, self.dt, self.setpoint_filter.enabled)?;
        let setpoint_step = self
            .setpoint_step
            .validate()?
            .filter(|_| setpoint_filter_beta.is_none());
        let shortest_path = joints
            .iter()
            .map(|j| self.shortest_path.enabled && j.kind == JointKind::Continuous)
            .collect();
        let joint_limit_push = self.joint_limit_push.validate()?;
        Ok(Params {
            dt: self.dt,
            alpha: self.alpha,
            hold: self.hold,
            frame,
            kp,
            kd,
            ks,
            ks_inv,
            kr,
            kr_inv,
            kl,
            klp,
            ktp,
            ktd,
            torque_limit,
            torque_step_limit,
            null_space,
            setpoint_filter_beta,
            shortest_path,
            joint_limit_push,
            lower: JointVector::from_iterator(n, joints.iter().map(|j| j.lower)),
            upper: JointVector::from_iterator(n, joints.iter().map(|j| j.upper)),
            velocity: JointVector::from_iterator(n, joints.iter().map(|j| j.velocity)),
            reach: Reach::of(model, frame),
            setpoint_step,
            trajectory,
        })
    }
}

impl GainsConfig {
    /// K_p, K_d (semi-definite), K_s, K_r (definite), K_l, K_lp (any) n×n;
    /// K_tp, K_td (semi-definite) 6×6.
    fn validate(&self, n: usize) -> Result<Gains, ConfigError> {
        let joint = |field: &str,
                     spec: &MatrixSpec,
                     kind: Option<Definite>|
         -> Result<DMatrix<Real>, ConfigError> {
            let m = matrix(field, spec, n)?;
            if let Some(kind) = kind {
                check_definite(field, spec, &m, kind)?;
            }
            Ok(m)
        };
        let kp = joint("gains.kp", &self.kp, Some(Definite::SemiPositive))?;
        let kd = joint("gains.kd", &self.kd, Some(Definite::SemiPositive))?;
        let ks = joint("gains.ks", &self.ks, Some(Definite::Positive))?;
        let kr = joint("gains.kr", &self.kr, Some(Definite::Positive))?;
        let kl = joint("gains.kl", &self.kl, None)?;
        let klp = joint("gains.klp", &self.klp, None)?;
        let task = |field: &str, spec: &MatrixSpec| -> Result<Matrix6, ConfigError> {
            let m = matrix(field, spec, 6)?;
            check_definite(field, spec, &m, Definite::SemiPositive)?;
            Ok(Matrix6::from_iterator(m.iter().copied()))
        };
        let ktp = task("gains.ktp", &self.ktp)?;
        let ktd = task("gains.ktd", &self.ktd)?;
        // Positive definite was checked above, so these cannot fail.
        let ks_inv = ks
            .clone()
            .cholesky()
            .expect("ks is positive definite")
            .inverse();
        let kr_inv = kr
            .clone()
            .cholesky()
            .expect("kr is positive definite")
            .inverse();
        Ok(Gains {
            kp,
            kd,
            ks,
            ks_inv,
            kr,
            kr_inv,
            kl,
            klp,
            ktp,
            ktd,
        })
    }
}

impl TorqueLimitConfig {
    /// The |τ_c| bound per joint, Nm: `max`, else each joint's URDF effort
    /// (which must then be given); `None` when off.
    fn validate(&self, joints: &[Joint]) -> Result<Option<JointVector>, ConfigError> {
        if !self.enabled {
            return Ok(None);
        }
        let n = joints.len();
        Ok(Some(match &self.max {
            Some(spec) => vector("torque_limit.max", spec, n, |x| x > 0.0, "> 0 Nm")?,
            None => {
                let effort = JointVector::from_iterator(n, joints.iter().map(|j| j.effort));
                for (i, e) in effort.iter().enumerate() {
                    if !(e.is_finite() && *e > 0.0) {
                        return Err(ConfigError::OutOfRange {
                            field: format!(
                                "torque_limit.max (URDF effort of joint '{}')",
                                joints[i].name
                            ),
                            value: *e,
                            accepted: "> 0 Nm: give torque_limit.max when the URDF has no effort limit",
                        });
                    }
                }
                effort
            }
        }))
    }
}

impl TorqueRateLimitConfig {
    /// The largest τ_c change per period of `dt` s, Nm; `None` when off.
    fn validate(&self, n: usize, dt: Real) -> Result<Option<JointVector>, ConfigError> {
        if !self.enabled {
            return Ok(None);
        }
        let rate = vector(
            "torque_rate_limit.max_rate",
            &self.max_rate,
            n,
            |x| x > 0.0,
            "> 0 Nm/s",
        )?;
        Ok(Some(rate * dt))
    }
}

impl NullSpaceConfig {
    /// The null-space term's parameters; `None` when off.
    fn validate(&self, n: usize) -> Result<Option<NullSpaceParams>, ConfigError> {
        if !self.enabled {
            return Ok(None);
        }
        let posture = match &self.posture {
            None => None,
            Some(p) => {
                if p.len() != n {
                    return Err(ConfigError::WrongSize {
                        field: "null_space.posture".into(),
                        got: format!("{} values", p.len()),
                        expected: format!("{n} values"),
                    });
                }
                for (i, x) in p.iter().enumerate() {
                    finite(&format!("null_space.posture[{i}]"), *x)?;
                }
                Some(JointVector::from_column_slice(p))
            }
        };
        Ok(Some(NullSpaceParams {
            stiffness: vector(
                "null_space.stiffness",
                &self.stiffness,
                n,
                |x| x >= 0.0,
                ">= 0 Nm/rad",
            )?,
            damping: vector(
                "null_space.damping",
                &self.damping,
                n,
                |x| x >= 0.0,
                ">= 0 Nm s/rad",
            )?,
            lambda: check_range("null_space.lambda", self.lambda, self.lambda > 0.0, "> 0")?,
            posture,
        }))
    }
}

impl SetpointFilterConfig {
    /// The filter factor β = 1 - exp(-Δt/T) per period of `dt` s; `None`
    /// when off.
    fn validate(&self, dt: Real) -> Result<Option<Real>, ConfigError> {
        if !self.enabled {
            return Ok(None);
        }
        let t = check_range(
            "setpoint_filter.time_constant",
            self.time_constant,
            self.time_constant > 0.0,
            "> 0 s",
        )?;
        Ok(Some(1.0 - (-dt / t).exp()))
    }
}

impl SetpointStepConfig {
    /// The step bounds; `None` when off.
    fn validate(&self) -> Result<Option<SetpointStepParams>, ConfigError> {
        if !self.enabled {
            return Ok(None);
        }
        Ok(Some(SetpointStepParams {
            max_joint: check_range(
                "setpoint_step.max_joint",
                self.max_joint,
                self.max_joint > 0.0,
                "> 0 rad (m for prismatic joints)",
            )?,
            max_position: check_range(
                "setpoint_step.max_position",
                self.max_position,
                self.max_position > 0.0,
                "> 0 m",
            )?,
            max_rotation: check_range(
                "setpoint_step.max_rotation",
                self.max_rotation,
                self.max_rotation > 0.0,
                "> 0 rad",
            )?,
        }))
    }
}

impl TrajectoryConfig {
    /// The generator's limits; `None` when off. On with the setpoint filter
    /// on is refused.
    fn validate(
        &self,
        n: usize,
        dt: Real,
        filter_on: bool,
    ) -> Result<Option<TrajectoryParams>, ConfigError> {
        if !self.enabled {
            return Ok(None);
        }
        if filter_on {
            return Err(ConfigError::Exclusive {
                field: "trajectory.enabled",
                other: "setpoint_filter.enabled",
                why: "both shape a goal: choose the trajectory (time-optimal within velocity, acceleration and jerk limits) or the first-order filter, and set the other's enabled = false",
            });
        }
        let positive =
            |field: &str, v: Real, accepted: &'static str| check_range(field, v, v > 0.0, accepted);
        let per_joint = |field: &str, spec: &VectorSpec, accepted: &'static str| {
            vector(field, spec, n, |x| x > 0.0, accepted)
        };
        Ok(Some(TrajectoryParams {
            joint: AxisLimits {
                velocity: per_joint(
                    "trajectory.max_joint_velocity",
                    &self.max_joint_velocity,
                    "> 0 rad/s (m/s for prismatic joints)",
                )?,
                acceleration: per_joint(
                    "trajectory.max_joint_acceleration",
                    &self.max_joint_acceleration,
                    "> 0 rad/s^2 (m/s^2 for prismatic joints)",
                )?,
                jerk: per_joint(
                    "trajectory.max_joint_jerk",
                    &self.max_joint_jerk,
                    "> 0 rad/s^3 (m/s^3 for prismatic joints)",
                )?,
            },
            task: TaskLimits {
                linear_velocity: positive(
                    "trajectory.max_linear_velocity",
                    self.max_linear_velocity,
                    "> 0 m/s",
                )?,
                linear_acceleration: positive(
                    "trajectory.max_linear_acceleration",
                    self.max_linear_acceleration,
                    "> 0 m/s^2",
                )?,
                linear_jerk: positive(
                    "trajectory.max_linear_jerk",
                    self.max_linear_jerk,
                    "> 0 m/s^3",
                )?,
                angular_velocity: positive(
                    "trajectory.max_angular_velocity",
                    self.max_angular_velocity,
                    "> 0 rad/s",
                )?,
                angular_acceleration: positive(
                    "trajectory.max_angular_acceleration",
                    self.max_angular_acceleration,
                    "> 0 rad/s^2",
                )?,
                angular_jerk: positive(
                    "trajectory.max_angular_jerk",
                    self.max_angular_jerk,
                    "> 0 rad/s^3",
                )?,
            },
            stream_timeout: check_range(
                "trajectory.stream_timeout",
                self.stream_timeout,
                self.stream_timeout >= dt && self.stream_timeout.is_finite(),
                "finite, >= the control period dt s",
            )?,
        }))
    }
}

impl JointLimitPushConfig {
    /// The push's margin and spring rate; `None` when off.
    fn validate(&self) -> Result<Option<LimitPushParams>, ConfigError> {
        if !self.enabled {
            return Ok(None);
        }
        Ok(Some(LimitPushParams {
            margin: check_range(
                "joint_limit_push.margin",
                self.margin,
                self.margin >= 0.0,
                ">= 0 rad",
            )?,
            stiffness: check_range(
                "joint_limit_push.stiffness",
                self.stiffness,
                self.stiffness >= 0.0,
                ">= 0 Nm/rad",
            )?,
        }))
    }
}
