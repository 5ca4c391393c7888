//! Every value of the package from the model at the home pose, by the
//! formulas of the crate docs.

use anyhow::{Context, Result, bail};
use model::math::{Jacobian, JointMatrix, JointVector};
use model::{
    Data, JointKind, Model, ReferenceFrame, crba, forward_kinematics, frame_jacobian,
    frame_placement,
};

use crate::chain::{Arm, Source};
use crate::{
    BREAKAWAY_RATIO, COULOMB_FRACTION, DEFLECTION_AT_RATED, DT, KL, KLP, NOISE_FRACTION,
    OMEGA_H_TARGET, OMEGA_JOINT, OMEGA_MOTOR, OMEGA_TASK, SPRING_ZETA, ZETA_JOINT, ZETA_TASK,
    frame_of, sig,
};

/// Every derived value, for writing; per driven joint unless said.
pub(crate) struct Derived {
    pub name: String,
    pub urdf_name: String,
    /// The URDF's path as given.
    pub source: String,
    pub model: Model,
    pub end_frame: String,
    pub locked: Vec<(String, f64, &'static str)>,
    /// rad.
    pub home: Vec<f64>,
    /// M(q_home), kg m².
    pub m: JointMatrix,
    /// Λ_ii, the task inertia's diagonal (x, y, z, rx, ry, rz).
    pub lambda: Vec<f64>,
    /// K_s, Nm/rad.
    pub ks: Vec<f64>,
    /// B, kg m².
    pub b: Vec<f64>,
    pub kp: Vec<f64>,
    pub kd: Vec<f64>,
    pub ktp: Vec<f64>,
    /// K_td, 6×6 rows (translation then rotation), N s/m and Nm s/rad.
    pub ktd: Vec<Vec<f64>>,
    /// The task law's least damped joint-space mode at home with a
    /// diagonal K_td = 2 ζ √(K_tp Λ_ii) instead: (rad/s, damping ratio).
    pub diagonal_least_damped: (f64, f64),
    /// Nm.
    pub coulomb: Vec<f64>,
    /// Nm.
    pub breakaway: Vec<f64>,
    /// Nm s/rad.
    pub viscous: Vec<f64>,
    /// D_s, Nm s/rad.
    pub damping: Vec<f64>,
    /// Nm.
    pub noise: Vec<f64>,
    /// The demo's joint step, rad.
    pub joint_step: Vec<f64>,
    /// The demo's task move, m (base frame).
    pub task_move: [f64; 3],
    /// The demo's push, N.
    pub push_force: f64,
    /// The plant's fastest mode, rad/s.
    pub omega_max: f64,
    /// Substeps per period.
    pub substeps: u32,
    /// Friction observer static bound, breakaway / (B K_l K_lp), rad.
    pub observer_bound: Vec<f64>,
    /// The links' contact spheres.
    pub spheres: Vec<sim_plant::scene::ContactSphere>,
    /// Where they came from, in words.
    pub spheres_from: String,
}

impl Derived {
    pub(crate) fn new(src: &Source, arm: Arm, home: Vec<f64>) -> Result<Self> {
        let Arm {
            model,
            end_frame,
            locked,
            name,
        } = arm;
        let n = model.nq();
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
        let (a, jac) = inertia_and_jacobian(&model, &mut data, &q, &m, &b, &end_frame);
        let lambda = task_inertia(&a, &jac)?;
        let ktp: Vec<f64> = lambda
            .iter()
            .map(|l| sig(l * OMEGA_TASK * OMEGA_TASK, 2))
            .collect();
        let diagonal: Vec<f64> = (0..6)
            .map(|i| 2.0 * ZETA_TASK * (ktp[i] * lambda[i]).sqrt())
            .collect();
        let (ktd, diagonal_least_damped) = task_damping(&a, &jac, &ktp, &diagonal)?;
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
        let (joint_step, task_move) = demo_moves(&model, &data, &home, &end_frame);
        // An arm that cannot move along x at all gets a 1 N push (and no
        // stiffness to measure it against).
        let push_force = if ktp[0] > 0.0 {
            sig(ktp[0] * 0.1, 2)
        } else {
            1.0
        };
        let (spheres, spheres_from) = crate::spheres::contact_spheres(&model, &src.text);
        let mut d = Self {
            spheres,
            spheres_from,
            name,
            urdf_name: src.urdf_name.clone(),
            source: src.file.clone(),
            model,
            end_frame,
            locked,
            home,
            m,
            lambda,
            ks,
            b,
            kp,
            kd,
            ktp,
            ktd,
            diagonal_least_damped,
            coulomb,
            breakaway,
            viscous,
            damping,
            noise,
            joint_step,
            task_move,
            push_force,
            omega_max: 0.0,
            substeps: 0,
            observer_bound: Vec::new(),
        };
        d.omega_max = d.fastest_mode(&q, &effort, &src.file)?;
        d.substeps = ((d.omega_max * DT / OMEGA_H_TARGET).ceil() as u32).max(10);
        d.observer_bound = (0..n)
            .map(|i| d.breakaway[i] / (d.b[i] * KL * KLP))
            .collect();
        Ok(d)
    }

