//! Shared helpers of the integration tests.
#![allow(dead_code)]

use model::Model;
use sim_plant::{Command, Plant, PlantParams};

/// A Gen3 plant with `edit` applied to the default parameters.
pub fn gen3(edit: impl FnOnce(&mut PlantParams)) -> Plant {
    let mut p = PlantParams::gen3();
    edit(&mut p);
    Plant::new(Model::gen3(), p).unwrap()
}

/// A Gen3 plant without gravity.
pub fn gen3_no_gravity(edit: impl FnOnce(&mut PlantParams)) -> Plant {
    let mut p = PlantParams::gen3();
    edit(&mut p);
    let mut m = Model::gen3();
    m.set_gravity(nalgebra::Vector3::zeros());
    Plant::new(m, p).unwrap()
}

/// A pose away from singularities and limits, rad.
pub const POSE: [f64; 7] = [0.3, 0.6, -0.4, -1.2, 0.5, 0.8, -0.2];

/// Step with `current` and the brakes released.
pub fn step(plant: &mut Plant, current: &[f64]) {
    plant
        .step(Some(&Command {
            current,
            brake: false,
        }))
        .unwrap();
}
