//! The URDF protocol 10's `GetRobotModel` answers with, written from the
//! package's model: libfranka 0.21 reads each of `joint1`..`joint7`'s
//! `<limit>` and `<position_based_velocity_limits>` (a robot's own URDF
//! carries more; this one carries what libfranka needs and the package's
//! figures).

use model::{JointKind, Model};
use sim_plant::PlantParams;

/// Deceleration the velocity-limit element states, rad/s² (the emulator's
/// figure: no Franka data is copied).
const DECELERATION_LIMIT: f64 = 10.0;

/// The URDF text: a chain of the model's driven joints with their limits.
pub fn robot_model_urdf(model: &Model, params: &PlantParams) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "<?xml version=\"1.0\"?>");
    let _ = writeln!(s, "<robot name=\"{}\">", xml(model.name()));
    let _ = writeln!(s, "  <link name=\"base\"/>");
    let mut parent = "base".to_string();
    for (i, j) in model.joints().iter().enumerate() {
        let child = format!("link{}", i + 1);
        let kind = match j.kind {
            JointKind::Prismatic => "prismatic",
            _ => "revolute",
        };
        // Effort: what the current limit gives through the torque constant.
        let effort = params
            .joint
            .get(i)
            .map_or(j.effort, |p| p.current_limit * p.torque_constant);
        let _ = writeln!(s, "  <link name=\"{child}\"/>");
        let _ = writeln!(
            s,
            "  <joint name=\"{}\" type=\"{kind}\">\n    <parent link=\"{parent}\"/>\n    <child link=\"{child}\"/>\n    <axis xyz=\"{} {} {}\"/>\n    <limit lower=\"{}\" upper=\"{}\" velocity=\"{}\" effort=\"{effort}\"/>\n    <position_based_velocity_limits velocity_offset=\"{}\" deceleration_limit=\"{DECELERATION_LIMIT}\"/>\n  </joint>",
            xml(&j.name),
            j.axis.x,
            j.axis.y,
            j.axis.z,
            j.lower,
            j.upper,
            j.velocity,
            j.velocity,
        );
        parent = child;
    }
    let _ = writeln!(s, "</robot>");
    s
}

fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('"', "&quot;")
}
