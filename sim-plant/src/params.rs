//! Immutable plant parameters: TOML layout, embedded Kinova Gen3 defaults and
//! validation.
//!
//! The TOML layout (every key required; `src/defaults.toml` holds all but the joints; the Gen3 joints are in `robots/gen3/robot.toml`):
//!
//! ```toml
//! control_period = 0.001   # s, one Plant::step
//! substeps = 10            # integration steps per control period
//! integrator = "multi_rate" # or "aba_per_substep" (the reference)
//! multi_rate_max_motion = 1.0e-3 # rad between link evaluations (multi-rate)
//! seed = 0                 # sensor-noise RNG seed
//! [switches]               # validation switches, all false for the full model
//! rigid = false
//! frictionless = false
//! no_rotor_inertia = false
//! no_limits = false
//! [brake]
//! timeout = 0.010          # s without a current command -> brakes engage
//! [sensor]
//! torque_sign = 1.0        # +1 or -1
//! [limits]
//! margin = 0.01            # rad beyond the URDF limit where the stop begins
//! stiffness = 20000.0      # Nm/rad
//! damping = 20.0           # Nm*s/rad
//! [[joint]]                # one table per model joint, in model order
//! name = "joint_1"
//! rotor_inertia = 0.3      # B, kg*m^2 (reflected to the output)
//! stiffness = 4000.0       # Ks, Nm/rad
//! damping = 3.0            # Ds, Nm*s/rad
//! torque_constant = 11.0   # Nm/A at the output
//! current_limit = 8.0      # A
//! coulomb = 2.0            # Nm
//! breakaway = 2.6          # Nm (static friction, >= coulomb)
//! viscous = 2.0            # Nm*s/rad
//! stribeck_velocity = 0.02 # rad/s
//! stick_velocity = 0.001   # rad/s, Karnopp band
//! position_resolution = 2.4e-5  # rad per encoder count
//! velocity_resolution = 1.0e-4  # rad/s per count of the velocity estimate
//! torque_noise = 0.05      # Nm, standard deviation
//! torque_bias = 0.0        # Nm
//! ```
//!
//! Gen3 defaults and where they come from:
//! - `rotor_inertia` 0.3 / 0.18 kg·m² and `stiffness` 4000 / 3500 Nm/rad
//!   (joints 1–4 / 5–7): the values the anchor compliant controller was tuned
//!   with; Kinova does not publish the actuator model.
//! - `torque_constant` 11 / 7.6 Nm/A at the output and `current_limit`
//!   8 / 4 A: Kinova's public figures (torque-to-current ratio of the
//!   Kortex hardware interface; the hardware saturation a Kinova maintainer
//!   stated).
//! - `damping` Ds 3 / 0.5 Nm·s/rad: harmonic drives and torque-sensor
//!   flexures are lightly damped. With ζ = Ds / (2 √(Ks J)) and J the link
//!   inertia the joint mode sees, Ds = 3 gives ζ ≈ 0.03 on a proximal joint
//!   carrying the arm (J ≈ 0.5 kg·m²) and Ds = 0.5 gives ζ ≈ 0.04–0.16 on the
//!   wrist (J = 0.0007–0.013 kg·m²). Without any Ds the ~400–570 Hz wrist
//!   modes would ring for seconds, which real joints do not do. The explicit
//!   damping term stays far inside the integrator's limit: h Ds / J ≤ 0.08.
//! - friction (chosen, not identified): Coulomb 2 / 1 Nm is ≈ 5 % / 11 % of the
//!   39 / 9 Nm continuous rating, typical of a harmonic drive at the output;
//!   breakaway 1.3 × Coulomb (the usual Stribeck peak); viscous 2 / 0.8
//!   Nm·s/rad, i.e. about the Coulomb level at the 1.4 rad/s speed limit;
//!   Stribeck velocity 0.02 rad/s (≈ 1°/s) and the Karnopp band 1 mrad/s.
//! - sensors (assumed): an 18-bit absolute encoder at the output
//!   (2π / 2¹⁸ ≈ 2.4e-5 rad), a velocity estimate quantised to 1e-4 rad/s (the
//!   drive differentiates the much finer motor encoder), torque noise 0.05 /
//!   0.03 Nm standard deviation, no bias.

