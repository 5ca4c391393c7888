//! URDF → [`Model`]: parse with urdf-rs, check, fold fixed joints into their
//! parent body, order the moving joints depth-first from the root.

use crate::error::ModelError;
use crate::math::{ComInertia, Inertia, Isometry3, Matrix3, Real, Vector3};
use crate::model::{AxisForm, Frame, FrameId, Joint, JointKind, Model};
use nalgebra::{Translation3, Unit, UnitQuaternion};
use std::collections::HashMap;
use std::path::Path;

/// Relative tolerance of the inertia checks: URDF inertias are printed with
/// few digits, so a principal moment may miss the triangle inequality by rounding.
const INERTIA_TOL: Real = 1e-9;

fn pose(p: &urdf_rs::Pose) -> Isometry3 {
    let rot = UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]);
    Isometry3::from_parts(Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]), rot)
}

/// The first non-finite entry of a pose (`xyz` then `rpy`), as the field
/// name and value for an error message.
fn non_finite_pose(p: &urdf_rs::Pose) -> Option<(String, Real)> {
    let xyz = p
        .xyz
        .iter()
        .enumerate()
        .map(|(i, v)| (format!("xyz[{i}]"), *v));
    let rpy = p
        .rpy
        .iter()
        .enumerate()
        .map(|(i, v)| (format!("rpy[{i}]"), *v));
    xyz.chain(rpy).find(|(_, v)| !v.is_finite())
}

/// Check a link's mass and inertia tensor and return its inertia about its
/// centre of mass in the link frame.
fn link_inertia(link: &urdf_rs::Link) -> Result<Inertia, ModelError> {
    let ine = &link.inertial;
    if let Some((field, value)) = non_finite_pose(&ine.origin) {
        return Err(ModelError::BadInertia {
            link: link.name.clone(),
            reason: format!("inertial origin {field} = {value} is not finite"),
        });
    }
    let m = ine.mass.value;
    if !(m.is_finite() && m >= 0.0) {
        return Err(ModelError::BadMass {
            link: link.name.clone(),
            mass: m,
        });
    }
    let i = &ine.inertia;
    let i_frame = Matrix3::new(
        i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
    );
    let entries = [
        ("ixx", i.ixx),
        ("ixy", i.ixy),
        ("ixz", i.ixz),
        ("iyy", i.iyy),
        ("iyz", i.iyz),
        ("izz", i.izz),
    ];
    if let Some((field, value)) = entries.iter().find(|(_, v)| !v.is_finite()) {
        return Err(ModelError::BadInertia {
            link: link.name.clone(),
            reason: format!("inertia {field} = {value} kg·m² is not finite"),
        });
    }
    let mut eig: Vec<Real> = i_frame.symmetric_eigenvalues().iter().copied().collect();
    if eig.iter().any(|x| !x.is_finite()) {
        // Entries near f64::MAX overflow the eigen-solver.
        return Err(ModelError::BadInertia {
            link: link.name.clone(),
            reason: format!("principal moments {eig:?} kg·m² are not finite (entries too large)"),
        });
    }
    eig.sort_by(|a, b| a.total_cmp(b));
    let scale = eig[2].abs().max(Real::MIN_POSITIVE);
    if eig[0] < -INERTIA_TOL * scale {
        return Err(ModelError::BadInertia {
            link: link.name.clone(),
            reason: format!(
                "not positive semi-definite: principal moments {:.6e}, {:.6e}, {:.6e} kg·m²",
                eig[0], eig[1], eig[2]
            ),
        });
    }
    if eig[0] + eig[1] < eig[2] * (1.0 - 1e-6) - INERTIA_TOL * scale {
        return Err(ModelError::BadInertia {
            link: link.name.clone(),
            reason: format!(
                "violates the triangle inequality: {:.6e} + {:.6e} < {:.6e} kg·m²",
                eig[0], eig[1], eig[2]
            ),
        });
    }
    let x = pose(&ine.origin);
    let r = x.rotation.to_rotation_matrix();
    let i_c = r.matrix() * i_frame * r.matrix().transpose();
    finite_inertia(
        &link.name,
        Inertia::from_com(m, &x.translation.vector, &i_c),
    )
}

/// Refuses an inertia that overflowed while being composed (finite but huge
/// mass, centre of mass or moments).
fn finite_inertia(link: &str, i: Inertia) -> Result<Inertia, ModelError> {
    if i.m.is_finite() && i.h.iter().chain(i.i_o.iter()).all(|v| v.is_finite()) {
        Ok(i)
    } else {
        Err(ModelError::BadInertia {
            link: link.into(),
            reason: "mass, centre of mass and inertia overflow (values too large)".into(),
        })
    }
}

