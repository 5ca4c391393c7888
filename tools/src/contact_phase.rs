//! The contact phase `pliant demo` and `pliant compare` end with: a table
//! under the end frame, and the arm comes down onto it, presses with a
//! target force, slides along it and lifts off (issue 28).
//!
//! - **The table** ([`Plan::new`]): a 30 × 30 × 10 cm box (`[scene]`
//!   obstacle `table`, the default contact law) centred under the end frame
//!   at the phase's start pose, its top [`GAP`] below the lowest contact
//!   sphere of the end frame's body there, and lower where a sphere of an
//!   earlier phase's pose would come nearer (the home pose, the joint
//!   goals). It is in the scene from the
//!   run's start: the `contact_before` figure says it was not touched
//!   before the phase.
//! - **Descent**, only where the table lies lower than [`GAP`] under the
//!   start: pose goals [`DESCENT_STEP_NS`] apart, each at most
//!   [`DESCENT_STEP`] lower, down to [`GAP`] above touching.
//! - **Approach and press** after the descent: a pose goal
//!   F / K_tp,z below where the end frame touches the table (the goal's
//!   offset is the force: at rest the law pushes with K_tp,z times it; F
//!   the demo's push force, at most K_tp,z × [`MAX_OFFSET`]),
//!   same orientation; read [`SETTLE_NS`] later: the impact's peak force
//!   and the mean force of the last 0.5 s against F (bound: 10 % of F plus
//!   K_tp,z times the friction observer's static bound carried to the end
//!   frame, where the law's own pose may rest, and at most half of F).
//! - **Slide** [`SETTLE_NS`] later: the goal moves [`SLIDE`] along world x
//!   at the same depth, in [`SLIDE_STEPS`] goals over 2 s (2 cm/s); over its last 3 s the normal force's ripple
//!   (max − min) and its smallest value (bound: the arm stays pressed,
//!   at least half of F).
//! - **Lift off** [`SETTLE_NS`] later: the goal [`GAP`] above touching,
//!   over the slide's end; [`LIFT_NS`] later no force (bound 0) and the
//!   end frame at the goal (bound: the static bound at the frame).
//!
//! An arm of fewer than 6 joints gets, for every goal, the pose it can
//! take nearest to it ([`reachable`]): the position asked, the orientation
//! nearest the start's.
//!
//! Forces are read off the logged link state with the run's own contact
//! law ([`Reader::contact_force_at`]), every period.

use anyhow::Result;
use model::Model;
use model::math::{Isometry3, Vector3};
use system::config::SystemConfig;
use system::scenario::{Input, MS, Metric, Phase, Reader};

/// The table's top below the end body's lowest sphere at the start, m.
pub const GAP: f64 = 0.05;
/// The press goal's largest depth below touching, m.
pub const MAX_OFFSET: f64 = 0.05;
/// Half the table's side, m.
pub const HALF: f64 = 0.15;
/// How far the slide moves the goal along world x, m.
pub const SLIDE: f64 = 0.04;
/// The slide's goals: how many, and how far apart in time, ns.
pub const SLIDE_STEPS: usize = 20;
/// See [`SLIDE_STEPS`].
pub const SLIDE_STEP_NS: u64 = 100 * MS;
/// Time given to the approach and to the slide, ns.
pub const SETTLE_NS: u64 = 4_000 * MS;
/// Time given to the lift-off, ns.
pub const LIFT_NS: u64 = 3_000 * MS;
/// The time between two steps of a descent, ns.
pub const DESCENT_STEP_NS: u64 = 2_000 * MS;
/// The longest step of a descent, m (within the controller's default
/// `setpoint_step.max_position`, 0.2 m).
pub const DESCENT_STEP: f64 = 0.1;

