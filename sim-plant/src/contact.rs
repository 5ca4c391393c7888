//! Compliant contact between a link's contact sphere and a static
//! obstacle: the model, pure and tested alone. The plant applies it to
//! its links' spheres inside its substeps (`Plant`'s crate docs).
//!
//! # The model
//! - **Geometry.** A link carries spheres (centre, radius); an obstacle is
//!   a plane (its frame's z = 0, solid below), a box (half extents), a
//!   sphere or a capsule (a segment along its frame's z, half length and
//!   radius), placed in the world by an isometry. [`detect`] gives the
//!   penetration depth δ > 0, the contact normal n (world, from the
//!   obstacle into the sphere) and the contact point (on the sphere's
//!   surface, the deepest point).
//! - **Normal force**, Hunt–Crossley with a linear spring:
//!   F_n = max(0, k δ (1 + d δ̇)), δ̇ = −n · v the rate of penetration.
//!   It is zero at first touch (no jump at impact, unlike a spring–damper
//!   k δ + c δ̇), never pulls, and its damping scales with the depth, so a
//!   resting body's force is its weight. k in N/m enters the plant's
//!   stability check as any spring: ω = √(k / m) of the mass it carries.
//! - **Friction**, regularised Coulomb: F_t = −μ F_n v_t / √(|v_t|² + v_s²),
//!   v_t the slip velocity; |F_t| < μ F_n always, and F_t · v_t ≤ 0, so
//!   friction only takes energy. Below v_s it acts as a viscous damper
//!   μ F_n / v_s (no true stiction: a body on a slope creeps at a speed
//!   that v_s bounds).
//!
//! Power into the sphere: the spring k δ is conservative (potential
//! ½ k δ²); the damping gives −k d δ δ̇² ≤ 0 and friction F_t · v_t ≤ 0,
//! so contact never adds energy (tested).

use model::math::{Isometry3, Vector3};
use nalgebra::Point3;

/// An obstacle's shape, in its own frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// The half space z ≤ 0 (normal +z).
    Plane,
    /// A box centred on the origin, half extents along x, y, z, m.
    Box {
        /// Half extents, m (> 0 each).
        half: Vector3,
    },
    /// A sphere centred on the origin, radius m.
    Sphere {
        /// Radius, m (> 0).
        radius: f64,
    },
    /// A capsule: the segment z ∈ [−half_length, half_length] on the z
    /// axis, swept by `radius`, m.
    Capsule {
        /// Radius, m (> 0).
        radius: f64,
        /// Half the segment's length, m (≥ 0).
        half_length: f64,
    },
}

/// How an obstacle pushes back (`[scene.contact]` in TOML).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactParams {
    /// Normal stiffness k, N/m (> 0).
    pub stiffness: f64,
    /// Hunt–Crossley damping d, s/m (≥ 0): the force grows by d per m/s of
    /// penetration rate.
    pub damping: f64,
    /// Coulomb friction coefficient μ (≥ 0).
    pub friction: f64,
    /// Slip velocity v_s of the regularisation, m/s (> 0).
    pub slip_velocity: f64,
}

impl ContactParams {
    /// Every field in its range, or the first that is not: its name, its
    /// value and the accepted range.
    pub fn check(&self) -> Result<(), (&'static str, f64, &'static str)> {
        let fields = [
            ("stiffness", self.stiffness, "> 0 N/m", self.stiffness > 0.0),
            ("damping", self.damping, ">= 0 s/m", self.damping >= 0.0),
            ("friction", self.friction, ">= 0", self.friction >= 0.0),
            (
                "slip_velocity",
                self.slip_velocity,
                "> 0 m/s",
                self.slip_velocity > 0.0,
            ),
        ];
        for (name, v, range, ok) in fields {
            if !(v.is_finite() && ok) {
                return Err((name, v, range));
            }
        }
        Ok(())
    }
}

/// A static obstacle in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// Its frame in the world.
    pub pose: Isometry3,
    /// Its shape in that frame.
    pub shape: Shape,
    /// Its contact law.
    pub params: ContactParams,
}

/// A sphere touching an obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Penetration depth δ, m (> 0).
    pub depth: f64,
    /// Unit normal, world axes, from the obstacle into the sphere.
    pub normal: Vector3,
    /// The sphere's deepest point, world, m.
    pub point: Point3<f64>,
}

/// The contact of the sphere at `center` (world, m) with `radius` (m) and
/// `obstacle`, if they overlap.
pub fn detect(obstacle: &Obstacle, center: &Point3<f64>, radius: f64) -> Option<Contact> {
    let (distance, n) = signed_distance(obstacle, center)?;
    let depth = radius - distance;
    if depth <= 0.0 {
        return None;
    }
    Some(Contact {
        depth,
        normal: n,
        point: center - n * radius,
    })
}

