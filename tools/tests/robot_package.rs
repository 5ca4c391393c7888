//! Robot packages and `pliant robot init`, without processes: the built-in
//! packages validate; init derives a package that the system loader
//! accepts; bad URDFs and bad packages are refused with the file, the key
//! and the value.

use std::path::{Path, PathBuf};

use robot_init::{InitOptions, InitReport};
use robots::Package;
use system::config::{package_config, package_model};

/// `pliant robot init` as the command runs it: checked by `pliant up`'s loader.
fn init(o: &InitOptions) -> anyhow::Result<InitReport> {
    robot_init::init(o, |pkg| Ok(system::config::check_package(pkg)?))
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures/urdf")
        .join(name)
}

fn opts(urdf: &Path, out: &Path) -> InitOptions {
    InitOptions {
        urdf: urdf.to_path_buf(),
        out: out.to_path_buf(),
        name: None,
        end_frame: None,
        lock: Vec::new(),
        home: None,
        force: false,
    }
}

#[test]
fn every_builtin_package_validates_with_its_locked_joints_and_end_frame() {
    for b in robots::BUILTIN {
        let pkg = Package::builtin(b.name).unwrap();
        let model = package_model(&pkg).unwrap();
        let sys = package_config(&pkg, &model).unwrap();
        assert_eq!(model.nq(), pkg.robot.home.len(), "{}", b.name);
        assert_eq!(sys.plant.joint.len(), model.nq());
        let end = &model.frames()[model.end_frame().0].name;
        assert_eq!(Some(end), pkg.robot.end_frame.as_ref());
    }
    // The Panda's fingers are locked: 9 movable joints in the URDF, 7 driven.
    let panda = Package::builtin("panda").unwrap();
    assert_eq!(model::Model::from_urdf_str(&panda.urdf).unwrap().nq(), 9);
    assert_eq!(package_model(&panda).unwrap().nq(), 7);
}

fn write_urdf(dir: &Path, name: &str, body: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, format!("<robot name='bad'>{body}</robot>")).unwrap();
    p
}

const LINK: &str = "<inertial><mass value='1'/><inertia ixx='0.01' iyy='0.01' izz='0.01' ixy='0' ixz='0' iyz='0'/></inertial>";

fn link(name: &str) -> String {
    format!("<link name='{name}'>{LINK}</link>")
}

fn joint(name: &str, kind: &str, parent: &str, child: &str) -> String {
    format!(
        "<joint name='{name}' type='{kind}'><parent link='{parent}'/><child link='{child}'/><origin xyz='0 0 0.2'/><axis xyz='0 0 1'/><limit lower='-2' upper='2' effort='20' velocity='2'/></joint>"
    )
}

#[test]
fn init_refuses_urdfs_it_cannot_drive_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("pkg");
    let cases = [
        (
            "fixed.urdf",
            format!(
                "{}{}{}",
                link("a"),
                link("b"),
                joint("j", "fixed", "a", "b")
            ),
            vec!["fixed.urdf", "no movable joint"],
        ),
        (
            "floating.urdf",
            format!(
                "{}{}{}",
                link("a"),
                link("b"),
                joint("free", "floating", "a", "b")
            ),
            vec!["floating.urdf", "'free'", "floating"],
        ),
        (
            "planar.urdf",
            format!(
                "{}{}{}",
                link("a"),
                link("b"),
                joint("slide", "planar", "a", "b")
            ),
            vec!["planar.urdf", "'slide'", "planar"],
        ),
        (
            "tree.urdf",
            format!(
                "{}{}{}{}{}",
                link("a"),
                link("b"),
                link("c"),
                joint("j1", "revolute", "a", "b"),
                joint("j2", "revolute", "a", "c")
            ),
            vec!["tree.urdf", "branch", "'a'", "--end-frame"],
        ),
    ];
    for (file, body, needles) in cases {
        let urdf = write_urdf(dir.path(), file, &body);
        let e = format!("{:#}", init(&opts(&urdf, &out)).unwrap_err());
        for n in needles {
            assert!(e.contains(n), "{file}: {e:?} lacks {n:?}");
        }
        assert!(
            !out.exists(),
            "{file}: a refused URDF wrote {}",
            out.display()
        );
    }
    // The tree with an end frame: the other branch is locked and the package loads.
    let urdf = dir.path().join("tree.urdf");
    let mut o = opts(&urdf, &out);
    o.end_frame = Some("c".into());
    let r = init(&o).unwrap();
    assert_eq!(r.joints, ["j2"]);
    assert_eq!(r.locked[0].0, "j1");
    let pkg = Package::from_dir(&out).unwrap();
    assert_eq!(package_model(&pkg).unwrap().nq(), 1);
}

