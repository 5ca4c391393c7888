//! The loader itself: a file's tables over a base, each table's keys and
//! types, each process's own checks, then the checks between the tables
//! (in the order of the module docs of [`crate::config`]; the first failure
//! is the one reported).

use controller::ControllerConfig;
use hal::config::{HalConfig, HalConfigError};
use hal::{ActuatorError, Actuators};
use model::Model;
use model::config::merge_toml;
use robots::{LineIndex, value_at};
use serde::de::DeserializeOwned;
use sim_plant::{ParamsError, Plant, PlantError, PlantParams};

use super::{ConfigError, LAW_NAMES, SystemConfig};

/// Where a refusal points: the file's name and its lines, for a key path.
struct Place<'a> {
    source_name: &'a str,
    lines: LineIndex<'a>,
}

impl Place<'_> {
    /// The error for `key` (its line in the file, if it is there).
    fn err(&self, key: Option<String>, message: String) -> ConfigError {
        ConfigError {
            source_name: self.source_name.to_string(),
            line: key.as_deref().and_then(|k| self.lines.line_of(k)),
            key,
            message,
        }
    }

    /// The error of a `(key, message)` pair.
    fn at(&self, (key, message): (String, String)) -> ConfigError {
        self.err(Some(key), message)
    }
}

/// The loader: `text`'s tables (any of `skip` ignored) over `base`
/// (controller, plant, hal), validated against `model`.
pub(super) fn load_over(
    text: &str,
    source_name: &str,
    model: &Model,
    base: [toml::Table; 3],
    skip: &[&str],
) -> Result<SystemConfig, ConfigError> {
    let place = Place {
        source_name,
        lines: LineIndex::new(text),
    };
    let [c_over, p_over, h_over] = user_tables(text, &place, skip)?;
    let [mut c, mut p, mut h] = base;
    // The base's HAL period is the one it derived from its own plant: only
    // a period this text sets is checked; the merged plant's is written in.
    if !h_over.contains_key("control_period") {
        h.remove("control_period");
    }
    merge_toml(&mut c, c_over.clone());
    merge_toml(&mut p, p_over.clone());
    merge_toml(&mut h, h_over);
    // No value of any table means anything as NaN or infinity, enabled or
    // not: refused here, before a disabled extension could hide one.
    for (table, t) in [("controller", &c), ("plant", &p), ("hal", &h)] {
        finite(t, table).map_err(|e| place.at(scene_key(e)))?;
    }
    let controller: ControllerConfig = typed(c, "controller", &c_over).map_err(|e| place.at(e))?;
    let plant: PlantParams = typed(p, "plant", &p_over).map_err(|e| place.at(scene_key(e)))?;
    let mut hal = HalConfig::from_table(&h).map_err(|e| hal_table_error(&place, e))?;
    check_law(&controller, &place)?;
    let c_params = controller.validate(model).map_err(|e| {
        let key = format!("controller.{}", controller_field(&e));
        place.err(Some(key), format!("controller.{e}"))
    })?;
    if let Err(e) = Plant::new(model.clone(), plant.clone()) {
        return Err(place.at(scene_key(plant_error(&plant, &e))));
    }
    let actuators = hal.actuators().map_err(|e| actuator_error(&place, e))?;
    if actuators.n_joints() != model.nq() {
        return Err(place.err(
            Some("hal.torque_constant".into()),
            format!(
                "hal.torque_constant and hal.current_limit have {} entries: accepted {} (the model's joints)",
                actuators.n_joints(),
                model.nq()
            ),
        ));
    }
    check_period(&controller, &plant, &c_over, &p_over, &place)?;
    check_hal_period(&hal, &plant, &place)?;
    // The HAL ticks at the one control period: its file gets it written
    // in, so nothing but this file decides the real-time tick.
    hal.control_period = Some(plant.control_period);
    if let Some(limit) = &c_params.torque_limit {
        check_torque_limit(limit.as_slice(), &controller, &actuators, model, &place)?;
    }
    Ok(SystemConfig {
        controller,
        plant,
        hal,
    })
}

