//! The algorithms checked against each other, against finite differences and
//! against hand-derived numbers, on the Gen3 and on random chains.

use crate::common;

use common::*;
use model::math::{Jacobian, JointVector, Real};
use model::{
    Data, Model, ReferenceFrame, aba, crba, crba_and_nonlinear_effects, forward_kinematics,
    frame_jacobian, frame_placement, gravity, nonlinear_effects, rnea,
};

/// Every model the consistency tests run on: the Gen3, random 3- and 6-joint
/// chains with fixed links in between, one with prismatic joints, and a tree.
fn models() -> Vec<(String, Model)> {
    let mut out = vec![("gen3".to_string(), Model::gen3())];
    out.push((
        "chain3".into(),
        Model::from_urdf_str(&random_chain_urdf(3, 3, &[], true)).unwrap(),
    ));
    out.push((
        "chain6".into(),
        Model::from_urdf_str(&random_chain_urdf(6, 6, &[], true)).unwrap(),
    ));
    out.push((
        "prismatic".into(),
        Model::from_urdf_str(&random_chain_urdf(7, 5, &[1, 3], true)).unwrap(),
    ));
    out.push(("tree".into(), Model::from_urdf_str(TREE_URDF).unwrap()));
    out
}

/// A base with two branches (two joints each) and a fixed tool on one branch.
const TREE_URDF: &str = r#"<robot name="tree">
<link name="base"><inertial><mass value="2"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
<link name="a1"><inertial><origin xyz="0.1 0 0.05"/><mass value="1"/><inertia ixx="0.01" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial></link>
<link name="a2"><inertial><origin xyz="0.1 0.02 0"/><mass value="0.7"/><inertia ixx="0.01" iyy="0.015" izz="0.02" ixy="0.001" ixz="0" iyz="0"/></inertial></link>
<link name="b1"><inertial><origin xyz="0 0.1 0"/><mass value="1.2"/><inertia ixx="0.02" iyy="0.01" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial></link>
<link name="b2"><inertial><origin xyz="0 0.05 0.05"/><mass value="0.5"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
<link name="tool"><inertial><origin xyz="0 0 0.03"/><mass value="0.3"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
<joint name="ja1" type="revolute"><parent link="base"/><child link="a1"/><origin xyz="0.1 0 0.2"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
<joint name="jb1" type="revolute"><parent link="base"/><child link="b1"/><origin xyz="-0.1 0 0.2" rpy="0.2 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
<joint name="ja2" type="revolute"><parent link="a1"/><child link="a2"/><origin xyz="0.2 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
<joint name="jb2" type="prismatic"><parent link="b1"/><child link="b2"/><origin xyz="0 0.2 0"/><axis xyz="0 1 0"/><limit lower="-0.1" upper="0.1" effort="10" velocity="2"/></joint>
<joint name="jt" type="fixed"><parent link="a2"/><child link="tool"/><origin xyz="0.2 0 0" rpy="0 1.57 0"/></joint>
</robot>"#;

fn max_abs(v: impl IntoIterator<Item = Real>) -> Real {
    v.into_iter().fold(0.0, |a: Real, x| a.max(x.abs()))
}

#[test]
fn gen3_fk_at_zero_matches_the_urdf_sum() {
    // Straight up: z is the sum of the joint offsets along the chain, y the
    // sum of the lateral 5.375/6.375/0.175 mm offsets, orientation identity
    // (the frame flips cancel: pi, ±pi/2 pairs, pi).
    let m = Model::gen3();
    let mut d = Data::new(&m);
    forward_kinematics(&m, &mut d, &JointVector::zeros(7));
    let x = frame_placement(&m, &d, m.frame_id("end_effector_link").unwrap());
    let z = 0.15643 + 0.12838 + 0.21038 + 0.21038 + 0.20843 + 0.10593 + 0.10593 + 0.061525;
    let y = -(0.005375 + 0.006375 + 0.006375 + 0.006375 + 0.00017505 + 0.00017505);
    let p = x.translation.vector;
    // 1e-4 m: the URDF rounds pi/2 to 1.5708 and pi to 3.1416.
    assert!(
        (p.x).abs() < 1e-4 && (p.y - y).abs() < 1e-4 && (p.z - z).abs() < 1e-4,
        "{p}"
    );
    assert!(x.rotation.angle() < 1e-4, "rotation {}", x.rotation.angle());
}