/// Signed distance (m) from `point` (world) to the obstacle's surface,
/// negative inside, and the outward unit normal there (world axes);
/// `None` at the very centre of a sphere or on a capsule's axis (no
/// direction to push).
pub fn signed_distance(obstacle: &Obstacle, point: &Point3<f64>) -> Option<(f64, Vector3)> {
    let c = obstacle.pose.inverse_transform_point(point);
    let (distance, normal) = match obstacle.shape {
        Shape::Plane => (c.z, Vector3::z()),
        Shape::Sphere { radius: r } => away_from(&c.coords, r)?,
        Shape::Capsule {
            radius: r,
            half_length,
        } => {
            let axis = Vector3::new(0.0, 0.0, c.z.clamp(-half_length, half_length));
            away_from(&(c.coords - axis), r)?
        }
        Shape::Box { half } => box_distance(&c.coords, &half)?,
    };
    Some((distance, obstacle.pose.rotation * normal))
}

/// Distance from a sphere of radius `r` at the origin to `v`, and the
/// direction; `None` at its very centre (no direction to push).
fn away_from(v: &Vector3, r: f64) -> Option<(f64, Vector3)> {
    let l = v.norm();
    (l > 0.0).then(|| (l - r, v / l))
}

/// Signed distance from the box of half extents `h` to `c`, and the
/// outward normal: outside, towards the nearest point; inside, through
/// the nearest face.
fn box_distance(c: &Vector3, h: &Vector3) -> Option<(f64, Vector3)> {
    let nearest = Vector3::new(
        c.x.clamp(-h.x, h.x),
        c.y.clamp(-h.y, h.y),
        c.z.clamp(-h.z, h.z),
    );
    let out = c - nearest;
    if out.norm() > 0.0 {
        return away_from(&out, 0.0);
    }
    let mut axis = 0;
    let mut depth = f64::INFINITY;
    for i in 0..3 {
        let d = h[i] - c[i].abs();
        if d < depth {
            depth = d;
            axis = i;
        }
    }
    let mut n = Vector3::zeros();
    n[axis] = if c[axis] >= 0.0 { 1.0 } else { -1.0 };
    Some((-depth, n))
}

/// The force on the sphere at `contact`, world axes, N, when its contact
/// point moves at `velocity` (world, m/s) against the obstacle at rest.
pub fn force(contact: &Contact, velocity: &Vector3, p: &ContactParams) -> Vector3 {
    let n = contact.normal;
    let v_n = n.dot(velocity);
    let penetration_rate = -v_n;
    let f_n = (p.stiffness * contact.depth * (1.0 + p.damping * penetration_rate)).max(0.0);
    let v_t = velocity - n * v_n;
    let slip = (v_t.norm_squared() + p.slip_velocity * p.slip_velocity).sqrt();
    n * f_n - v_t * (p.friction * f_n / slip)
}

#[cfg(test)]
mod tests {
    use super::*;
    use model::math::UnitQuaternion;

    const TABLE: ContactParams = ContactParams {
        stiffness: 1.0e5,
        damping: 2.0,
        friction: 0.5,
        slip_velocity: 1.0e-3,
    };

    fn at(shape: Shape, pose: Isometry3) -> Obstacle {
        Obstacle {
            pose,
            shape,
            params: TABLE,
        }
    }

    fn floor() -> Obstacle {
        at(Shape::Plane, Isometry3::identity())
    }

    #[test]
    fn a_sphere_above_the_floor_touches_nothing_and_one_in_it_is_pushed_out() {
        assert_eq!(detect(&floor(), &Point3::new(0.3, 0.1, 0.0501), 0.05), None);
        let c = detect(&floor(), &Point3::new(0.3, 0.1, 0.049), 0.05).unwrap();
        assert!((c.depth - 1e-3).abs() < 1e-12, "{c:?}");
        assert_eq!(c.normal, Vector3::z());
        assert!((c.point - Point3::new(0.3, 0.1, -0.001)).norm() < 1e-12);
        // At rest: the spring alone, k δ up.
        let f = force(&c, &Vector3::zeros(), &TABLE);
        assert!((f - Vector3::new(0.0, 0.0, 100.0)).norm() < 1e-9, "{f}");
    }

    #[test]
    fn a_tilted_plane_pushes_along_its_own_normal() {
        let tilt = UnitQuaternion::from_euler_angles(0.3, 0.0, 0.0);
        let o = at(
            Shape::Plane,
            Isometry3::from_parts(Default::default(), tilt),
        );
        let n = tilt * Vector3::z();
        let c = detect(&o, &Point3::from(n * 0.04), 0.05).unwrap();
        assert!((c.depth - 0.01).abs() < 1e-12 && (c.normal - n).norm() < 1e-12);
    }

