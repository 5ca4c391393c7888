//! `pliant model` as a user runs it: the real binary, its JSON and its errors.

use std::process::Command;

fn pliant(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pliant"))
        .args(args)
        .env_clear()
        .output()
        .expect("pliant runs")
}

#[test]
fn eval_prints_every_key_with_its_shape() {
    let out = pliant(&[
        "model",
        "eval",
        "--q=0.1,0.2,0.3,0.4,0.5,0.6,0.7",
        "--qd=0.1,0,0,0,0,0,0",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let obj = v.as_object().unwrap();
    let mut keys: Vec<&str> = obj.keys().map(|k| k.as_str()).collect();
    keys.sort();
    assert_eq!(
        keys,
        [
            "aba",
            "frame",
            "gravity",
            "jacobian_local",
            "jacobian_world_aligned",
            "mass_matrix",
            "position",
            "rnea",
            "rotation"
        ]
    );
    assert_eq!(v["frame"], "end_effector_link");
    let shape = |k: &str| {
        let a = v[k].as_array().unwrap();
        (a.len(), a[0].as_array().map_or(0, |r| r.len()))
    };
    assert_eq!(shape("position"), (3, 0));
    assert_eq!(shape("rotation"), (3, 3));
    assert_eq!(shape("jacobian_world_aligned"), (6, 7));
    assert_eq!(shape("jacobian_local"), (6, 7));
    assert_eq!(shape("mass_matrix"), (7, 7));
    for k in ["gravity", "rnea", "aba"] {
        assert_eq!(shape(k), (7, 0), "{k}");
    }
    // RNEA with q̈ = 0 and q̇ ≠ 0 differs from gravity by the velocity terms.
    assert_ne!(v["rnea"], v["gravity"]);
}

#[test]
fn eval_takes_any_urdf_and_frame() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("two.urdf");
    std::fs::write(
        &path,
        r#"<robot name="two"><link name="base"/>
<link name="a"><inertial><origin xyz="0.1 0 0"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
<link name="b"><inertial><origin xyz="0.1 0 0"/><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
<joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="5" velocity="1"/></joint>
<joint name="j2" type="prismatic"><parent link="a"/><child link="b"/><origin xyz="0.2 0 0"/><axis xyz="1 0 0"/><limit lower="0" upper="0.1" effort="5" velocity="1"/></joint>
</robot>"#,
    )
    .unwrap();
    let out = pliant(&[
        "model",
        "eval",
        "--urdf",
        path.to_str().unwrap(),
        "--frame",
        "a",
        "--q=0.5,0.05",
        "--tau=1,-2",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["frame"], "a");
    assert_eq!(v["mass_matrix"].as_array().unwrap().len(), 2);
    let info = pliant(&["model", "info", "--urdf", path.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(
        text.contains("prismatic") && text.contains("total mass: 2.0000 kg"),
        "{text}"
    );
}

#[test]
fn eval_refuses_bad_vectors_and_frames() {
    let cases: &[(&[&str], &str)] = &[
        (&["model", "eval", "--q=0,0"], "argument 'q' has 2 values"),
        (
            &["model", "eval", "--q=0,0,0,0,0,0,0", "--qd=0,0,nan,0,0,0,0"],
            "'qd'",
        ),
        (&["model", "eval", "--q=0,0,0,0,0,0,x"], "'x' at index 6"),
        (
            &["model", "eval", "--q=0,0,0,0,0,0,0", "--frame", "tool0"],
            "unknown frame 'tool0'; frames: base_link",
        ),
        (
            &["model", "eval", "--q=0", "--urdf", "/no/such.urdf"],
            "/no/such.urdf",
        ),
    ];
    for (args, want) in cases {
        let out = pliant(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(
            out.stdout.is_empty(),
            "nothing printed on stdout for a refused input"
        );
    }
}
