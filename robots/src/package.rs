//! A robot package, read and typed: where it came from, its `[robot]` and
//! `[demo]` tables, the other tables as written, and [`PackageError`];
//! finding one by `--robot` (a built-in name or a folder).

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::BUILTIN;
use crate::lines::LineIndex;

/// Where a package was read from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    /// Embedded in the binary.
    Builtin(&'static str),
    /// A folder on disk (absolute).
    Dir(PathBuf),
}

/// `[robot.payload]`: a point mass on the end frame.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Payload {
    /// Mass, kg (>= 0; 0 = none).
    pub mass: f64,
    /// Centre of mass, m, in the end frame's axes.
    #[serde(default)]
    pub com: [f64; 3],
}

/// `[robot]`: the arm.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// Package name and default namespace: `[a-z0-9_-]`, 1..=64 characters.
    pub name: String,
    /// URDF file, relative to the package folder.
    pub urdf: String,
    /// Task-space frame (a URDF link name); `None` = the deepest frame of
    /// the last moving body, allowed only for a serial chain.
    #[serde(default)]
    pub end_frame: Option<String>,
    /// Joints held fixed at a value (rad or m), e.g. gripper fingers, in
    /// file order.
    #[serde(default)]
    pub locked: toml::Table,
    /// Start pose, rad (m for prismatic joints), one per driven joint.
    pub home: Vec<f64>,
    /// Optional payload on the end frame.
    #[serde(default)]
    pub payload: Option<Payload>,
    /// The arm's tool flange (a URDF link), where a device that models
    /// its own load takes it (Franka's frame F: `panda_link8`); needed
    /// only by such a backend with a payload. It must be fixed to the
    /// same body as the end frame.
    #[serde(default)]
    pub flange: Option<String>,
}

/// Which hand a `[gripper]` is: the protocol its node speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GripperKind {
    /// The Franka Hand (its own controller, TCP 1338 at the arm's address;
    /// `pliant gripper`).
    FrankaHand,
}

impl GripperKind {
    /// The name `robot.toml` gives it.
    pub fn as_str(self) -> &'static str {
        match self {
            GripperKind::FrankaHand => "franka_hand",
        }
    }
}

/// `[gripper]`: a hand with its own controller, outside the arm's torque
/// loop. Its fingers are locked joints of the arm's model (a hand's
/// fingers move a few grams by a few cm: nothing the arm's dynamics
/// notice); the hand's width, measured by its node, places them (each at
/// width / number of fingers) in recordings and views.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperSection {
    /// The hand.
    pub kind: GripperKind,
    /// Its finger joints (prismatic, each in `robot.locked`), m each.
    pub fingers: Vec<String>,
    /// Its largest opening between the fingers, m (> 0).
    pub max_width: f64,
}

/// `[demo]`: the demo's phases, relative to the home pose.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemoSection {
    /// Joint-space step from home, rad per driven joint.
    pub joint_step: Vec<f64>,
    /// Task-space move of the end frame, m, world axes.
    pub task_move: [f64; 3],
    /// Push on the end frame along world x, N.
    pub push_force: f64,
    /// Step of the friction-observer phase, rad (+ even, − odd joints).
    pub observer_step: f64,
}

/// A robot package, read and typed (not yet checked against its model).
#[derive(Debug, Clone, PartialEq)]
pub struct Package {
    /// Where it came from.
    pub origin: Origin,
    /// `robot.toml`'s name in messages: its path, or `gen3/robot.toml (built-in)`.
    pub file: String,
    /// The text of `robot.toml` (for line numbers in later errors).
    pub text: String,
    /// The URDF's text.
    pub urdf: String,
    /// The URDF's name in messages.
    pub urdf_file: String,
    /// `[robot]`.
    pub robot: RobotSection,
    /// `[demo]`.
    pub demo: DemoSection,
    /// `[controller]` as written (merged over the controller's defaults by
    /// the controller crate).
    pub controller: toml::Table,
    /// `[plant]` as written.
    pub plant: toml::Table,
    /// `[hal]` as written.
    pub hal: toml::Table,
    /// `[scene]` as written (empty when absent): the static world the
    /// simulated arm can touch, merged into the plant's `scene`.
    pub scene: toml::Table,
    /// `[gripper]`, when the arm carries a hand with its own controller.
    pub gripper: Option<GripperSection>,
}

