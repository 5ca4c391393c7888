//! A goal inside a wall, in process: the package's own compliant law and
//! its plant in lockstep (the HAL's path mimicked as in
//! `plant_accuracy.rs`), a table under the end frame, and a task goal 2 cm
//! below where the table stops the arm. At rest the table must push back
//! with what the law's task stiffness predicts, K_tp,z × (z − z_d), within
//! 10 %, for every built-in robot:
//! - with frictionless motors, z is where the end frame rests (the goal's
//!   penetration of the table);
//! - with the package's motor friction, z is the law's own nominal end
//!   frame, FK(q_n): stuck motors hold up to their breakaway torque, which
//!   the model-free observer leaves within its static bound
//!   breakaway / (K_r K_l K_lp) (0.023 rad on the Gen3's proximal joints),
//!   so the real arm rests millimetres from the nominal one and the force
//!   measured from the real pose is off by that much stiffness × offset
//!   (printed, not asserted).

use controller::{Controller, Reading, Setpoint};
use model::math::Vector3;
use model::{Data, forward_kinematics, frame_placement};
use sim_plant::{Command, Plant};
use std::collections::BTreeMap;
use tests::{Extra, args};

/// `[[scene.obstacle]]` "table": a box under the package's end frame at
/// home, clear of the base, its top `cut` m above the lowest contact
/// sphere of the end frame's body (negative: below it, a gap).
fn table_under_the_end_frame(pkg: &robots::Package, cut: f64) -> String {
    let model = system::config::package_model(pkg).unwrap();
    let base = system::config::package_config(pkg, &model).unwrap();
    let mut data = Data::new(&model);
    let home = nalgebra::DVector::from_column_slice(&pkg.robot.home);
    forward_kinematics(&model, &mut data, &home);
    let end = model.end_frame();
    let end_body = model.frames()[end.0].body;
    let x_home = frame_placement(&model, &data, end);
    let low = base
        .plant
        .contact_sphere
        .iter()
        .filter(|s| model.frames()[model.frame_id(&s.link).unwrap().0].body == end_body)
        .map(|s| {
            let f = frame_placement(&model, &data, model.frame_id(&s.link).unwrap());
            (f * nalgebra::Point3::from(s.center)).z - s.radius
        })
        .fold(f64::INFINITY, f64::min);
    format!(
        "[[scene.obstacle]]\nname = \"table\"\nshape = \"box\"\nposition = [{}, {}, {}]\nhalf_extents = [0.15, 0.15, 0.05]\n",
        x_home.translation.x,
        x_home.translation.y,
        low + cut - 0.05
    )
}

/// How far above the lowest sphere at home the table's top is, m, and how
/// far below the stopped end frame the goal is.
const GAP: f64 = 0.01;
const INSIDE: f64 = 0.02;

#[test]
fn a_goal_inside_a_table_is_held_at_its_surface_with_the_laws_force() {
    let _machine = tests::shared();
    for b in robots::BUILTIN {
        held_at_the_surface(b.name, true);
        held_at_the_surface(b.name, false);
    }
}

fn held_at_the_surface(robot: &str, frictionless: bool) {
    let pkg = robots::Package::builtin(robot).unwrap();
    let model = system::config::package_model(&pkg).unwrap();
    let base = system::config::package_config(&pkg, &model).unwrap();
    let mut data = Data::new(&model);
    let end = model.end_frame();
    let home = nalgebra::DVector::from_column_slice(&pkg.robot.home);
    forward_kinematics(&model, &mut data, &home);
    let x_home = frame_placement(&model, &data, end);
    let scene = format!(
        "[plant.switches]\nfrictionless = {frictionless}\n{}",
        table_under_the_end_frame(&pkg, -GAP)
    );
    let system = system::config::load_str_over(&scene, "scene.toml", &model, &base).unwrap();
    let k_z = match &system.controller.gains.ktp {
        controller::MatrixSpec::Scalar(s) => *s,
        controller::MatrixSpec::Diagonal(d) => d[2],
        controller::MatrixSpec::Full(rows) => rows[2][2],
    };
    let mut plant = Plant::new(model.clone(), system.plant.clone()).unwrap();
    plant.reset_at_rest(&pkg.robot.home).unwrap();
    let mut law = Controller::new(&system.controller, model.clone()).unwrap();
    let r = plant.readings();
    law.start(&Reading {
        q_s: r.theta.as_slice(),
        qd_s: r.theta_dot.as_slice(),
        tau_s: r.tau_s.as_slice(),
    })
    .unwrap();
    let k_t: Vec<f64> = plant
        .params()
        .joint
        .iter()
        .map(|j| j.torque_constant)
        .collect();
    let n = plant.nq();
    let mut current = vec![0.0; n];
    // The goal: the home pose's orientation, GAP + INSIDE below home (the
    // table stops the arm GAP below home, minus its sinking F / k).
    let goal = x_home.translation.vector - Vector3::new(0.0, 0.0, GAP + INSIDE);
    law.set_setpoint(&Setpoint::Task {
        position: goal,
        orientation: *x_home.rotation.quaternion(),
    })
    .unwrap();
    let mut q_n = nalgebra::DVector::zeros(n);
    for _ in 0..6000 {
        let r = plant.readings();
        let out = law
            .step(&Reading {
                q_s: r.theta.as_slice(),
                qd_s: r.theta_dot.as_slice(),
                tau_s: r.tau_s.as_slice(),
            })
            .unwrap();
        let tau_c = out.tau_c.clone();
        q_n.copy_from(&out.q_n);
        plant
            .step(Some(&Command {
                current: &current,
                brake: false,
            }))
            .unwrap();
        for i in 0..n {
            current[i] = tau_c[i] / k_t[i];
        }
    }
    forward_kinematics(&model, &mut data, &plant.true_state().theta);
    let z_theta = frame_placement(&model, &data, end).translation.z;
    forward_kinematics(&model, &mut data, &q_n);
    let z_n = frame_placement(&model, &data, end).translation.z;

    forward_kinematics(&model, &mut data, &plant.true_state().q);
    let z_e = frame_placement(&model, &data, end).translation.z;
    let f: Vector3 = plant.contacts().iter().map(|c| c.force).sum();
    let z = if frictionless { z_e } else { z_n };
    let predicted = k_z * (z - goal.z);
    println!(
        "{robot}{}: goal {INSIDE} m inside the table; table force {:.3} N along z (|tangential| {:.3} N) on {} spheres; \
         K_tp,z = {k_z} N/m x (z - z_d): {:.3} N from the resting end frame ({:.4} m), {:.3} N from the law's nominal one ({:.4} m), motor side {:.4} m",
        if frictionless {
            ", frictionless motors"
        } else {
            ", motor friction"
        },
        f.z,
        f.xy().norm(),
        plant.contacts().len(),
        k_z * (z_e - goal.z),
        z_e - goal.z,
        k_z * (z_n - goal.z),
        z_n - goal.z,
        z_theta - goal.z,
    );
    assert!(
        !plant.contacts().is_empty(),
        "{robot}: the arm never reached the table"
    );
    assert!(
        (f.z - predicted).abs() <= 0.1 * predicted,
        "{robot}: table force {} N, predicted {predicted} N",
        f.z
    );
    // It rests at the surface: the goal's penetration is (nearly) all of
    // INSIDE, the table giving only F / k.
    assert!(
        (z_e - goal.z - INSIDE).abs() < 0.005,
        "{robot}: {}",
        z_e - goal.z
    );
}