/// The file's `[controller]`, `[plant]` and `[hal]` tables (empty where
/// absent); TOML syntax and table names checked.
fn user_tables(text: &str, place: &Place, skip: &[&str]) -> Result<[toml::Table; 3], ConfigError> {
    let user: toml::Table = toml::from_str(text).map_err(|e| ConfigError {
        source_name: place.source_name.to_string(),
        line: e.span().map(|s| place.lines.line_at(s.start)),
        key: None,
        message: format!("not valid TOML: {}", e.message()),
    })?;
    let mut tables: [toml::Table; 3] = Default::default();
    let mut scene = None;
    for (key, value) in user.iter() {
        if skip.contains(&key.as_str()) {
            continue;
        }
        if key == "scene" {
            let toml::Value::Table(t) = value else {
                return Err(place.err(
                    Some(key.clone()),
                    format!("scene = {value}: accepted a table ([scene])"),
                ));
            };
            scene = Some(t.clone());
            continue;
        }
        let Some(i) = ["controller", "plant", "hal"].iter().position(|t| t == key) else {
            return Err(place.err(
                Some(key.clone()),
                format!("unknown table [{key}]: accepted tables controller, plant, scene, hal"),
            ));
        };
        let toml::Value::Table(t) = value else {
            return Err(place.err(
                Some(key.clone()),
                format!("{key} = {value}: accepted a table ([{key}])"),
            ));
        };
        tables[i] = t.clone();
    }
    if tables[1].contains_key("scene") {
        return Err(place.err(
            Some("plant.scene".into()),
            "[plant.scene]: accepted [scene], a table of its own (the world, not the arm)".into(),
        ));
    }
    if let Some(t) = scene {
        tables[1].insert("scene".into(), toml::Value::Table(t));
    }
    Ok(tables)
}

/// A plant refusal's key and message as the file spells it: the plant's
/// `scene` is the file's own `[scene]` table.
fn scene_key((key, message): (String, String)) -> (String, String) {
    match key.strip_prefix("plant.scene") {
        Some(rest) => (
            format!("scene{rest}"),
            message.replacen("plant.scene", "scene", 1),
        ),
        None => (key, message),
    }
}

