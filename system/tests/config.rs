//! The system configuration loader (`system::config`): partial tables merge
//! over the defaults at any depth, and every refusal names the file, line,
//! key path, value and accepted range, including the checks between tables.

use system::config::{ConfigError, defaults, load_str};

fn ok(text: &str) -> system::config::SystemConfig {
    load_str(text, "sys.toml").unwrap_or_else(|e| panic!("{text}\n-> {e}"))
}

fn bad(text: &str) -> ConfigError {
    match load_str(text, "sys.toml") {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e,
    }
}

/// Asserts the error's key, line and that its text carries `parts`.
fn assert_err(e: &ConfigError, key: &str, line: Option<usize>, parts: &[&str]) {
    let text = e.to_string();
    assert_eq!(e.key.as_deref(), Some(key), "{text}");
    assert_eq!(e.line, line, "{text}");
    assert!(text.starts_with("sys.toml"), "{text}");
    assert!(text.contains(key), "{text}");
    for p in parts {
        assert!(text.contains(p), "'{p}' missing in: {text}");
    }
}

#[test]
fn the_empty_file_is_the_defaults() {
    assert_eq!(ok(""), defaults());
}

#[test]
fn a_file_with_only_a_hal_table_works() {
    let c = ok("[hal]\ncurrent_limit = [8, 8, 8, 8, 4, 4, 4]\n");
    let d = defaults();
    assert_eq!(c.plant, d.plant);
    assert_eq!(c.controller, d.controller);
    assert_eq!(
        c.hal.current_limit,
        Some(vec![8.0, 8.0, 8.0, 8.0, 4.0, 4.0, 4.0])
    );
}

#[test]
fn plant_switches_frictionless_alone_works() {
    let c = ok("[plant.switches]\nfrictionless = true\n");
    let d = defaults();
    assert!(c.plant.switches.frictionless);
    assert!(!c.plant.switches.rigid);
    assert_eq!(c.plant.joint, d.plant.joint);
    assert_eq!(c.plant.substeps, d.plant.substeps);
}

#[test]
fn plant_substeps_1_gives_the_stability_check_message() {
    let e = bad("[plant]\nsubsteps = 1\n");
    assert_err(
        &e,
        "plant.substeps",
        Some(2),
        &[
            "plant.substeps = 1",
            "stability check",
            "omega_max",
            "substeps >= ",
        ],
    );
}

#[test]
fn joint_entries_merge_by_index() {
    let c = ok("[[plant.joint]]\n[[plant.joint]]\nstiffness = 3000.0\n");
    let d = defaults();
    assert_eq!(c.plant.joint[1].stiffness, 3000.0);
    assert_eq!(c.plant.joint[1].name, "joint_2");
    assert_eq!(c.plant.joint[1].damping, d.plant.joint[1].damping);
    assert_eq!(c.plant.joint[0], d.plant.joint[0]);
    assert_eq!(c.plant.joint[6], d.plant.joint[6]);
    let e = bad("[[plant.joint]]\n[[plant.joint]]\nstiffness = -5\n");
    assert_err(
        &e,
        "plant.joint[1].stiffness",
        Some(3),
        &["= -5", "accepted > 0 Nm/rad"],
    );
    let e = bad("[[plant.joint]]\nname = \"joint_4\"\n");
    assert_err(
        &e,
        "plant.joint[0].name",
        Some(2),
        &["'joint_4'", "'joint_1'"],
    );
}

#[test]
fn wrong_types_name_key_value_and_what_is_accepted() {
    let e = bad("[controller]\ndt = \"fast\"\n");
    assert_err(&e, "controller.dt", Some(2), &["\"fast\"", "f64"]);
    let e = bad("[plant.switches]\nrigid = 1\n");
    assert_err(&e, "plant.switches.rigid", Some(2), &["= 1", "bool"]);
    let e = bad("[controller.gains]\nkp = \"stiff\"\n");
    assert_err(
        &e,
        "controller.gains.kp",
        Some(2),
        &["\"stiff\"", "a list of rows"],
    );
    let e = bad("[hal]\ncurrent_limit = 8\n");
    assert_err(&e, "hal.current_limit", Some(2), &["8", "list of numbers"]);
    let e = bad("plant = 3\n");
    assert_err(&e, "plant", Some(1), &["plant = 3", "accepted a table"]);
}

#[test]
fn unknown_keys_and_tables_are_refused_with_their_path() {
    let e = bad("[controller.gains]\nkpp = 1\n");
    assert_err(
        &e,
        "controller.gains.kpp",
        Some(2),
        &["unknown field", "kp"],
    );
    let e = bad("\n[plant]\nsubstpes = 3\n");
    assert_err(
        &e,
        "plant.substpes",
        Some(3),
        &["unknown field", "substeps"],
    );
    let e = bad("[[plant.joint]]\nstiffnes = 3\n");
    assert_err(&e, "plant.joint[0].stiffnes", Some(2), &["unknown field"]);
    let e = bad("[hal]\nspeed = [1]\n");
    assert_err(
        &e,
        "hal.speed",
        Some(2),
        &["unknown key", "torque_constant"],
    );
    let e = bad("[plantt]\nseed = 1\n");
    assert_err(
        &e,
        "plantt",
        Some(1),
        &["unknown table", "controller, plant, scene, hal"],
    );
}

