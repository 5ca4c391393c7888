//! What one period publishes: the torque command's header and the status
//! sample (nominal state, command, pose, counters), filled after each step
//! and for the idle reports.

use controller::{Law, Mode};
use model::math::{Isometry3, Real};
use model::{forward_kinematics, frame_placement};
use wire::{ControlMode, Sensors, Status, Torques};

use crate::ControlNode;

impl<L: Law> ControlNode<L> {
    /// The command of the last [`Cycle::Command`].
    pub fn torques(&self) -> &Torques {
        &self.torques
    }

    /// Stamps the command as handed to iceoryx2 at `now_ns` (CLOCK_MONOTONIC,
    /// ns: [`Torques::sent_ns`]); call right before sending it, so that
    /// controller → HAL transport excludes the status bookkeeping.
    pub fn stamp_sent(&mut self, now_ns: u64) {
        self.torques.sent_ns = now_ns;
    }

    /// The status of the last command, or of the last idle report.
    pub fn status(&self) -> &Status {
        &self.status
    }

    /// After a step that answers `s`, computed from `t0` to `t1` (monotonic,
    /// ns): the torque sample's header, the status (the law's
    /// [`controller::LawStatus`], its defaults where it has nothing, and
    /// the pose), the step window and the counters.
    pub(crate) fn fill_samples(&mut self, s: &Sensors, t0: u64, t1: u64) {
        let n = self.n;
        let out = self.ctl.status();
        let compute_ns = t1.saturating_sub(t0);
        let mode = control_mode(out.mode);

        let t = &mut self.torques;
        t.seq += 1;
        t.stamp_ns = t1;
        t.sensor_seq = s.seq;
        t.sensor_stamp_ns = s.stamp_ns;
        t.hal_instance_id = s.hal_instance_id;
        t.mode = mode.code();

        // LawStatus's defaults: the measurement for a law without a
        // nominal plant, τ_c for τ_task, no friction estimate.
        let q_n = out.q_n.unwrap_or(s.q_s());
        let tau_c = &self.torques.tau_c[..n];
        let st = &mut self.status;
        st.q_n[..n].copy_from_slice(q_n);
        st.qd_n[..n].copy_from_slice(out.qd_n.unwrap_or(s.qd_s()));
        match out.f {
            Some(f) => st.f[..n].copy_from_slice(f),
            None => st.f[..n].fill(0.0),
        }
        st.tau_task[..n].copy_from_slice(out.tau_task.unwrap_or(tau_c));
        st.tau_c[..n].copy_from_slice(tau_c);
        let x_n = match out.x_n {
            Some(x_n) => x_n,
            None => {
                self.q_fk.copy_from_slice(q_n);
                forward_kinematics(self.ctl.model(), &mut self.fk, &self.q_fk);
                frame_placement(self.ctl.model(), &self.fk, self.ctl.task_frame())
            }
        };
        set_pose(st, &x_n);
        st.sensor_seq = s.seq;
        st.device_time_ns = s.device_time_ns;
        st.backend_kind = s.backend_kind;
        st.compute_ns = compute_ns;
        st.mode = mode.code();

        self.record_step();
        self.stats.commands += 1;
        self.stats.compute_ns_sum += compute_ns;
        self.stats.compute_ns_max = self.stats.compute_ns_max.max(compute_ns);
        self.fill_counters(t1);
    }

    /// The state, counters and stamp of the status sample.
    pub(crate) fn fill_counters(&mut self, stamp_ns: u64) {
        let st = &mut self.status;
        st.seq += 1;
        st.stamp_ns = stamp_ns;
        st.hal_instance_id = self.hal_instance_id;
        st.commands = self.stats.commands;
        st.setpoint_seq = self.goal.map_or(0, |g| g.seq);
        st.setpoints_rejected = self.stats.setpoints_rejected;
        st.sensor_losses = self.stats.sensor_losses;
        st.state = self.state.code();
    }
}

fn control_mode(mode: Mode) -> ControlMode {
    match mode {
        Mode::Joint => ControlMode::Joint,
        Mode::Task => ControlMode::Task,
    }
}

/// Writes x_n into the status: position, and orientation as (w, x, y, z).
fn set_pose(st: &mut Status, x_n: &Isometry3) {
    let p = x_n.translation.vector;
    st.x_n_position = [p.x, p.y, p.z];
    let q = x_n.rotation.quaternion();
    let wxyz: [Real; 4] = [q.w, q.i, q.j, q.k];
    st.x_n_orientation = wxyz;
}
