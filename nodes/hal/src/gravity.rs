//! g(q) from the robot package's model, for backends whose device
//! compensates gravity itself ([`hal::gravity`]): `hal` links no model,
//! the `hal` process does.

use std::sync::Arc;

use hal::gravity::{Gravity, GravitySource};
use model::math::JointVector;
use model::{Data, Model};

/// The package's model, shared by every instance made from it.
#[derive(Debug)]
pub struct PackageGravity {
    model: Arc<Model>,
    robot: String,
    payload_mass: f64,
}

impl PackageGravity {
    /// g(q) of `model`, the package `robot`'s, which carries a payload of
    /// `payload_mass` kg at its end frame (0: none).
    pub fn new(model: Model, robot: &str, payload_mass: f64) -> Self {
        Self {
            model: Arc::new(model),
            robot: robot.to_owned(),
            payload_mass,
        }
    }
}

impl GravitySource for PackageGravity {
    fn make(&self) -> Box<dyn Gravity> {
        let n = self.model.nq();
        Box::new(ModelGravity {
            data: Data::new(&self.model),
            model: Arc::clone(&self.model),
            q: JointVector::zeros(n),
        })
    }

    fn describe(&self) -> String {
        format!(
            "robot package {}'s model, {} joints",
            self.robot,
            self.model.nq()
        )
    }

    fn payload_mass(&self) -> f64 {
        self.payload_mass
    }
}

/// One backend's workspace: the model's data and the position vector,
/// made once.
struct ModelGravity {
    model: Arc<Model>,
    data: Data,
    q: JointVector,
}

impl Gravity for ModelGravity {
    fn gravity(&mut self, q: &[f64], tau_g: &mut [f64]) {
        self.q.as_mut_slice().copy_from_slice(q);
        let g = model::gravity(&self.model, &mut self.data, &self.q);
        tau_g.copy_from_slice(g.as_slice());
    }
}