/// A whole lockstep system (real binaries, real shared memory) whose
/// system file puts a table 1 cm under the arm's wrist at home, and a goal
/// 3 cm below home that presses the wrist onto it: `pliant record` takes
/// the plant's contacts like any channel, and each message
/// decodes back into a `wire::Contact` naming the link and the table, the
/// table pushing up.
#[test]
fn a_recording_holds_the_contacts() {
    let _machine = tests::exclusive();
    let pkg = robots::Package::gen3();
    let config = table_under_the_end_frame(&pkg, -0.01);
    let slow = || args(&["--spin-us", "0"]);
    let extra = Extra {
        plant: slow(),
        hal: slow(),
        controller: slow(),
    };
    let mut s = tests::start_configured("contact-rec", "lockstep", &extra, Some(&config));
    s.wait_running(tests::STARTUP).unwrap();
    // A goal 3 cm below home: the wrist comes down onto the table 1 cm
    // below it and presses.
    let model = system::config::package_model(&pkg).unwrap();
    let mut data = Data::new(&model);
    forward_kinematics(
        &model,
        &mut data,
        &nalgebra::DVector::from_column_slice(&pkg.robot.home),
    );
    let x = frame_placement(&model, &data, model.end_frame());
    let p = x.translation.vector;
    let r = x.rotation.quaternion();
    let goal = wire::Setpoint::pose([p.x, p.y, p.z - 0.03], [r.w, r.i, r.j, r.k]).unwrap();
    s.set(goal, Vec::new()).unwrap();
    s.advance(2.0).unwrap();
    let out = s.processes.dir.path().join("run.mcap");
    crate::record::record(&mut s, "1", &out);
    let bytes = std::fs::read(&out).unwrap();
    let topic = format!("pliant/{}/plant/contacts", s.processes.ns.ns);
    let joints: Vec<String> = (1..=7).map(|i| format!("joint_{i}")).collect();
    let mut per_seq: BTreeMap<u64, Vec<wire::Contact>> = BTreeMap::new();
    let mut schema = None;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic != topic {
            continue;
        }
        schema.get_or_insert_with(|| m.channel.schema.as_ref().unwrap().name.clone());
        assert_eq!(m.channel.message_encoding, "json");
        let c: wire::Contact = tools::record::schema::decode(&m.data, &joints).unwrap();
        assert_eq!(m.log_time, c.device_time_ns, "logged at its device time");
        per_seq.entry(c.seq).or_default().push(c);
    }
    assert_eq!(schema.as_deref(), Some("pliant/Contact/v1"));
    println!(
        "{} steps with contacts recorded in 1 s, {} contacts in the last",
        per_seq.len(),
        per_seq.values().last().map_or(0, Vec::len)
    );
    assert!(
        per_seq.len() >= 900,
        "contacts in {} steps only",
        per_seq.len()
    );
    for contacts in per_seq.values() {
        let count = contacts[0].count as usize;
        assert!(count >= 1);
        assert_eq!(contacts.len(), count.min(16), "one message per contact");
        for (k, c) in contacts.iter().enumerate() {
            assert_eq!(c.index as usize, k);
            assert_eq!(c.link(), "bracelet_link");
            assert_eq!(c.obstacle(), "table");
            assert!(c.force[2] > 0.0 && c.depth > 0.0, "{c:?}");
        }
    }
    s.into_processes().stop_and_check_clean();
}
