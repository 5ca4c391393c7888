//! The system configuration: one TOML file with the tables `[controller]`,
//! `[plant]` and `[hal]`, merged over the robot package's (the built-in
//! Kinova Gen3 unless `--robot` names another) and validated as a whole
//! (each process's checks and the checks between them) before any process
//! starts. The package's own tables are validated the same way first, over
//! the crates' robot-neutral defaults, so that a bad package value is
//! reported at its line of `robot.toml`.
//!
//! Merge rule ([`model::config::merge_toml`], the same in every process): a
//! table merges key by key at any depth; an array of tables (`[[plant.joint]]`)
//! merges entry by entry by index (the file's i-th entry over the default
//! i-th, the defaults' later entries kept); any other value replaces the
//! default whole. So `[plant.switches] frictionless = true` alone is a whole
//! configuration, and so is a file with only a `[hal]` table.
//!
//! Checks, in this order, the first failure reported: TOML syntax; table
//! names; each table's keys and types (unknown keys refused); the
//! controller's ranges and sizes against the model; the plant's ranges, its
//! joint list against the model and its stability check (substeps against
//! the stiffest mode); the HAL's actuator constants; then across tables:
//! every table has the model's joint count, `controller.dt` equals
//! `plant.control_period` (and a `hal.control_period`, if set, equals
//! them; the HAL's file gets the one period written in), and an enabled controller torque limit is at most
//! the HAL's `current_limit × torque_constant` on every joint.
//!
//! [`load_str`] is a pure function: a rejected file changes nothing.

mod annotated;
mod load;

use std::path::Path;

use controller::ControllerConfig;
use hal::config::HalConfig;
use model::Model;
use robots::Package;
use sim_plant::PlantParams;

use load::load_over;

/// The laws the `controller` binary runs (`controller.law`).
pub use controller::LAW_NAMES;

/// The tables a system file may hold. `[scene]` (the static world) is the
/// plant's: it is merged into [`SystemConfig::plant`]'s `scene`.
pub const TABLES: [&str; 4] = ["controller", "plant", "scene", "hal"];

/// A whole system's configuration, merged and validated.
#[derive(Debug, Clone, PartialEq)]
pub struct SystemConfig {
    /// The controller's (complete).
    pub controller: ControllerConfig,
    /// The plant's (complete).
    pub plant: PlantParams,
    /// The HAL's (both lists set).
    pub hal: HalConfig,
}

/// Why a system file was refused: where (file, line) and which key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{source_name}{}: {message}", line.map(|l| format!(", line {l}")).unwrap_or_default())]
pub struct ConfigError {
    /// The file's name as given (or `<defaults>`).
    pub source_name: String,
    /// 1-based line of the key in the file; `None` when the key is not in the
    /// file (its value is the default) or the error has no place.
    pub line: Option<usize>,
    /// Dotted key path from the file's root, e.g. `plant.joint[2].stiffness`;
    /// `None` only for a file that is not TOML.
    pub key: Option<String>,
    /// What is wrong: the key, the value and what is accepted.
    pub message: String,
}

/// The built-in Gen3 package's configuration.
pub fn defaults() -> SystemConfig {
    let pkg = Package::gen3();
    package_config(&pkg, &Model::gen3()).expect("the built-in Gen3 package is valid (tested)")
}

/// A package's own configuration: its `[controller]`, `[plant]` and
/// `[hal]` tables over the robot-neutral defaults, validated against
/// `model` (the package's), errors at their line of `robot.toml`.
pub fn package_config(pkg: &Package, model: &Model) -> Result<SystemConfig, ConfigError> {
    let neutral = [
        ControllerConfig::defaults_merged(toml::Table::new())
            .expect("neutral controller defaults parse"),
        PlantParams::defaults_merged(toml::Table::new()).expect("neutral plant defaults parse"),
        toml::Table::new(),
    ];
    load_over(
        &pkg.text,
        &pkg.file,
        model,
        neutral,
        &["robot", "demo", "gripper"],
    )
}

/// A package through the loader `pliant up` uses: its model, then its
/// tables validated together with it (the plant's stability check
/// included). What `pliant robot init` checks the package it wrote with.
pub fn check_package(pkg: &Package) -> Result<(), ConfigError> {
    let model = package_model(pkg)?;
    package_config(pkg, &model).map(|_| ())
}

