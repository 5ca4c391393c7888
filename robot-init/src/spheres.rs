//! The contact spheres `robot init` writes: from the URDF's collision
//! primitives where a link has them, otherwise derived from the body's
//! inertia and joints ([`sim_plant::scene::derive_spheres`]).
//!
//! A primitive becomes spheres in its link's frame:
//! - a sphere is itself;
//! - a cylinder or capsule of radius r and length L is spheres of radius r
//!   along its axis (the collision frame's z), both ends included, at most
//!   r apart;
//! - a box is spheres along its longest axis whose radius is the box's
//!   half-diagonal across the other two (they cover its cross-section);
//! - a mesh gives none: the body then gets derived spheres.

use model::Model;
use model::math::{Isometry3, UnitQuaternion, Vector3};
use nalgebra::{Point3, Translation3};
use sim_plant::scene::{ContactSphere, derive_spheres};

/// The spheres, and where they came from in words (for the file's comment).
pub(crate) fn contact_spheres(model: &Model, urdf: &str) -> (Vec<ContactSphere>, String) {
    let derived = derive_spheres(model);
    let Ok(robot) = urdf_rs::read_from_string(urdf) else {
        return (derived, derived_note());
    };
    let mut from_primitives: Vec<ContactSphere> = Vec::new();
    let mut bodies = std::collections::BTreeSet::new();
    for link in &robot.links {
        let Ok(id) = model.frame_id(&link.name) else {
            continue;
        };
        let body = model.frames()[id.0].body;
        if body == 0 {
            continue;
        }
        for c in &link.collision {
            let origin = pose(&c.origin);
            let spheres = primitive(&c.geometry);
            if spheres.is_empty() {
                continue;
            }
            bodies.insert(body);
            for (p, r) in spheres {
                let p = origin * p;
                from_primitives.push(ContactSphere {
                    link: link.name.clone(),
                    center: [round(p.x), round(p.y), round(p.z)],
                    radius: round(r),
                });
            }
        }
    }
    if bodies.is_empty() {
        return (derived, derived_note());
    }
    let body_of =
        |s: &ContactSphere| model.frames()[model.frame_id(&s.link).expect("a model link").0].body;
    let mut out = from_primitives;
    out.extend(
        derived
            .into_iter()
            .filter(|s| !bodies.contains(&body_of(s))),
    );
    let note = format!(
        "from the URDF's collision primitives on {} of the {} moving bodies (cylinders and capsules as spheres along their axis, boxes along their longest side), {}",
        bodies.len(),
        model.nq(),
        if bodies.len() == model.nq() {
            "nothing derived".to_string()
        } else {
            format!("the others {}", derived_note())
        }
    );
    (out, note)
}

fn derived_note() -> String {
    let (lo, hi) = sim_plant::scene::DERIVED_RADIUS;
    format!(
        "derived (no collision primitive): along each body from its joint to the next, at most r apart, r = the body's radius of gyration about that segment within [{lo}, {hi}] m"
    )
}

fn pose(p: &urdf_rs::Pose) -> Isometry3 {
    let [x, y, z] = *p.xyz;
    let [r, pi, yaw] = *p.rpy;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, pi, yaw),
    )
}

/// Centres (in the collision frame) and radius of a primitive's spheres.
fn primitive(g: &urdf_rs::Geometry) -> Vec<(Point3<f64>, f64)> {
    match g {
        urdf_rs::Geometry::Sphere { radius } => vec![(Point3::origin(), *radius)],
        urdf_rs::Geometry::Cylinder { radius, length }
        | urdf_rs::Geometry::Capsule { radius, length } => {
            along(Vector3::z() * (length / 2.0), *radius)
        }
        urdf_rs::Geometry::Box { size } => {
            let h = Vector3::new(size[0], size[1], size[2]) / 2.0;
            let axis = h.imax();
            let others: Vec<f64> = (0..3).filter(|i| *i != axis).map(|i| h[i]).collect();
            let r = others[0].hypot(others[1]);
            let mut half = Vector3::zeros();
            half[axis] = h[axis];
            along(half, r)
        }
        urdf_rs::Geometry::Mesh { .. } => Vec::new(),
    }
}

/// Spheres of radius `r` from −`half` to `half`, at most `r` apart.
fn along(half: Vector3, r: f64) -> Vec<(Point3<f64>, f64)> {
    if r.is_nan() || r <= 0.0 {
        return Vec::new();
    }
    let len = 2.0 * half.norm();
    let count = if len < 1e-6 {
        0
    } else {
        (len / r).ceil() as usize
    };
    (0..=count)
        .map(|k| {
            let t = if count == 0 {
                0.5
            } else {
                k as f64 / count as f64
            };
            (Point3::from(-half + half * (2.0 * t)), r)
        })
        .collect()
}

fn round(x: f64) -> f64 {
    let r = (x * 1.0e4).round() / 1.0e4;
    if r == 0.0 { 0.0 } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_become_spheres_and_meshes_fall_back_to_derived() {
        let urdf = r#"<robot name="two">
  <link name="base"/>
  <link name="a">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.04" length="0.2"/></geometry></collision>
  </link>
  <link name="b">
    <inertial><origin xyz="0 0 0.1"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><mesh filename="b.stl"/></geometry></collision>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 0 0.2"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>"#;
        let model = Model::from_urdf_str(urdf).unwrap();
        let (s, note) = contact_spheres(&model, urdf);
        let on_a: Vec<_> = s.iter().filter(|s| s.link == "a").collect();
        // 0.2 m at most 0.04 apart: 6 spheres from z = 0 to 0.2.
        assert_eq!(on_a.len(), 6, "{s:?}");
        assert!(on_a.iter().all(|s| s.radius == 0.04));
        assert_eq!(on_a[0].center, [0.0, 0.0, 0.0]);
        assert_eq!(on_a[5].center, [0.0, 0.0, 0.2]);
        assert!(
            s.iter().any(|s| s.link == "b"),
            "the mesh body is derived: {s:?}"
        );
        assert!(note.contains("1 of the 2 moving bodies"), "{note}");
        let (_, r) = primitive(&urdf_rs::Geometry::Box {
            size: urdf_rs::Vec3([0.1, 0.6, 0.08]),
        })[0];
        assert!((r - 0.05f64.hypot(0.04)).abs() < 1e-12);
    }
}
