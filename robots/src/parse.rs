//! Reading `robot.toml`: the tables, `[robot]` and `[demo]` typed, and
//! the checks that need no model, each refusal naming the file, the line,
//! the key and the value.

use crate::lines::{LineIndex, value_at};
use crate::{DemoSection, GripperSection, Origin, Package, PackageError, RobotSection, TABLES};

impl Package {
    /// Parses `robot.toml` text; `read_urdf` fetches the URDF it names.
    pub(crate) fn parse(
        text: &str,
        file: &str,
        origin: Origin,
        read_urdf: impl FnOnce(&str) -> Result<(String, String), String>,
    ) -> Result<Package, PackageError> {
        let lines = LineIndex::new(text);
        let err = |key: &str, message: String| PackageError {
            file: file.to_string(),
            line: lines.line_of(key),
            key: Some(key.to_string()),
            message,
        };
        let mut root: toml::Table = toml::from_str(text).map_err(|e| PackageError {
            file: file.to_string(),
            line: e.span().map(|s| lines.line_at(s.start)),
            key: None,
            message: format!("not valid TOML: {}", e.message()),
        })?;
        if let Some(k) = root.keys().find(|k| !TABLES.contains(&k.as_str())) {
            return Err(err(
                k,
                format!("unknown table [{k}]: accepted tables {}", TABLES.join(", ")),
            ));
        }
        let mut table = |name: &str, required: bool| -> Result<toml::Table, PackageError> {
            match root.remove(name) {
                Some(toml::Value::Table(t)) => Ok(t),
                Some(v) => Err(err(
                    name,
                    format!("{name} = {v}: accepted a table [{name}]"),
                )),
                None if required => Err(PackageError {
                    file: file.to_string(),
                    line: None,
                    key: Some(name.to_string()),
                    message: format!(
                        "the table [{name}] is missing: accepted a package with [robot], [demo], [controller], [plant] and [hal]"
                    ),
                }),
                None => Ok(toml::Table::new()),
            }
        };
        let robot_t = table("robot", true)?;
        let demo_t = table("demo", true)?;
        let controller = table("controller", true)?;
        let plant = table("plant", true)?;
        let hal = table("hal", true)?;
        let scene = table("scene", false)?;
        let gripper_t = root.remove("gripper");
        let robot: RobotSection = typed(robot_t, "robot").map_err(|(k, m)| err(&k, m))?;
        let demo: DemoSection = typed(demo_t, "demo").map_err(|(k, m)| err(&k, m))?;

        check_sections(&robot, &demo).map_err(|(k, m)| err(&k, m))?;
        let gripper: Option<GripperSection> = match gripper_t {
            None => None,
            Some(toml::Value::Table(t)) => {
                let g: GripperSection = typed(t, "gripper").map_err(|(k, m)| err(&k, m))?;
                check_gripper(&robot, &g).map_err(|(k, m)| err(&k, m))?;
                Some(g)
            }
            Some(v) => {
                return Err(err(
                    "gripper",
                    format!("gripper = {v}: accepted a table [gripper]"),
                ));
            }
        };
        let (urdf, urdf_file) = read_urdf(&robot.urdf)
            .map_err(|m| err("robot.urdf", format!("robot.urdf = {:?}: {m}", robot.urdf)))?;
        Ok(Package {
            origin,
            file: file.to_string(),
            text: text.to_string(),
            urdf,
            urdf_file,
            robot,
            demo,
            controller,
            plant,
            hal,
            scene,
            gripper,
        })
    }
}

/// `[gripper]`: a positive width, and fingers that are locked joints (the
/// arm's torque loop does not drive them).
fn check_gripper(robot: &RobotSection, g: &GripperSection) -> Result<(), Refusal> {
    if !(g.max_width.is_finite() && g.max_width > 0.0) {
        return Err((
            "gripper.max_width".into(),
            format!(
                "gripper.max_width = {}: accepted finite and > 0 m",
                g.max_width
            ),
        ));
    }
    if g.fingers.is_empty() {
        return Err((
            "gripper.fingers".into(),
            "gripper.fingers = []: accepted one or more finger joints (each in robot.locked)"
                .into(),
        ));
    }
    for (i, f) in g.fingers.iter().enumerate() {
        if !robot.locked.contains_key(f) {
            let k = format!("gripper.fingers[{i}]");
            return Err((
                k.clone(),
                format!(
                    "{k} = {f:?} is not in robot.locked: accepted the hand's finger joints, each held by robot.locked (the hand's own controller moves them, not the arm's torques)"
                ),
            ));
        }
    }
    Ok(())
}

/// What a check of `[robot]` and `[demo]` refuses: the key and the message
/// (the caller adds the file and the line).
type Refusal = (String, String);

