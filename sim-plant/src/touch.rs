//! The plant's links against its scene: each contact sphere's centre and
//! point Jacobian at a reference state, the sphere–obstacle pairs that can
//! touch before the next reference, and the joint torque Σ Jᵀ F of the
//! pairs in contact at a substep's state.
//!
//! Per reference (once per multi-rate chunk, or per substep in the exact
//! schemes) a sphere's centre p_r and its 3×n point Jacobian J at q_r are
//! computed from the placements and motion subspaces the link-side call
//! left in `Data`. Within the chunk a substep's centre is
//! p ≈ p_r + J (q − q_r) and its velocity J q̇: the chunk moves q by at
//! most `multi_rate_max_motion` (1 mrad), so the neglected second-order
//! term is ≈ ℓ Δq² ≈ 1 µm on a 1 m arm, three orders below a resting
//! contact's depth (F / k ≈ 0.2 mm at 20 N on 1e5 N/m). The force then
//! enters the link as Jᵀ F with the same J, so contact power is F · J q̇
//! exactly and the scheme adds no energy of its own.
//!
//! Broad phase: a pair is kept for the chunk when its distance at the
//! reference is within the sphere's reach, |J q̇_r| τ plus a 5 mm margin;
//! at most the spheres × obstacles pairs, in a buffer sized once.

use model::math::{JointVector, Vector3};
use model::{Data, Model};
use nalgebra::Point3;

use crate::contact::{Obstacle, detect, force, signed_distance};
use crate::scene::ContactSphere;

/// A contact of the last substep: which sphere touches which obstacle,
/// where and with what force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActiveContact {
    /// Index into the plant's `contact_sphere` list.
    pub sphere: usize,
    /// Index into the plant's `scene.obstacle` list.
    pub obstacle: usize,
    /// The sphere's deepest point, world, m.
    pub point: Point3<f64>,
    /// Unit normal from the obstacle into the sphere, world.
    pub normal: Vector3,
    /// Penetration depth, m.
    pub depth: f64,
    /// Force on the link, world axes, N (normal and friction).
    pub force: Vector3,
}

/// Distance beyond a chunk's predicted reach at which a pair is still
/// checked, m: covers the velocity change within a chunk (10 m/s² over
/// 1 ms moves 5 µm) a thousand times over.
const REACH_MARGIN: f64 = 5.0e-3;

/// One sphere, resolved against the model.
#[derive(Debug, Clone)]
struct BodySphere {
    /// The body it is fixed to (0 = root, j + 1 = joint j's body).
    body: usize,
    /// Centre in the body's frame, m.
    center: Point3<f64>,
    /// Radius, m.
    radius: f64,
}

/// The spheres, the obstacles and the per-reference scratch.
#[derive(Debug, Clone)]
pub(crate) struct ContactSet {
    spheres: Vec<BodySphere>,
    obstacles: Vec<Obstacle>,
    /// Per sphere, its centre at the reference, world, m.
    p_ref: Vec<Point3<f64>>,
    /// Per sphere, its 3×n point Jacobian at the reference, world axes,
    /// column-major: sphere s's column j is `jac[s][3 j .. 3 j + 3]`.
    jac: Vec<Vec<f64>>,
    /// The reference link position, rad.
    q_ref: JointVector,
    /// Pairs (sphere, obstacle) that may touch before the next reference.
    pairs: Vec<(usize, usize)>,
    /// Contacts of the last substep.
    active: Vec<ActiveContact>,
}

impl ContactSet {
    /// The set for `spheres` on `model` against `obstacles`, or `None` when
    /// either is empty (nothing can touch). Spheres are checked
    /// ([`crate::scene::check_spheres`]) before.
    pub(crate) fn new(
        model: &Model,
        spheres: &[ContactSphere],
        obstacles: Vec<Obstacle>,
    ) -> Option<Self> {
        if spheres.is_empty() || obstacles.is_empty() {
            return None;
        }
        let n = model.nq();
        let spheres: Vec<BodySphere> = spheres
            .iter()
            .map(|s| {
                let id = model.frame_id(&s.link).expect("checked in validate");
                let f = &model.frames()[id.0];
                BodySphere {
                    body: f.body,
                    center: f.placement * Point3::from(s.center),
                    radius: s.radius,
                }
            })
            .collect();
        let pairs = spheres.len() * obstacles.len();
        Some(Self {
            p_ref: vec![Point3::origin(); spheres.len()],
            jac: vec![vec![0.0; 3 * n]; spheres.len()],
            q_ref: JointVector::zeros(n),
            pairs: Vec::with_capacity(pairs),
            active: Vec::with_capacity(pairs),
            spheres,
            obstacles,
        })
    }

