//! Conversions between the robot's units (degrees, f32, reversed torque
//! sign) and Pliant's (SI, f64, joint convention).
//!
//! Torque ↔ current uses [`hal::actuator`] (11 Nm/A on joints 1–4,
//! 7.6 Nm/A on joints 5–7 for the Gen3), so the limits live in one place.

use std::f64::consts::PI;

/// Degrees to radians, widening to f64.
pub fn deg_to_rad(deg: f32) -> f64 {
    f64::from(deg).to_radians()
}

/// Radians to degrees, narrowed to the wire's f32.
pub fn rad_to_deg(rad: f64) -> f32 {
    rad.to_degrees() as f32
}

/// Degrees per second to radians per second.
pub fn deg_s_to_rad_s(deg_s: f32) -> f64 {
    f64::from(deg_s).to_radians()
}

/// Radians per second to degrees per second (f32).
pub fn rad_s_to_deg_s(rad_s: f64) -> f32 {
    rad_s.to_degrees() as f32
}

/// A measured position, degrees (the robot reports 0..360), as an angle in
/// (-π, π] rad: joint limits and the model are centred on zero.
pub fn position_deg_to_rad_wrapped(deg: f32) -> f64 {
    wrap_to_pi(deg_to_rad(deg))
}

/// `angle` (rad) wrapped to (-π, π].
pub fn wrap_to_pi(angle: f64) -> f64 {
    let a = angle.rem_euclid(2.0 * PI); // [0, 2π)
    if a > PI { a - 2.0 * PI } else { a }
}

/// The angle equal to `wrapped` modulo 2π closest to `previous` (rad): keeps
/// a continuous joint's angle continuous across the 0/360° seam.
pub fn unwrap_near(previous: f64, wrapped: f64) -> f64 {
    previous + wrap_to_pi(wrapped - previous)
}

/// The measured joint torque (Nm, f32, as the actuator reports it) in the
/// joint convention of the command and the model: the sign is reversed.
pub fn measured_torque_to_joint(tau_measured: f32) -> f64 {
    -f64::from(tau_measured)
}

/// A joint torque (Nm) in the joint convention as the wire's
/// `torque_joint` command: no sign change (only the feedback is reversed).
pub fn joint_torque_to_command(tau: f64) -> f32 {
    tau as f32
}