    /// The fastest mode of the plant as sim-plant checks it, at zero and at
    /// home, rad/s.
    fn fastest_mode(&self, q: &JointVector, effort: &[f64], file: &str) -> Result<f64> {
        let (model, n) = (&self.model, self.model.nq());
        let mut plant = sim_plant::PlantParams::defaults_merged(toml::Table::new())?;
        let joints_toml = (0..n)
            .map(|i| {
                let j = &model.joints()[i];
                let mut t = toml::Table::new();
                t.insert("name".into(), j.name.clone().into());
                for (k, v) in [
                    ("rotor_inertia", self.b[i]),
                    ("stiffness", self.ks[i]),
                    ("damping", self.damping[i]),
                    ("torque_constant", 1.0),
                    ("current_limit", effort[i]),
                    ("coulomb", self.coulomb[i]),
                    ("breakaway", self.breakaway[i]),
                    ("viscous", self.viscous[i]),
                    ("stribeck_velocity", 0.02),
                    ("stick_velocity", 0.001),
                    ("position_resolution", 2.4e-5),
                    ("velocity_resolution", 1.0e-4),
                    ("torque_noise", self.noise[i]),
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
        let bv = JointVector::from_column_slice(&self.b);
        let omega_max = [JointVector::zeros(n), q.clone()]
            .iter()
            .map(|qq| sim_plant::max_natural_frequency(model, &params, &stops, &bv, qq, None))
            .fold(0.0, f64::max);
        if !omega_max.is_finite() {
            bail!(
                "{file}: the plant's fastest mode is not finite (a link without mass or inertia on a driven joint?)"
            );
        }
        Ok(omega_max)
    }
}

/// Λ_ii of the 6×6 task inertia through the nominal motor (the law acts on
/// M + B), x, y, z, rx, ry, rz.
/// A matrix as rows.
type Rows = Vec<Vec<f64>>;

/// K_td that damps every joint-space mode of the task law at home at
/// ζ = [`ZETA_TASK`]: with A = M + B and K_q = Jᵀ K_tp J (the law's
/// stiffness in joint space, N m/rad), D_q = 2 ζ A^½ (A^-½ K_q A^-½)^½ A^½
/// (each mode of A q̈ + D_q q̇ + K_q q = 0 then has ratio ζ) and
/// K_td = J⁺ᵀ D_q J⁺ (J⁺ the pseudo-inverse: Jᵀ K_td J = D_q, since D_q
/// is zero where J is). A diagonal 2 ζ √(K_tp,ii Λ_ii) damps each task
/// axis alone and leaves the modes that move several (an arm of fewer
/// than 6 joints above all) under-damped: the SO-101's least damped, 0.22 Hz,
/// at ζ = 0.16, overshot every pose goal by a fifth and was still moving
/// 3 s later. An arm of fewer than 6 joints cannot move along some task
/// twists: there K_td gets its own smallest damping, which acts on
/// nothing at home and keeps the matrix definite once rounded.
///
/// Returns the rows (3 significant digits, or more where fewer would
/// leave the matrix indefinite) and, for the note, the least damped mode's
/// (ω rad/s, ζ) under the diagonal `diagonal` instead.
fn task_damping(
    a: &JointMatrix,
    jac: &Jacobian,
    ktp: &[f64],
    diagonal: &[f64],
) -> Result<(Rows, (f64, f64))> {
    use nalgebra::{DMatrix, Matrix6, Vector6};
    let n = a.nrows();
    let j = DMatrix::from_iterator(6, n, jac.iter().cloned());
    let k = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(ktp));
    let kq = j.transpose() * &k * &j;
    let root = |s: &DMatrix<f64>, f: fn(f64) -> f64| {
        let e = s.clone().symmetric_eigen();
        &e.eigenvectors * DMatrix::from_diagonal(&e.eigenvalues.map(f)) * e.eigenvectors.transpose()
    };
    let a_half = root(a, |v| v.sqrt());
    let a_half_inv = root(a, |v| 1.0 / v.sqrt());
    let inner = &a_half_inv * &kq * &a_half_inv;
    let dq = &a_half * root(&inner, |v| v.max(0.0).sqrt()) * &a_half * (2.0 * ZETA_TASK);
    let j_pinv = j
        .clone()
        .pseudo_inverse(1e-12)
        .map_err(|e| anyhow::anyhow!("the end frame's Jacobian at home: {e}"))?;
    let d = j_pinv.transpose() * dq * &j_pinv;
    let mut d6 = Matrix6::from_iterator(d.iter().cloned());
    d6 = (d6 + d6.transpose()) * 0.5;
    // The twists the arm cannot make: J Jᵀ's null space.
    let jj = Matrix6::from_iterator((&j * j.transpose()).iter().cloned());
    let e = jj.symmetric_eigen();
    let top = e.eigenvalues.max();
    let de = d6.symmetric_eigen();
    let smallest = de
        .eigenvalues
        .iter()
        .copied()
        .filter(|v| *v > 1e-9 * de.eigenvalues.max())
        .fold(f64::INFINITY, f64::min);
    for (i, ev) in e.eigenvalues.iter().enumerate() {
        if *ev < 1e-9 * top {
            let v: Vector6<f64> = e.eigenvectors.column(i).into();
            d6 += v * v.transpose() * smallest;
        }
    }
    let rows = (3..=12)
        .map(|digits| {
            (0..6)
                .map(|r| {
                    (0..6)
                        .map(|c| sig(d6[(r, c)], digits))
                        .collect::<Vec<f64>>()
                })
                .collect::<Vec<_>>()
        })
        .find(|rows| {
            let m = Matrix6::from_fn(|r, c| rows[r][c]);
            m.symmetric_eigenvalues().min() > 0.0
        })
        .context("K_td at home is not definite")?;
    // The least damped mode under the diagonal damping, for the note.
    let dd = j.transpose()
        * DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(diagonal))
        * &j;
    let least_damped = modes(a, &kq, &dd)?
        .into_iter()
        .fold(
            (0.0, f64::INFINITY),
            |best, m| if m.1 < best.1 { m } else { best },
        );
    Ok((rows, least_damped))
}

/// (ω rad/s, ζ) of every mode of A q̈ + D_q q̇ + K_q q = 0 (joint space,
/// n×n each) but those of zero stiffness (an arm of more than 6 joints
/// has null-space modes the task law leaves alone).
fn modes(a: &JointMatrix, kq: &JointMatrix, dq: &JointMatrix) -> Result<Vec<(f64, f64)>> {
    let n = a.nrows();
    let a_inv = a
        .clone()
        .try_inverse()
        .context("M(q_home) + B is singular")?;
    let mut sys = JointMatrix::zeros(2 * n, 2 * n);
    sys.view_mut((0, n), (n, n)).fill_with_identity();
    sys.view_mut((n, 0), (n, n)).copy_from(&(-(&a_inv * kq)));
    sys.view_mut((n, n), (n, n)).copy_from(&(-(&a_inv * dq)));
    Ok(sys
        .complex_eigenvalues()
        .iter()
        .filter(|l| l.norm() > 1e-3)
        .map(|l| (l.norm(), -l.re / l.norm()))
        .collect())
}

/// A = M(q) + B (joint-space inertia with the rotors, kg m²) and the end
/// frame's 6×n Jacobian at `q`, world-aligned.
fn inertia_and_jacobian(
    model: &Model,
    data: &mut Data,
    q: &JointVector,
    m: &JointMatrix,
    b: &[f64],
    end_frame: &str,
) -> (JointMatrix, Jacobian) {
    let mut a = m.clone();
    for (i, bi) in b.iter().enumerate() {
        a[(i, i)] += bi;
    }
    forward_kinematics(model, data, q);
    let mut jac = Jacobian::zeros(model.nq());
    frame_jacobian(
        model,
        data,
        frame_of(model, end_frame),
        ReferenceFrame::LocalWorldAligned,
        &mut jac,
    );
    (a, jac)
}

/// Λ_ii of Λ = (J A⁻¹ Jᵀ)⁻¹, A = M + B (see [`inertia_and_jacobian`]).
fn task_inertia(mb: &JointMatrix, jac: &Jacobian) -> Result<Vec<f64>> {
    let n = mb.nrows();
    let mb_inv = mb
        .clone()
        .try_inverse()
        .context("M(q_home) + B is singular")?;
    let lambda_inv = jac * mb_inv * jac.transpose();
    // For fewer than 6 joints (or a singular direction) the inverse's
    // diagonal 1/(Λ⁻¹)_ii is used, the inertia felt along that one
    // direction alone.
    Ok(match lambda_inv.try_inverse() {
        Some(l) if n >= 6 && l.iter().all(|v| v.is_finite()) => (0..6).map(|i| l[(i, i)]).collect(),
        // A direction the arm cannot move at all (Λ⁻¹_ii = 0) gets no
        // stiffness: nothing to be stiff with.
        _ => (0..6)
            .map(|i| {
                let d = lambda_inv[(i, i)];
                if d > 1e-9 { 1.0 / d } else { 0.0 }
            })
            .collect(),
    })
}

/// The demo's phases: a 0.2 rad step toward the side with more room, a
/// 4 cm move toward the base axis and down (the push is K_tp,x × 10 cm,
/// twice the Gen3's 5 cm, so that static friction, which holds back a
/// fixed share of the displacement, weighs half as much in the stiffness
/// check). `data` holds the kinematics at home.
fn demo_moves(model: &Model, data: &Data, home: &[f64], end_frame: &str) -> (Vec<f64>, [f64; 3]) {
    let joint_step: Vec<f64> = model
        .joints()
        .iter()
        .zip(home)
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
    let p_home = frame_placement(model, data, frame_of(model, end_frame))
        .translation
        .vector;
    let toward = |x: f64| if x > 0.0 { -0.04 } else { 0.04 };
    (joint_step, [toward(p_home.x), toward(p_home.y), -0.04])
}

/// The task law's damping as the package file gives it: every
/// joint-space mode of the task law at the home pose at ζ = 0.7, for an
/// arm of fewer joints than task axes (the SO-101, 5) and one of more (the
/// iiwa 14, 7), read back from the file as `pliant up` reads it.
#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};

