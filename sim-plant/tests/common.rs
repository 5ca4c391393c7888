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

/// The lowest point of the plant's contact spheres at link position `q`,
/// world z, m, and the sphere's index.
pub fn lowest_sphere(plant: &Plant, q: &[f64]) -> (f64, usize) {
    let model = plant.model();
    let mut data = model::Data::new(model);
    model::forward_kinematics(model, &mut data, &nalgebra::DVector::from_column_slice(q));
    let mut low = (f64::INFINITY, 0);
    for (i, s) in plant.params().contact_sphere.iter().enumerate() {
        let id = model.frame_id(&s.link).unwrap();
        let f = model::frame_placement(model, &data, id);
        let c = f * nalgebra::Point3::from(s.center);
        if c.z - s.radius < low.0 {
            low = (c.z - s.radius, i);
        }
    }
    low
}

/// `[scene]` with one obstacle given as TOML (a `[[scene.obstacle]]` body).
pub fn with_obstacle(p: &mut PlantParams, obstacle: &str) {
    *p = p
        .merged_with_toml(&format!("[[scene.obstacle]]\n{obstacle}\n"))
        .unwrap();
}