/// Checks a moving joint's `<limit>`: effort and velocity finite and >= 0
/// (0 = not given); for a revolute or prismatic joint lower and upper finite
/// with lower <= upper; a continuous joint's lower and upper are ignored but
/// must not be NaN.
fn check_limits(j: &urdf_rs::Joint, kind: JointKind) -> Result<(Real, Real), ModelError> {
    let l = &j.limit;
    let bad = |reason: String| ModelError::BadJoint {
        joint: j.name.clone(),
        reason,
    };
    for (field, v, unit) in [
        ("effort", l.effort, "Nm or N"),
        ("velocity", l.velocity, "rad/s or m/s"),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(bad(format!(
                "limit {field} = {v} {unit}; accepted: finite and >= 0"
            )));
        }
    }
    let ranged = !matches!(kind, JointKind::Continuous);
    for (field, v) in [("lower", l.lower), ("upper", l.upper)] {
        if v.is_nan() || (ranged && !v.is_finite()) {
            return Err(bad(format!("limit {field} = {v}; accepted: finite")));
        }
    }
    if !ranged {
        return Ok((Real::NEG_INFINITY, Real::INFINITY));
    }
    if l.lower > l.upper {
        return Err(bad(format!("limits lower {} > upper {}", l.lower, l.upper)));
    }
    Ok((l.lower, l.upper))
}

fn joint_kind(j: &urdf_rs::Joint) -> Result<Option<JointKind>, ModelError> {
    use urdf_rs::JointType as T;
    let unsupported = |k: &str| ModelError::UnsupportedJoint {
        joint: j.name.clone(),
        kind: k.into(),
    };
    match j.joint_type {
        T::Revolute => Ok(Some(JointKind::Revolute)),
        T::Continuous => Ok(Some(JointKind::Continuous)),
        T::Prismatic => Ok(Some(JointKind::Prismatic)),
        T::Fixed => Ok(None),
        T::Floating => Err(unsupported("floating")),
        T::Planar => Err(unsupported("planar")),
        T::Spherical => Err(unsupported("spherical")),
    }
}

fn axis_of(j: &urdf_rs::Joint) -> Result<(Unit<Vector3>, AxisForm), ModelError> {
    let a = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
    let n = a.norm();
    if !(n.is_finite() && n > 1e-12) {
        return Err(ModelError::BadJoint {
            joint: j.name.clone(),
            reason: format!("axis {:?} has no direction", j.axis.xyz.0),
        });
    }
    let u = Unit::new_normalize(a);
    let form = if u.x == 1.0 {
        AxisForm::X
    } else if u.y == 1.0 {
        AxisForm::Y
    } else if u.z == 1.0 {
        AxisForm::Z
    } else {
        AxisForm::General
    };
    Ok((u, form))
}

impl Model {
    /// Build a model from URDF text.
    pub fn from_urdf_str(xml: &str) -> Result<Model, ModelError> {
        let robot = urdf_rs::read_from_string(xml).map_err(|e| ModelError::Parse(e.to_string()))?;
        build(&robot)
    }

    /// Build a model from a URDF file.
    pub fn from_urdf_file(path: impl AsRef<Path>) -> Result<Model, ModelError> {
        let path = path.as_ref();
        let xml = std::fs::read_to_string(path).map_err(|e| ModelError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Model::from_urdf_str(&xml)
    }

    /// The embedded Gen3 when `path` is `None`, else the file.
    pub fn from_urdf_or_gen3(path: Option<&Path>) -> Result<Model, ModelError> {
        match path {
            Some(p) => Model::from_urdf_file(p),
            None => Ok(Model::gen3()),
        }
    }

    /// Build a model from URDF text with the joints `locked` held fixed at
    /// their values (rad or m, inside the joint's limits), e.g. gripper
    /// fingers: such a joint becomes a fixed joint at that position, so its
    /// child link's inertia folds into the parent body (Pinocchio's reduced
    /// model).
    pub fn from_urdf_str_locked(xml: &str, locked: &[(String, Real)]) -> Result<Model, ModelError> {
        let robot = urdf_rs::read_from_string(xml).map_err(|e| ModelError::Parse(e.to_string()))?;
        for (name, value) in locked {
            let Some(j) = robot.joints.iter().find(|j| &j.name == name) else {
                return Err(ModelError::Locked {
                    joint: name.clone(),
                    reason: "the URDF has no joint of that name".into(),
                });
            };
            let Some(kind) = joint_kind(j)? else {
                return Err(ModelError::Locked {
                    joint: name.clone(),
                    reason: "it is a fixed joint already".into(),
                });
            };
            let (lower, upper) = check_limits(j, kind)?;
            if !(value.is_finite() && *value >= lower && *value <= upper) {
                return Err(ModelError::Locked {
                    joint: name.clone(),
                    reason: format!(
                        "value {value} is outside the joint's limits: accepted {lower}..={upper}"
                    ),
                });
            }
        }
        build_with(&robot, locked)
    }
}

/// The fixed transform of a locked joint at `value`: origin · motion(value).
fn locked_motion(j: &urdf_rs::Joint, value: Real) -> Result<Isometry3, ModelError> {
    let (axis, _) = axis_of(j)?;
    let motion = match j.joint_type {
        urdf_rs::JointType::Prismatic => Isometry3::from_parts(
            Translation3::from(axis.into_inner() * value),
            UnitQuaternion::identity(),
        ),
        _ => Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&axis, value),
        ),
    };
    Ok(pose(&j.origin) * motion)
}