#[test]
fn nan_inf_negative_and_huge_values_are_refused_with_the_range() {
    let e = bad("[plant.limits]\nstiffness = nan\n");
    assert_err(&e, "plant.limits.stiffness", Some(2), &["= nan", "finite"]);
    let e = bad("[controller]\nalpha = inf\n");
    assert_err(&e, "controller.alpha", Some(2), &["= inf", "finite"]);
    // Even in a disabled extension.
    let e = bad("[controller.null_space]\ndamping = -inf\n");
    assert_err(
        &e,
        "controller.null_space.damping",
        Some(2),
        &["-inf", "finite"],
    );
    let e = bad("[hal]\ntorque_constant = [11, 11, 11, nan, 7.6, 7.6, 7.6]\n");
    assert_err(&e, "hal.torque_constant[3]", Some(2), &["nan", "finite"]);
    let e = bad("[controller]\nalpha = 1.5\n");
    assert_err(
        &e,
        "controller.alpha",
        Some(2),
        &["= 1.5", "0 <= alpha < 1"],
    );
    let e = bad("[plant]\nsubsteps = -1\n");
    assert_err(
        &e,
        "plant.substeps",
        Some(2),
        &["-1", "accepted an integer 0..=4294967295"],
    );
    let e = bad("[plant]\nsubsteps = 99999999999\n");
    assert_err(
        &e,
        "plant.substeps",
        Some(2),
        &["99999999999", "0..=4294967295"],
    );
    let e = bad("[plant.brake]\ntimeout = -0.01\n");
    assert_err(&e, "plant.brake.timeout", Some(2), &["= -0.01", "> 0 s"]);
    let e = bad("[hal]\ncurrent_limit = [8, 8, 8, 8, 4, 4, -4]\n");
    assert_err(&e, "hal.current_limit[6]", Some(2), &["-4", "> 0"]);
    // A huge stiffness makes a mode no substep resolves.
    let e = bad("[[plant.joint]]\nstiffness = 1e300\n");
    assert_err(&e, "plant.substeps", None, &["stability check"]);
    let e = bad("[controller.gains]\nks = 0\n");
    assert_err(&e, "controller.gains.ks", Some(2), &["positive definite"]);
}

#[test]
fn joint_counts_must_agree_with_the_model() {
    let e = bad("[hal]\ntorque_constant = [11, 11]\ncurrent_limit = [8, 8]\n");
    assert_err(
        &e,
        "hal.torque_constant",
        Some(2),
        &["2 entries", "accepted 7"],
    );
    let e = bad("[hal]\ncurrent_limit = [8, 8]\n");
    assert_err(
        &e,
        "hal.current_limit",
        Some(2),
        &["7 entries", "current_limit has 2"],
    );
    let e = bad("[controller.gains]\nkp = [1, 2, 3]\n");
    assert_err(&e, "controller.gains.kp", Some(2), &["3 values", "7"]);
    let mut eight = String::new();
    for _ in 0..7 {
        eight.push_str("[[plant.joint]]\n");
    }
    let gen3 = robots::BUILTIN[0].robot_toml;
    let joint = &gen3[gen3.find("[[plant.joint]]").unwrap()..];
    let joint =
        joint[..joint[1..].find("[[plant.joint]]").unwrap() + 1].replace("joint_1", "joint_8");
    eight.push_str(&joint);
    let e = bad(&eight);
    assert_err(
        &e,
        "plant.joint",
        Some(1),
        &["8 [[joint]] tables", "7 joints"],
    );
}

#[test]
fn controller_torque_limit_is_checked_against_hal_current_limit_times_torque_constant() {
    // Gen3: 11 Nm/A x 8 A = 88 Nm >= the 39 Nm URDF effort; 1 A gives 11 Nm.
    let e = bad("[hal]\ncurrent_limit = [1, 8, 8, 8, 4, 4, 4]\n");
    assert_err(
        &e,
        "hal.current_limit[0]",
        Some(2),
        &[
            "joint 0",
            "39 Nm",
            "1 A x 11 Nm/A = 11 Nm",
            "accepted <= 11 Nm",
        ],
    );
    let e = bad("[controller.torque_limit]\nmax = 100\n");
    assert_err(
        &e,
        "controller.torque_limit.max",
        Some(2),
        &["100 Nm", "= 88 Nm", "accepted <= 88 Nm"],
    );
    // Below the HAL's limit it is fine; with the limit off it is the user's call.
    ok("[controller.torque_limit]\nmax = 30\n");
    ok(
        "[hal]\ncurrent_limit = [1, 8, 8, 8, 4, 4, 4]\n[controller.torque_limit]\nenabled = false\n",
    );
}

