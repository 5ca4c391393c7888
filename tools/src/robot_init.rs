//! `pliant robot init URDF --out DIR`: a robot package from any serial-chain
//! URDF, every value derived from the URDF by a stated formula (written as a
//! comment next to the value), then checked by the same loader `pliant up`
//! uses (the plant's stability check included).
//!
//! The derivation, per driven joint i (effort limit τ_i, velocity limit
//! v_i, M = M(q_home) the joint-space mass matrix at the home pose):
//!
//! | value | formula |
//! |---|---|
//! | joint stiffness K_s | τ_i / 0.01 rad (the rated torque deflects the joint 0.57°; Gen3 4000 Nm/rad at 39 Nm, Panda 7000 at 87) |
//! | rotor inertia B | K_s / ω_m², ω_m = 125 rad/s (motor mode at 20 Hz, the Gen3's 115–140 rad/s) |
//! | K_p | (M_ii + B_i) ω_j², ω_j = 2π · 1 Hz |
//! | K_d | 2 ζ √(K_p (M_ii + B_i)), ζ = 0.5 |
//! | K_l, K_lp | 75, 5 1/s (the Gen3's observer rates) |
//! | K_tp (i = x, y, z, rx, ry, rz) | Λ_ii ω_t², Λ = (J (M + B)⁻¹ Jᵀ)⁻¹, ω_t = 2π · 1 Hz |
//! | K_td | 2 ζ √(K_tp Λ_ii), ζ = 0.7 |
//! | Coulomb friction | 3 % of τ_i; breakaway 1.3 × Coulomb; viscous Coulomb / v_i |
//! | spring damping D_s | 2 · 0.05 √(K_s M_ii) (5 % of critical on the joint mode) |
//! | torque noise | 0.13 % of τ_i (the Gen3's 0.05 Nm at 39 Nm) |
//! | substeps | the smallest ≥ 10 with ω_max · dt / substeps ≤ 0.4 (the plant accepts ≤ 0.5) |
//!
//! The home pose is searched, not guessed: of 4096 candidate poses (a
//! Halton sequence over each joint's range less a 0.4 rad margin, at most
//! ±1.5 rad from the range's middle), the one with the largest
//! manipulability (√det(J Jᵀ), or √det(Jᵀ J) for 6 joints or fewer) whose end frame lies above the base and whose
//! gravity torque is at most half of every effort limit.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use model::math::{Jacobian, JointMatrix, JointVector};
use model::{
    Data, JointKind, Model, ReferenceFrame, crba, forward_kinematics, frame_jacobian,
    frame_placement, gravity,
};

/// Stated constants of the derivation (see the module docs).
const DEFLECTION_AT_RATED: f64 = 0.01;
const OMEGA_MOTOR: f64 = 125.0;
const OMEGA_JOINT: f64 = 2.0 * std::f64::consts::PI;
const ZETA_JOINT: f64 = 0.5;
const OMEGA_TASK: f64 = 2.0 * std::f64::consts::PI;
const ZETA_TASK: f64 = 0.7;
const KL: f64 = 75.0;
const KLP: f64 = 5.0;
const COULOMB_FRACTION: f64 = 0.03;
const BREAKAWAY_RATIO: f64 = 1.3;
const SPRING_ZETA: f64 = 0.05;
const NOISE_FRACTION: f64 = 0.0013;
const HOME_MARGIN: f64 = 0.4;
const HOME_SPAN: f64 = 1.5;
const HOME_CANDIDATES: usize = 4096;
const OMEGA_H_TARGET: f64 = 0.4;
const DT: f64 = 0.001;

/// What `pliant robot init` was asked.
#[derive(Debug, Clone)]
pub struct InitOptions {
    /// The URDF file.
    pub urdf: PathBuf,
    /// The package folder to write.
    pub out: PathBuf,
    /// Package name; default: from the URDF's robot name.
    pub name: Option<String>,
    /// End frame (a link name); default: the chain's last link.
    pub end_frame: Option<String>,
    /// Joints to hold fixed, (name, value rad or m).
    pub lock: Vec<(String, f64)>,
    /// Home pose, rad; default: searched.
    pub home: Option<Vec<f64>>,
    /// Overwrite an existing robot.toml.
    pub force: bool,
}

