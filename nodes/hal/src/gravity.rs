//! g(q) from the robot package's model, for backends whose device
//! compensates gravity itself ([`hal::gravity`]): `hal` links no model,
//! the `hal` process does.

use std::sync::Arc;

use hal::gravity::{FlangeLoad, Gravity, GravitySource};
use model::math::JointVector;
use model::{Data, Model};

/// The package's model, shared by every instance made from it.
#[derive(Debug)]
pub struct PackageGravity {
    model: Arc<Model>,
    robot: String,
    flange_load: Result<Option<FlangeLoad>, String>,
}

impl PackageGravity {
    /// g(q) of `model`, the model of `pkg` (named `robot` on the command
    /// line), with its payload in the flange's frame.
    pub fn new(model: Model, pkg: &robots::Package, robot: &str) -> Self {
        let flange_load = model
            .package_payload_at_flange(pkg)
            .map(|l| l.map(|(mass, com)| FlangeLoad { mass, com }))
            .map_err(|e| e.to_string());
        Self {
            model: Arc::new(model),
            robot: robot.to_owned(),
            flange_load,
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

    fn flange_load(&self) -> Result<Option<FlangeLoad>, String> {
        self.flange_load.clone()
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
