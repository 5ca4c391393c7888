//! Forward kinematics: the world placement of every body and frame.

use crate::data::Data;
use crate::math::{Isometry3, JointVector, Real, Vector3, spatial};
use crate::model::{AxisForm, FrameId, Joint, JointKind, Model};
use nalgebra::{Translation3, UnitQuaternion};

/// Placement of the child body in the parent body frame for joint position `q`.
#[inline]
fn joint_placement(j: &Joint, q: Real) -> Isometry3 {
    match j.kind {
        JointKind::Revolute | JointKind::Continuous => {
            let (s, c) = (0.5 * q).sin_cos();
            // Half-angle quaternion about the axis, built directly for the
            // common unit axes to skip the normalisation.
            let r = match j.axis_form {
                AxisForm::X => {
                    UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(c, s, 0.0, 0.0))
                }
                AxisForm::Y => {
                    UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(c, 0.0, s, 0.0))
                }
                AxisForm::Z => {
                    UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(c, 0.0, 0.0, s))
                }
                AxisForm::General => {
                    let a = j.axis.into_inner() * s;
                    UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(c, a.x, a.y, a.z))
                }
            };
            Isometry3::from_parts(j.origin.translation, j.origin.rotation * r)
        }
        JointKind::Prismatic => {
            let d = j.origin.rotation * (j.axis.into_inner() * q);
            Isometry3::from_parts(
                Translation3::from(j.origin.translation.vector + d),
                j.origin.rotation,
            )
        }
    }
}

/// World placement `o_mi` of every body and the world motion subspace `s` of
/// every joint, for joint positions `q` (rad or m, length nq).
///
/// Results: `data.o_mi`, `data.s`.
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &JointVector) {
    debug_assert_eq!(q.len(), model.nq(), "q has the wrong length");
    data.o_mi[0] = Isometry3::identity();
    for (i, j) in model.joints.iter().enumerate() {
        let o_mp = data.o_mi[j.parent_body];
        let o_mb = o_mp * joint_placement(j, q[i]);
        let axis: Vector3 = match j.axis_form {
            // The world z axis of the body: third column of its rotation.
            AxisForm::Z => {
                let qq = o_mb.rotation.quaternion();
                let (w, x, y, z) = (qq.w, qq.i, qq.j, qq.k);
                Vector3::new(
                    2.0 * (x * z + w * y),
                    2.0 * (y * z - w * x),
                    1.0 - 2.0 * (x * x + y * y),
                )
            }
            _ => o_mb.rotation * j.axis.into_inner(),
        };
        data.s[i] = match j.kind {
            // Velocity of the body point at the world origin: p × ω.
            JointKind::Revolute | JointKind::Continuous => {
                spatial(&axis, &o_mb.translation.vector.cross(&axis))
            }
            JointKind::Prismatic => spatial(&Vector3::zeros(), &axis),
        };
        data.o_mi[i + 1] = o_mb;
    }
}

/// World placement of `frame` from the last [`forward_kinematics`] call.
#[inline]
pub fn frame_placement(model: &Model, data: &Data, frame: FrameId) -> Isometry3 {
    let f = &model.frames[frame.0];
    data.o_mi[f.body] * f.placement
}