/// The checks of `[robot]` and `[demo]` that need no model, in this order
/// (so that a package with several mistakes always names the same one):
/// the name, finite numbers, locked values, the payload, the demo's values
/// and its joint step's length.
fn check_sections(robot: &RobotSection, demo: &DemoSection) -> Result<(), Refusal> {
    check_name(robot)?;
    check_finite(robot, demo)?;
    check_locked(robot)?;
    check_payload(robot)?;
    check_demo(robot, demo)
}

/// `robot.name`: a namespace-safe name.
fn check_name(robot: &RobotSection) -> Result<(), Refusal> {
    if !valid_name(&robot.name) {
        return Err((
            "robot.name".into(),
            format!(
                "robot.name = {:?}: accepted 1..=64 characters of a-z, 0-9, '_' and '-'",
                robot.name
            ),
        ));
    }
    Ok(())
}

/// `robot.home`, `demo.joint_step` and `demo.task_move`: finite numbers.
fn check_finite(robot: &RobotSection, demo: &DemoSection) -> Result<(), Refusal> {
    for (key, v) in robot
        .home
        .iter()
        .enumerate()
        .map(|(i, v)| (format!("robot.home[{i}]"), *v))
        .chain(
            demo.joint_step
                .iter()
                .enumerate()
                .map(|(i, v)| (format!("demo.joint_step[{i}]"), *v)),
        )
        .chain(
            demo.task_move
                .iter()
                .enumerate()
                .map(|(i, v)| (format!("demo.task_move[{i}]"), *v)),
        )
    {
        if !v.is_finite() {
            return Err((
                key.clone(),
                format!("{key} = {v}: accepted a finite number"),
            ));
        }
    }
    Ok(())
}

/// `robot.locked`: finite numbers (rad or m).
fn check_locked(robot: &RobotSection) -> Result<(), Refusal> {
    for (key, v) in &robot.locked {
        let ok = match v {
            toml::Value::Float(x) => x.is_finite(),
            toml::Value::Integer(_) => true,
            _ => false,
        };
        if !ok {
            let k = format!("robot.locked.{key}");
            return Err((
                k.clone(),
                format!("{k} = {v}: accepted a finite number (rad or m)"),
            ));
        }
    }
    Ok(())
}

/// `robot.payload`: a finite, non-negative mass at a finite point.
fn check_payload(robot: &RobotSection) -> Result<(), Refusal> {
    if let Some(p) = &robot.payload {
        if !(p.mass.is_finite() && p.mass >= 0.0) {
            return Err((
                "robot.payload.mass".into(),
                format!(
                    "robot.payload.mass = {}: accepted finite and >= 0 kg",
                    p.mass
                ),
            ));
        }
        if let Some(i) = p.com.iter().position(|c| !c.is_finite()) {
            let k = format!("robot.payload.com[{i}]");
            return Err((k.clone(), format!("{k} = {}: accepted finite, m", p.com[i])));
        }
    }
    Ok(())
}

/// `demo.push_force` and `demo.observer_step` finite and positive, and one
/// `demo.joint_step` entry per `robot.home` entry.
fn check_demo(robot: &RobotSection, demo: &DemoSection) -> Result<(), Refusal> {
    if !(demo.push_force.is_finite() && demo.push_force > 0.0) {
        return Err((
            "demo.push_force".into(),
            format!(
                "demo.push_force = {}: accepted finite and > 0 N",
                demo.push_force
            ),
        ));
    }
    if !(demo.observer_step.is_finite() && demo.observer_step > 0.0) {
        return Err((
            "demo.observer_step".into(),
            format!(
                "demo.observer_step = {}: accepted finite and > 0 rad",
                demo.observer_step
            ),
        ));
    }
    if robot.home.len() != demo.joint_step.len() {
        return Err((
            "demo.joint_step".into(),
            format!(
                "demo.joint_step has {} entries but robot.home has {}: accepted one entry per driven joint in each",
                demo.joint_step.len(),
                robot.home.len()
            ),
        ));
    }
    Ok(())
}

/// A namespace-safe package name.
fn valid_name(s: &str) -> bool {
    (1..=64).contains(&s.len())
        && s.bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-')
}

/// Deserialises `[prefix]`, the error as (key path, message).
fn typed<T: serde::de::DeserializeOwned>(
    table: toml::Table,
    prefix: &str,
) -> Result<T, (String, String)> {
    serde_path_to_error::deserialize(toml::Value::Table(table.clone())).map_err(|e| {
        let path = e.path().to_string();
        let key = if path == "." {
            prefix.to_string()
        } else {
            format!("{prefix}.{path}")
        };
        let inner = e.into_inner().message().to_string();
        let value = if path == "." {
            None
        } else {
            value_at(&table, &path)
        };
        let message = match value {
            Some(val) => format!("{key} = {val}: {inner}"),
            None => format!("{key}: {inner}"),
        };
        (key, message)
    })
}
