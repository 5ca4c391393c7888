//! The multi-rate elastic plant against the reference scheme (ABA in every
//! substep, the only scheme before issue 18), in process: each plant is
//! driven by its own compliant controller with the Gen3 package's demo
//! configuration, through the demo's own moves, and the two link
//! trajectories must agree within 1e-4 rad over 2 s.
//!
//! The sequence (sizes from the package's `[demo]` table): hold 0.2 s, the
//! demo's joint step (a step of q_d: the largest torques the demo makes),
//! then at 1.2 s the demo's push (`push_force` along world x on the end
//! frame) for 0.5 s, then its release; 2 s in all. Each period the HAL's
//! path is mimicked: the readings θ, θ̇, τ_s go to the controller, its τ_c
//! comes back as the current τ_c / k_t for the next period.

use controller::{Controller, Reading, Setpoint};
use model::math::Vector6;
use sim_plant::{Command, Integrator, Plant};

const PERIODS: usize = 2000;
const STEP_AT: usize = 200;
const PUSH_AT: usize = 1200;
const PUSH_PERIODS: usize = 500;

struct Run {
    plant: Plant,
    law: Controller,
    current: Vec<f64>,
    k_t: Vec<f64>,
}

impl Run {
    fn new(integrator: Integrator) -> Run {
        let pkg = robots::Package::gen3();
        let model = system::config::package_model(&pkg).unwrap();
        let system = system::config::package_config(&pkg, &model).unwrap();
        let mut params = system.plant;
        params.integrator = integrator;
        let mut plant = Plant::new(model.clone(), params).unwrap();
        plant.reset_at_rest(&pkg.robot.home).unwrap();
        let mut law = Controller::new(&system.controller, model).unwrap();
        let r = plant.readings();
        law.start(&Reading {
            q_s: r.theta.as_slice(),
            qd_s: r.theta_dot.as_slice(),
            tau_s: r.tau_s.as_slice(),
        })
        .unwrap();
        let k_t = plant
            .params()
            .joint
            .iter()
            .map(|j| j.torque_constant)
            .collect();
        let n = plant.nq();
        Run {
            plant,
            law,
            current: vec![0.0; n],
            k_t,
        }
    }

    fn period(&mut self) {
        let r = self.plant.readings();
        let out = self
            .law
            .step(&Reading {
                q_s: r.theta.as_slice(),
                qd_s: r.theta_dot.as_slice(),
                tau_s: r.tau_s.as_slice(),
            })
            .unwrap();
        let tau_c = out.tau_c.clone();
        self.plant
            .step(Some(&Command {
                current: &self.current,
                brake: false,
            }))
            .unwrap();
        // The HAL sends this period's τ_c with the next plant step.
        for i in 0..tau_c.len() {
            self.current[i] = tau_c[i] / self.k_t[i];
        }
    }
}

#[test]
fn multi_rate_matches_the_per_substep_aba_within_1e_4_rad_over_2_s() {
    let _machine = tests::shared();
    let pkg = robots::Package::gen3();
    let mut fast = Run::new(Integrator::MultiRate);
    let mut reference = Run::new(Integrator::AbaPerSubstep);
    let n = fast.plant.nq();
    let q_d: Vec<f64> = (0..n)
        .map(|i| pkg.robot.home[i] + pkg.demo.joint_step[i])
        .collect();
    let end = fast.plant.model().end_frame();
    let end_name = fast.plant.model().frames()[end.0].name.clone();
    let push = Vector6::new(pkg.demo.push_force, 0.0, 0.0, 0.0, 0.0, 0.0);

    let (mut dq, mut dtheta, mut dtau) = (0.0_f64, 0.0_f64, 0.0_f64);
    let mut moved = 0.0_f64;
    for k in 0..PERIODS {
        if k == STEP_AT {
            for r in [&mut fast, &mut reference] {
                r.law
                    .set_setpoint(&Setpoint::Joint {
                        q_d: &q_d,
                        qd_d: None,
                    })
                    .unwrap();
            }
        }
        if k == PUSH_AT {
            for r in [&mut fast, &mut reference] {
                r.plant
                    .apply_wrench(&end_name, push, PUSH_PERIODS as f64 * 1e-3)
                    .unwrap();
            }
        }
        fast.period();
        reference.period();
        let (a, b) = (fast.plant.true_state(), reference.plant.true_state());
        for i in 0..n {
            dq = dq.max((a.q[i] - b.q[i]).abs());
            dtheta = dtheta.max((a.theta[i] - b.theta[i]).abs());
            dtau = dtau.max((a.tau_j[i] - b.tau_j[i]).abs());
            moved = moved.max((b.q[i] - pkg.robot.home[i]).abs());
        }
    }
    let evaluations = fast.plant.link_evaluations() as f64 / PERIODS as f64;
    println!(
        "multi-rate vs ABA per substep, 2 s: max |dq| {dq:.3e} rad, max |dtheta| {dtheta:.3e} rad, \
         max |dtau_J| {dtau:.3e} Nm; link evaluations per period {evaluations:.3}; \
         largest joint excursion {moved:.3} rad"
    );
    // The run did move: the step and the push are not a hold.
    assert!(moved > 0.2, "the arm moved only {moved} rad");
    assert!(dq <= 1e-4, "link positions differ by {dq} rad");
    assert!(dtheta <= 1e-4, "motor positions differ by {dtheta} rad");
    // The reference saw nothing of the multi-rate counter.
    assert_eq!(reference.plant.link_evaluations(), 0);
}