use serde::{Deserialize, Serialize};

use crate::scene::{ContactSphere, SceneParams};
use thiserror::Error;

/// The embedded Gen3 parameter file.
pub const DEFAULTS_TOML: &str = include_str!("defaults.toml");

/// Per-joint actuator, friction and sensor parameters. All at the joint
/// output (link side of the gear), SI units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointParams {
    /// Joint name; must equal the model joint at the same index.
    pub name: String,
    /// Rotor inertia B reflected to the output, kg·m².
    pub rotor_inertia: f64,
    /// Joint stiffness Ks, Nm/rad.
    pub stiffness: f64,
    /// Joint damping Ds, Nm·s/rad.
    pub damping: f64,
    /// Torque constant at the output (gear ratio included), Nm/A.
    pub torque_constant: f64,
    /// Current saturation, A (the motor current is clamped to ±this).
    pub current_limit: f64,
    /// Coulomb friction τ_c, Nm.
    pub coulomb: f64,
    /// Breakaway (static) friction τ_s ≥ τ_c, Nm.
    pub breakaway: f64,
    /// Viscous friction coefficient, Nm·s/rad.
    pub viscous: f64,
    /// Stribeck velocity v_s, rad/s.
    pub stribeck_velocity: f64,
    /// Karnopp stick band: below this motor speed the motor can stick, rad/s.
    pub stick_velocity: f64,
    /// Motor-side position quantum, rad.
    pub position_resolution: f64,
    /// Motor-side velocity quantum, rad/s.
    pub velocity_resolution: f64,
    /// Torque-sensor noise standard deviation, Nm.
    pub torque_noise: f64,
    /// Torque-sensor bias, Nm.
    pub torque_bias: f64,
}

/// Validation switches that simplify the plant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Switches {
    /// Motor and link move as one body (θ = q); the rotor inertia is added to
    /// the joint unless `no_rotor_inertia`.
    pub rigid: bool,
    /// No motor friction.
    pub frictionless: bool,
    /// Drop the rotor inertia; only allowed with `rigid` (an elastic joint
    /// without rotor inertia has no motor dynamics).
    pub no_rotor_inertia: bool,
    /// No end stops.
    pub no_limits: bool,
}

/// The elastic plant's integration scheme ([`crate::integrate`]).
///
/// Both advance the stiff spring–motor coupling, the friction and the end
/// stops in `substeps` semi-implicit Euler substeps; they differ in how often
/// the link's rigid-body dynamics are evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Multi-rate: the link inertia M(q) (factored once) and the bias
    /// C(q, q̇) q̇ + g(q) are evaluated once per control period, at the state
    /// predicted for the middle of the period; each substep solves with them.
    /// About 4× cheaper than [`Integrator::AbaPerSubstep`] on the Gen3; its
    /// error against it is bounded in `tests/tests/plant_accuracy.rs`.
    #[default]
    MultiRate,
    /// Articulated-body algorithm in every substep: the rigid-body dynamics at
    /// the substep's own state. The reference the multi-rate scheme is
    /// checked against (the only scheme before issue 18).
    AbaPerSubstep,
}

/// Brake settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BrakeParams {
    /// Time without a current command after which the brakes engage, s.
    pub timeout: f64,
}

/// Sensor settings common to all joints.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorParams {
    /// Sign of the torque reading: τ_s = sign (τ_J + bias) + noise; +1 or −1.
    pub torque_sign: f64,
}

/// End stops (link side), active only on joints with finite URDF limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitParams {
    /// Distance of the stop beyond the URDF limit, rad.
    pub margin: f64,
    /// Stop stiffness, Nm/rad.
    pub stiffness: f64,
    /// Stop damping while in contact, Nm·s/rad.
    pub damping: f64,
}

