//! The checks every law makes before it takes a reading or a setpoint:
//! lengths, finite values, joint and velocity limits, unit quaternion,
//! reach, and the `[setpoint_step]` bound. Each failure is an error naming
//! the field, the value and what is accepted; nothing allocates on success
//! (a joint-limit error carries the joint's name).

use crate::extensions;
use crate::io::{QUATERNION_NORM_TOLERANCE, Reading, Setpoint, SetpointError, StepError};
use crate::params::{Params, SetpointStepParams};
use model::Model;
use model::math::{Isometry3, JointVector, Real, Vector3};
use nalgebra::{Quaternion, Translation3, UnitQuaternion};

/// A reading's checks (every law's): q_s, q̇_s and τ_s each of length `n`
/// and finite, in that order.
pub(crate) fn check_reading(n: usize, r: &Reading<'_>) -> Result<(), StepError> {
    check_slice(r.q_s, n, "q_s", reading_len, reading_nan)?;
    check_slice(r.qd_s, n, "qd_s", reading_len, reading_nan)?;
    check_slice(r.tau_s, n, "tau_s", reading_len, reading_nan)
}

/// The kind of a setpoint, for [`SetpointError::NotSupported`].
pub(crate) fn setpoint_kind(setpoint: &Setpoint<'_>) -> &'static str {
    match setpoint {
        Setpoint::Joint { .. } => "joint",
        Setpoint::Task { .. } => "task",
    }
}

fn check_slice<E>(
    v: &[Real],
    n: usize,
    field: &'static str,
    len_err: fn(&'static str, usize, usize) -> E,
    nan_err: fn(&'static str, usize, Real) -> E,
) -> Result<(), E> {
    if v.len() != n {
        return Err(len_err(field, v.len(), n));
    }
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(nan_err(field, i, v[i])),
        None => Ok(()),
    }
}

fn reading_len(field: &'static str, got: usize, expected: usize) -> StepError {
    StepError::WrongLength {
        field,
        got,
        expected,
    }
}
fn reading_nan(field: &'static str, index: usize, value: Real) -> StepError {
    StepError::NonFinite {
        field,
        index,
        value,
    }
}
fn setpoint_len(field: &'static str, got: usize, expected: usize) -> SetpointError {
    SetpointError::WrongLength {
        field,
        got,
        expected,
    }
}
fn setpoint_nan(field: &'static str, index: usize, value: Real) -> SetpointError {
    SetpointError::NonFinite {
        field,
        index,
        value,
    }
}

fn outside(
    model: &Model,
    field: &'static str,
    index: usize,
    value: Real,
    lower: Real,
    upper: Real,
) -> SetpointError {
    SetpointError::OutsideLimits {
        field,
        index,
        joint: model.joints()[index].name.clone(),
        value,
        lower,
        upper,
    }
}

/// A joint setpoint's checks (every law's): lengths, finite, within the
/// joint limits (q_d) and URDF velocity limits (q̇_d), and the
/// `step_bound` (`[setpoint_step]`, `None` while the law interpolates) measured from `q_from` (rad; the way the law
/// will go: the shortest one for a continuous joint with shortest_path on).
pub(crate) fn check_joint(
    model: &Model,
    p: &Params,
    step_bound: Option<&SetpointStepParams>,
    q_from: &JointVector,
    q_d: &[Real],
    qd_d: Option<&[Real]>,
) -> Result<(), SetpointError> {
    let n = model.nq();
    check_slice(q_d, n, "q_d", setpoint_len, setpoint_nan)?;
    for (i, &v) in q_d.iter().enumerate() {
        if v < p.lower[i] || v > p.upper[i] {
            return Err(outside(model, "q_d", i, v, p.lower[i], p.upper[i]));
        }
    }
    if let Some(qd_d) = qd_d {
        check_slice(qd_d, n, "qd_d", setpoint_len, setpoint_nan)?;
        for (i, &v) in qd_d.iter().enumerate() {
            let vmax = p.velocity[i];
            // A URDF without a velocity limit gives 0: no bound.
            if vmax > 0.0 && v.abs() > vmax {
                return Err(outside(model, "qd_d", i, v, -vmax, vmax));
            }
        }
    }
    if let Some(bound) = step_bound {
        for (i, &v) in q_d.iter().enumerate() {
            let from = q_from[i];
            let step = if p.shortest_path[i] {
                extensions::wrap_to_pi(v - from)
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

/// A task setpoint's checks (every law's): finite, unit quaternion, within
/// the reach, and `step_bound` (`[setpoint_step]`) measured from `x_from()`
/// (called only when that bound is on: it may cost a forward kinematics).
/// Returns x_d.
pub(crate) fn check_task(
    p: &Params,
    step_bound: Option<&SetpointStepParams>,
    x_from: impl FnOnce() -> Isometry3,
    position: Vector3,
    orientation: Quaternion<Real>,
) -> Result<Isometry3, SetpointError> {
    for (i, &v) in position.iter().enumerate() {
        if !v.is_finite() {
            return Err(SetpointError::NonFinite {
                field: "position",
                index: i,
                value: v,
            });
        }
    }
    let wijk = [orientation.w, orientation.i, orientation.j, orientation.k];
    for (i, &v) in wijk.iter().enumerate() {
        if !v.is_finite() {
            return Err(SetpointError::NonFinite {
                field: "orientation",
                index: i,
                value: v,
            });
        }
    }
    let norm = orientation.norm();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(SetpointError::NonUnitQuaternion {
            norm,
            tolerance: QUATERNION_NORM_TOLERANCE,
        });
    }
    let reach = &p.reach;
    let distance = (position - reach.center).norm();
    if distance > reach.radius {
        return Err(SetpointError::OutOfReach {
            x: position.x,
            y: position.y,
            z: position.z,
            distance,
            cx: reach.center.x,
            cy: reach.center.y,
            cz: reach.center.z,
            reach: reach.radius,
        });
    }
    let rotation = UnitQuaternion::new_normalize(orientation);
    if let Some(bound) = step_bound {
        let x_from = x_from();
        let step = (position - x_from.translation.vector).norm();
        if step > bound.max_position {
            return Err(SetpointError::PositionStep {
                step,
                max: bound.max_position,
            });
        }
        let step = x_from.rotation.angle_to(&rotation);
        if step > bound.max_rotation {
            return Err(SetpointError::RotationStep {
                step,
                max: bound.max_rotation,
            });
        }
    }
    Ok(Isometry3::from_parts(
        Translation3::from(position),
        rotation,
    ))
}
