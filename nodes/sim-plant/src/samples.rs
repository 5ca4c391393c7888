//! The plant's state into the wire samples (in place, no allocation).

use sim_plant::Plant;
use wire::{Readings, Truth, monotonic_ns};

/// Device flags shared by readings and truth: brakes (by request or by the
/// plant's own command timeout) and the timeout itself.
fn flags(plant: &Plant) -> u32 {
    let mut f = 0;
    if plant.brakes_engaged() {
        f |= Readings::BRAKES_ENGAGED;
    }
    if plant.command_timed_out() {
        f |= Readings::COMMAND_TIMEOUT;
    }
    f
}

/// Fill `out` with the plant's readings of its last period: `seq` and the
/// seq of the currents applied before it, the simulated time, θ, θ̇ (motor
/// side, rad, rad/s), τ_s (Nm), the flowing current (A) and the brakes.
pub fn fill_readings(
    plant: &Plant,
    seq: u64,
    currents_seq: u64,
    period_ns: u64,
    out: &mut Readings,
) {
    let r = plant.readings();
    let n = plant.nq();
    out.seq = seq;
    out.currents_seq = currents_seq;
    out.device_time_ns = plant.periods() * period_ns;
    out.n_joints = n as u32;
    out.flags = flags(plant);
    // All joints brake together in the plant.
    out.brake_mask = if r.brake_engaged {
        ((1u64 << n) - 1) as u32
    } else {
        0
    };
    out.fault_mask = 0;
    out.position_mut().copy_from_slice(r.theta.as_slice());
    out.velocity_mut().copy_from_slice(r.theta_dot.as_slice());
    out.torque_mut().copy_from_slice(r.tau_s.as_slice());
    out.current_mut().copy_from_slice(r.current.as_slice());
    out.stamp_ns = monotonic_ns();
}

/// Fill `out` with the true state (q, q̇, θ, θ̇, τ_J, τ_f, Jᵀ F_ext), stamped
/// with the seq of the readings of the same period.
pub fn fill_truth(plant: &Plant, seq: u64, period_ns: u64, out: &mut Truth) {
    let s = plant.true_state();
    out.seq = seq;
    out.device_time_ns = plant.periods() * period_ns;
    out.n_joints = plant.nq() as u32;
    out.flags = flags(plant);
    out.q_mut().copy_from_slice(s.q.as_slice());
    out.qd_mut().copy_from_slice(s.qd.as_slice());
    out.theta_mut().copy_from_slice(s.theta.as_slice());
    out.thetad_mut().copy_from_slice(s.theta_dot.as_slice());
    out.tau_j_mut().copy_from_slice(s.tau_j.as_slice());
    out.tau_f_mut()
        .copy_from_slice(plant.friction_torque().as_slice());
    out.tau_ext_mut()
        .copy_from_slice(plant.external_joint_torque().as_slice());
    out.stamp_ns = monotonic_ns();
}