/// Why a package was refused: the file, the line, the key and the value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}{}: {message}", line.map(|l| format!(", line {l}")).unwrap_or_default())]
pub struct PackageError {
    /// The file (`robot.toml`'s path, or the `--robot` argument).
    pub file: String,
    /// 1-based line of the key, when the file holds it.
    pub line: Option<usize>,
    /// Dotted key path, e.g. `robot.home[2]`.
    pub key: Option<String>,
    /// What is wrong: key, value and what is accepted.
    pub message: String,
}

/// The tables `robot.toml` may hold.
pub const TABLES: [&str; 7] = [
    "robot",
    "demo",
    "controller",
    "plant",
    "scene",
    "hal",
    "gripper",
];

impl Package {
    /// The built-in package `name`.
    pub fn builtin(name: &str) -> Option<Package> {
        let b = BUILTIN.iter().find(|b| b.name == name)?;
        Some(
            Package::parse(
                b.robot_toml,
                &format!("{}/robot.toml (built-in)", b.name),
                Origin::Builtin(b.name),
                |_| {
                    Ok((
                        b.urdf.to_string(),
                        format!("{}/{} (built-in)", b.name, b.urdf_name),
                    ))
                },
            )
            .expect("built-in packages are valid (tested)"),
        )
    }

    /// The built-in Kinova Gen3 7-DOF.
    pub fn gen3() -> Package {
        Package::builtin("gen3").expect("gen3 is built in")
    }

    /// What `--robot` names: a built-in name, or a folder holding
    /// `robot.toml` (or that file itself). A bare built-in name wins over a
    /// folder of that name in the working directory (write `./gen3` for it).
    pub fn resolve(arg: &str) -> Result<Package, PackageError> {
        let bare = !arg.contains('/');
        if bare && let Some(p) = Package::builtin(arg) {
            return Ok(p);
        }
        let path = Path::new(arg);
        let dir = if path.is_dir() {
            path.to_path_buf()
        } else if path.is_file() && path.file_name().is_some_and(|f| f == "robot.toml") {
            path.parent().unwrap_or(Path::new(".")).to_path_buf()
        } else {
            let names: Vec<&str> = BUILTIN.iter().map(|b| b.name).collect();
            return Err(PackageError {
                file: arg.to_string(),
                line: None,
                key: None,
                message: format!(
                    "--robot {arg}: accepted a built-in robot ({}) or a package folder holding robot.toml (pliant robot init URDF --out DIR writes one)",
                    names.join(", ")
                ),
            });
        };
        Package::from_dir(&dir)
    }

    /// Reads the package in folder `dir`.
    pub fn from_dir(dir: &Path) -> Result<Package, PackageError> {
        let dir = std::fs::canonicalize(dir).map_err(|e| PackageError {
            file: dir.display().to_string(),
            line: None,
            key: None,
            message: format!("cannot open the package folder: {e}"),
        })?;
        let file = dir.join("robot.toml");
        let file_name = file.display().to_string();
        let text = std::fs::read_to_string(&file).map_err(|e| PackageError {
            file: file_name.clone(),
            line: None,
            key: None,
            message: format!("cannot read the package file: {e}"),
        })?;
        let d = dir.clone();
        Package::parse(&text, &file_name, Origin::Dir(dir), move |urdf| {
            let p = d.join(urdf);
            std::fs::read_to_string(&p)
                .map(|t| (t, p.display().to_string()))
                .map_err(|e| format!("cannot read {}: {e}", p.display()))
        })
    }

    /// The package name (`[robot].name`), the default namespace.
    pub fn name(&self) -> &str {
        &self.robot.name
    }

    /// What to hand a child process as `--robot` so that it reads this same
    /// package: the built-in name, or the folder's absolute path.
    pub fn arg(&self) -> String {
        match &self.origin {
            Origin::Builtin(n) => (*n).to_string(),
            Origin::Dir(d) => d.display().to_string(),
        }
    }

    /// Locked joints as (name, value) in file order; values rad or m.
    pub fn locked(&self) -> Vec<(String, f64)> {
        self.robot
            .locked
            .iter()
            .map(|(k, v)| {
                let x = match v {
                    toml::Value::Float(x) => *x,
                    toml::Value::Integer(i) => *i as f64,
                    _ => unreachable!("checked at parse"),
                };
                (k.clone(), x)
            })
            .collect()
    }