    /// The obstacles, placed.
    pub(crate) fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Contacts of the last substep.
    pub(crate) fn active(&self) -> &[ActiveContact] {
        &self.active
    }

    /// Forget the last substep's contacts (a reset).
    pub(crate) fn clear(&mut self) {
        self.active.clear();
        self.pairs.clear();
    }

    /// Take the reference at `q_ref`, whose placements and motion subspaces
    /// `data` holds (after any kinematics call at `q_ref`), with link
    /// velocity `qd_ref`, for a horizon of `tau` s: the centres, the
    /// Jacobians and the pairs within reach.
    pub(crate) fn prepare(
        &mut self,
        model: &Model,
        data: &Data,
        q_ref: &JointVector,
        qd_ref: &JointVector,
        tau: f64,
    ) {
        self.q_ref.copy_from(q_ref);
        self.pairs.clear();
        for (s, sp) in self.spheres.iter().enumerate() {
            let p = data.o_mi[sp.body] * sp.center;
            self.p_ref[s] = p;
            let jac = &mut self.jac[s];
            let mut v = Vector3::zeros();
            let mut next = sp.body.checked_sub(1);
            while let Some(i) = next {
                let m = &data.s[i];
                let w = Vector3::new(m[0], m[1], m[2]);
                // The motion subspace at the world origin, shifted to p.
                let col = Vector3::new(m[3], m[4], m[5]) + w.cross(&p.coords);
                jac[3 * i..3 * i + 3].copy_from_slice(col.as_slice());
                v += col * qd_ref[i];
                next = model.joints()[i].parent;
            }
            let reach = sp.radius + v.norm() * tau + REACH_MARGIN;
            for (o, ob) in self.obstacles.iter().enumerate() {
                if signed_distance(ob, &p).is_some_and(|(d, _)| d < reach) {
                    self.pairs.push((s, o));
                }
            }
        }
    }

    /// Σ Jᵀ F over the pairs in contact at link state (`q`, `qd`), into
    /// `tau` (Nm, overwritten); the contacts into [`ContactSet::active`].
    pub(crate) fn torque(&mut self, q: &JointVector, qd: &JointVector, tau: &mut JointVector) {
        tau.fill(0.0);
        self.active.clear();
        let n = q.len();
        for &(s, o) in &self.pairs {
            let jac = &self.jac[s];
            let mut p = self.p_ref[s];
            let mut v = Vector3::zeros();
            for (j, col) in jac.chunks_exact(3).enumerate().take(n) {
                let col = Vector3::new(col[0], col[1], col[2]);
                p += col * (q[j] - self.q_ref[j]);
                v += col * qd[j];
            }
            let ob = &self.obstacles[o];
            let Some(c) = detect(ob, &p, self.spheres[s].radius) else {
                continue;
            };
            let f = force(&c, &v, &ob.params);
            for (j, col) in jac.chunks_exact(3).enumerate().take(n) {
                tau[j] += col[0] * f.x + col[1] * f.y + col[2] * f.z;
            }
            self.active.push(ActiveContact {
                sphere: s,
                obstacle: o,
                point: c.point,
                normal: c.normal,
                depth: c.depth,
                force: f,
            });
        }
    }

    /// The contact springs' potential ½ Σ k δ² at the placements `data`
    /// holds (exact, every pair), J.
    pub(crate) fn potential(&self, data: &Data) -> f64 {
        let mut e = 0.0;
        for sp in &self.spheres {
            let p = data.o_mi[sp.body] * sp.center;
            for ob in &self.obstacles {
                if let Some(c) = detect(ob, &p, sp.radius) {
                    e += 0.5 * ob.params.stiffness * c.depth * c.depth;
                }
            }
        }
        e
    }

    /// The sum over spheres of Jᵀ J at the placements `data` holds: with
    /// the stiffest obstacle's k, what contact can add to the link
    /// stiffness (every sphere pressed in every direction at once, a bound).
    pub(crate) fn jt_j(&mut self, model: &Model, data: &Data) -> model::math::JointMatrix {
        let n = model.nq();
        let zero = JointVector::zeros(n);
        self.prepare(model, data, &zero, &zero, 0.0);
        let mut m = model::math::JointMatrix::zeros(n, n);
        for jac in &self.jac {
            for a in 0..n {
                for b in 0..n {
                    m[(a, b)] += (0..3).map(|k| jac[3 * a + k] * jac[3 * b + k]).sum::<f64>();
                }
            }
        }
        self.clear();
        m
    }
}
