//! The `hal` binary's configuration file (TOML): the arm's actuator
//! constants and the control period. Every key is optional; a missing one
//! takes the robot package's value (its `[hal]` table, and for the period
//! the package's one control period, [`HalConfig::for_package`]); the
//! command line overrides the actuator constants. The period is the
//! system's: `pliant up` writes the validated system file's into it, and a
//! `--period-us` that contradicts it is refused.
//!
//! ```toml
//! torque_constant = [11.0, 11.0, 11.0, 11.0, 7.6, 7.6, 7.6]  # Nm/A, joint side
//! current_limit = [8.0, 8.0, 8.0, 8.0, 4.0, 4.0, 4.0]        # A
//! control_period = 0.001                                     # s
//! ```
//!
//! ```
//! let cfg = hal::config::HalConfig::from_toml_str("current_limit = [1, 2]\ntorque_constant = [3.0, 4.0]")?;
//! let act = cfg.actuators()?;
//! assert_eq!(act.torque_limit(1), 8.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::path::Path;

use crate::actuator::{ActuatorError, Actuators};

/// The keys a HAL config file accepts.
pub const KEYS: [&str; 3] = ["torque_constant", "current_limit", "control_period"];

/// Accepted control periods, s: the range of the HAL's `--period-us`
/// (50 µs to 1 s).
pub const CONTROL_PERIOD_RANGE: (f64, f64) = (50e-6, 1.0);

/// The HAL configuration as written.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HalConfig {
    /// Joint-side torque per motor current, Nm/A, one per joint.
    pub torque_constant: Option<Vec<f64>>,
    /// Motor current limit, A, one per joint.
    pub current_limit: Option<Vec<f64>>,
    /// The control period, s: the HAL's real-time tick, stamped on every
    /// sensor sample (`Sensors::period_ns`).
    pub control_period: Option<f64>,
}

/// Why a HAL configuration could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum HalConfigError {
    /// The file could not be read.
    #[error("hal config {path:?} could not be read: {source}")]
    Read {
        /// The path given.
        path: String,
        /// What the system said.
        source: std::io::Error,
    },
    /// The text is not TOML.
    #[error("hal config is not valid TOML: {0}")]
    Parse(String),
    /// A key this HAL does not know.
    #[error(
        "hal config: unknown key {key:?}: accepted keys are torque_constant, current_limit, control_period"
    )]
    UnknownKey {
        /// The key.
        key: String,
    },
    /// `control_period` is not a number of seconds in
    /// [`CONTROL_PERIOD_RANGE`].
    #[error(
        "hal config: control_period = {value}: accepted a number of seconds from 5e-5 to 1 (50 µs to 1 s)"
    )]
    Period {
        /// The value as written.
        value: String,
    },
    /// A key whose value is not a list of numbers.
    #[error("hal config: {field} must be a list of numbers (one per joint), got {value}")]
    NotNumbers {
        /// The key.
        field: &'static str,
        /// The value as written.
        value: String,
    },
}

impl HalConfig {
    /// Reads and parses `path`.
    pub fn from_file(path: &Path) -> Result<Self, HalConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| HalConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// Parses TOML text; unknown keys are refused.
    pub fn from_toml_str(text: &str) -> Result<Self, HalConfigError> {
        let table: toml::Table =
            toml::from_str(text).map_err(|e| HalConfigError::Parse(e.to_string()))?;
        Self::from_table(&table)
    }

    /// Reads a parsed table (e.g. the `[hal]` table of a system file);
    /// unknown keys are refused.
    pub fn from_table(table: &toml::Table) -> Result<Self, HalConfigError> {
        let mut cfg = Self::default();
        for (key, value) in table {
            let field = match KEYS.iter().find(|k| **k == key) {
                Some(k) => *k,
                None => return Err(HalConfigError::UnknownKey { key: key.clone() }),
            };
            if field == "control_period" {
                cfg.control_period = Some(period(value)?);
                continue;
            }
            let list = numbers(value).ok_or_else(|| HalConfigError::NotNumbers {
                field,
                value: value.to_string(),
            })?;
            match field {
                "torque_constant" => cfg.torque_constant = Some(list),
                _ => cfg.current_limit = Some(list),
            }
        }
        Ok(cfg)
    }

    /// Fields of `other` that are set replace these.
    pub fn overridden_by(mut self, other: HalConfig) -> Self {
        if other.torque_constant.is_some() {
            self.torque_constant = other.torque_constant;
        }
        if other.current_limit.is_some() {
            self.current_limit = other.current_limit;
        }
        if other.control_period.is_some() {
            self.control_period = other.control_period;
        }
        self
    }

    /// The control period in ns, if one is set.
    pub fn period_ns(&self) -> Option<u64> {
        self.control_period.map(|p| (p * 1e9).round() as u64)
    }

    /// A robot package's `[hal]` table. Its control period, when the
    /// table has none, is the package's own: `[plant] control_period`, or
    /// `[controller] dt` (the system loader checks that they agree), so a
    /// package written for 2 ms ticks at 2 ms without a system file.
    pub fn for_package(pkg: &robots::Package) -> Result<Self, HalConfigError> {
        let mut cfg = Self::from_table(&pkg.hal)?;
        if cfg.control_period.is_none() {
            let own = pkg
                .plant
                .get("control_period")
                .or_else(|| pkg.controller.get("dt"));
            if let Some(v) = own {
                cfg.control_period = Some(period(v)?);
            }
        }
        Ok(cfg)
    }

    /// The checked actuator constants; both lists must be set.
    pub fn actuators(&self) -> Result<Actuators, ActuatorError> {
        let tc = self
            .torque_constant
            .as_deref()
            .ok_or(ActuatorError::Missing {
                field: "torque_constant",
            })?;
        let il = self
            .current_limit
            .as_deref()
            .ok_or(ActuatorError::Missing {
                field: "current_limit",
            })?;
        Actuators::new(tc, il)
    }
}

/// A control period in seconds within [`CONTROL_PERIOD_RANGE`].
fn period(value: &toml::Value) -> Result<f64, HalConfigError> {
    let p = value
        .as_float()
        .or_else(|| value.as_integer().map(|i| i as f64));
    match p {
        Some(p) if (CONTROL_PERIOD_RANGE.0..=CONTROL_PERIOD_RANGE.1).contains(&p) => Ok(p),
        _ => Err(HalConfigError::Period {
            value: value.to_string(),
        }),
    }
}

fn numbers(value: &toml::Value) -> Option<Vec<f64>> {
    value
        .as_array()?
        .iter()
        .map(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
        .collect()
}
