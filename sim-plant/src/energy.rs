//! Total mechanical energy of the plant, for validation.

use crate::plant::Plant;
use model::{crba, gravity};

/// Energy terms, J.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Energy {
    /// ½ q̇ᵀ M(q) q̇ (rigid: ½ q̇ᵀ (M + B) q̇), J.
    pub kinetic_link: f64,
    /// ½ Σ B θ̇² (zero in rigid mode, where it is in `kinetic_link`), J.
    pub kinetic_motor: f64,
    /// ½ Σ Ks (θ − q)² (zero in rigid mode), J.
    pub spring: f64,
    /// Gravity potential −g · Σ mᵢ cᵢ of the moving bodies, world frame, J.
    pub potential: f64,
    /// ½ K_stop · penetration² summed over end stops in contact, J.
    pub stops: f64,
    /// ½ k δ² summed over the contact spheres in an obstacle, J.
    pub contact: f64,
}

impl Energy {
    /// Sum of all terms, J.
    pub fn total(&self) -> f64 {
        self.kinetic_link
            + self.kinetic_motor
            + self.spring
            + self.potential
            + self.stops
            + self.contact
    }
}

impl Plant {
    /// The mechanical energy of the true state. Not for the control loop (it
    /// runs CRBA and the gravity pass), but allocation-free.
    pub fn energy(&mut self) -> Energy {
        let n = self.nq();
        let rigid = self.params.switches.rigid;
        let s = &self.state;
        let m = crba(&self.model, &mut self.data, &s.q);
        let mut kinetic_link = 0.0;
        for i in 0..n {
            for j in 0..n {
                kinetic_link += 0.5 * s.qd[i] * m[(i, j)] * s.qd[j];
            }
        }
        let (mut kinetic_motor, mut spring, mut stops) = (0.0, 0.0, 0.0);
        for (i, jp) in self.params.joint.iter().enumerate() {
            if rigid {
                kinetic_link += 0.5 * self.b[i] * s.qd[i] * s.qd[i];
            } else {
                kinetic_motor += 0.5 * self.b[i] * s.theta_dot[i] * s.theta_dot[i];
                let d = s.theta[i] - s.q[i];
                spring += 0.5 * jp.stiffness * d * d;
            }
            let (lo, hi) = self.stops[i];
            let pen = if s.q[i] > hi {
                s.q[i] - hi
            } else if s.q[i] < lo {
                lo - s.q[i]
            } else {
                0.0
            };
            stops += 0.5 * self.params.limits.stiffness * pen * pen;
        }
        // The gravity pass leaves each subtree's first mass moment Σ m c in
        // world axes in `sub_h`; the subtrees hanging off the root cover every
        // moving body.
        gravity(&self.model, &mut self.data, &s.q);
        let g = self.model.gravity();
        let mut potential = 0.0;
        for (i, j) in self.model.joints().iter().enumerate() {
            if j.parent_body == 0 {
                potential -= g.dot(&self.data.sub_h[i + 1]);
            }
        }
        // The gravity pass left the placements at q.
        let contact = self
            .contacts
            .as_ref()
            .map_or(0.0, |c| c.potential(&self.data));
        Energy {
            contact,
            kinetic_link,
            kinetic_motor,
            spring,
            potential,
            stops,
        }
    }
}
