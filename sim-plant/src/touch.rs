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
    /// Index into [`ContactSet::bodies`].
    body: usize,
    /// Centre in the body's frame, m.
    center: Point3<f64>,
    /// Radius, m.
    radius: f64,
}

/// A body that carries spheres, and its state at the reference.
#[derive(Debug, Clone)]
struct TouchBody {
    /// Its index in the model (0 = root, j + 1 = joint j's body).
    body: usize,
    /// The joints that move it, root first.
    support: Vec<usize>,
    /// Its spheres: `spheres[first..first + count]`.
    first: usize,
    count: usize,
    /// Its origin at the reference, world, m.
    o_ref: Vector3,
    /// Its 6×n Jacobian at the reference, world axes: column j is
    /// `jac[6 j .. 6 j + 6]`, the origin's linear velocity then the angular
    /// velocity per unit q̇_j (zero off `support`).
    jac: Vec<f64>,
    /// Some of its spheres may touch before the next reference.
    active: bool,
    /// Scratch of a substep: origin displacement and rotation since the
    /// reference, origin velocity, angular velocity, and the wrench about
    /// the current origin.
    d_o: Vector3,
    d_theta: Vector3,
    v_o: Vector3,
    omega: Vector3,
}

/// The spheres, the obstacles and the per-reference scratch.
///
/// Per reference each body with spheres gets its origin o_r and 6×n
/// Jacobian (J_v, J_ω); a sphere's centre is p_r. Within the chunk a
/// substep moves the body's origin by J_v Δq and turns it by J_ω Δq
/// (Δq = q − q_r), so p ≈ p_r + J_v Δq + J_ω Δq × (p_r − o_r), and the
/// sphere moves at v = J_v q̇ + J_ω q̇ × (p − o); a force f at p enters as
/// J_vᵀ f + J_ωᵀ ((p − o) × f), summed per body into one wrench: the power
/// f · v equals the joint power exactly. One body Jacobian serves all its
/// spheres, so the cost per substep is three 6×n products per body that
/// may touch plus a few flops per sphere.
#[derive(Debug, Clone)]
pub(crate) struct ContactSet {
    spheres: Vec<BodySphere>,
    bodies: Vec<TouchBody>,
    obstacles: Vec<Obstacle>,
    /// Per sphere, its centre at the reference, world, m.
    p_ref: Vec<Point3<f64>>,
    /// The reference link position, rad.
    q_ref: JointVector,
    /// q − q_ref of the substep, rad.
    dq: JointVector,
    /// Pairs (sphere, obstacle) that may touch before the next reference,
    /// grouped by body in body order.
    pairs: Vec<(usize, usize)>,
    /// Contacts of the last substep.
    active: Vec<ActiveContact>,
    /// Per sphere here, its index in the parameters' `contact_sphere` list.
    sphere_index: Vec<usize>,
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
        // (model body, centre in its frame, radius), grouped by body.
        let mut resolved: Vec<(usize, Point3<f64>, f64, usize)> = spheres
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let id = model.frame_id(&s.link).expect("checked in validate");
                let f = &model.frames()[id.0];
                (f.body, f.placement * Point3::from(s.center), s.radius, k)
            })
            .collect();
        resolved.sort_by_key(|r| (r.0, r.3));
        let mut bodies: Vec<TouchBody> = Vec::new();
        let mut out = Vec::with_capacity(resolved.len());
        let mut order = Vec::with_capacity(resolved.len());
        for (body, center, radius, k) in resolved {
            if bodies.last().is_none_or(|b| b.body != body) {
                let mut support = Vec::new();
                let mut next = body.checked_sub(1);
                while let Some(i) = next {
                    support.push(i);
                    next = model.joints()[i].parent;
                }
                support.reverse();
                bodies.push(TouchBody {
                    body,
                    support,
                    first: out.len(),
                    count: 0,
                    o_ref: Vector3::zeros(),
                    jac: vec![0.0; 6 * n],
                    active: false,
                    d_o: Vector3::zeros(),
                    d_theta: Vector3::zeros(),
                    v_o: Vector3::zeros(),
                    omega: Vector3::zeros(),
                });
            }
            let b = bodies.len() - 1;
            bodies[b].count += 1;
            out.push(BodySphere {
                body: b,
                center,
                radius,
            });
            order.push(k);
        }
        let pairs = out.len() * obstacles.len();
        Some(Self {
            p_ref: vec![Point3::origin(); out.len()],
            q_ref: JointVector::zeros(n),
            dq: JointVector::zeros(n),
            pairs: Vec::with_capacity(pairs),
            active: Vec::with_capacity(pairs),
            sphere_index: order,
            spheres: out,
            bodies,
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
        for b in &mut self.bodies {
            b.active = false;
        }
    }

    /// Take the reference at `q_ref`, whose placements and motion subspaces
    /// `data` holds (after any kinematics call at `q_ref`), with link
    /// velocity `qd_ref`, for a horizon of `tau` s: each body's origin and
    /// Jacobian, the spheres' centres, and the pairs within reach (a
    /// sphere's reach: its radius, the distance its centre can travel in
    /// `tau` at the reference velocity, and [`REACH_MARGIN`]).
    pub(crate) fn prepare(
        &mut self,
        data: &Data,
        q_ref: &JointVector,
        qd_ref: &JointVector,
        tau: f64,
    ) {
        self.q_ref.copy_from(q_ref);
        self.pairs.clear();
        for b in &mut self.bodies {
            let placement = &data.o_mi[b.body];
            let o = placement.translation.vector;
            b.o_ref = o;
            let (mut v, mut w) = (Vector3::zeros(), Vector3::zeros());
            for &i in &b.support {
                let m = &data.s[i];
                let ang = Vector3::new(m[0], m[1], m[2]);
                // The motion subspace at the world origin, shifted to o.
                let lin = Vector3::new(m[3], m[4], m[5]) + ang.cross(&o);
                b.jac[6 * i..6 * i + 3].copy_from_slice(lin.as_slice());
                b.jac[6 * i + 3..6 * i + 6].copy_from_slice(ang.as_slice());
                v += lin * qd_ref[i];
                w += ang * qd_ref[i];
            }
            b.active = false;
            for s in b.first..b.first + b.count {
                let sp = &self.spheres[s];
                let p = placement * sp.center;
                self.p_ref[s] = p;
                let speed = (v + w.cross(&(p.coords - o))).norm();
                let reach = sp.radius + speed * tau + REACH_MARGIN;
                for (k, ob) in self.obstacles.iter().enumerate() {
                    if signed_distance(ob, &p).is_some_and(|(d, _)| d < reach) {
                        self.pairs.push((s, k));
                        b.active = true;
                    }
                }
            }
        }
    }

    /// Σ Jᵀ F over the pairs in contact at link state (`q`, `qd`), into
    /// `tau` (Nm, overwritten); the contacts into [`ContactSet::active`].
    pub(crate) fn torque(&mut self, q: &JointVector, qd: &JointVector, tau: &mut JointVector) {
        tau.fill(0.0);
        self.active.clear();
        if self.pairs.is_empty() {
            return;
        }
        let n = q.len();
        for j in 0..n {
            self.dq[j] = q[j] - self.q_ref[j];
        }
        for b in &mut self.bodies {
            if !b.active {
                continue;
            }
            let (mut d_o, mut d_t, mut v, mut w) = (
                Vector3::zeros(),
                Vector3::zeros(),
                Vector3::zeros(),
                Vector3::zeros(),
            );
            for &i in &b.support {
                let c = &b.jac[6 * i..6 * i + 6];
                let lin = Vector3::new(c[0], c[1], c[2]);
                let ang = Vector3::new(c[3], c[4], c[5]);
                d_o += lin * self.dq[i];
                d_t += ang * self.dq[i];
                v += lin * qd[i];
                w += ang * qd[i];
            }
            b.d_o = d_o;
            b.d_theta = d_t;
            b.v_o = v;
            b.omega = w;
        }
        // Per body, the wrench of its contacts about its current origin.
        let mut current: Option<usize> = None;
        let (mut f_sum, mut m_sum) = (Vector3::zeros(), Vector3::zeros());
        for k in 0..self.pairs.len() {
            let (s, o) = self.pairs[k];
            let sp = &self.spheres[s];
            if current.is_some_and(|c| c != sp.body) {
                self.apply(current.unwrap_or_default(), &f_sum, &m_sum, tau);
                f_sum = Vector3::zeros();
                m_sum = Vector3::zeros();
            }
            current = Some(sp.body);
            let b = &self.bodies[sp.body];
            let r_ref = self.p_ref[s].coords - b.o_ref;
            let p = Point3::from(self.p_ref[s].coords + b.d_o + b.d_theta.cross(&r_ref));
            let ob = &self.obstacles[o];
            let Some(c) = detect(ob, &p, sp.radius) else {
                continue;
            };
            let r = p.coords - (b.o_ref + b.d_o);
            let vel = b.v_o + b.omega.cross(&r);
            let f = force(&c, &vel, &ob.params);
            f_sum += f;
            m_sum += r.cross(&f);
            self.active.push(ActiveContact {
                sphere: self.sphere_index[s],
                obstacle: o,
                point: c.point,
                normal: c.normal,
                depth: c.depth,
                force: f,
            });
        }
        if let Some(c) = current {
            self.apply(c, &f_sum, &m_sum, tau);
        }
    }

    /// τ += J_vᵀ f + J_ωᵀ m of body `b` (index into `bodies`).
    fn apply(&self, b: usize, f: &Vector3, m: &Vector3, tau: &mut JointVector) {
        if f.norm_squared() == 0.0 && m.norm_squared() == 0.0 {
            return;
        }
        let b = &self.bodies[b];
        for &i in &b.support {
            let c = &b.jac[6 * i..6 * i + 6];
            tau[i] += c[0] * f.x + c[1] * f.y + c[2] * f.z + c[3] * m.x + c[4] * m.y + c[5] * m.z;
        }
    }

    /// The contact springs' potential ½ Σ k δ² at the placements `data`
    /// holds (exact, every pair), J.
    pub(crate) fn potential(&self, data: &Data) -> f64 {
        let mut e = 0.0;
        for sp in &self.spheres {
            let p = data.o_mi[self.bodies[sp.body].body] * sp.center;
            for ob in &self.obstacles {
                if let Some(c) = detect(ob, &p, sp.radius) {
                    e += 0.5 * ob.params.stiffness * c.depth * c.depth;
                }
            }
        }
        e
    }

    /// The sum over spheres of J_pᵀ J_p (J_p = J_v − [p − o]× J_ω, the
    /// centre's 3×n Jacobian) at the placements `data` holds: with the
    /// stiffest obstacle's k, what contact can add to the link stiffness
    /// (every sphere pressed in every direction at once, a bound).
    pub(crate) fn jt_j(&mut self, model: &Model, data: &Data) -> model::math::JointMatrix {
        let n = model.nq();
        let zero = JointVector::zeros(n);
        self.prepare(data, &zero, &zero, 0.0);
        let mut m = model::math::JointMatrix::zeros(n, n);
        let mut jp = vec![Vector3::zeros(); n];
        for (s, sp) in self.spheres.iter().enumerate() {
            let b = &self.bodies[sp.body];
            let r = self.p_ref[s].coords - b.o_ref;
            jp.iter_mut().for_each(|c| *c = Vector3::zeros());
            for &i in &b.support {
                let c = &b.jac[6 * i..6 * i + 6];
                let lin = Vector3::new(c[0], c[1], c[2]);
                let ang = Vector3::new(c[3], c[4], c[5]);
                jp[i] = lin + ang.cross(&r);
            }
            for a in 0..n {
                for c in 0..n {
                    m[(a, c)] += jp[a].dot(&jp[c]);
                }
            }
        }
        self.clear();
        m
    }
}

