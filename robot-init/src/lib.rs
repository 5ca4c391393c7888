//! URDF to robot package, the library behind `pliant robot init URDF --out
//! DIR`: a robot package from any serial-chain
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
//! | K_td (6×6) | every joint-space mode of the task law at home damped at ζ = 0.7: J⁺ᵀ D_q J⁺, D_q = 2 ζ A^½ (A^-½ Jᵀ K_tp J A^-½)^½ A^½, A = M + B (a diagonal 2 ζ √(K_tp Λ_ii) left the SO-101's least damped mode, 0.22 Hz, at ζ 0.16) |
//! | Coulomb friction | 3 % of τ_i; breakaway = Coulomb (no Stribeck dip: identify it); viscous Coulomb / v_i |
//! | spring damping D_s | 2 · 0.05 √(K_s M_ii) (5 % of critical on the joint mode) |
//! | torque noise | 0.13 % of τ_i (the Gen3's 0.05 Nm at 39 Nm) |
//! | substeps | the smallest ≥ 10 with ω_max · dt / substeps ≤ 0.4 (the plant accepts ≤ 0.5) |
//!
//! The home pose is searched, not guessed: of 4096 candidate poses (a
//! Halton sequence over each joint's range less a 0.4 rad margin, at most
//! ±1.5 rad from the range's middle), the one with the largest
//! manipulability (√det(J Jᵀ), or √det(Jᵀ J) for 6 joints or fewer) whose end frame lies above the base and whose
//! gravity torque is at most half of every effort limit.
//!
//! [`init`] writes the package and hands it to a check the caller gives
//! (`pliant robot init` passes the loader `pliant up` uses, from the
//! `system` crate), so this crate needs nothing above the model and the
//! plant.

mod chain;
mod derive;
mod home;
mod spheres;
mod text;

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use model::Model;

/// Stated constants of the derivation (see the crate docs).
pub(crate) const DEFLECTION_AT_RATED: f64 = 0.01;
pub(crate) const OMEGA_MOTOR: f64 = 125.0;
pub(crate) const OMEGA_JOINT: f64 = 2.0 * std::f64::consts::PI;
pub(crate) const ZETA_JOINT: f64 = 0.5;
pub(crate) const OMEGA_TASK: f64 = 2.0 * std::f64::consts::PI;
pub(crate) const ZETA_TASK: f64 = 0.7;
pub(crate) const KL: f64 = 75.0;
pub(crate) const KLP: f64 = 5.0;
pub(crate) const COULOMB_FRACTION: f64 = 0.03;
/// Breakaway over Coulomb: 1, no Stribeck dip. A dip (breakaway above the
/// Coulomb level, the Gen3's 1.3) makes friction fall as a joint starts to
/// move, and a joint that creeps, as one does while the arm slides along a
/// surface, then sticks and slips at the friction observer's rate: on the
/// SO-101 (0.39 Nm breakaway against 0.3 Nm Coulomb on a 3 Nm/rad joint)
/// the shoulder's slips hopped the wrist off a table it pressed on with
/// 0.8 N. How deep an arm's dip is can only be identified; the derivation
/// does not guess one (the Panda's identified friction, Gaz et al., has
/// none either).
pub(crate) const BREAKAWAY_RATIO: f64 = 1.0;
pub(crate) const SPRING_ZETA: f64 = 0.05;
pub(crate) const NOISE_FRACTION: f64 = 0.0013;
pub(crate) const HOME_MARGIN: f64 = 0.4;
pub(crate) const HOME_SPAN: f64 = 1.5;
pub(crate) const HOME_CANDIDATES: usize = 4096;
pub(crate) const OMEGA_H_TARGET: f64 = 0.4;
pub(crate) const DT: f64 = 0.001;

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

/// Derives the package, writes it and hands it to `check`; nothing is
/// written when a check before writing fails.
pub fn init(
    opts: &InitOptions,
    check: impl FnOnce(&robots::Package) -> Result<()>,
) -> Result<InitReport> {
    let src = chain::Source::read(&opts.urdf)?;
    let arm = chain::Arm::of(&src, opts)?;
    let home = home::home_pose(&arm.model, opts.home.as_deref(), &src.file)?;
    let d = derive::Derived::new(&src, arm, home)?;
    write(opts, &src, &d)?;
    let pkg = robots::Package::from_dir(&opts.out)?;
    check(&pkg)?;
    Ok(InitReport {
        dir: std::fs::canonicalize(&opts.out)?,
        name: d.name.clone(),
        joints: names(&d.model),
        locked: d.locked.clone(),
        end_frame: d.end_frame.clone(),
        home: d.home.clone(),
        omega_max: d.omega_max,
        substeps: d.substeps,
        observer_bound: d.observer_bound.clone(),
    })
}

/// Writes the URDF (unless it is there already), robot.toml and SOURCE.md.
fn write(opts: &InitOptions, src: &chain::Source, d: &derive::Derived) -> Result<()> {
    if opts.out.join("robot.toml").exists() && !opts.force {
        bail!(
            "--out {}: a package is there already (robot.toml): accepted a new folder, or --force to overwrite",
            opts.out.display()
        );
    }
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("--out {}: cannot create the folder", opts.out.display()))?;
    let urdf_out = opts.out.join(&src.urdf_name);
    if std::fs::canonicalize(&opts.urdf).ok() != std::fs::canonicalize(&urdf_out).ok() {
        std::fs::write(&urdf_out, &src.text)
            .with_context(|| format!("cannot write {}", urdf_out.display()))?;
    }
    std::fs::write(opts.out.join("robot.toml"), d.robot_toml())?;
    std::fs::write(opts.out.join("SOURCE.md"), d.source_md())?;
    Ok(())
}

pub(crate) fn frame_of(model: &Model, name: &str) -> model::FrameId {
    model.frame_id(name).expect("the end frame was checked")
}

pub(crate) fn names(model: &Model) -> Vec<String> {
    model.joints().iter().map(|j| j.name.clone()).collect()
}

/// A namespace-safe name from the URDF's robot name.
pub(crate) fn package_name(urdf: &str) -> String {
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
pub(crate) fn sig(x: f64, digits: i32) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let e = x.abs().log10().floor() as i32;
    let f = 10f64.powi(digits - 1 - e);
    (x * f).round() / f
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_rounded_to_significant_digits() {
        assert_eq!(sig(1234.5, 2), 1200.0);
        assert_eq!(sig(0.0012345, 3), 0.00123);
        assert_eq!(sig(-87.0 / 0.01, 3), -8700.0);
        assert_eq!(sig(0.0, 3), 0.0);
        assert!(sig(f64::NAN, 3).is_nan());
    }

    #[test]
    fn package_names_are_namespace_safe() {
        assert_eq!(package_name("Franka Panda!"), "franka_panda_");
        assert_eq!(package_name("gen3-7dof"), "gen3-7dof");
        assert_eq!(package_name(""), "robot");
        assert_eq!(package_name(&"x".repeat(100)).len(), 64);
    }

    #[test]
    fn lock_takes_joint_equals_value() {
        assert_eq!(parse_lock(" finger = 0.02 "), Ok(("finger".into(), 0.02)));
        let e = parse_lock("finger").unwrap_err();
        assert!(e.contains("accepted JOINT=VALUE"), "{e}");
        let e = parse_lock("finger=wide").unwrap_err();
        assert!(e.contains("\"wide\" is not a number"), "{e}");
    }
}
