//! The contact phase `pliant demo` and `pliant compare` end with: a table
//! under the end frame, and the arm comes down onto it, presses with a
//! target force, slides along it and lifts off (issue 28).
//!
//! - **The table** ([`Plan::new`]): a 10 cm high box (`[scene]` obstacle
//!   `table`, the default contact law) under the end body's sphere
//!   nearest the end frame at the phase's start pose and along the
//!   slide's way, two of its radii wider on every side, narrower where
//!   another link's sphere would lie over it as low as the end body (a
//!   light arm's gripper can slope up from its wrist); its top [`GAP`]
//!   below the lowest sphere over it, and lower where a sphere of an
//!   earlier phase's pose, or of the joint-space way between them, would
//!   come nearer (the home pose, the joint goals). It is in the scene
//!   from the run's start: the `contact_before` figure says it was not
//!   touched before the phase.
//! - **Descent**, only where the table lies lower than [`GAP`] under the
//!   start: pose goals [`DESCENT_STEP_NS`] apart, each at most
//!   [`DESCENT_STEP`] lower, down to [`GAP`] above touching.
//! - **Approach and press** after the descent: a pose goal
//!   F / K_z below where the end frame touches the table (the goal's
//!   offset is the force: at rest the law pushes with K_z times it; K_z
//!   what K_tp gives along z, [`crate::demo::realized_stiffness`]; F the
//!   demo's push force, at most K_z × [`MAX_OFFSET`]),
//!   same orientation; read [`SETTLE_NS`] later: the impact's peak force
//!   and the mean force of the last 0.5 s against F (bound: 10 % of F plus
//!   K_z times the friction observer's static bound carried to the end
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
/// The table's largest margin around the end body's sphere nearest the
/// end frame, m.
pub const HALF: f64 = 0.15;
/// How much higher than the end body's lowest sphere any other link's
/// sphere over the table should be at the phase's start, m (the table
/// narrows to keep them off it).
pub const CLEAR: f64 = 0.005;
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
    /// What the law's task stiffness gives along z at the start,
    /// N/m ([`crate::demo::realized_stiffness`]).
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

/// A contact sphere where joint positions put it.
struct Placed {
    body: usize,
    /// Centre, world, m.
    c: nalgebra::Point3<f64>,
    radius: f64,
    /// Its lowest point's height, m.
    bottom: f64,
}

/// How far past its goal a joint step's way is followed, as a share of
/// the step: a joint law damped at ζ = 0.5 (`robot init`'s K_d)
/// overshoots by e^(−πζ/√(1−ζ²)) = 16 %.
pub const OVERSHOOT: f64 = 0.25;

/// Joint positions along the straight joint-space way through `poses`
/// (rad), each step followed to [`OVERSHOOT`] past its goal, every 5 % of
/// it.
fn steps_between(poses: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut out: Vec<Vec<f64>> = poses.first().cloned().into_iter().collect();
    for w in poses.windows(2) {
        let k_end = (20.0 * (1.0 + OVERSHOOT)).round() as usize;
        for k in 1..=k_end {
            let s = k as f64 / 20.0;
            out.push(
                w[0].iter()
                    .zip(&w[1])
                    .map(|(a, b)| a + s * (b - a))
                    .collect(),
            );
        }
    }
    out
}

/// Every contact sphere of `system`'s plant at joint positions `q` (rad).
fn sphere_bottoms(model: &Model, system: &SystemConfig, q: &[f64]) -> Vec<Placed> {
    let mut data = model::Data::new(model);
    model::forward_kinematics(
        model,
        &mut data,
        &model::math::JointVector::from_column_slice(q),
    );
    system
        .plant
        .contact_sphere
        .iter()
        .filter_map(|s| {
            let id = model.frame_id(&s.link).ok()?;
            let c = model::frame_placement(model, &data, id) * nalgebra::Point3::from(s.center);
            Some(Placed {
                body: model.frames()[id.0].body,
                c,
                radius: s.radius,
                bottom: c.z - s.radius,
            })
        })
        .collect()
}