/// The model of `pkg`, its errors as configuration errors.
pub fn package_model(pkg: &Package) -> Result<Model, ConfigError> {
    Model::from_package(pkg).map_err(|e| ConfigError {
        source_name: e.file,
        line: e.line,
        key: e.key,
        message: e.message,
    })
}

/// Reads, merges and validates the system file at `path` (Gen3).
pub fn load_file(path: &Path) -> Result<SystemConfig, ConfigError> {
    load_file_for(path, &Package::gen3())
}

/// Reads, merges and validates the system file at `path` over `pkg`.
pub fn load_file_for(path: &Path, pkg: &Package) -> Result<SystemConfig, ConfigError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
        source_name: name.clone(),
        line: None,
        key: None,
        message: format!("cannot read the file: {e}"),
    })?;
    load_str_for_package(&text, &name, pkg)
}

/// Merges the system file `text` (named `source_name` in errors) over the
/// built-in Gen3 package and validates the result.
pub fn load_str(text: &str, source_name: &str) -> Result<SystemConfig, ConfigError> {
    load_str_for_package(text, source_name, &Package::gen3())
}

/// Merges the system file `text` over `pkg`'s configuration and validates
/// the result against `pkg`'s model.
pub fn load_str_for_package(
    text: &str,
    source_name: &str,
    pkg: &Package,
) -> Result<SystemConfig, ConfigError> {
    let model = package_model(pkg)?;
    let base = package_config(pkg, &model)?;
    load_str_over(text, source_name, &model, &base)
}

/// [`load_str`] against `model` (its own joints), over the Gen3 package's
/// configuration.
pub fn load_str_for(
    text: &str,
    source_name: &str,
    model: &Model,
) -> Result<SystemConfig, ConfigError> {
    load_str_over(text, source_name, model, &defaults())
}

/// Merges `text` over `base` and validates against `model`.
pub fn load_str_over(
    text: &str,
    source_name: &str,
    model: &Model,
    base: &SystemConfig,
) -> Result<SystemConfig, ConfigError> {
    let tables = [
        toml::Table::try_from(&base.controller).expect("controller config is TOML data"),
        base.plant.to_table(),
        hal_table(&base.hal),
    ];
    load_over(text, source_name, model, tables, &[])
}

/// The HAL's table as written (the lists that are set).
fn hal_table(h: &HalConfig) -> toml::Table {
    let mut t = toml::Table::new();
    for (k, v) in [
        ("torque_constant", &h.torque_constant),
        ("current_limit", &h.current_limit),
    ] {
        if let Some(v) = v {
            t.insert(
                k.into(),
                toml::Value::Array(v.iter().map(|x| toml::Value::Float(*x)).collect()),
            );
        }
    }
    if let Some(p) = h.control_period {
        t.insert("control_period".into(), toml::Value::Float(p));
    }
    t
}

impl SystemConfig {
    /// The three merged tables as one TOML table.
    pub fn to_table(&self) -> toml::Table {
        let mut t = toml::Table::new();
        t.insert(
            "controller".into(),
            toml::Value::Table(
                toml::Table::try_from(&self.controller).expect("controller config is TOML data"),
            ),
        );
        // The plant's scene is the file's own [scene] table.
        let mut plant = self.plant.to_table();
        let scene = plant.remove("scene");
        t.insert("plant".into(), toml::Value::Table(plant));
        if let Some(scene) = scene {
            t.insert("scene".into(), scene);
        }
        t.insert("hal".into(), toml::Value::Table(hal_table(&self.hal)));
        t
    }

    /// Each process's complete configuration file, written into `dir`:
    /// `(process name, path)` for `controller`, `sim-plant`, `hal`.
    pub fn write_process_files(
        &self,
        dir: &Path,
    ) -> anyhow::Result<Vec<(String, std::path::PathBuf)>> {
        let mut out = Vec::new();
        let mut t = self.to_table();
        // The sim-plant's own file holds its scene.
        t.insert("plant".into(), toml::Value::Table(self.plant.to_table()));
        for (table, process) in [
            ("plant", "sim-plant"),
            ("hal", "hal"),
            ("controller", "controller"),
        ] {
            let file = dir.join(format!("{process}.toml"));
            std::fs::write(&file, toml::to_string(&t[table])?)?;
            out.push((process.to_string(), file));
        }
        Ok(out)
    }
}
