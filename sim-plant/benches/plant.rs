//! Plant steps per second on the Gen3 (one step = one 1 ms control period).
//!
//! `cargo bench -p sim-plant`; `sim-plant/benches/vs-mujoco` runs it between
//! two timings of MuJoCo's rigid 1 ms step of the same arm and prints the
//! ratios. Goals: rigid + frictionless at one substep per period ≥ 285 000
//! steps/s (issue 4: MuJoCo 4.0.1, Euler 1 ms, on this machine kind); one
//! elastic period (10 substeps) no dearer than MuJoCo's rigid step (issue
//! 18: `elastic_multi_rate_held_10khz_substeps`, the arm held as under a
//! controller). The `elastic_full_*` ids are the reference scheme (ABA in
//! every substep), kept under their names from before the multi-rate
//! scheme.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use model::math::JointVector;
use model::{Data, Model, gravity};
use sim_plant::{Command, Integrator, Plant, PlantParams};
use std::hint::black_box;

use std::f64::consts::{FRAC_PI_2, PI};

/// The Gen3 "home" pose, rad.
const Q0: [f64; 7] = [
    0.0,
    0.261_799_39,
    PI,
    -2.268_928_03,
    0.0,
    0.959_931_09,
    FRAC_PI_2,
];

fn plant(edit: impl FnOnce(&mut PlantParams)) -> Plant {
    let mut p = PlantParams::gen3();
    edit(&mut p);
    let mut plant = Plant::new(Model::gen3(), p).unwrap();
    plant.reset_at_rest(&Q0).unwrap();
    plant
}

fn bench(c: &mut Criterion, name: &str, plant: Plant) {
    bench_with(c, name, plant, [0.1; 7]);
}

/// Step `plant` with `current` (A) held, from the home pose at rest.
fn bench_with(c: &mut Criterion, name: &str, mut plant: Plant, current: [f64; 7]) {
    let mut g = c.benchmark_group("plant_step");
    g.throughput(Throughput::Elements(1));
    let mut k = 0u64;
    g.bench_function(name, |b| {
        b.iter(|| {
            // Re-start now and then so the arm never runs away.
            k += 1;
            if k.is_multiple_of(2000) {
                plant.reset_at_rest(&Q0).unwrap();
            }
            let r = plant
                .step(Some(&Command {
                    current: black_box(&current),
                    brake: false,
                }))
                .unwrap();
            black_box(r.tau_s[0]);
        })
    });
    g.finish();
    if plant.link_evaluations() > 0 {
        println!(
            "{name}: {:.2} link evaluations per period",
            plant.link_evaluations() as f64 / k.max(1) as f64
        );
    }
}

fn benches(c: &mut Criterion) {
    let rigid = |p: &mut PlantParams| {
        p.switches.rigid = true;
        p.switches.frictionless = true;
        p.substeps = 1;
    };
    bench(
        c,
        "rigid_frictionless_no_rotor_inertia_1khz_aba",
        plant(|p| {
            rigid(p);
            p.switches.no_rotor_inertia = true;
            p.switches.no_limits = true;
        }),
    );
    bench(
        c,
        "rigid_frictionless_rotor_inertia_1khz_crba",
        plant(rigid),
    );
    // The reference scheme, ABA in every substep (the ids keep their names
    // from before the multi-rate scheme existed).
    let aba = |p: &mut PlantParams| p.integrator = Integrator::AbaPerSubstep;
    bench(c, "elastic_full_10khz_substeps", plant(aba));
    // The fewest substeps the stability check accepts for the Gen3 (8 kHz).
    bench(
        c,
        "elastic_full_8khz_substeps",
        plant(|p| {
            aba(p);
            p.substeps = 8;
        }),
    );
    // The default: link dynamics once per period, springs in 10 substeps.
    // With 0.1 A the arm falls (up to several rad/s), so some periods take
    // more than one evaluation.
    bench(c, "elastic_multi_rate_10khz_substeps", plant(|_| {}));
    // The same arm held by a gravity current, as under a controller: one
    // evaluation per period. Both schemes, for the ratio.
    let held = plant(|_| {});
    let mut data = Data::new(held.model());
    let g = gravity(
        held.model(),
        &mut data,
        &JointVector::from_column_slice(&Q0),
    )
    .clone();
    let mut hold = [0.0; 7];
    for (i, j) in held.params().joint.iter().enumerate() {
        hold[i] = g[i] / j.torque_constant;
    }
    bench_with(c, "elastic_multi_rate_held_10khz_substeps", held, hold);
    // Held, pressing 20 N down on a table that cuts 5 mm into the lowest
    // sphere of the end frame's body at home (issue 28: the same contact as
    // MuJoCo's `--table --press 20` in vs-mujoco).
    let (pressing, press) = pressing_table(&g, 20.0);
    bench_with(
        c,
        "elastic_multi_rate_pressing_table_10khz_substeps",
        pressing,
        press,
    );
    bench_with(c, "elastic_full_held_10khz_substeps", plant(aba), hold);
}

/// The Gen3 at home with a table (a 30 × 30 × 10 cm box under the end
/// frame) 5 mm into the lowest sphere of its end frame's body, and the
/// current that holds it (gravity `g` at home) and presses `force` N down
/// at the end frame: (g + J_pᵀ (0, 0, −force)) / k_t.
fn pressing_table(g: &JointVector, force: f64) -> (Plant, [f64; 7]) {
    let model = Model::gen3();
    let mut data = Data::new(&model);
    let q0 = JointVector::from_column_slice(&Q0);
    model::forward_kinematics(&model, &mut data, &q0);
    let end = model.end_frame();
    let end_body = model.frames()[end.0].body;
    let params = PlantParams::gen3();
    let low = params
        .contact_sphere
        .iter()
        .filter(|s| model.frames()[model.frame_id(&s.link).unwrap().0].body == end_body)
        .map(|s| {
            let f = model::frame_placement(&model, &data, model.frame_id(&s.link).unwrap());
            (f * nalgebra::Point3::from(s.center)).z - s.radius
        })
        .fold(f64::INFINITY, f64::min);
    let x = model::frame_placement(&model, &data, end).translation;
    let params = params
        .merged_with_toml(&format!(
            "[[scene.obstacle]]\nname = \"table\"\nshape = \"box\"\nposition = [{}, {}, {}]\nhalf_extents = [0.15, 0.15, 0.05]\n",
            x.x,
            x.y,
            low + 0.005 - 0.05
        ))
        .unwrap();
    let mut jac = model::math::Jacobian::zeros(7);
    model::frame_jacobian(
        &model,
        &data,
        end,
        model::ReferenceFrame::LocalWorldAligned,
        &mut jac,
    );
    let mut current = [0.0; 7];
    for (i, j) in params.joint.iter().enumerate() {
        current[i] = (g[i] - jac[(2, i)] * force) / j.torque_constant;
    }
    let mut plant = Plant::new(model, params).unwrap();
    plant.reset_at_rest(&Q0).unwrap();
    (plant, current)
}

criterion_group!(plant_benches, benches);
criterion_main!(plant_benches);
