//! The world the arm can touch, as parameters: `[scene]` (static
//! obstacles and their contact law) and `[[contact_sphere]]` (the spheres
//! each link touches with), with their checks. The contact model itself is
//! [`crate::contact`].
//!
//! ```toml
//! [scene.contact]          # the law of every obstacle that gives none
//! stiffness = 1.0e5        # k, N/m
//! damping = 10.0           # Hunt–Crossley d, s/m
//! friction = 0.5           # Coulomb μ
//! slip_velocity = 0.01     # v_s of the regularised friction, m/s
//! [[scene.obstacle]]
//! name = "table"
//! shape = "box"            # plane | box | sphere | capsule
//! position = [0.6, 0.0, 0.1]  # m, world (default 0)
//! rpy = [0.0, 0.0, 0.0]    # rad, roll pitch yaw as URDF (default 0)
//! half_extents = [0.3, 0.4, 0.1]  # box only, m
//! # radius (sphere, capsule) and half_length (capsule, along its z), m;
//! # stiffness, damping, friction, slip_velocity override [scene.contact]
//! [[contact_sphere]]       # in a package: [[plant.contact_sphere]]
//! link = "bracelet_link"   # a URDF link of the model
//! center = [0.0, 0.0, -0.05]  # m, in that link's frame
//! radius = 0.045           # m
//! ```
//!
//! A plane is its frame's z = 0 with the solid below (normal +z): the
//! default pose is the floor through the robot's base. A capsule's segment
//! runs along its frame's z.

use model::Model;
use model::math::{Isometry3, UnitQuaternion, Vector3};
use nalgebra::Translation3;
use serde::{Deserialize, Serialize};

use crate::contact::{ContactParams, Obstacle, Shape};
use crate::params::ParamsError;

/// `[scene]`: static obstacles and their contact law.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneParams {
    /// The contact law of every obstacle that does not give its own.
    pub contact: ContactParams,
    /// The obstacles (none: the arm touches nothing).
    #[serde(default)]
    pub obstacle: Vec<ObstacleParams>,
}

/// An obstacle's shape, as `shape` names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShapeKind {
    /// The half space below its frame's z = 0.
    Plane,
    /// A box, `half_extents`.
    Box,
    /// A sphere, `radius`.
    Sphere,
    /// A capsule along its frame's z, `radius` and `half_length`.
    Capsule,
}

impl ShapeKind {
    /// The name `shape` gives it.
    pub fn as_str(self) -> &'static str {
        match self {
            ShapeKind::Plane => "plane",
            ShapeKind::Box => "box",
            ShapeKind::Sphere => "sphere",
            ShapeKind::Capsule => "capsule",
        }
    }
}

/// One `[[scene.obstacle]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleParams {
    /// Its name in contact reports (unique, not empty).
    pub name: String,
    /// Its shape.
    pub shape: ShapeKind,
    /// Its frame's origin, world, m.
    #[serde(default)]
    pub position: [f64; 3],
    /// Its frame's orientation, roll pitch yaw about the world's fixed
    /// x, y, z (URDF's convention), rad.
    #[serde(default)]
    pub rpy: [f64; 3],
    /// Box: half extents along its x, y, z, m (> 0 each).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_extents: Option<[f64; 3]>,
    /// Sphere, capsule: radius, m (> 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// Capsule: half the length of its segment along its z, m (≥ 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_length: Option<f64>,
    /// Overrides `scene.contact.stiffness`, N/m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiffness: Option<f64>,
    /// Overrides `scene.contact.damping`, s/m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping: Option<f64>,
    /// Overrides `scene.contact.friction`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub friction: Option<f64>,
    /// Overrides `scene.contact.slip_velocity`, m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slip_velocity: Option<f64>,
}

/// One `[[contact_sphere]]`: a sphere fixed to a link, what the link
/// touches obstacles with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSphere {
    /// A URDF link (frame) of the model.
    pub link: String,
    /// Centre in that link's frame, m.
    pub center: [f64; 3],
    /// Radius, m (> 0).
    pub radius: f64,
}