/// What was written and checked.
#[derive(Debug, Clone)]
pub struct InitReport {
    /// The package folder.
    pub dir: PathBuf,
    /// Package name.
    pub name: String,
    /// Driven joints.
    pub joints: Vec<String>,
    /// Joints locked (name, value), given or off the chain to the end frame.
    pub locked: Vec<(String, f64, &'static str)>,
    /// The end frame.
    pub end_frame: String,
    /// The home pose, rad.
    pub home: Vec<f64>,
    /// Fastest plant mode at home, rad/s, and the substeps chosen.
    pub omega_max: f64,
    /// Substeps per 1 ms period.
    pub substeps: u32,
    /// Friction observer static bound per joint, breakaway / (K_r K_l K_lp), rad.
    pub observer_bound: Vec<f64>,
}

/// Writes the package and validates it; nothing is written when a check
/// before writing fails.
pub fn init(opts: &InitOptions) -> Result<InitReport> {
    let urdf_name = opts
        .urdf
        .file_name()
        .and_then(|f| f.to_str())
        .map(str::to_string)
        .with_context(|| format!("{}: not a file name", opts.urdf.display()))?;
    let text = std::fs::read_to_string(&opts.urdf)
        .with_context(|| format!("{}: cannot read the URDF", opts.urdf.display()))?;
    let file = opts.urdf.display().to_string();
    let full = Model::from_urdf_str(&text).map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
    if full.nq() == 0 {
        bail!(
            "{file}: the URDF has no movable joint: accepted at least one revolute, continuous or prismatic joint"
        );
    }
    // Which joints drive the end frame: those on its support chain. Others
    // (fingers, a second branch) are locked; a branching tree without an
    // end frame has no answer to "which chain", so it is refused.
    let end_frame = match &opts.end_frame {
        Some(f) => {
            full.frame_id(f)
                .map_err(|e| anyhow::anyhow!("--end-frame {f:?}: {e}"))?;
            f.clone()
        }
        None => {
            if let Some(at) = full.branch() {
                bail!(
                    "{file}: the moving joints branch below link '{at}' and no end frame is named: accepted --end-frame LINK (the task frame; joints off its chain are then locked) or --lock JOINT=VALUE for the other branches"
                );
            }
            full.frames()[full.end_frame().0].name.clone()
        }
    };
    let mut locked: Vec<(String, f64, &'static str)> = Vec::new();
    for (name, value) in &opts.lock {
        let Some(i) = full.joint_index(name) else {
            bail!(
                "--lock {name}={value}: the URDF has no movable joint '{name}': accepted one of {}",
                names(&full).join(", ")
            );
        };
        let j = &full.joints()[i];
        if !(value.is_finite() && *value >= j.lower && *value <= j.upper) {
            bail!(
                "--lock {name}={value}: accepted {}..={} (the joint's limits)",
                j.lower,
                j.upper
            );
        }
        locked.push((name.clone(), *value, "given with --lock"));
    }
    let frame = full.frame_id(&end_frame)?;
    let chain = full.support(full.frames()[frame.0].body);
    for (i, j) in full.joints().iter().enumerate() {
        if !chain.contains(&i) && !locked.iter().any(|(n, _, _)| *n == j.name) {
            let v = 0.0_f64.clamp(j.lower, j.upper);
            locked.push((j.name.clone(), v, "not on the chain to the end frame"));
        }
    }
    let lock_list: Vec<(String, f64)> = locked.iter().map(|(n, v, _)| (n.clone(), *v)).collect();
    let mut model = Model::from_urdf_str_locked(&text, &lock_list)
        .map_err(|e| anyhow::anyhow!("{file}: {e}"))?;
    if model.nq() == 0 {
        bail!(
            "{file}: no joint is left to drive once {} are locked: accepted at least one",
            lock_list
                .iter()
                .map(|(n, _)| n.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if model.nq() > wire::MAX_JOINTS {
        bail!(
            "{file}: {} driven joints: accepted 1..={} (wire::MAX_JOINTS)",
            model.nq(),
            wire::MAX_JOINTS
        );
    }
    model.set_end_frame(&end_frame)?;
    let n = model.nq();
    for j in model.joints() {
        if j.effort.is_nan() || j.effort <= 0.0 {
            bail!(
                "{file}: joint '{}' has limit effort = {} Nm: accepted > 0 (robot init derives stiffness, gains and friction from it)",
                j.name,
                j.effort
            );
        }
    }
    let name = match &opts.name {
        Some(n) => n.clone(),
        None => package_name(model.name()),
    };

    let home = match &opts.home {
        Some(h) => {
            model.check_vector("--home", h)?;
            for (i, (q, j)) in h.iter().zip(model.joints()).enumerate() {
                if *q < j.lower || *q > j.upper {
                    bail!(
                        "--home[{i}] ({}) = {q} rad: accepted {}..={} (the joint's limits)",
                        j.name,
                        j.lower,
                        j.upper
                    );
                }
            }
            h.clone()
        }
        None => search_home(&model).with_context(|| format!("{file}: no home pose found"))?,
    };
    let q = JointVector::from_column_slice(&home);
    let mut data = Data::new(&model);
    let m: JointMatrix = crba(&model, &mut data, &q).clone();
    let effort: Vec<f64> = model.joints().iter().map(|j| j.effort).collect();
    let ks: Vec<f64> = effort
        .iter()
        .map(|t| sig(t / DEFLECTION_AT_RATED, 3))
        .collect();
    let b: Vec<f64> = ks
        .iter()
        .map(|k| sig(k / (OMEGA_MOTOR * OMEGA_MOTOR), 3))
        .collect();
    let kp: Vec<f64> = (0..n)
        .map(|i| sig((m[(i, i)] + b[i]) * OMEGA_JOINT * OMEGA_JOINT, 2))
        .collect();
    let kd: Vec<f64> = (0..n)
        .map(|i| sig(2.0 * ZETA_JOINT * (kp[i] * (m[(i, i)] + b[i])).sqrt(), 2))
        .collect();
    // Task-space inertia through the nominal motor (the law acts on M + B).
    let mut mb = m.clone();
    for i in 0..n {
        mb[(i, i)] += b[i];
    }
    forward_kinematics(&model, &mut data, &q);
    let mut jac = Jacobian::zeros(n);
    frame_jacobian(
        &model,
        &data,
        frame_of(&model, &end_frame),
        ReferenceFrame::LocalWorldAligned,
        &mut jac,
    );
    let mb_inv = mb
        .clone()
        .try_inverse()
        .context("M(q_home) + B is singular")?;
    let lambda_inv = &jac * mb_inv * jac.transpose();
    // Λ_ii of the 6×6 task inertia; for fewer than 6 joints (or a
    // singular direction) the inverse's diagonal 1/(Λ⁻¹)_ii is used, the
    // inertia felt along that one direction alone.
    let lambda_diag: Vec<f64> = match lambda_inv.try_inverse() {
        Some(l) if n >= 6 && l.iter().all(|v| v.is_finite()) => (0..6).map(|i| l[(i, i)]).collect(),
        // A direction the arm cannot move at all (Λ⁻¹_ii = 0) gets no
        // stiffness: nothing to be stiff with.
        _ => (0..6)
            .map(|i| {
                let d = lambda_inv[(i, i)];
                if d > 1e-9 { 1.0 / d } else { 0.0 }
            })
            .collect(),
    };
    let ktp: Vec<f64> = lambda_diag
        .iter()
        .map(|l| sig(l * OMEGA_TASK * OMEGA_TASK, 2))
        .collect();
    let ktd: Vec<f64> = (0..6)
        .map(|i| sig(2.0 * ZETA_TASK * (ktp[i] * lambda_diag[i]).sqrt(), 2))
        .collect();
    let coulomb: Vec<f64> = effort
        .iter()
        .map(|t| sig(COULOMB_FRACTION * t, 3))
        .collect();
    let breakaway: Vec<f64> = coulomb
        .iter()
        .map(|c| sig(BREAKAWAY_RATIO * c, 3))
        .collect();
    let viscous: Vec<f64> = model
        .joints()
        .iter()
        .zip(&coulomb)
        .map(|(j, c)| sig(c / if j.velocity > 0.0 { j.velocity } else { 1.0 }, 3))
        .collect();
    let damping: Vec<f64> = (0..n)
        .map(|i| sig(2.0 * SPRING_ZETA * (ks[i] * m[(i, i)]).sqrt(), 2))
        .collect();
    let noise: Vec<f64> = effort.iter().map(|t| sig(NOISE_FRACTION * t, 2)).collect();

    // Demo phases: a 0.2 rad step toward the side with more room, a 4 cm
    // move toward the base axis and down, a push of K_tp,x × 10 cm (twice
    // the Gen3's 5 cm, so that static friction, which holds back a fixed
    // share of the displacement, weighs half as much in the stiffness check).
    let joint_step: Vec<f64> = model
        .joints()
        .iter()
        .zip(&home)
        .map(|(j, h)| {
            let up = j.upper - h;
            let down = h - j.lower;
            if up.min(f64::MAX) >= down.min(f64::MAX) {
                if up >= 0.25 { 0.2 } else { 0.0 }
            } else if down >= 0.25 {
                -0.2
            } else {
                0.0
            }
        })
        .collect();
    let p_home = frame_placement(&model, &data, frame_of(&model, &end_frame))
        .translation
        .vector;
    let toward = |x: f64| if x > 0.0 { -0.04 } else { 0.04 };
    let task_move = [toward(p_home.x), toward(p_home.y), -0.04];
    // An arm that cannot move along x at all gets a 1 N push (and no
    // stiffness to measure it against).
    let push_force = if ktp[0] > 0.0 {
        sig(ktp[0] * 0.1, 2)
    } else {
        1.0
    };

    // Substeps: fastest mode of the plant as sim-plant checks it.
    let mut plant = sim_plant::PlantParams::defaults_merged(toml::Table::new())?;
    let joints_toml = (0..n)
        .map(|i| {
            let j = &model.joints()[i];
            let mut t = toml::Table::new();
            t.insert("name".into(), j.name.clone().into());
            for (k, v) in [
                ("rotor_inertia", b[i]),
                ("stiffness", ks[i]),
                ("damping", damping[i]),
                ("torque_constant", 1.0),
                ("current_limit", effort[i]),
                ("coulomb", coulomb[i]),
                ("breakaway", breakaway[i]),
                ("viscous", viscous[i]),
                ("stribeck_velocity", 0.02),
                ("stick_velocity", 0.001),
                ("position_resolution", 2.4e-5),
                ("velocity_resolution", 1.0e-4),
                ("torque_noise", noise[i]),
                ("torque_bias", 0.0),
            ] {
                t.insert(k.into(), v.into());
            }
            toml::Value::Table(t)
        })
        .collect::<Vec<_>>();
    plant.insert("joint".into(), toml::Value::Array(joints_toml));
    let params: sim_plant::PlantParams = plant.try_into()?;
    let stops: Vec<(f64, f64)> = model
        .joints()
        .iter()
        .map(|j| match j.kind {
            JointKind::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
            _ => (j.lower, j.upper),
        })
        .collect();
    let bv = JointVector::from_column_slice(&b);
    let omega_max = [JointVector::zeros(n), q.clone()]
        .iter()
        .map(|qq| sim_plant::max_natural_frequency(&model, &params, &stops, &bv, qq))
        .fold(0.0, f64::max);
    if !omega_max.is_finite() {
        bail!(
            "{file}: the plant's fastest mode is not finite (a link without mass or inertia on a driven joint?)"
        );
    }
    let substeps = ((omega_max * DT / OMEGA_H_TARGET).ceil() as u32).max(10);
    let observer_bound: Vec<f64> = (0..n).map(|i| breakaway[i] / (b[i] * KL * KLP)).collect();

    // Write, after every check that can fail without the files.
    if opts.out.join("robot.toml").exists() && !opts.force {
        bail!(
            "--out {}: a package is there already (robot.toml): accepted a new folder, or --force to overwrite",
            opts.out.display()
        );
    }
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("--out {}: cannot create the folder", opts.out.display()))?;
    let urdf_out = opts.out.join(&urdf_name);
    if std::fs::canonicalize(&opts.urdf).ok() != std::fs::canonicalize(&urdf_out).ok() {
        std::fs::write(&urdf_out, &text)
            .with_context(|| format!("cannot write {}", urdf_out.display()))?;
    }
    let d = Derived {
        name: &name,
        urdf_name: &urdf_name,
        source: &file,
        model: &model,
        end_frame: &end_frame,
        locked: &locked,
        home: &home,
        m: &m,
        lambda: &lambda_diag,
        ks: &ks,
        b: &b,
        kp: &kp,
        kd: &kd,
        ktp: &ktp,
        ktd: &ktd,
        coulomb: &coulomb,
        breakaway: &breakaway,
        viscous: &viscous,
        damping: &damping,
        noise: &noise,
        joint_step: &joint_step,
        task_move,
        push_force,
        omega_max,
        substeps,
    };
    std::fs::write(opts.out.join("robot.toml"), d.robot_toml())?;
    std::fs::write(opts.out.join("SOURCE.md"), d.source_md())?;

    // The written package through the loader `pliant up` uses.
    let pkg = robots::Package::from_dir(&opts.out)?;
    let checked = system::config::package_model(&pkg)?;
    system::config::package_config(&pkg, &checked)?;
    Ok(InitReport {
        dir: std::fs::canonicalize(&opts.out)?,
        name,
        joints: names(&model),
        locked,
        end_frame,
        home,
        omega_max,
        substeps,
        observer_bound,
    })
}

fn frame_of(model: &Model, name: &str) -> model::FrameId {
    model.frame_id(name).expect("the end frame was checked")
}

fn names(model: &Model) -> Vec<String> {
    model.joints().iter().map(|j| j.name.clone()).collect()
}

/// A namespace-safe name from the URDF's robot name.
fn package_name(urdf: &str) -> String {
    let s: String = urdf
        .to_ascii_lowercase()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .take(64)
        .collect();
    if s.is_empty() { "robot".into() } else { s }
}

/// `x` rounded to `digits` significant digits (the derivation is no more
/// precise than that, and the file reads better).
fn sig(x: f64, digits: i32) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let e = x.abs().log10().floor() as i32;
    let f = 10f64.powi(digits - 1 - e);
    (x * f).round() / f
}

/// Radical inverse of `i` in base `b` (the Halton sequence).
fn halton(mut i: usize, b: usize) -> f64 {
    let (mut f, mut r) = (1.0, 0.0);
    while i > 0 {
        f /= b as f64;
        r += f * (i % b) as f64;
        i /= b;
    }
    r
}

const PRIMES: [usize; 16] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53];

/// The home pose search of the module docs.
fn search_home(model: &Model) -> Result<Vec<f64>> {
    let n = model.nq();
    let mut data = Data::new(model);
    let frame = model.end_frame();
    let mut jac = Jacobian::zeros(n);
    let base_z = 0.0;
    let ranges: Vec<(f64, f64)> = model
        .joints()
        .iter()
        .map(|j| {
            let (lo, hi) = match j.kind {
                JointKind::Continuous => (-std::f64::consts::PI, std::f64::consts::PI),
                _ => (j.lower, j.upper),
            };
            let mid = 0.5 * (lo + hi);
            let half = (0.5 * (hi - lo) - HOME_MARGIN).clamp(0.0, HOME_SPAN);
            (mid - half, mid + half)
        })
        .collect();
    let mut best: Option<(f64, Vec<f64>)> = None;
    for k in 1..=HOME_CANDIDATES {
        let q: Vec<f64> = (0..n)
            .map(|i| {
                let (lo, hi) = ranges[i];
                lo + (hi - lo) * halton(k, PRIMES[i % PRIMES.len()])
            })
            .collect();
        let qv = JointVector::from_column_slice(&q);
        forward_kinematics(model, &mut data, &qv);
        let p = frame_placement(model, &data, frame).translation.vector;
        if p.z <= base_z + 0.05 {
            continue;
        }
        let g = gravity(model, &mut data, &qv).clone();
        if (0..n).any(|i| g[i].abs() > 0.5 * model.joints()[i].effort) {
            continue;
        }
        forward_kinematics(model, &mut data, &qv);
        frame_jacobian(
            model,
            &data,
            frame,
            ReferenceFrame::LocalWorldAligned,
            &mut jac,
        );
        // Volume of the velocity ellipsoid: √det(J Jᵀ) for a redundant
        // arm, √det(Jᵀ J) (the product of the singular values) otherwise.
        let w = if n > 6 {
            (&jac * jac.transpose()).determinant()
        } else {
            (jac.transpose() * &jac).determinant()
        };
        let w = w.max(0.0).sqrt();
        if best.as_ref().is_none_or(|(bw, _)| w > *bw) {
            best = Some((w, q));
        }
    }
    match best {
        Some((w, q)) if w > 1e-6 => Ok(q.iter().map(|v| sig(*v, 3)).collect()),
        _ => bail!(
            "none of {HOME_CANDIDATES} poses inside the limits has the end frame above the base, gravity within half the effort limits and a non-singular Jacobian: accepted --home Q"
        ),
    }
}

/// Every derived value, for writing.
struct Derived<'a> {
    name: &'a str,
    urdf_name: &'a str,
    source: &'a str,
    model: &'a Model,
    end_frame: &'a str,
    locked: &'a [(String, f64, &'static str)],
    home: &'a [f64],
    m: &'a JointMatrix,
    lambda: &'a [f64],
    ks: &'a [f64],
    b: &'a [f64],
    kp: &'a [f64],
    kd: &'a [f64],
    ktp: &'a [f64],
    ktd: &'a [f64],
    coulomb: &'a [f64],
    breakaway: &'a [f64],
    viscous: &'a [f64],
    damping: &'a [f64],
    noise: &'a [f64],
    joint_step: &'a [f64],
    task_move: [f64; 3],
    push_force: f64,
    omega_max: f64,
    substeps: u32,
}