/// Where the table is and what the phase asks.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The `[scene]` obstacle to merge into the run's system file.
    pub scene: String,
    /// The end frame's pose where the phase starts.
    pub start: Isometry3,
    /// The end frame's height when its lowest sphere touches the table, m.
    pub z_touch: f64,
    /// The force to press with, N.
    pub force: f64,
    /// The law's task stiffness along z, N/m.
    pub k_z: f64,
    /// The heights of the descent's goals before the press, m: steps of
    /// at most [`DESCENT_STEP`] down to [`GAP`] above touching, where the
    /// table lies lower than [`GAP`] under the start (empty otherwise).
    pub descent: Vec<f64>,
    /// For an arm of fewer than 6 joints, its model and joint positions
    /// near the start: each goal of the phase is then the pose it can
    /// take nearest to it ([`reachable`]). None with 6 joints or more.
    pub reach: Option<(Model, Vec<f64>)>,
}

/// The end frame's pose and its 6×n Jacobian (world-aligned: linear then
/// angular rows) at joint positions `q`, `data` the scratch.
pub fn end_frame_at(
    model: &Model,
    data: &mut model::Data,
    q: &model::math::JointVector,
) -> (Isometry3, model::math::Jacobian) {
    model::forward_kinematics(model, data, q);
    let mut jac = model::math::Jacobian::zeros(model.nq());
    model::frame_jacobian(
        model,
        data,
        model.end_frame(),
        model::ReferenceFrame::LocalWorldAligned,
        &mut jac,
    );
    (model::frame_placement(model, data, model.end_frame()), jac)
}

/// The pose an arm of fewer than 6 joints can take nearest to a goal:
/// its end frame at `p` (world, m) exactly, turned as near to `r` as that
/// allows, found from joint positions `seed` (rad) by damped least squares
/// on J_pᵀ J_p + w J_ωᵀ J_ω with a small w (position first). Such an arm
/// cannot keep its orientation along a line (its reachable poses are
/// n-dimensional), and a goal that asked it to would have the law trade
/// height for orientation: off a table it presses on. Returns the joint
/// positions and the orientation.
pub fn reachable(
    model: &Model,
    seed: &[f64],
    p: Vector3,
    r: &model::math::UnitQuaternion,
) -> (Vec<f64>, model::math::UnitQuaternion) {
    const W: f64 = 1e-3;
    let n = model.nq();
    let mut q = model::math::JointVector::from_column_slice(seed);
    let mut data = model::Data::new(model);
    let mut rotation = *r;
    for _ in 0..200 {
        let (x, jac) = end_frame_at(model, &mut data, &q);
        rotation = x.rotation;
        let e_p = p - x.translation.vector;
        let e_r = (r * x.rotation.inverse()).scaled_axis();
        let (jp, jw) = (jac.rows(0, 3), jac.rows(3, 3));
        let h = jp.transpose() * jp
            + jw.transpose() * jw * W
            + model::math::JointMatrix::identity(n, n) * 1e-9;
        let g = jp.transpose() * nalgebra::DVector::from_column_slice(e_p.as_slice())
            + jw.transpose() * nalgebra::DVector::from_column_slice(e_r.as_slice()) * W;
        let Some(dq) = h.lu().solve(&g) else {
            break;
        };
        q += &dq;
        if dq.norm() < 1e-12 {
            break;
        }
    }
    (q.as_slice().to_vec(), rotation)
}

