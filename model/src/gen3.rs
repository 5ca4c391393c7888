//! The embedded Kinova Gen3 7-DOF model, so that no path is needed.

use crate::model::Model;

/// Pliant's own URDF of the Kinova Gen3 7-DOF arm (vision module, no gripper),
/// end frame `end_effector_link`.
pub const GEN3_URDF: &str = include_str!("../robots/gen3_7dof.urdf");

impl Model {
    /// The embedded Kinova Gen3 7-DOF model with gravity (0, 0, -9.81) m/s².
    pub fn gen3() -> Model {
        Model::from_urdf_str(GEN3_URDF).expect("the embedded Gen3 URDF is valid (tested)")
    }

    /// The text of the embedded Gen3 URDF.
    pub fn gen3_urdf() -> &'static str {
        GEN3_URDF
    }
}