#[test]
fn gen3_fk_joint_1_quarter_turn() {
    // Joint 1's axis points down (frame flipped by pi about x), so +pi/2
    // turns the straight arm by -pi/2 about world z: (x, y) -> (y, -x).
    let m = Model::gen3();
    let mut d = Data::new(&m);
    let mut q = JointVector::zeros(7);
    q[0] = std::f64::consts::FRAC_PI_2;
    forward_kinematics(&m, &mut d, &q);
    let p = frame_placement(&m, &d, m.end_frame()).translation.vector;
    assert!(
        (p.x + 0.02485).abs() < 1e-4 && p.y.abs() < 1e-4 && (p.z - 1.187385).abs() < 1e-4,
        "{p}"
    );
}

#[test]
fn gen3_fk_matches_plain_chain_product() {
    let m = Model::gen3();
    let mut d = Data::new(&m);
    let mut r = rng(11);
    for _ in 0..20 {
        let q = random_vector(&mut r, 7, 3.0);
        forward_kinematics(&m, &mut d, &q);
        let got = to_matrix(&frame_placement(&m, &d, m.end_frame()));
        let want = gen3_fk_by_hand(q.as_slice());
        assert!((got - want).abs().max() < 1e-12, "q = {q}\n{got}\n{want}");
    }
}

#[test]
fn jacobian_matches_finite_differences() {
    for (name, m) in models() {
        let n = m.nq();
        let mut d = Data::new(&m);
        let mut r = rng(5);
        let eps = 1e-6;
        for frame in [m.end_frame(), model::FrameId(m.frames().len() / 2)] {
            for _ in 0..5 {
                let q = random_vector(&mut r, n, 1.5);
                forward_kinematics(&m, &mut d, &q);
                let x0 = frame_placement(&m, &d, frame);
                let mut jw = Jacobian::zeros(n);
                let mut jl = Jacobian::zeros(n);
                frame_jacobian(&m, &d, frame, ReferenceFrame::LocalWorldAligned, &mut jw);
                frame_jacobian(&m, &d, frame, ReferenceFrame::Local, &mut jl);
                for k in 0..n {
                    let mut qp = q.clone();
                    qp[k] += eps;
                    let mut qm = q.clone();
                    qm[k] -= eps;
                    forward_kinematics(&m, &mut d, &qp);
                    let xp = frame_placement(&m, &d, frame);
                    forward_kinematics(&m, &mut d, &qm);
                    let xm = frame_placement(&m, &d, frame);
                    let dp = (xp.translation.vector - xm.translation.vector) / (2.0 * eps);
                    // World angular velocity from R(q+) R(q-)^T.
                    let dw = (xp.rotation * xm.rotation.inverse()).scaled_axis() / (2.0 * eps);
                    let col = jw.column(k);
                    let err = max_abs(
                        (0..3)
                            .map(|i| col[i] - dp[i])
                            .chain((0..3).map(|i| col[3 + i] - dw[i])),
                    );
                    assert!(
                        err < 1e-6,
                        "{name} joint {k}: world-aligned column off by {err}"
                    );
                    // Local = world-aligned rotated into the frame's axes.
                    let lin = x0.rotation.inverse_transform_vector(&dp);
                    let ang = x0.rotation.inverse_transform_vector(&dw);
                    let cl = jl.column(k);
                    let err = max_abs(
                        (0..3)
                            .map(|i| cl[i] - lin[i])
                            .chain((0..3).map(|i| cl[3 + i] - ang[i])),
                    );
                    assert!(err < 1e-6, "{name} joint {k}: local column off by {err}");
                }
            }
        }
    }
}