fn build(robot: &urdf_rs::Robot) -> Result<Model, ModelError> {
    build_with(robot, &[])
}

fn build_with(robot: &urdf_rs::Robot, locked: &[(String, Real)]) -> Result<Model, ModelError> {
    let link_index: HashMap<&str, usize> = robot
        .links
        .iter()
        .enumerate()
        .map(|(i, l)| (l.name.as_str(), i))
        .collect();
    check_names(robot, &link_index)?;
    let (children, root) = link_tree(robot, &link_index)?;

    let mut model = Model {
        name: robot.name.clone(),
        joints: Vec::new(),
        bodies: vec![link_inertia(&robot.links[root])?],
        bodies_c: Vec::new(),
        body_names: vec![robot.links[root].name.clone()],
        frames: vec![Frame {
            name: robot.links[root].name.clone(),
            body: 0,
            placement: Isometry3::identity(),
        }],
        gravity: Vector3::new(0.0, 0.0, -9.81),
        end_frame: FrameId(0),
    };

    let mut visited = 1usize;
    let tree = Tree {
        robot,
        children: &children,
        link_index: &link_index,
        locked,
    };
    walk(
        &tree,
        root,
        0,
        &Isometry3::identity(),
        &mut model,
        &mut visited,
    )?;
    model.bodies_c = model.bodies.iter().map(ComInertia::from_inertia).collect();
    if visited != robot.links.len() {
        let reached: std::collections::HashSet<&str> =
            model.frames.iter().map(|f| f.name.as_str()).collect();
        let cut: Vec<&str> = robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|l| !reached.contains(l))
            .collect();
        return Err(ModelError::Structure(format!(
            "links {} are not connected to the root '{}' (their joints form a loop)",
            cut.join(", "),
            robot.links[root].name
        )));
    }
    // The end frame: the deepest frame on the last moving body, i.e. the last
    // one pushed for it in depth-first order.
    let last_body = model.joints.len();
    model.end_frame = FrameId(
        model
            .frames
            .iter()
            .rposition(|f| f.body == last_body)
            .unwrap_or(0),
    );
    Ok(model)
}

/// Links exist, and no two links or two joints share a name.
fn check_names(
    robot: &urdf_rs::Robot,
    link_index: &HashMap<&str, usize>,
) -> Result<(), ModelError> {
    if robot.links.is_empty() {
        return Err(ModelError::Structure("the robot has no links".into()));
    }
    if link_index.len() != robot.links.len() {
        let dup = duplicate(robot.links.iter().map(|l| l.name.as_str()));
        return Err(ModelError::Structure(format!(
            "two links are named '{}'",
            dup.unwrap_or_default()
        )));
    }
    if let Some(dup) = duplicate(robot.joints.iter().map(|j| j.name.as_str())) {
        return Err(ModelError::Structure(format!(
            "two joints are named '{dup}'"
        )));
    }
    Ok(())
}

