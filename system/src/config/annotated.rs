//! `pliant config show`: the merged configuration as TOML, each key with
//! its unit and accepted range in a comment.

use std::fmt::Write as _;

use super::{SystemConfig, TABLES};

impl SystemConfig {
    /// The merged configuration as a TOML document, every key with its unit
    /// and accepted range in a comment (what `pliant config show` prints).
    pub fn to_annotated_toml(&self) -> String {
        let mut out = String::from(
            "# Pliant system configuration: the file merged over the embedded Gen3 defaults.\n\
             # Every key is shown; units are SI, per joint lists in model joint order.\n",
        );
        let t = self.to_table();
        for table in TABLES {
            if let Some(toml::Value::Table(sub)) = t.get(table) {
                out.push('\n');
                emit_table(&mut out, sub, table, false);
            }
        }
        out
    }
}

fn emit_table(out: &mut String, t: &toml::Table, path: &str, array_entry: bool) {
    let _ = writeln!(
        out,
        "{}",
        if array_entry {
            format!("[[{path}]]")
        } else {
            format!("[{path}]")
        }
    );
    for (k, v) in t {
        if is_table_like(v) {
            continue;
        }
        let key = format!("{path}.{k}");
        match unit(&key) {
            Some(u) => {
                let _ = writeln!(out, "{k} = {v}  # {u}");
            }
            None => {
                let _ = writeln!(out, "{k} = {v}");
            }
        }
    }
    for (key, note) in OPTIONAL {
        if let Some(rest) = key.strip_prefix(path)
            && let Some(name) = rest.strip_prefix('.')
            && !name.contains('.')
            && !t.contains_key(name)
        {
            let _ = writeln!(out, "# {name}: omitted = {note}");
        }
    }
    for (k, v) in t {
        let sub = format!("{path}.{k}");
        match v {
            toml::Value::Table(st) => {
                out.push('\n');
                emit_table(out, st, &sub, false);
            }
            toml::Value::Array(a) if is_table_like(v) => {
                for e in a {
                    if let toml::Value::Table(et) = e {
                        out.push('\n');
                        emit_table(out, et, &sub, true);
                    }
                }
            }
            _ => {}
        }
    }
}

fn is_table_like(v: &toml::Value) -> bool {
    match v {
        toml::Value::Table(_) => true,
        toml::Value::Array(a) => !a.is_empty() && a.iter().all(toml::Value::is_table),
        _ => false,
    }
}

/// Optional keys and what their absence means.
const OPTIONAL: [(&str, &str); 3] = [
    ("controller.end_frame", "the model's end frame"),
    (
        "controller.torque_limit.max",
        "the URDF effort limit of each joint, Nm",
    ),
    ("controller.null_space.posture", "q_s at (re)start, rad"),
];

/// Unit and range of a key (array indices dropped: `plant.joint.stiffness`).
fn unit(key: &str) -> Option<&'static str> {
    UNITS.iter().find(|(k, _)| *k == key).map(|(_, u)| *u)
}

