//! The task law's damping `robot init` derives: every joint-space mode of
//! the task law at the home pose at ζ = 0.7, for an arm of fewer joints
//! than task axes (the SO-101, 5) and one of more (the iiwa 14, 7). The
//! package is read back from its file, as `pliant up` reads it.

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
    let opts = robot_init::InitOptions {
        urdf: fixture(urdf),
        out: out.clone(),
        name: None,
        end_frame: extra_end_frame.map(str::to_string),
        lock: Vec::new(),
        home: None,
        force: false,
    };
    robot_init::init(&opts, |_| Ok(())).unwrap();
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
    let n = model.nq();
    let q = model::math::JointVector::from_column_slice(&pkg.robot.home);
    let mut data = model::Data::new(&model);
    let m = model::crba(&model, &mut data, &q).clone();
    model::forward_kinematics(&model, &mut data, &q);
    let mut jac = model::math::Jacobian::zeros(n);
    model::frame_jacobian(
        &model,
        &data,
        model.end_frame(),
        model::ReferenceFrame::LocalWorldAligned,
        &mut jac,
    );
    let j = DMatrix::from_iterator(6, n, jac.iter().cloned());
    let k = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(ktp));
    let d = DMatrix::from_fn(6, 6, |r, c| ktd[r][c]);
    let mut a = DMatrix::from_iterator(n, n, m.iter().cloned());
    for i in 0..n {
        a[(i, i)] += kr[i];
    }
    let a_inv = a.try_inverse().unwrap();
    let mut sys = DMatrix::zeros(2 * n, 2 * n);
    sys.view_mut((0, n), (n, n)).fill_with_identity();
    sys.view_mut((n, 0), (n, n))
        .copy_from(&(-(&a_inv * j.transpose() * &k * &j)));
    sys.view_mut((n, n), (n, n))
        .copy_from(&(-(&a_inv * j.transpose() * &d * &j)));
    let modes = sys
        .complex_eigenvalues()
        .iter()
        .filter(|l| l.norm() > 1e-3)
        .map(|l| (l.norm(), -l.re / l.norm()))
        .collect();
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

/// The SO-101's slowest mode, 0.22 Hz, had ζ 0.16 with a diagonal K_td;
/// the file says so beside the matrix that damps it at 0.7.
#[test]
fn every_task_mode_of_a_five_joint_arm_is_damped_at_0_7() {
    let (modes, text) = task_modes("so101.urdf", Some("gripper_frame_link"));
    assert_eq!(modes.len(), 10, "{modes:?}");
    assert_damped(&modes, &text);
    assert!(
        text.contains("would leave the slowest mode (0.22 Hz) at zeta 0.16"),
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
