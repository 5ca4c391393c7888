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
    bench_with(c, "elastic_full_held_10khz_substeps", plant(aba), hold);
}

criterion_group!(plant_benches, benches);
criterion_main!(plant_benches);