#[test]
fn gravity_is_the_gradient_of_potential_energy_and_rnea_at_rest() {
    for (name, m) in models() {
        let n = m.nq();
        let mut d = Data::new(&m);
        let mut r = rng(6);
        for _ in 0..5 {
            let q = random_vector(&mut r, n, 1.5);
            let g = gravity(&m, &mut d, &q).clone();
            let eps = 1e-6;
            for k in 0..n {
                let mut qp = q.clone();
                qp[k] += eps;
                let mut qm = q.clone();
                qm[k] -= eps;
                let du = (potential(&m, &mut d, &qp) - potential(&m, &mut d, &qm)) / (2.0 * eps);
                assert!(
                    (du - g[k]).abs() < 1e-6,
                    "{name} joint {k}: dU/dq {du} vs g {}",
                    g[k]
                );
            }
            let z = JointVector::zeros(n);
            let tau = rnea(&m, &mut d, &q, &z, &z).clone();
            assert!(
                (tau - &g).abs().max() < 1e-12,
                "{name}: gravity differs from RNEA at rest"
            );
        }
    }
}

#[test]
fn the_combined_call_equals_crba_and_nonlinear_effects_bit_for_bit() {
    for (name, m) in models() {
        let n = m.nq();
        let mut d = Data::new(&m);
        let mut r = rng(11);
        for _ in 0..10 {
            let q = random_vector(&mut r, n, 1.5);
            let qd = random_vector(&mut r, n, 2.0);
            let mm = crba(&m, &mut d, &q).clone();
            let nle = nonlinear_effects(&m, &mut d, &q, &qd).clone();
            // A different state in between, so stale data cannot pass.
            crba(&m, &mut d, &qd);
            let (m2, nle2) = crba_and_nonlinear_effects(&m, &mut d, &q, &qd);
            assert_eq!(&mm, m2, "{name}: M differs");
            assert_eq!(&nle, nle2, "{name}: bias differs");
        }
    }
}

#[test]
fn aba_inverts_rnea_and_crba_matches_rnea_columns() {
    for (name, m) in models() {
        let n = m.nq();
        let mut d = Data::new(&m);
        let mut r = rng(7);
        for _ in 0..10 {
            let q = random_vector(&mut r, n, 1.5);
            let qd = random_vector(&mut r, n, 2.0);
            let tau = random_vector(&mut r, n, 5.0);
            let qdd = aba(&m, &mut d, &q, &qd, &tau).clone();
            let back = rnea(&m, &mut d, &q, &qd, &qdd).clone();
            assert!(
                (&back - &tau).abs().max() < 1e-9,
                "{name}: RNEA(ABA(tau)) = {back} != {tau}"
            );

            let mm = crba(&m, &mut d, &q).clone();
            assert!(
                (&mm - mm.transpose()).abs().max() == 0.0,
                "{name}: M not symmetric"
            );
            assert!(
                mm.clone().cholesky().is_some(),
                "{name}: M not positive definite"
            );
            let z = JointVector::zeros(n);
            let g = gravity(&m, &mut d, &q).clone();
            for k in 0..n {
                let mut e = JointVector::zeros(n);
                e[k] = 1.0;
                let col = rnea(&m, &mut d, &q, &z, &e).clone() - &g;
                assert!(
                    (col - mm.column(k)).abs().max() < 1e-12,
                    "{name}: M column {k} differs from RNEA"
                );
            }
            let nle = nonlinear_effects(&m, &mut d, &q, &qd).clone();
            assert!(
                (&mm * &qdd + nle - &tau).abs().max() < 1e-9,
                "{name}: M qdd + nle != tau"
            );
        }
    }
}