/// Each link's child joints (indices into `robot.joints`) and the one root
/// link: every joint names existing links, no link has two parents, and
/// exactly one link has none.
fn link_tree(
    robot: &urdf_rs::Robot,
    link_index: &HashMap<&str, usize>,
) -> Result<(Vec<Vec<usize>>, usize), ModelError> {
    let mut has_parent = vec![false; robot.links.len()];
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); robot.links.len()];
    for (ji, j) in robot.joints.iter().enumerate() {
        let p = *link_index.get(j.parent.link.as_str()).ok_or_else(|| {
            ModelError::Structure(format!(
                "joint '{}' names parent link '{}', which does not exist",
                j.name, j.parent.link
            ))
        })?;
        let c = *link_index.get(j.child.link.as_str()).ok_or_else(|| {
            ModelError::Structure(format!(
                "joint '{}' names child link '{}', which does not exist",
                j.name, j.child.link
            ))
        })?;
        if has_parent[c] {
            return Err(ModelError::Structure(format!(
                "link '{}' is the child of two joints",
                j.child.link
            )));
        }
        has_parent[c] = true;
        children[p].push(ji);
    }
    let roots: Vec<usize> = (0..robot.links.len()).filter(|&i| !has_parent[i]).collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => {
            return Err(ModelError::Structure(
                "no root link (the joints form a loop)".into(),
            ));
        }
        many => {
            let names: Vec<&str> = many.iter().map(|&i| robot.links[i].name.as_str()).collect();
            return Err(ModelError::Structure(format!(
                "more than one root link: {}",
                names.join(", ")
            )));
        }
    };
    Ok((children, root))
}

/// A name that occurs twice, if any.
fn duplicate<'a>(names: impl Iterator<Item = &'a str>) -> Option<&'a str> {
    let mut seen = std::collections::HashSet::new();
    names.into_iter().find(|n| !seen.insert(*n))
}

/// The parsed URDF with its index, as `walk` reads it.
struct Tree<'a> {
    robot: &'a urdf_rs::Robot,
    children: &'a [Vec<usize>],
    link_index: &'a HashMap<&'a str, usize>,
    locked: &'a [(String, Real)],
}

/// Visit the joints below `link` (which belongs to `body`, its frame at
/// `b_ml` in the body frame) depth-first in file order.
fn walk(
    tree: &Tree<'_>,
    link: usize,
    body: usize,
    b_ml: &Isometry3,
    model: &mut Model,
    visited: &mut usize,
) -> Result<(), ModelError> {
    let robot = tree.robot;
    for &ji in &tree.children[link] {
        let j = &robot.joints[ji];
        let child = tree.link_index[j.child.link.as_str()];
        let lnk = &robot.links[child];
        if let Some((field, value)) = non_finite_pose(&j.origin) {
            return Err(ModelError::BadJoint {
                joint: j.name.clone(),
                reason: format!("origin {field} = {value} is not finite"),
            });
        }
        let lock = tree
            .locked
            .iter()
            .find(|(n, _)| *n == j.name)
            .map(|(_, v)| *v);
        let b_mj = match lock {
            Some(v) => b_ml * locked_motion(j, v)?,
            None => b_ml * pose(&j.origin),
        };
        if b_mj.translation.vector.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::BadJoint {
                joint: j.name.clone(),
                reason: "origin overflows composed with its fixed parents (values too large)"
                    .into(),
            });
        }
        *visited += 1;
        let kind = match lock {
            Some(_) => None,
            None => joint_kind(j)?,
        };
        match kind {
            None => {
                // Fixed: the child link is rigid in `body`; its frame stays addressable.
                let ine = finite_inertia(&lnk.name, link_inertia(lnk)?.transformed(&b_mj))?;
                model.bodies[body] = finite_inertia(&lnk.name, model.bodies[body] + ine)?;
                model.frames.push(Frame {
                    name: lnk.name.clone(),
                    body,
                    placement: b_mj,
                });
                walk(tree, child, body, &b_mj, model, visited)?;
            }
            Some(kind) => {
                let (axis, axis_form) = axis_of(j)?;
                let (lower, upper) = check_limits(j, kind)?;
                let idx = model.joints.len();
                model.joints.push(Joint {
                    name: j.name.clone(),
                    kind,
                    parent: body.checked_sub(1),
                    parent_body: body,
                    axis,
                    origin: b_mj,
                    lower,
                    upper,
                    velocity: j.limit.velocity,
                    effort: j.limit.effort,
                    axis_form,
                });
                let new_body = idx + 1;
                model.bodies.push(link_inertia(lnk)?);
                model.body_names.push(lnk.name.clone());
                model.frames.push(Frame {
                    name: lnk.name.clone(),
                    body: new_body,
                    placement: Isometry3::identity(),
                });
                walk(
                    tree,
                    child,
                    new_body,
                    &Isometry3::identity(),
                    model,
                    visited,
                )?;
            }
        }
    }
    Ok(())
}