/// `controller.law` names a law the `controller` binary runs.
fn check_law(controller: &ControllerConfig, place: &Place) -> Result<(), ConfigError> {
    if LAW_NAMES.contains(&controller.law.as_str()) {
        return Ok(());
    }
    Err(place.err(
        Some("controller.law".into()),
        format!(
            "controller.law = {:?}: accepted {}",
            controller.law,
            LAW_NAMES
                .iter()
                .map(|l| format!("{l:?}"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    ))
}

/// `controller.dt` equals `plant.control_period`: the key blamed is the one
/// the file set (the controller's when it set both or neither).
fn check_period(
    controller: &ControllerConfig,
    plant: &PlantParams,
    c_over: &toml::Table,
    p_over: &toml::Table,
    place: &Place,
) -> Result<(), ConfigError> {
    let dt = controller.dt;
    let period = plant.control_period;
    if (dt - period).abs() <= 1e-12 * period.abs().max(dt.abs()) {
        return Ok(());
    }
    let key = if c_over.contains_key("dt") || !p_over.contains_key("control_period") {
        "controller.dt"
    } else {
        "plant.control_period"
    };
    Err(place.err(
        Some(key.into()),
        format!(
            "controller.dt = {dt} s but plant.control_period = {period} s: accepted equal (both are the one control period)"
        ),
    ))
}

/// A `hal.control_period` the file (or the package) sets equals
/// `plant.control_period` (already checked equal to `controller.dt`).
fn check_hal_period(
    hal: &HalConfig,
    plant: &PlantParams,
    place: &Place,
) -> Result<(), ConfigError> {
    let period = plant.control_period;
    match hal.control_period {
        Some(h) if (h - period).abs() > 1e-12 * period.abs().max(h.abs()) => Err(place.err(
            Some("hal.control_period".into()),
            format!(
                "hal.control_period = {h} s but plant.control_period = {period} s: accepted equal (both are the one control period)"
            ),
        )),
        _ => Ok(()),
    }
}

/// An enabled controller torque limit is at most the HAL's
/// `current_limit × torque_constant` on every joint; the key blamed is the
/// first of the three the file sets.
fn check_torque_limit(
    limit: &[f64],
    controller: &ControllerConfig,
    actuators: &Actuators,
    model: &Model,
    place: &Place,
) -> Result<(), ConfigError> {
    for (i, tau_max) in limit.iter().enumerate() {
        let hal_max = actuators.torque_limit(i);
        if *tau_max <= hal_max {
            continue;
        }
        let lines = &place.lines;
        let key = if lines.line_of("controller.torque_limit.max").is_some() {
            "controller.torque_limit.max".to_string()
        } else if lines.line_of("hal.current_limit").is_some() {
            format!("hal.current_limit[{i}]")
        } else if lines.line_of("hal.torque_constant").is_some() {
            format!("hal.torque_constant[{i}]")
        } else {
            "controller.torque_limit.max".to_string()
        };
        let joint = &model.joints()[i].name;
        let what = match controller.torque_limit.max {
            Some(_) => format!("controller.torque_limit.max[{i}] (joint {i}, '{joint}')"),
            None => format!(
                "controller.torque_limit.max (omitted: the URDF effort limit of joint {i}, '{joint}')"
            ),
        };
        let kt = actuators.torque_constant()[i];
        let imax = actuators.current_limit()[i];
        return Err(place.err(
            Some(key),
            format!(
                "{what} = {tau_max} Nm exceeds hal.current_limit[{i}] x hal.torque_constant[{i}] = {imax} A x {kt} Nm/A = {hal_max} Nm: accepted <= {hal_max} Nm (the HAL refuses a larger command and brakes the arm)",
            ),
        ));
    }
    Ok(())
}

/// A refusal of the `[hal]` table's keys or types.
fn hal_table_error(place: &Place, e: HalConfigError) -> ConfigError {
    match e {
        HalConfigError::UnknownKey { key } => place.err(
            Some(format!("hal.{key}")),
            format!(
                "unknown key hal.{key}: accepted keys torque_constant, current_limit, control_period"
            ),
        ),
        HalConfigError::Period { value } => place.err(
            Some("hal.control_period".into()),
            format!(
                "hal.control_period = {value}: accepted a number of seconds from 5e-5 to 1 (50 µs to 1 s); = plant.control_period"
            ),
        ),
        HalConfigError::NotNumbers { field, value } => place.err(
            Some(format!("hal.{field}")),
            format!("hal.{field} = {value}: accepted a list of numbers (one per joint)"),
        ),
        other => place.err(Some("hal".into()), format!("hal: {other}")),
    }
}

/// A refusal of the HAL's actuator constants.
fn actuator_error(place: &Place, e: ActuatorError) -> ConfigError {
    match e {
        ActuatorError::Missing { field } => place.err(
            Some(format!("hal.{field}")),
            format!("hal.{field} is not given: accepted a list of numbers, one per joint"),
        ),
        ActuatorError::NotPositive {
            field,
            joint,
            value,
        } => place.err(
            Some(format!("hal.{field}[{joint}]")),
            format!("hal.{field}[{joint}] = {value}: accepted finite and > 0"),
        ),
        ActuatorError::LengthMismatch {
            torque_constants,
            current_limits,
        } => place.err(
            Some("hal.current_limit".into()),
            format!(
                "hal.torque_constant has {torque_constants} entries but hal.current_limit has {current_limits}: accepted one entry per joint in each"
            ),
        ),
        ActuatorError::JointCount { value } => place.err(
            Some("hal.torque_constant".into()),
            format!(
                "hal.torque_constant and hal.current_limit have {value} entries: accepted 1..={}",
                wire::MAX_JOINTS
            ),
        ),
    }
}

/// Deserialises the merged `table` of `[prefix]`, the error as (key path,
/// message with the value as written in `user` and what is accepted).
fn typed<T: DeserializeOwned>(
    table: toml::Table,
    prefix: &str,
    user: &toml::Table,
) -> Result<T, (String, String)> {
    serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
        let path = e.path().to_string();
        let key = if path == "." {
            prefix.to_string()
        } else {
            format!("{prefix}.{path}")
        };
        let inner = e.into_inner().message().to_string();
        let accepted = if inner.contains("MatrixSpec") {
            "accepted a number (s I), a list of numbers (the diagonal) or a list of rows (the full matrix)".to_string()
        } else if inner.contains("VectorSpec") {
            "accepted a number (every joint) or one number per joint".to_string()
        } else if inner.contains("expected u32") {
            format!("{inner}: accepted an integer 0..={}", u32::MAX)
        } else if inner.contains("expected u64") {
            format!("{inner}: accepted an integer 0..={}", i64::MAX)
        } else {
            inner
        };
        let value = if path == "." {
            None
        } else {
            value_at(user, &path)
        };
        let message = match value {
            Some(v) => format!("{key} = {v}: {accepted}"),
            None => format!("{key}: {accepted}"),
        };
        (key, message)
    })
}

/// The first non-finite float under `t` (key path `prefix...`).
fn finite(t: &toml::Table, prefix: &str) -> Result<(), (String, String)> {
    fn value(v: &toml::Value, path: &str) -> Result<(), (String, String)> {
        match v {
            toml::Value::Float(x) if !x.is_finite() => Err((
                path.to_string(),
                format!("{path} = {v}: accepted a finite number"),
            )),
            toml::Value::Table(t) => finite(t, path),
            toml::Value::Array(a) => {
                for (i, e) in a.iter().enumerate() {
                    value(e, &format!("{path}[{i}]"))?;
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }
    for (k, v) in t {
        value(v, &format!("{prefix}.{k}"))?;
    }
    Ok(())
}

/// The field a controller validation error names (without index).
fn controller_field(e: &controller::ConfigError) -> String {
    use controller::ConfigError as E;
    match e {
        E::NonFinite { field, .. }
        | E::OutOfRange { field, .. }
        | E::WrongSize { field, .. }
        | E::NotSymmetric { field, .. }
        | E::NotDefinite { field, .. } => field.split(' ').next().unwrap_or(field).to_string(),
        E::UnknownFrame(_) => "end_frame".into(),
        E::Exclusive { field, .. } => field.to_string(),
    }
}

/// Key path and message of a `Plant::new` refusal.
fn plant_error(p: &PlantParams, e: &PlantError) -> (String, String) {
    match e {
        PlantError::Params(pe) => match pe {
            ParamsError::OutOfRange {
                field,
                value,
                range,
            } => (
                format!("plant.{field}"),
                format!("plant.{field} = {value}: accepted {range}"),
            ),
            ParamsError::RotorInertiaOnElasticJoint { field, value } => (
                format!("plant.{field}"),
                format!(
                    "plant.{field} = {value} on an elastic joint: accepted > 0 kg*m^2 (0 only with plant.switches.rigid = true)"
                ),
            ),
            ParamsError::JointCount { given, expected } => (
                "plant.joint".into(),
                format!(
                    "plant.joint: {given} [[joint]] tables after merging over the defaults, the model has {expected} joints: accepted {expected}"
                ),
            ),
            ParamsError::JointName {
                index,
                given,
                expected,
            } => (
                format!("plant.joint[{index}].name"),
                format!(
                    "plant.joint[{index}].name = '{given}': accepted '{expected}' (the model's joint at that index; entries merge by index)"
                ),
            ),
            ParamsError::Invalid { field, message } => (
                format!("plant.{field}"),
                format!("plant.{field}: {message}"),
            ),
            ParamsError::NoRotorInertiaNeedsRigid => (
                "plant.switches.no_rotor_inertia".into(),
                "plant.switches.no_rotor_inertia = true: accepted only with plant.switches.rigid = true (an elastic joint needs rotor inertia)".into(),
            ),
            ParamsError::Parse(m) => ("plant".into(), format!("plant: {m}")),
        },
        PlantError::SubstepTooLong {
            substep,
            omega_max,
            min_substeps,
        } => (
            "plant.substeps".into(),
            format!(
                "plant.substeps = {} (substep h = {substep} s): the plant's stability check fails: the fastest mode has omega_max = {omega_max:.1} rad/s{}, accepted omega_max * h <= {}, i.e. substeps >= {min_substeps} at control_period = {} s",
                p.substeps,
                if p.scene.obstacle.is_empty() || p.contact_sphere.is_empty() {
                    ""
                } else {
                    " (the scene's contact stiffness on every contact sphere included)"
                },
                sim_plant::MAX_OMEGA_H,
                p.control_period
            ),
        ),
    }
}