/// Two-link planar arm in the x-y plane, gravity along -y, against the
/// textbook closed form (Spong, Hutchinson, Vidyasagar, ch. 7).
#[test]
fn two_link_planar_arm_matches_closed_form() {
    let (m1, m2, l1, lc1, lc2, i1, i2) = (1.3, 0.8, 0.5, 0.2, 0.3, 0.04, 0.02);
    let urdf = format!(
        r#"<robot name="planar"><link name="base"/>
<link name="link1"><inertial><origin xyz="{lc1} 0 0"/><mass value="{m1}"/><inertia ixx="0.001" iyy="{i1}" izz="{i1}" ixy="0" ixz="0" iyz="0"/></inertial></link>
<link name="link2"><inertial><origin xyz="{lc2} 0 0"/><mass value="{m2}"/><inertia ixx="0.001" iyy="{i2}" izz="{i2}" ixy="0" ixz="0" iyz="0"/></inertial></link>
<joint name="j1" type="continuous"><parent link="base"/><child link="link1"/><axis xyz="0 0 1"/></joint>
<joint name="j2" type="continuous"><parent link="link1"/><child link="link2"/><origin xyz="{l1} 0 0"/><axis xyz="0 0 1"/></joint>
</robot>"#
    );
    let mut m = Model::from_urdf_str(&urdf).unwrap();
    let g0 = 9.81;
    m.set_gravity(nalgebra::Vector3::new(0.0, -g0, 0.0));
    let mut d = Data::new(&m);
    let mut r = rng(8);
    for _ in 0..10 {
        let q = random_vector(&mut r, 2, 3.0);
        let qd = random_vector(&mut r, 2, 2.0);
        let qdd = random_vector(&mut r, 2, 2.0);
        let (c2, s2) = (q[1].cos(), q[1].sin());
        let m11 = i1 + i2 + m1 * lc1 * lc1 + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c2);
        let m12 = i2 + m2 * (lc2 * lc2 + l1 * lc2 * c2);
        let m22 = i2 + m2 * lc2 * lc2;
        let h = m2 * l1 * lc2 * s2;
        let cq1 = -h * (2.0 * qd[0] * qd[1] + qd[1] * qd[1]);
        let cq2 = h * qd[0] * qd[0];
        let g1 = (m1 * lc1 + m2 * l1) * g0 * q[0].cos() + m2 * lc2 * g0 * (q[0] + q[1]).cos();
        let g2 = m2 * lc2 * g0 * (q[0] + q[1]).cos();
        let tau1 = m11 * qdd[0] + m12 * qdd[1] + cq1 + g1;
        let tau2 = m12 * qdd[0] + m22 * qdd[1] + cq2 + g2;
        let tau = rnea(&m, &mut d, &q, &qd, &qdd).clone();
        assert!(
            (tau[0] - tau1).abs() < 1e-12 && (tau[1] - tau2).abs() < 1e-12,
            "{tau} vs {tau1}, {tau2}"
        );
        let mm = crba(&m, &mut d, &q).clone();
        assert!(
            (mm[(0, 0)] - m11).abs() < 1e-12
                && (mm[(0, 1)] - m12).abs() < 1e-12
                && (mm[(1, 1)] - m22).abs() < 1e-12
        );
        let g = gravity(&m, &mut d, &q).clone();
        assert!((g[0] - g1).abs() < 1e-12 && (g[1] - g2).abs() < 1e-12);
    }
}