const UNITS: &[(&str, &str)] = &[
    (
        "controller.law",
        "\"compliant\", \"joint-impedance\" or \"cartesian-impedance\"",
    ),
    ("controller.dt", "s, > 0; = plant.control_period"),
    (
        "controller.alpha",
        "torque low-pass of eq. (1), 0 <= alpha < 1",
    ),
    ("controller.hold", "\"joint\" or \"task\""),
    ("controller.end_frame", "frame name of the model"),
    (
        "controller.gains.kp",
        "Nm/rad, n x n (scalar, diagonal or rows), positive semi-definite",
    ),
    (
        "controller.gains.kd",
        "Nm*s/rad, n x n, positive semi-definite",
    ),
    ("controller.gains.ks", "Nm/rad, n x n, positive definite"),
    ("controller.gains.kr", "kg*m^2, n x n, positive definite"),
    ("controller.gains.kl", "1/s, n x n"),
    ("controller.gains.klp", "1/s, n x n"),
    (
        "controller.gains.ktp",
        "6 x 6: N/m (x y z), Nm/rad (rotation), positive semi-definite",
    ),
    (
        "controller.gains.ktd",
        "6 x 6: N*s/m (x y z), Nm*s/rad (rotation), positive semi-definite",
    ),
    ("controller.torque_limit.enabled", "true or false"),
    (
        "controller.torque_limit.max",
        "Nm per joint, > 0, <= hal current_limit x torque_constant",
    ),
    ("controller.torque_rate_limit.enabled", "true or false"),
    (
        "controller.torque_rate_limit.max_rate",
        "Nm/s, > 0 (scalar or per joint)",
    ),
    ("controller.null_space.enabled", "true or false"),
    ("controller.null_space.stiffness", "Nm/rad, >= 0"),
    ("controller.null_space.damping", "Nm*s/rad, >= 0"),
    (
        "controller.null_space.lambda",
        "pseudo-inverse damping, Jacobian units, > 0",
    ),
    ("controller.null_space.posture", "rad per joint"),
    ("controller.setpoint_filter.enabled", "true or false"),
    ("controller.setpoint_filter.time_constant", "s, > 0"),
    (
        "controller.trajectory.enabled",
        "true or false (the online trajectory generator behind every goal); not true with setpoint_filter",
    ),
    (
        "controller.trajectory.max_joint_velocity",
        "rad/s (m/s), > 0 (scalar or per joint)",
    ),
    (
        "controller.trajectory.max_joint_acceleration",
        "rad/s^2 (m/s^2), > 0 (scalar or per joint)",
    ),
    (
        "controller.trajectory.max_joint_jerk",
        "rad/s^3 (m/s^3), > 0 (scalar or per joint)",
    ),
    (
        "controller.trajectory.max_linear_velocity",
        "m/s per world axis, > 0",
    ),
    (
        "controller.trajectory.max_linear_acceleration",
        "m/s^2 per world axis, > 0",
    ),
    (
        "controller.trajectory.max_linear_jerk",
        "m/s^3 per world axis, > 0",
    ),
    (
        "controller.trajectory.max_angular_velocity",
        "rad/s about each world axis, > 0",
    ),
    (
        "controller.trajectory.max_angular_acceleration",
        "rad/s^2 about each world axis, > 0",
    ),
    (
        "controller.trajectory.max_angular_jerk",
        "rad/s^3 about each world axis, > 0",
    ),
    (
        "controller.trajectory.stream_timeout",
        "s, >= controller.dt (a moving target with no goal for this long comes to rest at the last goal)",
    ),
    ("controller.shortest_path.enabled", "true or false"),
    ("controller.joint_limit_push.enabled", "true or false"),
    ("controller.joint_limit_push.margin", "rad (or m), >= 0"),
    (
        "controller.joint_limit_push.stiffness",
        "Nm/rad (or N/m), >= 0",
    ),
    ("plant.control_period", "s, > 0"),
    (
        "plant.substeps",
        "integration steps per period, >= 1 and enough for the stability check",
    ),
    ("plant.seed", "sensor-noise RNG seed"),
    ("plant.switches.rigid", "true or false"),
    ("plant.switches.frictionless", "true or false"),
    (
        "plant.switches.no_rotor_inertia",
        "true or false (only with rigid)",
    ),
    ("plant.switches.no_limits", "true or false"),
    (
        "plant.brake.timeout",
        "s without a command before the brakes engage, > 0",
    ),
    ("plant.sensor.torque_sign", "+1 or -1"),
    ("plant.limits.margin", "rad beyond the URDF limit, >= 0"),
    ("plant.limits.stiffness", "Nm/rad, > 0"),
    ("plant.limits.damping", "Nm*s/rad, >= 0"),
    ("plant.joint.name", "the model's joint at this index"),
    ("plant.joint.rotor_inertia", "kg*m^2, > 0 (>= 0 when rigid)"),
    ("plant.joint.stiffness", "Nm/rad, > 0"),
    ("plant.joint.damping", "Nm*s/rad, >= 0"),
    ("plant.joint.torque_constant", "Nm/A at the output, > 0"),
    ("plant.joint.current_limit", "A, > 0"),
    ("plant.joint.coulomb", "Nm, >= 0"),
    ("plant.joint.breakaway", "Nm, >= coulomb"),
    ("plant.joint.viscous", "Nm*s/rad, >= 0"),
    ("plant.joint.stribeck_velocity", "rad/s, > 0"),
    ("plant.joint.stick_velocity", "rad/s, > 0"),
    ("plant.joint.position_resolution", "rad, >= 0 (0 = none)"),
    ("plant.joint.velocity_resolution", "rad/s, >= 0 (0 = none)"),
    ("plant.joint.torque_noise", "Nm standard deviation, >= 0"),
    ("plant.joint.torque_bias", "Nm, finite"),
    ("plant.contact_sphere.link", "a URDF link of the model"),
    ("plant.contact_sphere.center", "m in the link's frame"),
    ("plant.contact_sphere.radius", "m, > 0"),
    ("scene.contact.stiffness", "N/m, > 0 (Hunt-Crossley k)"),
    ("scene.contact.damping", "s/m, >= 0 (Hunt-Crossley d)"),
    ("scene.contact.friction", "Coulomb coefficient, >= 0"),
    (
        "scene.contact.slip_velocity",
        "m/s, > 0 (friction regularisation)",
    ),
    ("scene.obstacle.name", "unique, not empty"),
    (
        "scene.obstacle.shape",
        "\"plane\", \"box\", \"sphere\" or \"capsule\"",
    ),
    ("scene.obstacle.position", "m, world"),
    ("scene.obstacle.rpy", "rad, roll pitch yaw (URDF)"),
    ("scene.obstacle.half_extents", "m, > 0 each (box)"),
    ("scene.obstacle.radius", "m, > 0 (sphere, capsule)"),
    (
        "scene.obstacle.half_length",
        "m, >= 0 (capsule, along its z)",
    ),
    ("scene.obstacle.stiffness", "N/m, > 0 (over scene.contact)"),
    ("scene.obstacle.damping", "s/m, >= 0 (over scene.contact)"),
    ("scene.obstacle.friction", ">= 0 (over scene.contact)"),
    (
        "scene.obstacle.slip_velocity",
        "m/s, > 0 (over scene.contact)",
    ),
    ("hal.torque_constant", "Nm/A per joint, joint side, > 0"),
    ("hal.current_limit", "A per joint, > 0"),
    (
        "hal.control_period",
        "s; = plant.control_period (the real-time tick)",
    ),
];