    /// The error for `key` of this package's `robot.toml` (line looked up).
    pub fn error(&self, key: &str, message: String) -> PackageError {
        PackageError {
            file: self.file.clone(),
            line: LineIndex::new(&self.text).line_of(key),
            key: Some(key.to_string()),
            message,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_parses_and_names_itself() {
        for b in BUILTIN {
            let p = Package::builtin(b.name).unwrap();
            assert_eq!(p.name(), b.name);
            assert_eq!(p.arg(), b.name);
            assert_eq!(p.robot.home.len(), p.demo.joint_step.len());
        }
        assert!(Package::builtin("ur5").is_none());
    }

    #[test]
    fn resolve_refuses_what_is_neither_with_the_choices() {
        let e = Package::resolve("no/such/dir").unwrap_err();
        assert!(e.message.contains("gen3, panda"), "{e}");
        assert!(e.message.contains("no/such/dir"), "{e}");
    }

    fn with(dir: &Path, toml: &str) -> Result<Package, PackageError> {
        std::fs::write(dir.join("robot.toml"), toml).unwrap();
        std::fs::write(dir.join("arm.urdf"), "<robot name='x'/>").unwrap();
        Package::resolve(dir.to_str().unwrap())
    }

    const GOOD: &str = r#"
[robot]
name = "arm"
urdf = "arm.urdf"
home = [0.0, 0.5]
[demo]
joint_step = [0.1, 0.1]
task_move = [0.0, 0.0, 0.05]
push_force = 5.0
observer_step = 0.1
[controller]
[plant]
[hal]
"#;

    #[test]
    fn a_folder_package_reads_its_urdf_and_gives_its_path_to_children() {
        let dir = tempfile::tempdir().unwrap();
        let p = with(dir.path(), GOOD).unwrap();
        assert_eq!(p.name(), "arm");
        assert!(p.urdf.contains("robot"));
        assert_eq!(
            p.arg(),
            std::fs::canonicalize(dir.path())
                .unwrap()
                .display()
                .to_string()
        );
        // The file itself names the package too.
        let q = Package::resolve(dir.path().join("robot.toml").to_str().unwrap()).unwrap();
        assert_eq!(q, p);
    }

    #[test]
    fn bad_packages_name_file_line_key_and_value() {
        let dir = tempfile::tempdir().unwrap();
        let cases = [
            (
                GOOD.replace("home = [0.0, 0.5]", "home = [0.0]"),
                "demo.joint_step",
                "robot.home has 1",
            ),
            (
                GOOD.replace("\"arm\"", "\"Arm X\""),
                "robot.name",
                "\"Arm X\"",
            ),
            (
                GOOD.replace("push_force = 5.0", "push_force = -5.0"),
                "demo.push_force",
                "-5",
            ),
            (
                GOOD.replace("arm.urdf\"", "missing.urdf\""),
                "robot.urdf",
                "missing.urdf",
            ),
            (GOOD.replace("[hal]", "[hall]"), "hall", "unknown table"),
            (GOOD.replace("[hal]", ""), "hal", "missing"),
            (
                GOOD.replace("home = [", "homee = 1\nhome = ["),
                "robot.homee",
                "homee",
            ),
            (
                GOOD.replace("home = [0.0, 0.5]", "home = [0.0, \"x\"]"),
                "robot.home[1]",
                "\"x\"",
            ),
            (
                GOOD.replace("[robot]", "[robot]\nlocked = { f = \"open\" }"),
                "robot.locked.f",
                "open",
            ),
            (
                format!(
                    "{GOOD}[gripper]\nkind = \"robotiq\"\nfingers = [\"f\"]\nmax_width = 0.08\n"
                ),
                "gripper.kind",
                "robotiq",
            ),
            (
                format!(
                    "{GOOD}[gripper]\nkind = \"franka_hand\"\nfingers = [\"f\"]\nmax_width = 0.08\n"
                ),
                "gripper.fingers[0]",
                "not in robot.locked",
            ),
            (
                format!(
                    "{}[gripper]\nkind = \"franka_hand\"\nfingers = [\"f\"]\nmax_width = -0.08\n",
                    GOOD.replace("[robot]", "[robot]\nlocked = { f = 0.0 }")
                ),
                "gripper.max_width",
                "-0.08",
            ),
        ];
        for (text, key, needle) in cases {
            let e = with(dir.path(), &text).unwrap_err();
            assert_eq!(e.key.as_deref(), Some(key), "{e}");
            assert!(e.to_string().contains(needle), "{e}");
            assert!(e.file.ends_with("robot.toml"), "{e}");
        }
        // A line is given where the file holds the key.
        let e = with(
            dir.path(),
            &GOOD.replace("push_force = 5.0", "push_force = 0.0"),
        )
        .unwrap_err();
        assert_eq!(e.line, Some(9), "{e}");
    }
}