#[test]
fn controller_dt_must_be_the_plant_control_period() {
    let e = bad("[controller]\ndt = 0.002\n");
    assert_err(
        &e,
        "controller.dt",
        Some(2),
        &["0.002 s", "0.001 s", "accepted equal"],
    );
    ok("[controller]\ndt = 0.002\n[plant]\ncontrol_period = 0.002\nsubsteps = 20\n");
}

/// Issue 24: one control period. The HAL's tick is the plant's period
/// (written into the HAL's file), and a `[hal] control_period` that
/// contradicts it is refused naming both values.
#[test]
fn the_hal_period_is_the_one_control_period() {
    let c = ok("[controller]\ndt = 0.002\n[plant]\ncontrol_period = 0.002\nsubsteps = 20\n");
    assert_eq!(c.hal.control_period, Some(0.002));
    assert_eq!(
        c.to_table()["hal"]["control_period"].as_float(),
        Some(0.002)
    );
    assert_eq!(defaults().hal.control_period, Some(0.001));
    let c = ok("[hal]\ncontrol_period = 0.001\n");
    assert_eq!(c.hal.control_period, Some(0.001));
    let e = bad("[hal]\ncontrol_period = 0.002\n");
    assert_err(
        &e,
        "hal.control_period",
        Some(2),
        &[
            "0.002 s",
            "plant.control_period = 0.001 s",
            "accepted equal",
        ],
    );
    let e = bad("[hal]\ncontrol_period = -1\n");
    assert_err(
        &e,
        "hal.control_period",
        Some(2),
        &["-1", "accepted a number of seconds"],
    );
}

#[test]
fn not_toml_gives_the_line() {
    let e = bad("[plant]\nseed = = 3\n");
    assert_eq!(e.line, Some(2), "{e}");
    assert!(e.to_string().contains("not valid TOML"), "{e}");
}

#[test]
fn a_rejected_file_changes_nothing() {
    let good = "[plant]\nseed = 7\n";
    let before = ok(good);
    let _ = bad("[plant]\nseed = 8\nsubsteps = 1\n");
    assert_eq!(ok(good), before);
    assert_eq!(before.plant.seed, 7);
}

#[test]
fn show_output_is_a_system_file_that_loads_to_the_same_config() {
    let c = ok("[plant]\nseed = 7\n[controller.gains]\nkl = 0\n");
    let shown = c.to_annotated_toml();
    assert!(
        shown.contains("seed = 7  # sensor-noise RNG seed"),
        "{shown}"
    );
    assert!(shown.contains("[[plant.joint]]"), "{shown}");
    assert!(
        shown.contains("# max: omitted = the URDF effort limit"),
        "{shown}"
    );
    assert_eq!(ok(&shown), c);
}

#[test]
fn a_scene_is_its_own_table_checked_key_by_key_and_shown() {
    let good = "[[scene.obstacle]]\nname = \"table\"\nshape = \"box\"\nposition = [0.5, 0.0, 0.1]\nhalf_extents = [0.3, 0.3, 0.05]\n";
    let c = load_str(good, "sys.toml").unwrap();
    assert_eq!(c.plant.scene.obstacle.len(), 1);
    assert_eq!(
        c.plant.scene.obstacle[0].half_extents,
        Some([0.3, 0.3, 0.05])
    );
    let shown = c.to_annotated_toml();
    assert!(
        shown.contains("[[scene.obstacle]]\nhalf_extents = [0.3, 0.3, 0.05]  # m, > 0 each (box)"),
        "{shown}"
    );
    assert!(shown.contains("[scene.contact]"), "{shown}");
    // What `config show` prints loads again as a system file.
    let again = load_str(&shown, "sys.toml").unwrap();
    assert_eq!(again.plant, c.plant);
    let cases = [
        (
            good.replace("half_extents = [0.3, 0.3, 0.05]\n", "radius = 0.1\n"),
            "scene.obstacle[0].half_extents",
            None,
            "missing: shape = \"box\" needs it",
        ),
        (
            good.replace("0.3, 0.3, 0.05", "0.3, -0.3, 0.05"),
            "scene.obstacle[0].half_extents[1]",
            Some(5),
            "= -0.3: accepted > 0 m",
        ),
        (
            good.replace("shape = \"box\"", "shape = \"cone\""),
            "scene.obstacle[0].shape",
            Some(3),
            "cone",
        ),
        (
            format!("{good}[scene.contact]\nstiffness = -5.0\n"),
            "scene.contact.stiffness",
            Some(7),
            "= -5: accepted > 0 N/m",
        ),
        (
            format!("{good}friction = -1.0\n"),
            "scene.obstacle[0].friction",
            Some(6),
            "= -1: accepted >= 0",
        ),
        (
            "[plant.scene]\nobstacle = []\n".to_string(),
            "plant.scene",
            Some(1),
            "accepted [scene]",
        ),
    ];
    for (text, key, line, part) in cases {
        let e = load_str(&text, "sys.toml").unwrap_err();
        assert_err(&e, key, line, &[part]);
    }
}