/// The contacts of a link state, outside the plant: what the plant's
/// substep would find at (q, q̇) for `params`' spheres and scene, for
/// figures read off a recorded run (`system::scenario`). Built once,
/// then allocation-free.
#[derive(Debug, Clone)]
pub struct ContactProbe {
    set: Option<ContactSet>,
    data: Data,
    q: JointVector,
    qd: JointVector,
    tau: JointVector,
}

impl ContactProbe {
    /// The probe for `params`' contact spheres and scene on `model`
    /// (parameters validated against it before).
    pub fn new(model: &Model, params: &crate::PlantParams) -> Self {
        let n = model.nq();
        Self {
            set: ContactSet::new(model, &params.contact_sphere, params.scene.obstacles()),
            data: Data::new(model),
            q: JointVector::zeros(n),
            qd: JointVector::zeros(n),
            tau: JointVector::zeros(n),
        }
    }

    /// The contacts at link position `q` (rad) and velocity `qd` (rad/s),
    /// each sphere's centre and velocity exact (kinematics at `q`); empty
    /// without a scene.
    pub fn at(&mut self, model: &Model, q: &[f64], qd: &[f64]) -> &[ActiveContact] {
        let Some(set) = &mut self.set else {
            return &[];
        };
        self.q.copy_from_slice(q);
        self.qd.copy_from_slice(qd);
        model::forward_kinematics(model, &mut self.data, &self.q);
        set.prepare(&self.data, &self.q, &self.qd, 0.0);
        set.torque(&self.q, &self.qd, &mut self.tau);
        set.active()
    }
}