    #[test]
    fn spheres_capsules_and_boxes_give_depth_and_normal() {
        let ball = at(
            Shape::Sphere { radius: 0.1 },
            Isometry3::translation(1.0, 0.0, 0.0),
        );
        let c = detect(&ball, &Point3::new(1.0, 0.0, 0.14), 0.05).unwrap();
        assert!((c.depth - 0.01).abs() < 1e-12 && (c.normal - Vector3::z()).norm() < 1e-12);
        let rod = at(
            Shape::Capsule {
                radius: 0.02,
                half_length: 0.2,
            },
            Isometry3::identity(),
        );
        // Beside the segment: radial; beyond its end: from the end cap.
        let c = detect(&rod, &Point3::new(0.06, 0.0, 0.1), 0.05).unwrap();
        assert!((c.depth - 0.01).abs() < 1e-12 && (c.normal - Vector3::x()).norm() < 1e-12);
        let c = detect(&rod, &Point3::new(0.0, 0.0, 0.26), 0.05).unwrap();
        assert!((c.depth - 0.01).abs() < 1e-12 && (c.normal - Vector3::z()).norm() < 1e-12);
        let block = at(
            Shape::Box {
                half: Vector3::new(0.2, 0.1, 0.05),
            },
            Isometry3::identity(),
        );
        // Outside a face, outside an edge, and a centre inside the box.
        let c = detect(&block, &Point3::new(0.0, 0.14, 0.0), 0.05).unwrap();
        assert!((c.depth - 0.01).abs() < 1e-12 && (c.normal - Vector3::y()).norm() < 1e-12);
        let c = detect(&block, &Point3::new(0.23, 0.0, 0.08), 0.05).unwrap();
        let d = (0.03f64 * 0.03 * 2.0).sqrt();
        assert!((c.depth - (0.05 - d)).abs() < 1e-12, "{c:?}");
        let c = detect(&block, &Point3::new(0.0, 0.0, 0.04), 0.05).unwrap();
        assert!((c.depth - 0.06).abs() < 1e-12 && (c.normal - Vector3::z()).norm() < 1e-12);
        assert_eq!(detect(&block, &Point3::new(0.0, 0.0, 0.11), 0.05), None);
    }

    #[test]
    fn the_force_never_pulls_and_friction_stays_inside_its_cone() {
        let c = detect(&floor(), &Point3::new(0.0, 0.0, 0.045), 0.05).unwrap();
        // Leaving fast: the damping would pull; the force is clipped at 0.
        let f = force(&c, &Vector3::new(0.0, 0.0, 2.0), &TABLE);
        assert_eq!(f, Vector3::zeros());
        for v in [
            Vector3::new(1e-4, 0.0, 0.0),
            Vector3::new(0.3, -0.2, 0.0),
            Vector3::new(-5.0, 1.0, -0.01),
        ] {
            let f = force(&c, &v, &TABLE);
            let f_n = f.z;
            let f_t = Vector3::new(f.x, f.y, 0.0);
            assert!(f_n > 0.0);
            assert!(f_t.norm() < TABLE.friction * f_n, "{f} at {v}");
            assert!(f_t.dot(&v) <= 0.0, "friction opposes the slip: {f} at {v}");
        }
    }

    /// A 1 kg point mass (a sphere of 5 cm) dropped onto the floor with a
    /// sideways speed, semi-implicit Euler at 0.1 ms: its energy (kinetic,
    /// gravity, the contact spring's ½ k δ²) never rises by more than the
    /// integrator's own ripple, it comes to rest, and the resting normal
    /// force is its weight within 1 %.
    #[test]
    fn contact_takes_energy_never_gives_it_and_a_resting_body_weighs_its_weight() {
        let (m, r, g, h) = (1.0, 0.05, 9.81, 1.0e-4);
        let mut x = Point3::new(0.0, 0.0, 0.1);
        let mut v = Vector3::new(0.5, 0.2, 0.0);
        let energy = |x: &Point3<f64>, v: &Vector3| {
            let depth = (r - x.z).max(0.0);
            0.5 * m * v.norm_squared() + m * g * x.z + 0.5 * TABLE.stiffness * depth * depth
        };
        let mut e_prev = energy(&x, &v);
        let mut worst_rise: f64 = 0.0;
        let mut f = Vector3::zeros();
        for _ in 0..50_000 {
            f = detect(&floor(), &x, r).map_or(Vector3::zeros(), |c| force(&c, &v, &TABLE));
            v += h * (f / m - Vector3::new(0.0, 0.0, g));
            x += h * v;
            let e = energy(&x, &v);
            worst_rise = worst_rise.max(e - e_prev);
            e_prev = e;
        }
        // Semi-implicit Euler's bounded ripple on a k = 1e5 N/m spring at
        // h = 0.1 ms: ω h = 0.03; no step may gain more than a milli-joule.
        assert!(worst_rise < 1e-3, "energy rose by {worst_rise} J in a step");
        assert!(e_prev < energy(&Point3::new(0.0, 0.0, 0.1), &Vector3::new(0.5, 0.2, 0.0)));
        assert!(v.norm() < 1e-3, "at rest after 5 s: {v}");
        assert!(
            (f.z - m * g).abs() < 0.01 * m * g,
            "resting force {} N, weight {} N",
            f.z,
            m * g
        );
    }

    #[test]
    fn bad_parameters_name_the_field_the_value_and_the_range() {
        let bad = ContactParams {
            stiffness: -1.0,
            ..TABLE
        };
        assert_eq!(bad.check().unwrap_err(), ("stiffness", -1.0, "> 0 N/m"));
        let bad = ContactParams {
            slip_velocity: f64::NAN,
            ..TABLE
        };
        assert_eq!(bad.check().unwrap_err().0, "slip_velocity");
        assert_eq!(TABLE.check(), Ok(()));
    }
}