#[test]
fn init_writes_a_package_the_loader_accepts_with_each_formula_beside_its_value() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ur5e");
    let r = init(&opts(&fixture("ur5e.urdf"), &out)).unwrap();
    assert_eq!(r.joints.len(), 6);
    assert_eq!(r.end_frame, "tool0");
    assert!(r.omega_max * 1e-3 / f64::from(r.substeps) <= sim_plant::MAX_OMEGA_H);
    assert!(r.observer_bound.iter().all(|b| *b > 0.0 && *b < 0.05));
    let text = std::fs::read_to_string(out.join("robot.toml")).unwrap();
    for formula in [
        "K_s = effort / 0.01 rad",
        "B = K_s / w_m^2",
        "K_p = (M_ii + K_r) w_j^2",
        "K_tp = Lambda_ii w_t^2",
        "Coulomb = 0.03 x effort",
        "substeps = the smallest >= 10",
    ] {
        assert!(text.contains(formula), "robot.toml lacks {formula:?}");
    }
    let pkg = Package::from_dir(&out).unwrap();
    let model = package_model(&pkg).unwrap();
    let sys = package_config(&pkg, &model).unwrap();
    assert_eq!(sys.plant.substeps, r.substeps);
    // A second init over it is refused and changes nothing.
    let e = format!(
        "{:#}",
        init(&opts(&fixture("ur5e.urdf"), &out)).unwrap_err()
    );
    assert!(e.contains("--force"), "{e}");
    assert_eq!(
        std::fs::read_to_string(out.join("robot.toml")).unwrap(),
        text
    );
}

/// A copy of the built-in Gen3 package in `dir` with `edit` applied to robot.toml.
fn gen3_with(dir: &Path, edit: impl Fn(&str) -> String) -> Package {
    let b = robots::BUILTIN[0];
    std::fs::write(dir.join("robot.toml"), edit(b.robot_toml)).unwrap();
    std::fs::write(dir.join(b.urdf_name), b.urdf).unwrap();
    Package::from_dir(dir).unwrap()
}

fn refused(pkg: &Package) -> system::config::ConfigError {
    match package_model(pkg) {
        Err(e) => e,
        Ok(m) => package_config(pkg, &m).unwrap_err(),
    }
}

#[test]
fn bad_packages_are_refused_naming_file_line_key_and_value() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &str, &str, &[&str]); 5] = [
        (
            "kp = [20.0, 20.0, 20.0, 20.0, 10.0, 10.0, 10.0]",
            "kp = [20.0, 20.0, 20.0]",
            "controller.gains.kp",
            &["3 values", "7"],
        ),
        (
            "[[plant.joint]]\nname = \"joint_1\"",
            "substeps = 1\n\n[[plant.joint]]\nname = \"joint_1\"",
            "plant.substeps",
            &["substeps = 1", "stability", "substeps >="],
        ),
        (
            "current_limit = [8.0, 8.0, 8.0, 8.0, 4.0, 4.0, 4.0]",
            "current_limit = [8.0, 8.0]",
            "hal.current_limit",
            &["current_limit has 2"],
        ),
        (
            "name = \"joint_7\"",
            "name = \"joint_8\"",
            "plant.joint",
            &["joint_8", "joint_7"],
        ),
        (
            "end_frame = \"end_effector_link\"",
            "end_frame = \"no_such_link\"",
            "robot.end_frame",
            &["no_such_link", "end_effector_link"],
        ),
    ];
    for (from, to, key, needles) in cases {
        let pkg = gen3_with(dir.path(), |t| {
            assert!(t.contains(from), "the Gen3 package lacks {from:?}");
            t.replace(from, to)
        });
        let e = refused(&pkg);
        let text = e.to_string();
        assert!(text.contains("robot.toml"), "{text}");
        assert!(e.line.is_some(), "{text}");
        assert!(
            e.key.as_deref().is_some_and(|k| k.starts_with(key)),
            "{key}: {text}"
        );
        for n in needles {
            assert!(text.contains(n), "{key}: {text:?} lacks {n:?}");
        }
    }
}

#[test]
fn home_and_demo_lists_must_fit_the_driven_joints() {
    let dir = tempfile::tempdir().unwrap();
    let pkg = gen3_with(dir.path(), |t| {
        t.replace(
            "home = [0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57]",
            "home = [0.0, 0.26, 3.14, -2.27, 0.0, 0.96]",
        )
        .replace(
            "joint_step = [0.3, 0.2, 0.0, 0.3, 0.0, 0.2, 0.3]",
            "joint_step = [0.3, 0.2, 0.0, 0.3, 0.0, 0.2]",
        )
    });
    let e = refused(&pkg);
    assert_eq!(e.key.as_deref(), Some("robot.home"), "{e}");
    assert!(e.to_string().contains("6 entries: accepted 7"), "{e}");
    let pkg = gen3_with(dir.path(), |t| {
        t.replace(
            "joint_step = [0.3, 0.2, 0.0, 0.3, 0.0, 0.2, 0.3]",
            "joint_step = [0.3, 0.2, 0.0, -0.5, 0.0, 0.2, 0.3]",
        )
    });
    let e = refused(&pkg);
    assert_eq!(e.key.as_deref(), Some("demo.joint_step[3]"), "{e}");
    assert!(e.to_string().contains("-2.57"), "{e}");
}
