//! The unit tests of [`super`].

use super::*;

fn gen3() -> (wire::service::Namespace, Vec<String>) {
    let robot = TargetArgs::new("gen3", None);
    let pkg = robot.package().unwrap();
    let model = ::system::config::package_model(&pkg).unwrap();
    (
        robot.namespace().unwrap(),
        model.joints().iter().map(|j| j.name.clone()).collect(),
    )
}

#[test]
fn the_committed_layout_is_the_generated_one_and_names_real_fields() {
    let (ns, joints) = gen3();
    let file = concat!(env!("CARGO_MANIFEST_DIR"), "/foxglove/pliant.json");
    let text = std::fs::read_to_string(file).unwrap();
    let committed: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(
        committed,
        layout(ns.as_str(), &joints),
        "{file} is stale: regenerate it with `pliant view --layout {LAYOUT_FILE}`"
    );
    let n = check_layout(&committed, &advertised(&ns, &joints)).unwrap();
    // 7 q_s + 7 q_d + 7 tau_c + 7 f + 4 hops + status.compute_ns.
    assert_eq!(n, 33);
    let paths = layout_paths(&committed);
    assert!(paths.contains(&"pliant/gen3/hal/sensors.q_s.joint_1".to_string()));
    assert!(paths.contains(&"pliant/gen3/tools/setpoint.q_d.joint_7".to_string()));
}

#[test]
fn a_path_to_a_missing_field_or_topic_is_refused() {
    let (ns, joints) = gen3();
    let topics = advertised(&ns, &joints);
    let bad = |path: &str| {
        let l = json!({"configById": {"Plot!x": {"paths": [{"value": path}]}}});
        check_layout(&l, &topics).unwrap_err().to_string()
    };
    assert!(bad("pliant/gen3/hal/sensors.q_x.joint_1").contains("no field q_x.joint_1"));
    assert!(bad("pliant/gen3/hal/sensors.q_s.joint_9").contains("no field"));
    assert!(bad("pliant/gen3/hal/nothing.q_s.joint_1").contains("no channel"));
    assert!(bad("pliant/gen3/hal/sensors.q_s").contains("not a number"));
}

#[test]
fn topics_outside_the_bare_alphabet_are_quoted() {
    let t = path_topic("pliant/view-1/hal/sensors");
    assert_eq!(t, "\"pliant/view-1/hal/sensors\"");
    let p = format!("{t}.q_s.joint_1");
    assert_eq!(
        split_path(&p),
        Some(("pliant/view-1/hal/sensors", "q_s.joint_1"))
    );
    assert_eq!(
        split_path("pliant/gen3/hal/sensors.q_s.joint_1"),
        Some(("pliant/gen3/hal/sensors", "q_s.joint_1"))
    );
    let l = layout("view-1", &["a".to_string()]);
    assert!(
        layout_paths(&l)
            .iter()
            .all(|p| p.starts_with("\"pliant/view-1/"))
    );
}

#[test]
fn latency_needs_every_stamp_in_order() {
    let t = wire::Torques {
        sensor_seq: 5,
        hal_instance_id: 9,
        sensor_stamp_ns: 1_000,
        sensor_taken_ns: 1_300,
        sent_ns: 1_700,
        ..Default::default()
    };
    let mut sensors = VecDeque::new();
    assert!(latency_of(&t, &sensors).is_none(), "no sensors");
    sensors.push_back((9, 5, 1_000, 600));
    let v = latency_of(&t, &sensors).unwrap();
    assert_eq!(v["plant_to_hal_ns"], 400);
    assert_eq!(v["hal_to_controller_ns"], 300);
    assert_eq!(v["controller_answer_ns"], 400);
    assert_eq!(v["sensors_to_command_ns"], 700);
    let late = wire::Torques {
        sent_ns: 1_200,
        ..t
    };
    assert!(latency_of(&late, &sensors).is_none(), "out of order");
    let other = wire::Torques {
        hal_instance_id: 8,
        ..t
    };
    assert!(latency_of(&other, &sensors).is_none(), "another HAL");
}