fn out_of_range(field: String, value: f64, range: &'static str) -> ParamsError {
    ParamsError::OutOfRange {
        field,
        value,
        range,
    }
}

fn finite_and(
    field: impl Fn() -> String,
    v: f64,
    ok: bool,
    range: &'static str,
) -> Result<(), ParamsError> {
    if v.is_finite() && ok {
        Ok(())
    } else {
        Err(out_of_range(field(), v, range))
    }
}

/// `law` with obstacle `o`'s overrides.
fn law_of(law: &ContactParams, o: &ObstacleParams) -> ContactParams {
    ContactParams {
        stiffness: o.stiffness.unwrap_or(law.stiffness),
        damping: o.damping.unwrap_or(law.damping),
        friction: o.friction.unwrap_or(law.friction),
        slip_velocity: o.slip_velocity.unwrap_or(law.slip_velocity),
    }
}

/// `p` in its ranges ([`ContactParams::check`]), a refusal named
/// `{prefix}.{field}`.
fn check_law(p: &ContactParams, prefix: &str) -> Result<(), ParamsError> {
    p.check()
        .map_err(|(name, value, range)| out_of_range(format!("{prefix}.{name}"), value, range))
}

impl ObstacleParams {
    /// Its frame in the world.
    pub fn pose(&self) -> Isometry3 {
        let [x, y, z] = self.position;
        let [r, p, yaw] = self.rpy;
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(r, p, yaw),
        )
    }

    /// Its shape, once [`SceneParams::check`] has passed.
    fn shape(&self) -> Shape {
        match self.shape {
            ShapeKind::Plane => Shape::Plane,
            ShapeKind::Box => Shape::Box {
                half: Vector3::from(self.half_extents.unwrap_or_default()),
            },
            ShapeKind::Sphere => Shape::Sphere {
                radius: self.radius.unwrap_or_default(),
            },
            ShapeKind::Capsule => Shape::Capsule {
                radius: self.radius.unwrap_or_default(),
                half_length: self.half_length.unwrap_or_default(),
            },
        }
    }

    /// Its keys against its shape: each key the shape needs is given and in
    /// range, no key of another shape is.
    fn check(&self, at: &str) -> Result<(), ParamsError> {
        let kind = self.shape.as_str();
        let needs = |key: &str, given: bool, wanted: bool| -> Result<(), ParamsError> {
            match (given, wanted) {
                (false, true) => Err(ParamsError::Invalid {
                    field: format!("{at}.{key}"),
                    message: format!("missing: shape = \"{kind}\" needs it"),
                }),
                (true, false) => Err(ParamsError::Invalid {
                    field: format!("{at}.{key}"),
                    message: format!(
                        "given, but shape = \"{kind}\" has no {key} (box: half_extents; sphere: radius; capsule: radius, half_length; plane: none)"
                    ),
                }),
                _ => Ok(()),
            }
        };
        let s = self.shape;
        needs(
            "half_extents",
            self.half_extents.is_some(),
            s == ShapeKind::Box,
        )?;
        needs(
            "radius",
            self.radius.is_some(),
            matches!(s, ShapeKind::Sphere | ShapeKind::Capsule),
        )?;
        needs(
            "half_length",
            self.half_length.is_some(),
            s == ShapeKind::Capsule,
        )?;
        for (i, v) in self.position.iter().enumerate() {
            finite_and(|| format!("{at}.position[{i}]"), *v, true, "finite, m")?;
        }
        for (i, v) in self.rpy.iter().enumerate() {
            finite_and(|| format!("{at}.rpy[{i}]"), *v, true, "finite, rad")?;
        }
        if let Some(h) = self.half_extents {
            for (i, v) in h.iter().enumerate() {
                finite_and(|| format!("{at}.half_extents[{i}]"), *v, *v > 0.0, "> 0 m")?;
            }
        }
        if let Some(r) = self.radius {
            finite_and(|| format!("{at}.radius"), r, r > 0.0, "> 0 m")?;
        }
        if let Some(l) = self.half_length {
            finite_and(|| format!("{at}.half_length"), l, l >= 0.0, ">= 0 m")?;
        }
        Ok(())
    }
}