/// The pose an arm of fewer than 6 joints can take nearest to a goal:
/// its end frame at `p` (world, m) exactly, turned as near to `r` as that
/// allows, found from joint positions `seed` (rad) by damped least squares
/// on J_pᵀ J_p + w J_ωᵀ J_ω with a small w (position first). Such an arm
/// cannot keep its orientation along a line (its reachable poses are
/// n-dimensional), and a goal that asked it to would have the law trade
/// height for orientation: off a table it presses on. Returns the joint
/// positions and the orientation. For an arm that can take the pose
/// (6 joints or more, the goal in reach), the joint positions that take
/// it: [`Plan::new`] places its table by them.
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
    /// pose where the phase begins, taken from joint positions near
    /// `q_near`, rad), for pressing with `force` N under `system`'s law,
    /// or with K_z × [`MAX_OFFSET`] if that is less (the press's goal
    /// offset is at most that). `before`: joint positions (rad) the arm
    /// holds in earlier phases, in their order; the table is lowered until
    /// no sphere above its top comes within [`GAP`] of it at any of them
    /// or on the way between them ([`OVERSHOOT`] included).
    ///
    /// The table's top is a block under the end body's sphere nearest
    /// the end frame and along the slide's way ([`SLIDE`] along x), wider
    /// by two of its radii, and narrowed until no sphere of another link
    /// lies over it less than [`CLEAR`] above the end body's lowest (a
    /// light arm's gripper may slope up from its wrist: a wide table would
    /// meet the wrist first, and the phase would press through the wrong
    /// link). Where no width does (a bare flange beside its wrist's
    /// housing), the widest, and what lies lowest over it touches it.
    pub fn new(
        model: &Model,
        system: &SystemConfig,
        start: &Isometry3,
        force: f64,
        before: &[Vec<f64>],
        q_near: &[f64],
    ) -> Result<Plan> {
        let q_start = reachable(model, q_near, start.translation.vector, &start.rotation).0;
        let spheres = sphere_bottoms(model, system, &q_start);
        let end_body = model.frames()[model.end_frame().0].body;
        let ends: Vec<&Placed> = spheres.iter().filter(|s| s.body == end_body).collect();
        if ends.is_empty() {
            anyhow::bail!(
                "the contact phase needs a contact sphere on the end frame's body: the package's [[plant.contact_sphere]] has none there"
            );
        }
        let p = start.translation.vector;
        // The block's footprint: around the end body's sphere nearest the
        // end frame, along the slide's way (+x) too, `margin` wider.
        let tip = ends
            .iter()
            .min_by(|a, b| (a.c.coords - p).norm().total_cmp(&(b.c.coords - p).norm()))
            .expect("not empty");
        let (x0, x1, y) = (tip.c.x, tip.c.x + SLIDE, tip.c.y);
        let over = |s: &Placed, m: f64| {
            let reach = m + tip.radius + s.radius;
            s.c.x > x0 - reach && s.c.x < x1 + reach && (s.c.y - y).abs() < reach
        };
        let mut margin = (2.0 * tip.radius).min(HALF - tip.radius);
        // The end body's lowest over the block, and any other link's
        // sphere over it that is not clearly higher, m.
        let lowest = |m: f64| {
            let low = ends
                .iter()
                .filter(|s| over(s, m))
                .map(|s| s.bottom)
                .fold(f64::INFINITY, f64::min);
            let other = spheres
                .iter()
                .filter(|s| s.body != end_body && s.bottom < low + CLEAR && over(s, m))
                .min_by(|a, b| a.bottom.total_cmp(&b.bottom));
            (low, other)
        };
        // Narrow the margin until only the end body is lowest over it.
        // Where no margin does (a bare flange beside its wrist's housing,
        // as low as it), the widest block, and whatever lies lowest over
        // it touches it first.
        let widest = margin;
        let low = loop {
            let (low, other) = lowest(margin);
            match other {
                None => break low,
                Some(_) if margin > 0.0 => margin = (margin - 1e-3).max(0.0),
                Some(_) => {
                    margin = widest;
                    let (low, other) = lowest(margin);
                    break other.map_or(low, |o| low.min(o.bottom));
                }
            }
        };
        let half = margin + tip.radius;
        let (lo_x, hi_x) = (x0 - half, x1 + half);
        let (lo_y, hi_y) = (y - half, y + half);
        // Any sphere over the footprint at an earlier pose, or on the way
        // from one to the next, overshoot included.
        let mut top = low - GAP;
        for q in steps_between(before) {
            for s in sphere_bottoms(model, system, &q) {
                if over(&s, margin) {
                    top = top.min(s.bottom - GAP);
                }
            }
        }
        let scene = format!(
            "[[scene.obstacle]]\nname = \"table\"\nshape = \"box\"\nposition = [{}, {}, {}]\nhalf_extents = [{}, {}, 0.05]\n",
            0.5 * (lo_x + hi_x),
            0.5 * (lo_y + hi_y),
            top - 0.05,
            0.5 * (hi_x - lo_x),
            0.5 * (hi_y - lo_y),
        );
        // What the law's K_tp gives along z (an arm of fewer than 6
        // joints: what it realises of it, its other axes giving way).
        let ktp = system.controller.validate(model)?.ktp;
        let k_z = crate::demo::realized_stiffness(model, &q_start, &ktp, 2);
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
                    // A goal below the surface is an offset for the
                    // force: its orientation is the one the arm takes on
                    // the surface above it, where it rests (the one at the
                    // goal itself would turn the wrist against the press).
                    let on = Vector3::new(g.x, g.y, g.z.max(self.z_touch));
                    let (q_next, r) = reachable(model, q, on, &self.start.rotation);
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The SO-101's gripper slopes up from its wrist at the demo's start
    /// pose: a table as wide as the Gen3's would meet the wrist first.
    /// The plan's table lies under the gripper, and nothing of another
    /// link over it comes within [`CLEAR`] of the gripper's lowest sphere.
    #[test]
    fn a_light_arms_table_lies_under_its_gripper_not_its_wrist() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("so101");
        let opts = robot_init::InitOptions {
            urdf: std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../tests/fixtures/urdf/so101.urdf"),
            out: out.clone(),
            name: None,
            end_frame: Some("gripper_frame_link".into()),
            lock: Vec::new(),
            home: None,
            force: false,
        };
        robot_init::init(&opts, |_| Ok(())).unwrap();
        let pkg = robots::Package::from_dir(&out).unwrap();
        let model = Model::from_package(&pkg).unwrap();
        let base = system::config::package_config(&pkg, &model).unwrap();
        let (plan, with_table) =
            crate::demo::contact_plan(&model, &base, &pkg.robot.home, &pkg.demo).unwrap();
        let table = &with_table.plant.scene.obstacle[0];
        let (c, h) = (table.position, table.half_extents.unwrap());
        let top = c[2] + h[2];
        let reach = plan.reach.as_ref().unwrap();
        let start = plan.start.translation.vector;
        let q = reachable(&model, &reach.1, start, &plan.start.rotation).0;
        let spheres = sphere_bottoms(&model, &with_table, &q);
        let end_body = model.frames()[model.end_frame().0].body;
        let over = |s: &Placed, c: [f64; 3], h: [f64; 3]| {
            (s.c.x - c[0]).abs() < h[0] + s.radius && (s.c.y - c[1]).abs() < h[1] + s.radius
        };
        let lowest = |c: [f64; 3], h: [f64; 3]| {
            spheres
                .iter()
                .filter(|s| over(s, c, h))
                .min_by(|a, b| a.bottom.total_cmp(&b.bottom))
                .unwrap()
        };
        let low = lowest(c, h);
        assert_eq!(low.body, end_body, "the gripper meets the table first");
        // GAP below it, or lower (clear of the earlier poses' ways).
        assert!(top <= low.bottom - GAP + 1e-9, "{} {top}", low.bottom);
        for s in spheres
            .iter()
            .filter(|s| s.body != end_body && over(s, c, h))
        {
            assert!(
                s.bottom >= low.bottom + CLEAR,
                "{} {}",
                s.bottom,
                low.bottom
            );
        }
        // A 30 × 30 cm table under the end frame would meet another link.
        let wide = lowest([start.x, start.y, 0.0], [HALF, HALF, 0.0]);
        assert_ne!(wide.body, end_body);
    }
}
