//! The plant's links against a scene: energy in contact with friction, the
//! force a known torque presses with, and the two integration schemes in
//! contact.

use crate::common;
use common::{POSE, gen3, lowest_sphere, step, with_obstacle};
use model::math::{Jacobian, JointVector};
use model::{Data, ReferenceFrame, forward_kinematics, frame_jacobian, gravity};
use nalgebra::Vector3;
use sim_plant::{Command, Integrator, Plant, PlantParams};

/// The limp arm (no current, joint and contact friction on) falls from
/// `POSE` onto a table that touches its lowest sphere: its energy
/// (kinetic, gravity, joint springs, end stops, the contact springs'
/// ½ k δ²) never rises by more than the integrator's ripple, and contact
/// friction and damping take a good part of it.
#[test]
fn contact_with_friction_takes_energy_and_never_gives_it() {
    for integrator in [Integrator::MultiRate, Integrator::AbaPerSubstep] {
        let probe = gen3(|_| {});
        let (z, _) = lowest_sphere(&probe, &POSE);
        let mut plant = gen3(|p| {
            p.integrator = integrator;
            p.switches.no_limits = true;
            with_obstacle(
                p,
                &format!("name = \"table\"\nshape = \"plane\"\nposition = [0.0, 0.0, {z}]"),
            );
        });
        plant.reset_at_rest(&POSE).unwrap();
        let zero = [0.0; 7];
        let e0 = plant.energy().total();
        let (mut prev, mut worst_rise, mut touching, mut peak) = (e0, 0.0_f64, 0, 0.0_f64);
        for _ in 0..3_000 {
            step(&mut plant, &zero);
            let e = plant.energy();
            worst_rise = worst_rise.max(e.total() - prev);
            prev = e.total();
            if !plant.contacts().is_empty() {
                touching += 1;
                peak = peak.max(e.contact);
            }
        }
        println!(
            "contact, friction on ({integrator:?}): E0 = {e0:.4} J, E(3 s) = {prev:.4} J, worst rise per period {worst_rise:.3e} J, {touching} periods in contact, contact energy up to {peak:.3e} J"
        );
        assert!(touching > 1000, "in contact for {touching} periods only");
        assert!(peak > 0.0);
        // The joints' own test allows 1e-4 J of integrator ripple per
        // period; contact must not add to it.
        assert!(
            worst_rise < 1e-4,
            "energy rose by {worst_rise} J in one period"
        );
        assert!(prev < e0 - 1.0, "only {} J dissipated", e0 - prev);
    }
}

/// One sphere on the end frame, a table 1 mm below it, and a law that
/// holds the arm up and presses down with `press` N: τ = g(q) + J_pᵀ F −
/// D q̇, F = (0, 0, −press) (J_p the sphere centre's Jacobian, D = 2 Nm s/rad damping the
/// null space). Joints frictionless, so that at rest τ_J = τ exactly.
/// Returns the plant after `seconds`.
fn press(
    integrator: Integrator,
    press: f64,
    seconds: f64,
    edit: impl Fn(&mut PlantParams),
) -> Plant {
    let probe = gen3(|_| {});
    let model = probe.model().clone();
    let end = model.frame_id("end_effector_link").unwrap();
    let r = 0.03;
    let mut data = Data::new(&model);
    let q0 = JointVector::from_column_slice(&POSE);
    forward_kinematics(&model, &mut data, &q0);
    let z = model::frame_placement(&model, &data, end).translation.z - r - 1.0e-3;
    let mut plant = gen3(|p| {
        p.integrator = integrator;
        p.switches.frictionless = true;
        p.contact_sphere = vec![sim_plant::scene::ContactSphere {
            link: "end_effector_link".into(),
            center: [0.0; 3],
            radius: r,
        }];
        with_obstacle(
            p,
            &format!("name = \"table\"\nshape = \"plane\"\nposition = [0.0, 0.0, {z}]"),
        );
        edit(p);
    });
    plant.reset_at_rest(&POSE).unwrap();
    let k_t: Vec<f64> = plant
        .params()
        .joint
        .iter()
        .map(|j| j.torque_constant)
        .collect();
    let mut jac = Jacobian::zeros(7);
    let mut current = [0.0; 7];
    for _ in 0..(seconds * 1000.0) as usize {
        let s = plant.true_state();
        let (q, qd) = (s.q.clone(), s.qd.clone());
        let g = gravity(&model, &mut data, &q).clone();
        frame_jacobian(
            &model,
            &data,
            end,
            ReferenceFrame::LocalWorldAligned,
            &mut jac,
        );
        for i in 0..7 {
            // The link feels τ − g = J_pᵀ F with F = (0, 0, −press).
            let tau = g[i] - jac[(2, i)] * press - 2.0 * qd[i];
            current[i] = tau / k_t[i];
        }
        plant
            .step(Some(&Command {
                current: &current,
                brake: false,
            }))
            .unwrap();
    }
    plant
}

fn total_force(plant: &Plant) -> Vector3<f64> {
    plant.contacts().iter().map(|c| c.force).sum()
}

/// At rest the table pushes back with exactly the force the torque
/// presses with (within 1 %), sinking F / k into it.
#[test]
fn a_known_torque_presses_with_its_force() {
    for integrator in [Integrator::MultiRate, Integrator::AbaPerSubstep] {
        let plant = press(integrator, 20.0, 3.0, |_| {});
        let f = total_force(&plant);
        let c = plant.contacts()[0];
        println!(
            "pressing 20 N ({integrator:?}): contact force [{:.4}, {:.4}, {:.4}] N, depth {:.4e} m",
            f.x, f.y, f.z, c.depth
        );
        assert_eq!(plant.contacts().len(), 1);
        assert!((f.z - 20.0).abs() < 0.2, "normal force {} N", f.z);
        assert!(f.xy().norm() < 0.2, "tangential force {} N", f.xy().norm());
        let k = plant.params().scene.contact.stiffness;
        assert!(
            (c.depth - 20.0 / k).abs() < 0.02 * 20.0 / k,
            "depth {}",
            c.depth
        );
        assert!(plant.true_state().qd.amax() < 1e-3);
    }
}

/// The multi-rate scheme, whose contact is linearised about each chunk's
/// middle, against the reference that evaluates it at every substep: the
/// same press gives the same link trajectory.
#[test]
fn multi_rate_contact_agrees_with_the_reference() {
    let a = press(Integrator::MultiRate, 20.0, 0.5, |_| {});
    let b = press(Integrator::AbaPerSubstep, 20.0, 0.5, |_| {});
    let dq = (&a.true_state().q - &b.true_state().q).amax();
    let df = (total_force(&a) - total_force(&b)).norm();
    println!("multi-rate vs reference in contact after 0.5 s: |dq| {dq:.3e} rad, |dF| {df:.3e} N");
    assert!(dq < 1e-5, "{dq}");
    assert!(df < 0.05, "{df}");
}

/// A stiffer table than the substep resolves is refused at construction,
/// the contact stiffness named.
#[test]
fn a_table_too_stiff_for_the_substep_is_refused() {
    let mut p = PlantParams::gen3();
    with_obstacle(&mut p, "name = \"t\"\nshape = \"plane\"\nstiffness = 1.0e9");
    let e = Plant::new(model::Model::gen3(), p.clone())
        .unwrap_err()
        .to_string();
    assert!(e.contains("substep"), "{e}");
    p.scene.obstacle[0].stiffness = Some(1.0e5);
    Plant::new(model::Model::gen3(), p).unwrap();
}
