//! `Plant::step` allocates nothing: a counting global allocator (own test
//! binary, one test, so no other thread allocates meanwhile).

use model::Model;
use model::math::Vector6;
use sim_plant::{Command, Plant, PlantParams};

/// A table whose top cuts 5 mm into the arm's lowest sphere at `POSE`.
fn table(p: &mut PlantParams) {
    let probe = crate::common::gen3(|_| {});
    let (z, _) = crate::common::lowest_sphere(&probe, &crate::common::POSE);
    crate::common::with_obstacle(
        p,
        &format!(
            "name = \"table\"\nshape = \"box\"\nposition = [0.0, 0.0, {}]\nhalf_extents = [2.0, 2.0, 0.1]",
            z + 0.005 - 0.1
        ),
    );
}

#[test]
fn step_allocates_nothing_in_any_mode() {
    let modes: [fn(&mut PlantParams); 7] = [
        |_| {},
        table,
        |p| {
            p.integrator = sim_plant::Integrator::AbaPerSubstep;
            table(p);
        },
        |p| p.integrator = sim_plant::Integrator::AbaPerSubstep,
        |p| p.switches.rigid = true,
        |p| {
            p.switches.rigid = true;
            p.switches.no_rotor_inertia = true;
        },
        |p| p.switches.frictionless = true,
    ];
    // The counter counts (so a zero below means something).
    assert!(alloc_count::count(|| std::hint::black_box(vec![1u8; 16])).0 > 0);
    let q0 = crate::common::POSE;
    for edit in modes {
        let mut p = PlantParams::gen3();
        edit(&mut p);
        let mut plant = Plant::new(Model::gen3(), p).unwrap();
        plant.reset_at_rest(&q0).unwrap();
        let frame = plant.model().frame_id("end_effector_link").unwrap();
        let current = [0.5, -0.5, 0.3, 0.2, -0.1, 0.1, 9.0];
        let mut touched = 0;
        let (allocations, ()) = alloc_count::count(|| {
            plant
                .apply_wrench_id(frame, Vector6::new(1.0, 2.0, 3.0, 0.0, 0.1, 0.0), 0.01)
                .unwrap();
            for k in 0..300 {
                let cmd = Command {
                    current: &current,
                    brake: k > 250,
                };
                let r = plant
                    .step(if k % 7 == 0 { None } else { Some(&cmd) })
                    .unwrap();
                assert!(r.tau_s[0].is_finite());
                let _ = plant.energy();
                touched += plant.contacts().len();
            }
        });
        assert_eq!(allocations, 0, "step allocated {allocations} times");
        if !plant.params().scene.obstacle.is_empty() {
            assert!(touched > 0, "the table was never touched");
        }
        assert!(plant.true_state().t > 0.29);
        if plant.params().integrator == sim_plant::Integrator::MultiRate
            && !plant.params().switches.rigid
        {
            // 9 A on joint 7 spins it fast: split periods ran too.
            assert!(plant.link_evaluations() > 300);
        }
    }
}
