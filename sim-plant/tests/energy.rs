//! Energy bookkeeping of the elastic plant.

use crate::common;
use common::{POSE, gen3, step};
use sim_plant::Integrator;

#[test]
fn frictionless_zero_current_conserves_energy_over_10_s() {
    conserves_energy(Integrator::MultiRate);
}

#[test]
fn frictionless_zero_current_conserves_energy_over_10_s_with_aba_per_substep() {
    conserves_energy(Integrator::AbaPerSubstep);
}

/// The arm falls freely for 10 s (joints reach 6–16 rad/s, far beyond the
/// Gen3's 1.2–1.4 rad/s limits, so the multi-rate scheme splits most
/// periods).
fn conserves_energy(integrator: Integrator) {
    let mut plant = gen3(|p| {
        p.integrator = integrator;
        p.switches.frictionless = true;
        p.switches.no_limits = true;
        // Ds dissipates as friction does: conservation needs it off too.
        for j in &mut p.joint {
            j.damping = 0.0;
        }
    });
    plant.reset_at_rest(&POSE).unwrap();
    let zero = [0.0; 7];
    let e0 = plant.energy().total();
    let mut max_dev: f64 = 0.0;
    let mut moved: f64 = 0.0;
    for _ in 0..10_000 {
        step(&mut plant, &zero);
        let e = plant.energy().total();
        max_dev = max_dev.max((e - e0).abs());
        moved = moved.max((plant.true_state().q[1] - POSE[1]).abs());
    }
    let drift = plant.energy().total() - e0;
    println!(
        "energy ({integrator:?}): E0 = {e0:.6} J, drift after 10 s = {drift:.3e} J, max |E - E0| = {max_dev:.3e} J"
    );
    // The arm really fell (energy moved between potential and kinetic).
    assert!(moved > 0.5, "joint 2 moved only {moved} rad");
    // Measured: ABA per substep drift -3.4e-3 J, ripple up to 1.7e-2 J on
    // E0 = 36.5 J (the plain semi-implicit Euler drifted +5e-2 J;
    // integrate.rs docs); multi-rate drift -3.1e-3 J, ripple 1.8e-2 J.
    assert!(drift.abs() < 1e-2, "drift {drift} J");
    assert!(max_dev < 2e-2, "max deviation {max_dev} J");
}

#[test]
fn energy_never_increases_with_friction_and_zero_current() {
    for integrator in [Integrator::MultiRate, Integrator::AbaPerSubstep] {
        never_increases(integrator);
    }
}

fn never_increases(integrator: Integrator) {
    let mut plant = gen3(|p| {
        p.switches.no_limits = true;
        p.integrator = integrator;
    });
    plant.reset_at_rest(&POSE).unwrap();
    let zero = [0.0; 7];
    let e0 = plant.energy().total();
    let mut prev = e0;
    let mut worst_rise: f64 = 0.0;
    for _ in 0..5_000 {
        step(&mut plant, &zero);
        let e = plant.energy().total();
        worst_rise = worst_rise.max(e - prev);
        prev = e;
    }
    println!(
        "friction on ({integrator:?}): E0 = {e0:.4} J, E(5 s) = {prev:.4} J, worst rise per period {worst_rise:.3e} J"
    );
    // The integrator's bounded O(h) energy ripple (see the frictionless test)
    // is the only allowed rise.
    assert!(
        worst_rise < 1e-4,
        "energy rose by {worst_rise} J in one period"
    );
    assert!(prev < e0 - 1.0, "friction dissipated only {} J", e0 - prev);
}
