//! Shared by the kortex backend tests: a gravity-compensating controller.

#![allow(dead_code)]

use model::math::JointVector;
use model::{Data, Model, gravity};
use wire::{ControlMode as LawMode, Sensors, Torques};

/// A gravity-compensating controller: tau_c = g(q_s) (+ `extra` on the
/// last joint), answering each sample.
pub struct GravityComp {
    model: Model,
    data: Data,
    q: JointVector,
    cmd: Torques,
}

impl GravityComp {
    pub fn new(id: u64) -> Self {
        let model = Model::gen3();
        let data = Data::new(&model);
        let mut cmd = Torques::new(7, LawMode::Joint).unwrap();
        cmd.hal_instance_id = id;
        Self {
            model,
            data,
            q: JointVector::zeros(7),
            cmd,
        }
    }

    pub fn answer(&mut self, s: &Sensors, seq: u64, extra: f64) -> &Torques {
        self.q.as_mut_slice().copy_from_slice(s.q_s());
        let g = gravity(&self.model, &mut self.data, &self.q);
        self.cmd.tau_c_mut().copy_from_slice(g.as_slice());
        self.cmd.tau_c_mut()[6] += extra;
        self.cmd.sensor_seq = seq;
        &self.cmd
    }

    pub fn g(&mut self, q: &[f64]) -> Vec<f64> {
        self.q.as_mut_slice().copy_from_slice(q);
        gravity(&self.model, &mut self.data, &self.q)
            .as_slice()
            .to_vec()
    }
}