impl Plan {
    /// The table under the end frame at pose `start` (the end frame's
    /// pose where the phase begins), for pressing with `force` N under
    /// `system`'s law, or with K_tp,z × [`MAX_OFFSET`] if that is less (the
    /// press's goal offset is at most that). `before`: joint positions (rad) the arm holds in
    /// earlier phases; the table is lowered until no sphere above its
    /// footprint comes within [`GAP`] of it at any of them.
    pub fn new(
        model: &Model,
        system: &SystemConfig,
        start: &Isometry3,
        force: f64,
        before: &[Vec<f64>],
        q_near: &[f64],
    ) -> Result<Plan> {
        // The end body's spheres in the end frame: rigid with it, so their
        // height at `start` needs no joint positions.
        let end = &model.frames()[model.end_frame().0];
        let low = system
            .plant
            .contact_sphere
            .iter()
            .filter_map(|s| {
                let id = model.frame_id(&s.link).ok()?;
                let f = &model.frames()[id.0];
                (f.body == end.body).then(|| {
                    let c =
                        end.placement.inverse() * f.placement * nalgebra::Point3::from(s.center);
                    (start * c).z - s.radius
                })
            })
            .fold(f64::INFINITY, f64::min);
        if !low.is_finite() {
            anyhow::bail!(
                "the contact phase needs a contact sphere on the end frame's body: the package's [[plant.contact_sphere]] has none there"
            );
        }
        let p = start.translation.vector;
        // Any sphere over the table's footprint at an earlier pose.
        let mut top = low - GAP;
        let mut data = model::Data::new(model);
        for q in before {
            model::forward_kinematics(
                model,
                &mut data,
                &model::math::JointVector::from_column_slice(q),
            );
            for s in &system.plant.contact_sphere {
                let Ok(id) = model.frame_id(&s.link) else {
                    continue;
                };
                let c = model::frame_placement(model, &data, id) * nalgebra::Point3::from(s.center);
                let over =
                    (c.x - p.x).abs() < HALF + s.radius && (c.y - p.y).abs() < HALF + s.radius;
                if over {
                    top = top.min(c.z - s.radius - GAP);
                }
            }
        }
        let scene = format!(
            "[[scene.obstacle]]\nname = \"table\"\nshape = \"box\"\nposition = [{}, {}, {}]\nhalf_extents = [{HALF}, {HALF}, 0.05]\n",
            p.x,
            p.y,
            top - 0.05
        );
        let k_z = system.controller.validate(model)?.ktp[(2, 2)];
        let force = force.min(k_z * MAX_OFFSET);
        let z_touch = start.translation.z - (low - top);
        // Down to GAP above touching in steps the controller takes.
        let above = z_touch + GAP;
        let drop = start.translation.z - above;
        let steps = if drop > 1e-9 {
            (drop / DESCENT_STEP).ceil() as usize
        } else {
            0
        };
        let descent = (1..=steps)
            .map(|k| start.translation.z - drop * k as f64 / steps as f64)
            .collect();
        Ok(Plan {
            scene,
            start: *start,
            z_touch,
            force,
            k_z,
            descent,
            reach: (model.nq() < 6).then(|| (model.clone(), q_near.to_vec())),
        })
    }

    /// When the press begins after the phase's start, ns.
    pub fn press_after_ns(&self) -> u64 {
        self.descent.len() as u64 * DESCENT_STEP_NS
    }

    /// The phase's length, ns.
    pub fn length_ns(&self) -> u64 {
        self.press_after_ns() + 2 * SETTLE_NS + LIFT_NS
    }

    /// The goal of the press: F / K_z below the touching height.
    fn press_z(&self) -> f64 {
        self.z_touch - self.force / self.k_z
    }

