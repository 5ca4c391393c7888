//! Robot packages: everything robot-specific of a Pliant system in one folder.
//!
//! A package is a folder holding `robot.toml` and the URDF it names:
//!
//! ```toml
//! [robot]
//! name = "gen3"                  # the default namespace (pliant/<name>/...)
//! urdf = "gen3_7dof.urdf"        # relative to the folder
//! end_frame = "end_effector_link"  # task-space frame; required when the tree branches
//! locked = { finger_joint = 0.0 }  # joints held fixed at a value, rad or m (optional)
//! home = [0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57]  # rad, one per driven joint
//! flange = "bracelet_link"       # tool flange: where a device takes a payload (optional)
//! [robot.payload]                # optional point mass on the end frame
//! mass = 0.0                     # kg
//! com = [0.0, 0.0, 0.0]          # m, in the end frame's axes
//!
//! [demo]                         # the demo's phases, relative to home
//! joint_step = [0.3, 0.2, 0.0, 0.3, 0.0, 0.2, 0.3]  # rad per driven joint
//! task_move = [0.05, -0.05, -0.05]                  # m, world axes
//! push_force = 10.0              # N along world x on the end frame
//! observer_step = 0.15           # rad
//!
//! [controller]                   # merged over the controller's neutral defaults
//! [plant]                        # merged over the plant's neutral defaults
//! [hal]                          # torque_constant (Nm/A), current_limit (A)
//! ```
//!
//! This crate reads the package (the `[robot]` and `[demo]` tables typed,
//! the other three as TOML tables for the crates that own them) and embeds
//! the built-in packages ([`BUILTIN`]); it knows nothing of models or
//! control laws, so every other crate can depend on it. Checks that need
//! the model (joint counts, names, limits) are made where the model is
//! built: `model::Model::from_package` and the system configuration loader.

#![forbid(unsafe_code)]
#![warn(missing_docs)]

mod lines;
mod package;
mod parse;

pub use lines::{LineIndex, value_at};
pub use package::{
    DemoSection, GripperKind, GripperSection, Origin, Package, PackageError, Payload, RobotSection,
    TABLES,
};

/// A built-in package: its name and its files, embedded.
#[derive(Debug, Clone, Copy)]
pub struct Builtin {
    /// Package name (also `[robot].name`).
    pub name: &'static str,
    /// What it is, for listings.
    pub title: &'static str,
    /// The text of `robot.toml`.
    pub robot_toml: &'static str,
    /// The URDF's file name (`[robot].urdf`).
    pub urdf_name: &'static str,
    /// The URDF's text.
    pub urdf: &'static str,
    /// The text of `SOURCE.md`.
    pub source_md: &'static str,
}

/// The built-in packages, embedded in every binary: `--robot gen3`, `--robot panda`.
pub const BUILTIN: [Builtin; 2] = [
    Builtin {
        name: "gen3",
        title: "Kinova Gen3 7-DOF (vision module, no gripper)",
        robot_toml: include_str!("../gen3/robot.toml"),
        urdf_name: "gen3_7dof.urdf",
        urdf: include_str!("../gen3/gen3_7dof.urdf"),
        source_md: include_str!("../gen3/SOURCE.md"),
    },
    Builtin {
        name: "panda",
        title: "Franka Emika Panda 7-DOF with the Franka Hand (fingers locked)",
        robot_toml: include_str!("../panda/robot.toml"),
        urdf_name: "panda.urdf",
        urdf: include_str!("../panda/panda.urdf"),
        source_md: include_str!("../panda/SOURCE.md"),
    },
];

/// The built-in package every command uses when `--robot` is not given.
pub const DEFAULT_ROBOT: &str = "gen3";
