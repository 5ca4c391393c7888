//! Shared test helpers: URDF writers for random and hand-made chains, and a
//! plain chain-product FK written independently of the library.
#![allow(dead_code)]
// The Gen3 origins below are the URDF's rounded literals (3.1416, 1.5708) on
// purpose: the hand computation must use the same numbers as the file.
#![allow(clippy::approx_constant)]

use model::math::{Isometry3, JointVector, Real, Vector3};
use model::{Data, Model};
use nalgebra::{Matrix3, Matrix4, Rotation3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Deterministic RNG for a test.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Random vector with entries in [-r, r].
pub fn random_vector(rng: &mut ChaCha8Rng, n: usize, r: Real) -> JointVector {
    JointVector::from_fn(n, |_, _| rng.random_range(-r..r))
}

/// A link element with a random physically valid inertia.
pub fn random_link(rng: &mut ChaCha8Rng, name: &str) -> String {
    let m = rng.random_range(0.2..3.0);
    // Principal moments that satisfy the triangle inequality.
    let a: Real = rng.random_range(0.005..0.05);
    let b: Real = rng.random_range(0.005..0.05);
    let c: Real = rng.random_range((a - b).abs() + 1e-4..a + b);
    let rot = Rotation3::from_euler_angles(
        rng.random_range(-3.0..3.0),
        rng.random_range(-1.5..1.5),
        rng.random_range(-3.0..3.0),
    );
    let i =
        rot.matrix() * Matrix3::from_diagonal(&Vector3::new(a, b, c)) * rot.matrix().transpose();
    let (cx, cy, cz) = (
        rng.random_range(-0.1..0.1),
        rng.random_range(-0.1..0.1),
        rng.random_range(-0.1..0.2),
    );
    format!(
        r#"<link name="{name}"><inertial><origin xyz="{cx} {cy} {cz}" rpy="0 0 0"/><mass value="{m}"/>
<inertia ixx="{}" ixy="{}" ixz="{}" iyy="{}" iyz="{}" izz="{}"/></inertial></link>"#,
        i[(0, 0)],
        i[(0, 1)],
        i[(0, 2)],
        i[(1, 1)],
        i[(1, 2)],
        i[(2, 2)]
    )
}

/// A random serial chain of `n` joints; joint `k` is prismatic when
/// `prismatic[k]`, and every other joint is followed by a fixed joint and an
/// extra massive link (so fixed-joint folding is exercised).
pub fn random_chain_urdf(seed: u64, n: usize, prismatic: &[usize], with_fixed: bool) -> String {
    let mut r = rng(seed);
    let mut s = String::from("<robot name=\"random\">\n");
    s += &random_link(&mut r, "l0");
    let mut parent = "l0".to_string();
    for k in 0..n {
        let child = format!("l{}", k + 1);
        s += &random_link(&mut r, &child);
        let kind = if prismatic.contains(&k) {
            "prismatic"
        } else if k % 3 == 1 {
            "continuous"
        } else {
            "revolute"
        };
        let ax = Vector3::new(
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
            r.random_range(-1.0..1.0),
        )
        .normalize();
        let axis = match k % 4 {
            0 => "0 0 1".to_string(),
            1 => "0 1 0".to_string(),
            2 => "1 0 0".to_string(),
            _ => format!("{} {} {}", ax.x, ax.y, ax.z),
        };
        s += &format!(
            r#"<joint name="j{k}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>
<origin xyz="{} {} {}" rpy="{} {} {}"/><axis xyz="{axis}"/><limit lower="-2" upper="2" effort="50" velocity="2"/></joint>
"#,
            r.random_range(-0.2..0.2),
            r.random_range(-0.2..0.2),
            r.random_range(0.0..0.3),
            r.random_range(-3.0..3.0),
            r.random_range(-1.5..1.5),
            r.random_range(-3.0..3.0)
        );
        parent = child;
        if with_fixed && k % 2 == 0 {
            let extra = format!("f{k}");
            s += &random_link(&mut r, &extra);
            s += &format!(
                r#"<joint name="fix{k}" type="fixed"><parent link="{parent}"/><child link="{extra}"/>
<origin xyz="0.05 0.02 0.1" rpy="0.3 0.2 0.1"/></joint>
"#
            );
            parent = extra;
        }
    }
    s += r#"<link name="tip"/><joint name="tip_joint" type="fixed"><parent link=""#;
    s += &parent;
    s += r#""/><child link="tip"/><origin xyz="0 0 0.1" rpy="0 0 0"/></joint>
</robot>"#;
    s
}

/// 4×4 homogeneous transform from URDF xyz/rpy.
pub fn urdf_tf(xyz: [Real; 3], rpy: [Real; 3]) -> Matrix4<Real> {
    let (r, p, y) = (rpy[0], rpy[1], rpy[2]);
    // R = Rz(y) Ry(p) Rx(r), written out element by element.
    let (cr, sr, cp, sp, cy, sy) = (r.cos(), r.sin(), p.cos(), p.sin(), y.cos(), y.sin());
    Matrix4::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        xyz[0],
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        xyz[1],
        -sp,
        cp * sr,
        cp * cr,
        xyz[2],
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

/// Rotation about z by `q` as a 4×4 transform.
pub fn rot_z(q: Real) -> Matrix4<Real> {
    urdf_tf([0.0; 3], [0.0, 0.0, q])
}

/// The Gen3 joint origins as written in the URDF (xyz, rpy), then the
/// end-effector fixed joint.
pub const GEN3_ORIGINS: [([Real; 3], [Real; 3]); 8] = [
    ([0.0, 0.0, 0.15643], [3.1416, 0.0, 0.0]),
    ([0.0, 0.005375, -0.12838], [1.5708, 0.0, 0.0]),
    ([0.0, -0.21038, -0.006375], [-1.5708, 0.0, 0.0]),
    ([0.0, 0.006375, -0.21038], [1.5708, 0.0, 0.0]),
    ([0.0, -0.20843, -0.006375], [-1.5708, 0.0, 0.0]),
    ([0.0, 0.00017505, -0.10593], [1.5708, 0.0, 0.0]),
    ([0.0, -0.10593, -0.00017505], [-1.5708, 0.0, 0.0]),
    ([0.0, 0.0, -0.061525], [std::f64::consts::PI, 0.0, 0.0]),
];

/// Gen3 end-effector pose by the plain chain product T1 Rz(q1) T2 Rz(q2) … T_ee.
pub fn gen3_fk_by_hand(q: &[Real]) -> Matrix4<Real> {
    let mut t = Matrix4::identity();
    for (k, (xyz, rpy)) in GEN3_ORIGINS.iter().enumerate() {
        t *= urdf_tf(*xyz, *rpy);
        if k < 7 {
            t *= rot_z(q[k]);
        }
    }
    t
}

/// Frame placement as a 4×4 matrix.
pub fn to_matrix(x: &Isometry3) -> Matrix4<Real> {
    x.to_homogeneous()
}

/// Potential energy U(q) = -Σ m g·c (J) from the body inertias and placements.
pub fn potential(model: &Model, data: &mut Data, q: &JointVector) -> Real {
    model::forward_kinematics(model, data, q);
    let g = model.gravity();
    model
        .body_inertias()
        .iter()
        .zip(&data.o_mi)
        .map(|(ine, o)| {
            let c = o * nalgebra::Point3::from(ine.com());
            -ine.m * g.dot(&c.coords)
        })
        .sum()
}