/// Every plant parameter. Build with [`PlantParams::gen3`] or
/// [`PlantParams::from_toml_str`], then check with [`PlantParams::validate`]
/// (the plant does this in `Plant::new`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantParams {
    /// Control period: time one `Plant::step` advances, s.
    pub control_period: f64,
    /// Integration substeps per control period.
    pub substeps: u32,
    /// How the elastic plant's link side is integrated (rigid mode ignores
    /// it: it has one scheme).
    pub integrator: Integrator,
    /// Multi-rate: the most the fastest joint may move, rad, between two
    /// evaluations of the link dynamics; a period whose start speed would
    /// move it further is split into as many evaluations as that takes (at
    /// most one per substep).
    pub multi_rate_max_motion: f64,
    /// Seed of the sensor-noise RNG.
    pub seed: u64,
    /// Validation switches.
    pub switches: Switches,
    /// Brakes.
    pub brake: BrakeParams,
    /// Sensor settings.
    pub sensor: SensorParams,
    /// End stops.
    pub limits: LimitParams,
    /// The spheres the links touch obstacles with (none: no contact).
    #[serde(default)]
    pub contact_sphere: Vec<ContactSphere>,
    /// The static obstacles and their contact law.
    pub scene: SceneParams,
    /// One entry per model joint, in model order.
    pub joint: Vec<JointParams>,
}

/// A parameter file that cannot be read or a value outside its range.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ParamsError {
    /// The TOML does not parse or does not have the layout.
    #[error("plant parameters: {0}")]
    Parse(String),
    /// A value outside its accepted range.
    #[error("plant parameter {field} = {value}: accepted {range}")]
    OutOfRange {
        /// Field path, e.g. `joint[2].stiffness`.
        field: String,
        /// Value as given.
        value: f64,
        /// The accepted range, in words.
        range: &'static str,
    },
    /// Number of joint tables differs from the model.
    #[error("plant parameters have {given} [[joint]] tables, the model has {expected} joints")]
    JointCount {
        /// Tables given.
        given: usize,
        /// Model joints.
        expected: usize,
    },
    /// A joint table names another joint than the model at that index.
    #[error(
        "plant parameter joint[{index}].name = '{given}', the model joint at that index is '{expected}'"
    )]
    JointName {
        /// Index.
        index: usize,
        /// Name given.
        given: String,
        /// Model joint name.
        expected: String,
    },
    /// Zero rotor inertia on an elastic joint leaves the motor without dynamics.
    #[error(
        "plant parameter {field} = {value} on an elastic joint: accepted > 0 kg*m^2 \
         (zero rotor inertia is only allowed with switches.rigid)"
    )]
    RotorInertiaOnElasticJoint {
        /// Field path.
        field: String,
        /// Value as given, kg·m².
        value: f64,
    },
    /// A value that is not a number out of range: a name, a missing or
    /// extra key.
    #[error("plant parameter {field}: {message}")]
    Invalid {
        /// Field path, e.g. `scene.obstacle[0].radius`.
        field: String,
        /// What is wrong and what is accepted.
        message: String,
    },
    /// `no_rotor_inertia` without `rigid`.
    #[error(
        "switches.no_rotor_inertia requires switches.rigid: an elastic joint needs rotor inertia"
    )]
    NoRotorInertiaNeedsRigid,
}

impl PlantParams {
    /// The built-in Kinova Gen3 package's plant.
    pub fn gen3() -> Self {
        Self::for_package(&robots::Package::gen3())
            .expect("the built-in Gen3 package's [plant] parses (tested)")
    }

    /// A robot package's plant: its `[plant]` table, with its `[scene]` as
    /// `scene`, merged over [`DEFAULTS_TOML`]. Does not validate against a
    /// model.
    pub fn for_package(pkg: &robots::Package) -> Result<Self, ParamsError> {
        let mut plant = pkg.plant.clone();
        if !pkg.scene.is_empty() {
            plant.insert("scene".into(), toml::Value::Table(pkg.scene.clone()));
        }
        Self::defaults_merged(plant)?
            .try_into()
            .map_err(|e: toml::de::Error| ParamsError::Parse(e.to_string()))
    }

    /// [`DEFAULTS_TOML`] with `table` merged over it, untyped.
    pub fn defaults_merged(table: toml::Table) -> Result<toml::Table, ParamsError> {
        let mut base: toml::Table =
            toml::from_str(DEFAULTS_TOML).map_err(|e| ParamsError::Parse(e.to_string()))?;
        model::config::merge_toml(&mut base, table);
        Ok(base)
    }

