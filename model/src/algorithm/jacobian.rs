//! Geometric frame Jacobian.

use crate::data::Data;
use crate::math::{Jacobian, Vector3};
use crate::model::{FrameId, Model};

use super::kinematics::frame_placement;

/// The axes a frame Jacobian is expressed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReferenceFrame {
    /// Origin at the frame, world axes (Pinocchio's LOCAL_WORLD_ALIGNED):
    /// `J q̇` is the frame origin's velocity and the frame's angular velocity
    /// in world axes.
    LocalWorldAligned,
    /// Origin at the frame, the frame's own axes (Pinocchio's LOCAL).
    Local,
}

/// The 6×n geometric Jacobian of `frame` into `j`: rows 0..3 linear velocity
/// of the frame origin (m/s per unit q̇), rows 3..6 angular velocity (rad/s),
/// in the axes `reference` names. Columns of joints that do not move the frame
/// are zero. Needs [`super::kinematics::forward_kinematics`] first.
pub fn frame_jacobian(
    model: &Model,
    data: &Data,
    frame: FrameId,
    reference: ReferenceFrame,
    j: &mut Jacobian,
) {
    debug_assert_eq!(j.ncols(), model.nv(), "Jacobian has the wrong column count");
    j.fill(0.0);
    let o_mf = frame_placement(model, data, frame);
    let p = o_mf.translation.vector;
    let body = model.frames[frame.0].body;
    let mut next = body.checked_sub(1);
    while let Some(i) = next {
        let s = &data.s[i];
        let w = Vector3::new(s[0], s[1], s[2]);
        // World motion subspace at the world origin, shifted to the frame origin.
        let mut v = Vector3::new(s[3], s[4], s[5]) + w.cross(&p);
        let mut w = w;
        if reference == ReferenceFrame::Local {
            v = o_mf.rotation.inverse_transform_vector(&v);
            w = o_mf.rotation.inverse_transform_vector(&w);
        }
        let mut col = j.column_mut(i);
        col[0] = v.x;
        col[1] = v.y;
        col[2] = v.z;
        col[3] = w.x;
        col[4] = w.y;
        col[5] = w.z;
        next = model.joints[i].parent;
    }
}
