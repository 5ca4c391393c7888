//! Bad input gets an error that names what is wrong.

use model::{Model, ModelError};

fn link(name: &str, mass: f64, i: [f64; 6]) -> String {
    format!(
        r#"<link name="{name}"><inertial><mass value="{mass}"/><inertia ixx="{}" iyy="{}" izz="{}" ixy="{}" ixz="{}" iyz="{}"/></inertial></link>"#,
        i[0], i[1], i[2], i[3], i[4], i[5]
    )
}

fn one_joint(kind: &str, child: &str) -> String {
    format!(
        r#"<robot name="r">{}{child}<joint name="j" type="{kind}"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#,
        link("base", 1.0, [0.01, 0.01, 0.01, 0.0, 0.0, 0.0])
    )
}

#[test]
fn missing_file() {
    let e = Model::from_urdf_file("/definitely/not/here.urdf").unwrap_err();
    assert!(matches!(e, ModelError::Io { .. }), "{e}");
    assert!(e.to_string().contains("/definitely/not/here.urdf"));
}

#[test]
fn broken_xml() {
    let e = Model::from_urdf_str("<robot name=\"r\"><link name=\"a\"></robot>").unwrap_err();
    assert!(matches!(e, ModelError::Parse(_)), "{e}");
}

#[test]
fn unsupported_joint_types() {
    for kind in ["floating", "planar"] {
        let e = Model::from_urdf_str(&one_joint(
            kind,
            &link("arm", 1.0, [0.01, 0.01, 0.01, 0.0, 0.0, 0.0]),
        ))
        .unwrap_err();
        assert!(matches!(e, ModelError::UnsupportedJoint { .. }), "{e}");
        let s = e.to_string();
        assert!(s.contains(kind) && s.contains("'j'"), "{s}");
    }
}

#[test]
fn negative_mass_names_the_link() {
    let e = Model::from_urdf_str(&one_joint(
        "revolute",
        &link("arm", -0.5, [0.01, 0.01, 0.01, 0.0, 0.0, 0.0]),
    ))
    .unwrap_err();
    assert!(matches!(e, ModelError::BadMass { .. }), "{e}");
    assert!(
        e.to_string().contains("'arm'") && e.to_string().contains("-0.5"),
        "{e}"
    );
}

#[test]
fn inertia_not_positive_semidefinite() {
    let e = Model::from_urdf_str(&one_joint(
        "revolute",
        &link("arm", 1.0, [0.01, 0.01, -0.01, 0.0, 0.0, 0.0]),
    ))
    .unwrap_err();
    assert!(matches!(e, ModelError::BadInertia { .. }), "{e}");
    assert!(
        e.to_string().contains("'arm'") && e.to_string().contains("semi-definite"),
        "{e}"
    );
}

#[test]
fn inertia_violating_triangle_inequality() {
    // 0.01 + 0.01 < 0.05: positive definite yet no rigid body has it.
    let e = Model::from_urdf_str(&one_joint(
        "revolute",
        &link("arm", 1.0, [0.01, 0.01, 0.05, 0.0, 0.0, 0.0]),
    ))
    .unwrap_err();
    assert!(matches!(e, ModelError::BadInertia { .. }), "{e}");
    assert!(
        e.to_string().contains("'arm'") && e.to_string().contains("triangle"),
        "{e}"
    );
}

#[test]
fn massless_link_with_zero_inertia_is_valid() {
    let m = Model::from_urdf_str(&one_joint("fixed", &link("arm", 0.0, [0.0; 6]))).unwrap();
    assert_eq!(m.nq(), 0);
    assert!(m.frame_id("arm").is_ok());
}

#[test]
fn unknown_frame_lists_the_frames() {
    let e = Model::gen3().frame_id("gripper").unwrap_err();
    let s = e.to_string();
    assert!(
        s.contains("gripper") && s.contains("end_effector_link") && s.contains("base_link"),
        "{s}"
    );
}

#[test]
fn vector_of_wrong_length_or_nan_names_the_argument() {
    let m = Model::gen3();
    let e = m.check_vector("q", &[0.0; 3]).unwrap_err();
    assert_eq!(
        e,
        ModelError::WrongLength {
            arg: "q".into(),
            got: 3,
            expected: 7
        }
    );
    let e = m
        .check_vector("qd", &[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0])
        .unwrap_err();
    assert!(
        e.to_string().contains("'qd'") && e.to_string().contains("index 2"),
        "{e}"
    );
    assert!(m.check_vector("tau", &[0.0; 7]).is_ok());
}

#[test]
fn structure_errors() {
    let two_roots = format!(
        "<robot name=\"r\">{}{}</robot>",
        link(
            "a",
            1.0,
            [0.01; 3]
                .iter()
                .chain(&[0.0; 3])
                .copied()
                .collect::<Vec<_>>()
                .try_into()
                .unwrap()
        ),
        link("b", 1.0, [0.01, 0.01, 0.01, 0.0, 0.0, 0.0])
    );
    let e = Model::from_urdf_str(&two_roots).unwrap_err();
    assert!(e.to_string().contains("more than one root"), "{e}");
    let bad_parent = r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="fixed"><parent link="x"/><child link="b"/></joint></robot>"#;
    let e = Model::from_urdf_str(bad_parent).unwrap_err();
    assert!(e.to_string().contains("'x'"), "{e}");
}

/// `robot.flange` must name a frame, fixed to the end frame's body (a
/// load given at the end frame is fixed in it); each refusal names the
/// key and the value.
#[test]
fn a_flange_that_is_missing_or_moves_against_the_end_frame_is_refused() {
    let mut pkg = robots::Package::builtin("panda").unwrap();
    pkg.robot.flange = Some("no_such_link".into());
    let e = Model::from_package(&pkg).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("robot.flange"), "{e}");
    assert!(e.to_string().contains("\"no_such_link\""), "{e}");
    pkg.robot.flange = Some("panda_link6".into());
    let e = Model::from_package(&pkg).unwrap_err().to_string();
    assert!(
        e.contains("robot.flange = \"panda_link6\" moves against"),
        "{e}"
    );
    pkg.robot.flange = Some("panda_link8".into());
    let m = Model::from_package(&pkg).unwrap();
    // No payload: nothing to give.
    assert_eq!(m.package_payload_at_flange(&pkg).unwrap(), None);
}