    use model::Model;
    use nalgebra::DMatrix;

    fn fixture(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../tests/fixtures/urdf")
            .join(name)
    }

    /// A TOML number list as f64s.
    fn floats(v: &toml::Value) -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_float().unwrap())
            .collect()
    }

    /// (ω rad/s, ζ) of every mode of the task law linearised at home,
    /// A q̈ + Jᵀ K_td J q̇ + Jᵀ K_tp J q = 0 with A = M(q_home) + K_r, whose
    /// stiffness is not zero (an arm of more than 6 joints has null-space
    /// modes the task law leaves alone).
    fn task_modes(urdf: &str, extra_end_frame: Option<&str>) -> (Vec<(f64, f64)>, String) {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("pkg");
        let opts = crate::InitOptions {
            urdf: fixture(urdf),
            out: out.clone(),
            name: None,
            end_frame: extra_end_frame.map(str::to_string),
            lock: Vec::new(),
            home: None,
            force: false,
        };
        crate::init(&opts, |_| Ok(())).unwrap();
        let text = std::fs::read_to_string(out.join("robot.toml")).unwrap();
        let pkg = robots::Package::from_dir(&out).unwrap();
        let model = Model::from_package(&pkg).unwrap();
        let t: toml::Table = text.parse().unwrap();
        let gains = &t["controller"]["gains"];
        let ktp = floats(&gains["ktp"]);
        let ktd: Vec<Vec<f64>> = gains["ktd"]
            .as_array()
            .unwrap()
            .iter()
            .map(floats)
            .collect();
        let kr = floats(&gains["kr"]);
        let q = model::math::JointVector::from_column_slice(&pkg.robot.home);
        let mut data = model::Data::new(&model);
        let m = model::crba(&model, &mut data, &q).clone();
        let end = &model.frames()[model.end_frame().0].name;
        let (a, jac) = super::inertia_and_jacobian(&model, &mut data, &q, &m, &kr, end);
        let j = DMatrix::from_iterator(6, model.nq(), jac.iter().cloned());
        let k = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(ktp));
        let d = DMatrix::from_fn(6, 6, |r, c| ktd[r][c]);
        let kq = j.transpose() * &k * &j;
        let dq = j.transpose() * &d * &j;
        let modes = super::modes(&a, &kq, &dq).unwrap();
        (modes, text)
    }

    fn assert_damped(modes: &[(f64, f64)], text: &str) {
        assert!(!modes.is_empty());
        for (w, zeta) in modes {
            // 3 significant digits in the file: ζ within 1 %.
            assert!(
                (zeta - 0.7).abs() < 0.007,
                "a mode at {w:.3} rad/s has zeta {zeta:.4}: {modes:?}\n{text}"
            );
        }
    }

    /// The SO-101's least damped mode, 0.22 Hz, had ζ 0.16 with a diagonal K_td;
    /// the file says so beside the matrix that damps it at 0.7.
    #[test]
    fn every_task_mode_of_a_five_joint_arm_is_damped_at_0_7() {
        let (modes, text) = task_modes("so101.urdf", Some("gripper_frame_link"));
        assert_eq!(modes.len(), 10, "{modes:?}");
        assert_damped(&modes, &text);
        assert!(
            text.contains("would leave its least damped mode (0.22 Hz) at zeta 0.16"),
            "{text}"
        );
    }

    #[test]
    fn every_task_mode_of_a_seven_joint_arm_is_damped_at_0_7() {
        let (modes, text) = task_modes("iiwa14.urdf", None);
        // 7 joints, 6 task axes: 12 modes the task law is stiff in.
        assert_eq!(modes.len(), 12, "{modes:?}");
        assert_damped(&modes, &text);
    }
}