    /// Parse a TOML parameter file (layout in the module docs). Does not
    /// validate against a model; see [`PlantParams::validate`].
    pub fn from_toml_str(s: &str) -> Result<Self, ParamsError> {
        toml::from_str(s).map_err(|e| ParamsError::Parse(e.to_string()))
    }

    /// These parameters with the partial TOML `s` merged over them
    /// ([`model::config::merge_toml`]: tables key by key at any depth,
    /// `[[joint]]` entries by index, other values whole). Does not validate.
    pub fn merged_with_toml(&self, s: &str) -> Result<Self, ParamsError> {
        let over: toml::Table = toml::from_str(s).map_err(|e| ParamsError::Parse(e.to_string()))?;
        self.merged_with_table(over)
    }

    /// [`PlantParams::merged_with_toml`] for a parsed table.
    pub fn merged_with_table(&self, over: toml::Table) -> Result<Self, ParamsError> {
        let mut base =
            toml::Table::try_from(self).map_err(|e| ParamsError::Parse(e.to_string()))?;
        model::config::merge_toml(&mut base, over);
        base.try_into()
            .map_err(|e: toml::de::Error| ParamsError::Parse(e.to_string()))
    }

    /// The parameters as a TOML table (every key).
    ///
    /// # Panics
    ///
    /// If `seed` exceeds `i64::MAX` (TOML integers are i64; a seed read from
    /// TOML never does).
    pub fn to_table(&self) -> toml::Table {
        toml::Table::try_from(self).expect("plant parameters are plain TOML data")
    }

    /// Integration step h = control_period / substeps, s.
    pub fn substep(&self) -> f64 {
        self.control_period / f64::from(self.substeps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::Model;

    #[test]
    fn the_integrator_is_named_and_its_motion_bound_checked() {
        let m = Model::gen3();
        let base = PlantParams::gen3();
        assert_eq!(base.integrator, Integrator::MultiRate);
        let p = base
            .merged_with_toml("integrator = \"aba_per_substep\"\n")
            .unwrap();
        assert_eq!(p.integrator, Integrator::AbaPerSubstep);
        let e = base
            .merged_with_toml("integrator = \"rk4\"\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("rk4") && e.contains("multi_rate") && e.contains("aba_per_substep"),
            "{e}"
        );
        let mut p = base.clone();
        p.multi_rate_max_motion = 0.0;
        assert_eq!(
            p.validate(&m).unwrap_err().to_string(),
            "plant parameter multi_rate_max_motion = 0: accepted > 0 rad"
        );
    }

    #[test]
    fn a_partial_file_merges_over_the_defaults_at_any_depth() {
        let base = PlantParams::gen3();
        let p = base
            .merged_with_toml(
                "[switches]\nfrictionless = true\n[[joint]]\n[[joint]]\nstiffness = 3000.0\n",
            )
            .unwrap();
        assert!(p.switches.frictionless && !p.switches.rigid);
        assert_eq!(p.joint.len(), 7);
        assert_eq!(p.joint[0], base.joint[0]);
        assert_eq!(p.joint[1].stiffness, 3000.0);
        assert_eq!(p.joint[1].name, "joint_2");
        assert_eq!(p.substeps, base.substeps);
        let e = base
            .merged_with_toml("[brake]\ntimout = 1.0\n")
            .unwrap_err();
        assert!(e.to_string().contains("timout"), "{e}");
    }

    #[test]
    fn unknown_keys_and_missing_keys_do_not_parse() {
        let full = toml::to_string(&PlantParams::gen3()).unwrap();
        let bad = full.replace("substeps = 10", "substeps = 10\nsubstpes = 3");
        assert!(matches!(
            PlantParams::from_toml_str(&bad),
            Err(ParamsError::Parse(_))
        ));
        let missing = full.replace("seed = 0\n", "");
        assert!(matches!(
            PlantParams::from_toml_str(&missing),
            Err(ParamsError::Parse(_))
        ));
    }
}