#[test]
fn fixed_joint_folds_into_parent_body() {
    // A link split in two by a fixed joint has the dynamics of the merged
    // link: masses at x = 0.1 and x = 0.3 along link a (the roll of the fixed
    // joint moves neither b's centre of mass nor its isotropic inertia).
    let split = r#"<robot name="split"><link name="base"/>
<link name="a"><inertial><origin xyz="0.1 0 0"/><mass value="1"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial></link>
<link name="b"><inertial><origin xyz="0.1 0 0"/><mass value="2"/><inertia ixx="0.002" iyy="0.002" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial></link>
<joint name="j" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
<joint name="f" type="fixed"><parent link="a"/><child link="b"/><origin xyz="0.2 0 0" rpy="1.0 0 0"/></joint>
</robot>"#;
    // Merged by hand: m = 3, c = (1*0.1 + 2*0.3)/3; I_c about y and z gets
    // the parallel-axis terms 1*(c-0.1)^2 + 2*(0.3-c)^2.
    let c = (0.1 + 2.0 * 0.3) / 3.0;
    let par = (c - 0.1f64).powi(2) + 2.0 * (0.3 - c).powi(2);
    let merged = format!(
        r#"<robot name="merged"><link name="base"/>
<link name="a"><inertial><origin xyz="{c} 0 0"/><mass value="3"/><inertia ixx="0.003" iyy="{}" izz="{}" ixy="0" ixz="0" iyz="0"/></inertial></link>
<joint name="j" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>"#,
        0.003 + par,
        0.003 + par
    );
    let ms = Model::from_urdf_str(split).unwrap();
    let mm = Model::from_urdf_str(&merged).unwrap();
    assert_eq!(ms.nq(), 1);
    assert!(
        ms.frame_id("b").is_ok(),
        "the fixed link's frame stays addressable"
    );
    let (mut ds, mut dm) = (Data::new(&ms), Data::new(&mm));
    let q = JointVector::from_element(1, 0.7);
    let qd = JointVector::from_element(1, -1.1);
    let qdd = JointVector::from_element(1, 0.4);
    let a = rnea(&ms, &mut ds, &q, &qd, &qdd)[0];
    let b = rnea(&mm, &mut dm, &q, &qd, &qdd)[0];
    assert!((a - b).abs() < 1e-12, "split {a} vs merged {b}");
    // The fixed frame sits at x = 0.2 along the rotated link.
    forward_kinematics(&ms, &mut ds, &q);
    let p = frame_placement(&ms, &ds, ms.frame_id("b").unwrap())
        .translation
        .vector;
    assert!(
        (p - nalgebra::Vector3::new(0.2 * 0.7f64.cos(), 0.0, -0.2 * 0.7f64.sin())).norm() < 1e-12,
        "{p}"
    );
}

#[test]
fn payload_adds_gravity_load() {
    let mut m = Model::gen3();
    let mut d = Data::new(&m);
    let q = JointVector::from_vec(vec![0.0, 1.0, 0.0, 0.5, 0.0, 0.3, 0.0]);
    let g0 = gravity(&m, &mut d, &q).clone();
    let before = m.total_mass();
    m.add_point_mass(
        "end_effector_link",
        0.925,
        nalgebra::Vector3::new(0.0, 0.0, 0.058),
    )
    .unwrap();
    assert!((m.total_mass() - before - 0.925).abs() < 1e-12);
    let g1 = gravity(&m, &mut d, &q).clone();
    // Joint 2 carries the extra 0.925 kg at the tool's horizontal distance.
    assert!(
        (g1[1] - g0[1]).abs() > 1.0,
        "payload should change joint 2 gravity: {} vs {}",
        g0[1],
        g1[1]
    );
    assert!(
        m.add_point_mass("nope", 1.0, nalgebra::Vector3::zeros())
            .is_err()
    );
    assert!(
        m.add_point_mass("end_effector_link", -1.0, nalgebra::Vector3::zeros())
            .is_err()
    );
}

#[test]
fn gen3_model_facts() {
    let m = Model::gen3();
    assert_eq!(m.nq(), 7);
    assert_eq!(m.frames()[m.end_frame().0].name, "end_effector_link");
    let total: Real = [
        1.697, 1.3773, 1.1636, 1.1636, 0.9302, 0.6781, 0.6781, 0.5006,
    ]
    .iter()
    .sum();
    assert!((m.total_mass() - total).abs() < 1e-12);
    let j = m.joints();
    assert_eq!(j[0].kind, model::JointKind::Continuous);
    assert!(j[0].lower.is_infinite() && j[0].upper.is_infinite());
    assert_eq!(
        (j[1].lower, j[1].upper, j[1].effort, j[1].velocity),
        (-2.24, 2.24, 39.0, 1.3963)
    );
    assert_eq!(
        (j[5].lower, j[5].upper, j[5].effort, j[5].velocity),
        (-2.09, 2.09, 9.0, 1.2218)
    );
}