fn list(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(", ")
    )
}

/// A TOML float (always with a decimal point or exponent).
fn num(x: f64) -> String {
    let s = format!("{x}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") {
        s
    } else {
        format!("{s}.0")
    }
}

impl Derived<'_> {
    fn robot_toml(&self) -> String {
        let n = self.model.nq();
        let mut s = String::new();
        let effort: Vec<f64> = self.model.joints().iter().map(|j| j.effort).collect();
        let mii: Vec<f64> = (0..n).map(|i| sig(self.m[(i, i)], 3)).collect();
        let _ = writeln!(
            s,
            "# Pliant robot package written by `pliant robot init {}`.\n\
             # Every value below is derived from the URDF by the formula in its comment\n\
             # (defaults to start from, not identified figures: replace them with your\n\
             # arm's). Joints: {}. SI units throughout.\n",
            self.source,
            names(self.model).join(", ")
        );
        let _ = writeln!(
            s,
            "[robot]\nname = {:?}\nurdf = {:?}",
            self.name, self.urdf_name
        );
        let _ = writeln!(
            s,
            "# Task-space frame and the frame pushes act on.\nend_frame = {:?}",
            self.end_frame
        );
        if !self.locked.is_empty() {
            for (n, v, why) in self.locked {
                let _ = writeln!(s, "# locked: {n} at {v} ({why})");
            }
            let _ = writeln!(
                s,
                "locked = {{ {} }}",
                self.locked
                    .iter()
                    .map(|(n, v, _)| format!("{} = {}", toml_key(n), num(*v)))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        let _ = writeln!(
            s,
            "# Home pose, rad: of {HOME_CANDIDATES} poses inside the limits ({HOME_MARGIN} rad margin),\n\
             # the one with the largest manipulability sqrt(det(J J^T)) (J^T J for <= 6 joints)\n\
             # whose end frame is\n\
             # above the base and whose gravity torque is at most half of each effort limit.\n\
             home = {}\n",
            list(self.home)
        );
        let _ = writeln!(
            s,
            "[demo]\n# rad: 0.2 toward the side of each joint's range with more room from home.\n\
             joint_step = {}\n\
             # m, world axes: 4 cm toward the base axis and 4 cm down from the home pose.\n\
             task_move = {}\n\
             # N along world x: ktp_x ({} N/m) x 10 cm.\n\
             push_force = {}\n\
             # rad, + on even and - on odd joints.\nobserver_step = 0.1\n",
            list(self.joint_step),
            list(&self.task_move),
            num(self.ktp[0]),
            num(self.push_force)
        );
        let _ = writeln!(
            s,
            "[controller]\ndt = {}\n\n[controller.gains]\n\
             # M_ii(q_home), kg m^2 (the joint-space mass matrix at home): {}\n\
             # K_p = (M_ii + K_r) w_j^2, w_j = 2 pi 1 Hz, Nm/rad.\nkp = {}\n\
             # K_d = 2 zeta sqrt(K_p (M_ii + K_r)), zeta = {ZETA_JOINT}, Nm s/rad.\nkd = {}\n\
             # K_s = plant stiffness, Nm/rad.\nks = {}\n\
             # K_r = plant rotor_inertia, kg m^2.\nkr = {}\n\
             # K_l, K_lp, 1/s: the Gen3's observer rates.\nkl = {}\nklp = {}\n\
             # Lambda_ii of the task inertia (J (M + K_r)^-1 J^T)^-1 at home: {}\n\
             # K_tp = Lambda_ii w_t^2, w_t = 2 pi 1 Hz: N/m (x y z), Nm/rad (rotation).\nktp = {}\n\
             # K_td = 2 zeta sqrt(K_tp Lambda_ii), zeta = {ZETA_TASK}.\nktd = {}\n",
            num(DT),
            list(&mii),
            list(self.kp),
            list(self.kd),
            list(self.ks),
            list(self.b),
            list(&vec![KL; n]),
            list(&vec![KLP; n]),
            list(&self.lambda.iter().map(|v| sig(*v, 3)).collect::<Vec<_>>()),
            list(self.ktp),
            list(self.ktd),
        );
        let _ = writeln!(
            s,
            "[plant]\n\
             # Fastest mode of the plant (springs, end stops, M(q)) at q = 0 and at home:\n\
             # w_max = {:.0} rad/s; substeps = the smallest >= 10 with w_max dt / substeps <= {OMEGA_H_TARGET}.\n\
             substeps = {}\n",
            self.omega_max, self.substeps
        );
        for (i, j) in self.model.joints().iter().enumerate() {
            let _ = writeln!(
                s,
                "[[plant.joint]]\nname = {:?}\n\
                 # B = K_s / w_m^2, w_m = {OMEGA_MOTOR} rad/s (motor mode at 20 Hz).\nrotor_inertia = {}\n\
                 # K_s = effort / {DEFLECTION_AT_RATED} rad = {} Nm / {DEFLECTION_AT_RATED} rad.\nstiffness = {}\n\
                 # D_s = 2 x {SPRING_ZETA} sqrt(K_s M_ii).\ndamping = {}\n\
                 # Torque-commanded: 1 Nm per unit, the limit = the effort limit.\ntorque_constant = 1.0\ncurrent_limit = {}\n\
                 # Coulomb = {COULOMB_FRACTION} x effort; breakaway = {BREAKAWAY_RATIO} x Coulomb; viscous = Coulomb / velocity limit ({} rad/s).\n\
                 coulomb = {}\nbreakaway = {}\nviscous = {}\nstribeck_velocity = 0.02\nstick_velocity = 0.001\n\
                 # The Gen3's encoder figures; torque noise = {NOISE_FRACTION} x effort.\n\
                 position_resolution = 2.4e-5\nvelocity_resolution = 1.0e-4\ntorque_noise = {}\ntorque_bias = 0.0\n",
                j.name,
                num(self.b[i]),
                num(effort[i]),
                num(self.ks[i]),
                num(self.damping[i]),
                num(effort[i]),
                num(j.velocity),
                num(self.coulomb[i]),
                num(self.breakaway[i]),
                num(self.viscous[i]),
                num(self.noise[i]),
            );
        }
        let _ = writeln!(
            s,
            "[hal]\n# Torque-commanded (1 Nm per unit, limit = the URDF effort): put your\n\
             # drives' torque constants (Nm/A) and current limits (A) here.\n\
             torque_constant = {}\ncurrent_limit = {}",
            list(&vec![1.0; n]),
            list(&effort)
        );
        s
    }

    fn source_md(&self) -> String {
        format!(
            "# {}: where each figure comes from\n\n\
             `{}` is the URDF given to `pliant robot init` ({}): kinematics, inertias\n\
             and limits are that file's. Every other value of `robot.toml` is derived\n\
             from it by the formula in the comment beside the value (see `pliant robot\n\
             init --help`); they are defaults to start from, not identified figures.\n",
            self.name, self.urdf_name, self.source
        )
    }
}

/// A TOML key, quoted when it is not bare.
fn toml_key(k: &str) -> String {
    if !k.is_empty()
        && k.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
    {
        k.to_string()
    } else {
        format!("{k:?}")
    }
}

/// Parses `JOINT=VALUE` of `--lock`.
pub fn parse_lock(s: &str) -> Result<(String, f64), String> {
    let (n, v) = s
        .split_once('=')
        .ok_or_else(|| format!("--lock {s}: accepted JOINT=VALUE (rad or m)"))?;
    let v: f64 = v
        .trim()
        .parse()
        .map_err(|_| format!("--lock {s}: value {v:?} is not a number (rad or m)"))?;
    Ok((n.trim().to_string(), v))
}
