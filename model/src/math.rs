//! The one place that fixes the scalar type and the spatial-algebra helpers.
//!
//! Spatial vectors are [`Vector6`] with the angular part first (rows 0..3) and
//! the linear part second (rows 3..6), as in Featherstone. The algorithms work
//! with every spatial quantity expressed in world axes at the world origin, so
//! no per-joint spatial transform is needed in the recursions. Public outputs
//! (frame Jacobians) use the robotics order: linear first.

use nalgebra as na;

/// The scalar of every algorithm.
pub type Real = f64;
/// 3-vector.
pub type Vector3 = na::Vector3<Real>;
/// 3×3 matrix.
pub type Matrix3 = na::Matrix3<Real>;
/// Spatial vector, angular part first.
pub type Vector6 = na::Vector6<Real>;
/// Spatial matrix, angular block first.
pub type Matrix6 = na::Matrix6<Real>;
/// Rigid transform.
pub type Isometry3 = na::Isometry3<Real>;
/// Rotation.
pub type Rotation3 = na::Rotation3<Real>;
/// Unit quaternion.
pub type UnitQuaternion = na::UnitQuaternion<Real>;
/// Joint-space vector (length n, sized once).
pub type JointVector = na::DVector<Real>;
/// Joint-space matrix (n×n, sized once).
pub type JointMatrix = na::DMatrix<Real>;
/// 6×n frame Jacobian, rows linear then angular.
pub type Jacobian = na::Matrix6xX<Real>;

/// Skew-symmetric matrix of `v`: `skew(v) * w == v.cross(&w)`.
#[inline]
pub fn skew(v: &Vector3) -> Matrix3 {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Angular part of a spatial vector.
#[inline]
pub fn ang(s: &Vector6) -> Vector3 {
    Vector3::new(s[0], s[1], s[2])
}

/// Linear part of a spatial vector.
#[inline]
pub fn lin(s: &Vector6) -> Vector3 {
    Vector3::new(s[3], s[4], s[5])
}

/// Spatial vector from its angular and linear parts.
#[inline]
pub fn spatial(a: &Vector3, l: &Vector3) -> Vector6 {
    Vector6::new(a.x, a.y, a.z, l.x, l.y, l.z)
}

/// Motion cross motion, `m1 × m2` (Featherstone's `crm(m1) m2`).
#[inline]
pub fn cross_motion(m1: &Vector6, m2: &Vector6) -> Vector6 {
    let (w1, v1, w2, v2) = (ang(m1), lin(m1), ang(m2), lin(m2));
    spatial(&w1.cross(&w2), &(w1.cross(&v2) + v1.cross(&w2)))
}

/// Motion cross force, `m ×* f` (Featherstone's `crf(m) f`).
#[inline]
pub fn cross_force(m: &Vector6, f: &Vector6) -> Vector6 {
    let (w, v, n, fl) = (ang(m), lin(m), ang(f), lin(f));
    spatial(&(w.cross(&n) + v.cross(&fl)), &w.cross(&fl))
}

/// Rigid-body inertia as the three numbers that define it about a point:
/// mass `m` (kg), first moment `h = m c` (kg·m, `c` the centre of mass) and
/// rotational inertia `i_o` about the reference point (kg·m²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inertia {
    /// Mass, kg.
    pub m: Real,
    /// First mass moment `m c`, kg·m, in the axes of the reference frame.
    pub h: Vector3,
    /// Rotational inertia about the reference point, kg·m².
    pub i_o: Matrix3,
}

impl Inertia {
    /// No mass at all.
    pub fn zero() -> Self {
        Self {
            m: 0.0,
            h: Vector3::zeros(),
            i_o: Matrix3::zeros(),
        }
    }

    /// From mass, centre of mass `c` and the inertia `i_c` about the centre of
    /// mass, all in the reference frame's axes.
    pub fn from_com(m: Real, c: &Vector3, i_c: &Matrix3) -> Self {
        let i_o = i_c + m * (Matrix3::identity() * c.norm_squared() - c * c.transpose());
        Self { m, h: m * c, i_o }
    }

    /// Centre of mass in the reference frame, or the origin for a massless body.
    pub fn com(&self) -> Vector3 {
        if self.m > 0.0 {
            self.h / self.m
        } else {
            Vector3::zeros()
        }
    }

    /// Rotational inertia about the centre of mass.
    pub fn i_com(&self) -> Matrix3 {
        let c = self.com();
        self.i_o - self.m * (Matrix3::identity() * c.norm_squared() - c * c.transpose())
    }

    /// The same body seen from a frame in which the reference frame sits at
    /// `x` (`p_new = x * p_old`).
    pub fn transformed(&self, x: &Isometry3) -> Self {
        let r = x.rotation.to_rotation_matrix();
        let c = x * nalgebra::Point3::from(self.com());
        let i_c = r.matrix() * self.i_com() * r.matrix().transpose();
        Self::from_com(self.m, &c.coords, &i_c)
    }

    /// Spatial momentum `I v` of motion `v` (angular first).
    #[inline]
    pub fn mul_motion(&self, v: &Vector6) -> Vector6 {
        let (w, l) = (ang(v), lin(v));
        spatial(
            &(self.i_o * w + self.h.cross(&l)),
            &(self.m * l - self.h.cross(&w)),
        )
    }

    /// The 6×6 spatial inertia matrix (angular block first).
    pub fn matrix(&self) -> Matrix6 {
        let mut out = Matrix6::zeros();
        let hx = skew(&self.h);
        out.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.i_o);
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&hx);
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&hx.transpose());
        out.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(Matrix3::identity() * self.m));
        out
    }
}

/// A body's inertia kept about its centre of mass, the form that is cheapest
/// to carry into world axes every cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComInertia {
    /// Mass, kg.
    pub m: Real,
    /// Centre of mass in the body frame, m.
    pub c: Vector3,
    /// Rotational inertia about the centre of mass, body axes, kg·m².
    pub i_c: Matrix3,
}

impl ComInertia {
    /// From the reference-point form.
    pub fn from_inertia(i: &Inertia) -> Self {
        Self {
            m: i.m,
            c: i.com(),
            i_c: i.i_com(),
        }
    }

    /// The body's [`Inertia`] in world axes at the world origin when the body
    /// frame is placed at `o_mb`.
    #[inline]
    pub fn to_world(&self, o_mb: &Isometry3) -> Inertia {
        let r = o_mb.rotation.to_rotation_matrix();
        let r = r.matrix();
        let c = o_mb.translation.vector + r * self.c;
        let i_c = r * self.i_c * r.transpose();
        let mc = self.m * c;
        // Parallel axis: m (|c|² 1 − c cᵀ).
        let i_o = i_c + Matrix3::from_diagonal_element(mc.dot(&c)) - mc * c.transpose();
        Inertia {
            m: self.m,
            h: mc,
            i_o,
        }
    }
}

impl std::ops::Add for Inertia {
    type Output = Inertia;
    fn add(self, o: Inertia) -> Inertia {
        Inertia {
            m: self.m + o.m,
            h: self.h + o.h,
            i_o: self.i_o + o.i_o,
        }
    }
}