    /// The phase from `at` (ns): approach, slide, lift off, each a pose
    /// goal for a robot of `n` joints, and its figures.
    pub fn phase(&self, at: u64, n: usize) -> Result<Phase> {
        let p = self.start.translation.vector;
        let z = self.press_z();
        let press_at = at + self.press_after_ns();
        let slide_at = press_at + SETTLE_NS;
        let lift_at = slide_at + SETTLE_NS;
        let end = lift_at + LIFT_NS;
        let lifted = Vector3::new(p.x + SLIDE, p.y, self.z_touch + GAP);
        // Each goal's position, and when it is given.
        let mut goals: Vec<(u64, Vector3)> = self
            .descent
            .iter()
            .enumerate()
            .map(|(k, dz)| (at + k as u64 * DESCENT_STEP_NS, Vector3::new(p.x, p.y, *dz)))
            .collect();
        goals.push((press_at, Vector3::new(p.x, p.y, z)));
        for k in 1..=SLIDE_STEPS {
            let share = k as f64 / SLIDE_STEPS as f64;
            goals.push((
                slide_at + (k - 1) as u64 * SLIDE_STEP_NS,
                Vector3::new(p.x + SLIDE * share, p.y, z),
            ));
        }
        goals.push((lift_at, lifted));
        let mut seed = self.reach.as_ref().map(|(_, q)| q.clone());
        let mut phase = Phase::new("contact", at);
        for (t, g) in goals {
            let r = match (&self.reach, &mut seed) {
                (Some((model, _)), Some(q)) => {
                    let (q_next, r) = reachable(model, q, g, &self.start.rotation);
                    *q = q_next;
                    r
                }
                _ => self.start.rotation,
            };
            let r = r.into_inner();
            phase = phase.with(Input::pose(t, [g.x, g.y, g.z], [r.w, r.i, r.j, r.k], n)?);
        }
        let plan = self.clone();
        Ok(phase.measuring(move |rd| {
            let f = figures(rd, &plan, at)?;
            let q = rd.q_at(at)?;
            let (b_lin, _) = rd.frame_bound(&q, &rd.static_bound()?);
            // Where the law's own pose may rest, at most half the force.
            let force_bound = (0.1 * plan.force + plan.k_z * b_lin).min(0.5 * plan.force);
            let back = (rd.pose_at(end)?.translation.vector - lifted).norm();
            Ok(vec![
                Metric::new(
                    "contact",
                    "contact_before",
                    "largest table force before the phase",
                    "N",
                    f.before,
                )
                .at_most(0.0),
                Metric::new(
                    "contact",
                    "impact_peak",
                    "impact: peak table force",
                    "N",
                    f.impact_peak,
                ),
                Metric::new(
                    "contact",
                    "press_force",
                    "press: mean table force (target F)",
                    "N",
                    f.press_force,
                ),
                Metric::new(
                    "contact",
                    "press_err",
                    "press: |mean force - F|",
                    "N",
                    f.press_err,
                )
                .at_most(force_bound),
                Metric::new(
                    "contact",
                    "slide_ripple",
                    "slide: normal force max - min",
                    "N",
                    f.slide_ripple,
                ),
                Metric::new(
                    "contact",
                    "slide_min",
                    "slide: smallest normal force",
                    "N",
                    f.slide_min,
                )
                .at_least(0.5 * plan.force),
                Metric::new(
                    "contact",
                    "lift_force",
                    "lift off: table force",
                    "N",
                    f.lift_force,
                )
                .at_most(0.0),
                Metric::new("contact", "lift_err", "lift off: |p - p_d|", "m", back).at_most(b_lin),
            ])
        }))
    }
}

/// The contact phase's figures, N.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figures {
    /// Largest table force before the phase (0: untouched).
    pub before: f64,
    /// Largest normal force of the approach.
    pub impact_peak: f64,
    /// Mean normal force of the press's last 0.5 s.
    pub press_force: f64,
    /// |press_force − F|.
    pub press_err: f64,
    /// Normal force max − min over the slide's last 3 s.
    pub slide_ripple: f64,
    /// Smallest normal force over the slide's last 3 s.
    pub slide_min: f64,
    /// Table force at the lift-off's end.
    pub lift_force: f64,
}

/// The figures of the phase of `plan` that began at `start` (ns).
pub fn figures(r: &Reader<'_>, plan: &Plan, start: u64) -> Result<Figures> {
    let at = start + plan.press_after_ns();
    let all = r.contact_forces(0, at);
    let before = all.iter().map(|(_, f)| f.norm()).fold(0.0, f64::max);
    let approach = r.contact_forces(at, at + SETTLE_NS);
    let impact_peak = approach.iter().map(|(_, f)| f.z).fold(0.0, f64::max);
    let tail = r.contact_forces(at + SETTLE_NS - 500 * MS, at + SETTLE_NS);
    let press_force = tail.iter().map(|(_, f)| f.z).sum::<f64>() / tail.len().max(1) as f64;
    let slide = r.contact_forces(at + SETTLE_NS + 1_000 * MS, at + 2 * SETTLE_NS);
    let (lo, hi) = slide
        .iter()
        .fold((f64::INFINITY, 0.0_f64), |(lo, hi), (_, f)| {
            (lo.min(f.z), hi.max(f.z))
        });
    let lift_force = r.contact_force_at(at + 2 * SETTLE_NS + LIFT_NS)?.norm();
    Ok(Figures {
        before,
        impact_peak,
        press_force,
        press_err: (press_force - plan.force).abs(),
        slide_ripple: hi - lo,
        slide_min: lo,
        lift_force,
    })
}