impl SceneParams {
    /// The law, each obstacle's keys and the names (unique, not empty).
    pub fn check(&self) -> Result<(), ParamsError> {
        let c = &self.contact;
        check_law(c, "scene.contact")?;
        for (i, o) in self.obstacle.iter().enumerate() {
            let at = format!("scene.obstacle[{i}]");
            if o.name.is_empty() || self.obstacle[..i].iter().any(|p| p.name == o.name) {
                return Err(ParamsError::Invalid {
                    field: format!("{at}.name"),
                    message: format!(
                        "'{}': accepted a name no other obstacle has, not empty",
                        o.name
                    ),
                });
            }
            o.check(&at)?;
            check_law(&law_of(c, o), &at)?;
        }
        Ok(())
    }

    /// The obstacles, placed and with their laws (after [`SceneParams::check`]).
    pub fn obstacles(&self) -> Vec<Obstacle> {
        self.obstacle
            .iter()
            .map(|o| Obstacle {
                pose: o.pose(),
                shape: o.shape(),
                params: law_of(&self.contact, o),
            })
            .collect()
    }
}

/// Each sphere on a link of `model`, its centre finite and its radius > 0.
pub fn check_spheres(spheres: &[ContactSphere], model: &Model) -> Result<(), ParamsError> {
    for (i, s) in spheres.iter().enumerate() {
        let at = format!("contact_sphere[{i}]");
        if model.frame_id(&s.link).is_err() {
            return Err(ParamsError::Invalid {
                field: format!("{at}.link"),
                message: format!(
                    "'{}': accepted a link of the model ({})",
                    s.link,
                    model
                        .frames()
                        .iter()
                        .map(|f| f.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            });
        }
        for (k, v) in s.center.iter().enumerate() {
            finite_and(|| format!("{at}.center[{k}]"), *v, true, "finite, m")?;
        }
        finite_and(|| format!("{at}.radius"), s.radius, s.radius > 0.0, "> 0 m")?;
    }
    Ok(())
}

/// Smallest and largest radius [`derive_spheres`] gives, m: a finger's
/// width and a shoulder's.
pub const DERIVED_RADIUS: (f64, f64) = (0.02, 0.08);

/// Contact spheres for every moving body of `model`, from its inertia and
/// its joints alone (what `pliant robot init` writes where a URDF gives no
/// collision primitive):
/// - the body's *segment* runs from its joint's origin to each child
///   joint's origin, or, on a body without one, to the farthest frame
///   fixed to it (the flange, the end frame; at least twice its centre of
///   mass);
/// - the radius is the body's radius of gyration about that segment,
///   r = √(uᵀ I_c u / m) (a thin-walled tube's radius; a link's shell
///   carries its mass), within [`DERIVED_RADIUS`];
/// - spheres sit along the segment, both ends included, at most r apart,
///   so that neighbours overlap and the segment has no gap wider than
///   r (2 − √3) deep.
pub fn derive_spheres(model: &Model) -> Vec<ContactSphere> {
    let mut out = Vec::new();
    let inertias = model.body_inertias();
    for j in 0..model.nq() {
        let body = j + 1;
        let Some(frame) = model
            .frames()
            .iter()
            .find(|f| f.body == body && f.placement == Isometry3::identity())
            .or_else(|| model.frames().iter().find(|f| f.body == body))
        else {
            continue;
        };
        let mut ends: Vec<Vector3> = model
            .joints()
            .iter()
            .filter(|c| c.parent_body == body)
            .map(|c| c.origin.translation.vector)
            .collect();
        let inertia = &inertias[body];
        let com = if inertia.m > 0.0 {
            inertia.h / inertia.m
        } else {
            Vector3::zeros()
        };
        if ends.is_empty() {
            let far = model
                .frames()
                .iter()
                .filter(|f| f.body == body)
                .map(|f| f.placement.translation.vector)
                .fold(com * 2.0, |a, b| if b.norm() > a.norm() { b } else { a });
            ends.push(far);
        }
        for end in ends {
            let len = end.norm();
            let u = if len > 1e-9 { end / len } else { Vector3::z() };
            // The inertia about the centre of mass, from the reference form:
            // I_c = I_o − m ([c]ᵀ[c]).
            let c = model::math::skew(&com);
            let i_c = inertia.i_o + c * c * inertia.m;
            let gyration = if inertia.m > 0.0 {
                (u.dot(&(i_c * u)) / inertia.m).max(0.0).sqrt()
            } else {
                0.0
            };
            let r = gyration.clamp(DERIVED_RADIUS.0, DERIVED_RADIUS.1);
            // A body whose child joint sits at its own origin (a wrist's
            // intersecting axes) gets one sphere there.
            let count = if len < 1e-3 {
                0
            } else {
                ((len / r).ceil() as usize).max(1)
            };
            for k in 0..=count {
                let p = end * (k as f64 / count.max(1) as f64);
                out.push(ContactSphere {
                    link: frame.name.clone(),
                    center: [round_mm(p.x), round_mm(p.y), round_mm(p.z)],
                    radius: round_mm(r),
                });
            }
        }
    }
    out
}

/// `x` m to the nearest 0.1 mm (the file reads better; no contact figure
/// needs more).
fn round_mm(x: f64) -> f64 {
    let r = (x * 1.0e4).round() / 1.0e4;
    if r == 0.0 { 0.0 } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_packages_carry_the_derived_spheres() {
        for name in ["gen3", "panda"] {
            let pkg = robots::Package::builtin(name).unwrap();
            let m = Model::from_package(&pkg).unwrap();
            let derived = derive_spheres(&m);
            let p = crate::PlantParams::for_package(&pkg).unwrap();
            assert_eq!(p.contact_sphere, derived, "{name}");
            check_spheres(&derived, &m).unwrap();
            // Every moving body has spheres, each radius in its bounds.
            for b in 1..=m.nq() {
                let f = m.frames().iter().find(|f| f.body == b).unwrap();
                assert!(
                    derived
                        .iter()
                        .any(|s| m.frames()[m.frame_id(&s.link).unwrap().0].body == b),
                    "{name}: body {b} ({})",
                    f.name
                );
            }
            assert!(
                derived
                    .iter()
                    .all(|s| s.radius >= DERIVED_RADIUS.0 && s.radius <= DERIVED_RADIUS.1)
            );
        }
    }

    #[test]
    fn obstacle_keys_must_fit_their_shape() {
        let mut p = crate::PlantParams::gen3();
        let bad = [
            (
                "name = \"a\"\nshape = \"sphere\"",
                "scene.obstacle[0].radius: missing",
            ),
            (
                "name = \"a\"\nshape = \"plane\"\nradius = 0.1",
                "scene.obstacle[0].radius: given, but shape = \"plane\"",
            ),
            (
                "name = \"a\"\nshape = \"box\"\nhalf_extents = [0.1, 0.0, 0.1]",
                "scene.obstacle[0].half_extents[1] = 0: accepted > 0 m",
            ),
            (
                "name = \"a\"\nshape = \"capsule\"\nradius = 0.1\nhalf_length = -1.0",
                "scene.obstacle[0].half_length = -1",
            ),
            (
                "name = \"a\"\nshape = \"plane\"\nfriction = -0.5",
                "scene.obstacle[0].friction = -0.5: accepted >= 0",
            ),
            (
                "name = \"\"\nshape = \"plane\"",
                "scene.obstacle[0].name: '': accepted a name",
            ),
        ];
        let m = Model::gen3();
        for (toml, want) in bad {
            let q = p
                .merged_with_toml(&format!("[[scene.obstacle]]\n{toml}\n"))
                .unwrap();
            let e = q.validate(&m).unwrap_err().to_string();
            assert!(e.contains(want), "{toml}: {e}");
        }
        p.contact_sphere[0].link = "no_link".into();
        let e = p.validate(&m).unwrap_err().to_string();
        assert!(
            e.contains("contact_sphere[0].link: 'no_link': accepted a link of the model"),
            "{e}"
        );
    }
}
