//! The robot's 1 kHz clock: take the command that answers the last state,
//! step the arm one period with the robot's own compensation added, send
//! the next state. Allocation-free per tick (buffers and the model's data
//! are made once).

use std::io::Write;
use std::net::UdpSocket;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use hal_franka::protocol::command::{MAX_COMMAND_LEN, RobotCommand};
use hal_franka::protocol::services::{self, Command, MoveStatus, controller_mode};
use hal_franka::protocol::state::{
    ERRORS, MAX_STATE_LEN, RobotState, error, motion_mode, robot_mode,
};
use hal_franka::protocol::{JOINTS, Version};
use model::Data;
use model::Model;
use model::math::JointVector;
use sim_plant::PlantParams;

use crate::arm::Arm;

use crate::{Motion, Shared, lock};

/// The robot's period.
const PERIOD: Duration = Duration::from_millis(1);

/// A joint without friction (before the plant's parameters are read).
const NO_FRICTION: sim_plant::FrictionParams = sim_plant::FrictionParams {
    coulomb: 0.0,
    breakaway: 0.0,
    viscous: 0.0,
    stribeck_velocity: 1.0,
    stick_velocity: 1e-3,
};

/// The robot's friction compensation at motor speed `w` (rad/s), Nm: the
/// arm's own slip friction (the plant's Stribeck curve and viscous term),
/// faded in linearly over the Karnopp stick band, where the arm sticks
/// and nothing is compensated. A robot compensates the friction it has
/// identified; this one knows its plant's exactly. A smooth tanh over
/// a wider band (the first version: tanh(θ̇ / v_stribeck), 0.02 rad/s)
/// leaves a band where the net friction falls with speed (a negative
/// damping of F_c / v, 22 Nm s/rad on the Panda's joint 2, five times the
/// law's K_d) and the arm stuck and slipped around its goal: joint 2
/// settled 2.48e-3 rad from a step's goal, 6 % past the friction
/// observer's static bound, against 1.58e-3 with no compensation.
fn compensation(w: f64, p: &sim_plant::FrictionParams) -> f64 {
    sim_plant::slip(w, p) * (w.abs() / p.stick_velocity).min(1.0)
}

/// Commands the success rate is the share of (libfranka's documentation:
/// the last 100).
const RATE_WINDOW: usize = 100;

pub(crate) struct Tick {
    v: Version,
    arm: Arm,
    model: Model,
    data: Data,
    q_link: [f64; JOINTS],
    qd_link: [f64; JOINTS],
    q: JointVector,
    udp: UdpSocket,
    max_missed: u32,
    state: RobotState,
    command: RobotCommand,
    /// τ_J,d applied, Nm (the last command's; held while none comes).
    tau_d: [f64; JOINTS],
    current: [f64; JOINTS],
    /// g(q) of the robot's model at the last tick, Nm.
    g: [f64; JOINTS],
    /// Estimated external torque τ_J − g(q), Nm.
    tau_ext: [f64; JOINTS],
    friction: [sim_plant::FrictionParams; JOINTS],
    k_t: [f64; JOINTS],
    window: [bool; RATE_WINDOW],
    window_len: usize,
    window_next: usize,
    missed_in_row: u32,
    /// The last state went out in a running motion: its answer is due.
    awaiting: bool,
}

impl Tick {
    pub(crate) fn new(
        v: Version,
        arm: Arm,
        model: Model,
        params: &PlantParams,
        udp: UdpSocket,
        max_missed: u32,
    ) -> Self {
        let data = Data::new(&model);
        let mut t = Self {
            v,
            q: JointVector::zeros(JOINTS),
            data,
            udp,
            max_missed,
            state: RobotState::default(),
            command: RobotCommand::default(),
            tau_d: [0.0; JOINTS],
            current: [0.0; JOINTS],
            g: [0.0; JOINTS],
            tau_ext: [0.0; JOINTS],
            friction: [NO_FRICTION; JOINTS],
            k_t: [1.0; JOINTS],
            window: [false; RATE_WINDOW],
            window_len: 0,
            window_next: 0,
            missed_in_row: 0,
            awaiting: false,
            arm,
            model,
            q_link: [0.0; JOINTS],
            qd_link: [0.0; JOINTS],
        };
        for (i, j) in params.joint.iter().enumerate().take(JOINTS) {
            t.friction[i] = sim_plant::FrictionParams {
                coulomb: j.coulomb,
                breakaway: j.breakaway,
                viscous: j.viscous,
                stribeck_velocity: j.stribeck_velocity,
                stick_velocity: j.stick_velocity,
            };
            t.k_t[i] = j.torque_constant;
        }
        t
    }

    pub(crate) fn run(mut self, shared: &Mutex<Shared>, stop: &AtomicBool) {
        let _ = self.udp.set_nonblocking(true);
        let start = Instant::now();
        let mut k: u64 = 0;
        let mut rx = [0u8; MAX_COMMAND_LEN + 64];
        let mut tx = [0u8; MAX_STATE_LEN];
        let mut sent_at = start;
        // The robot's clock (`message_id`, ms) starts where it likes (a
        // real one counts from its boot). A bridge starts it at the running
        // plant's time, so that the HAL's device time (message_id periods)
        // is the plant's, as a sim HAL's is: the truth, the controller's
        // status and the schedules (`pliant demo --hal franka-emulated`)
        // then share one clock. Both count periods of CLOCK_MONOTONIC from
        // their start, so they stay within a period or two of each other.
        let mut clock0: Option<u64> = None;
        while !stop.load(Ordering::Relaxed) {
            k += 1;
            let deadline = start + PERIOD * (k as u32);
            let now = Instant::now();
            if deadline > now {
                std::thread::sleep(deadline - now);
            }
            let mut answered = self.drain(&mut rx, shared);
            if !answered && self.awaiting {
                // Each state gets a whole period from when it went out (a
                // tick that woke late must not shorten the client's).
                answered = self.wait_answer(sent_at + PERIOD, &mut rx, shared);
            }
            self.update_gravity();
            let mut s = lock(shared);
            if let Some(loaded) = s.loaded_model.take() {
                // A `SetLoad`: g(q) from the next tick on (the old model
                // is freed here, once per SetLoad, never per tick).
                (self.model, self.data) = *loaded;
            }
            self.account(answered, &mut s);
            let running = matches!(s.motion, Motion::Running { .. });
            if self.step(running).is_err() {
                // A plant that cannot step holds on its brakes.
                let _ = self.arm.step(&[0.0; JOINTS], true);
            }
            let c0 = *clock0
                .get_or_insert_with(|| self.arm.plant_time_ms().map_or(0, |t| t.saturating_sub(k)));
            self.fill_state(c0 + k, &mut s);
            self.awaiting = false;
            if let Some(c) = &s.client {
                let n = self.state.encode(self.v, &mut tx).unwrap_or(0);
                let _ = self.udp.send_to(&tx[..n], c.udp);
                sent_at = Instant::now();
                s.stats.states_sent += 1;
                self.awaiting = matches!(s.motion, Motion::Running { answered: true, .. });
            }
        }
        // Bridge: the plant brakes and its currents port is free for the
        // next HAL.
        self.arm.shutdown();
    }

    /// Takes every queued datagram; whether one answered the last state
    /// sent.
    fn drain(&mut self, rx: &mut [u8], shared: &Mutex<Shared>) -> bool {
        let mut answered = false;
        let (mut late, mut malformed) = (0, 0);
        while let Ok((n, _)) = self.udp.recv_from(rx) {
            let mut c = RobotCommand::default();
            if RobotCommand::decode(self.v, &rx[..n], &mut c).is_err() {
                malformed += 1;
                continue;
            }
            if c.message_id == self.state.message_id && self.state.message_id != 0 {
                self.command = c;
                answered = true;
            } else {
                late += 1;
            }
        }
        if late + malformed > 0 {
            let mut s = lock(shared);
            s.stats.commands_late += late;
            s.stats.commands_malformed += malformed;
        }
        answered
    }

    /// Waits until `until` for the answer to the last state.
    fn wait_answer(&mut self, until: Instant, rx: &mut [u8], shared: &Mutex<Shared>) -> bool {
        loop {
            let now = Instant::now();
            if now >= until {
                return false;
            }
            // Short sleeps, not a blocking read: the wait is a fraction of
            // a period, and the socket stays non-blocking for the drain.
            std::thread::sleep((until - now).min(Duration::from_micros(50)));
            if self.drain(rx, shared) {
                return true;
            }
        }
    }

    /// The motion's bookkeeping for this tick: the command taken or
    /// missed, the success rate, the reflexes, the end.
    fn account(&mut self, answered: bool, s: &mut Shared) {
        let Motion::Running {
            command_id,
            answered: started,
            ..
        } = s.motion
        else {
            self.tau_d = [0.0; JOINTS];
            self.window_len = 0;
            self.missed_in_row = 0;
            return;
        };
        if answered {
            s.stats.commands_in_time += 1;
            self.tau_d = self.command.tau_j_d;
            let finished = self.command.finishes(self.v);
            if s.log.len() < s.log.capacity() {
                let mut tau = [0.0; JOINTS];
                if !finished {
                    for (i, t) in tau.iter_mut().enumerate() {
                        *t = self.tau_d[i] + self.g[i];
                    }
                }
                s.log.push(crate::Applied {
                    message_id: self.command.message_id,
                    tau,
                    finished,
                });
            }
            self.missed_in_row = 0;
            self.record(true);
            if let Motion::Running { answered, .. } = &mut s.motion {
                *answered = true;
            }
            if self.command.finishes(self.v) {
                self.end(s, command_id, MoveStatus::Success);
                return;
            }
        } else if started {
            s.stats.states_missed += 1;
            self.missed_in_row += 1;
            self.record(false);
            if self.missed_in_row >= self.max_missed {
                self.reflex(s, command_id, error::COMMUNICATION_CONSTRAINTS);
                return;
            }
        }
        // The robot's own collision reflex, on the external torque it
        // estimates (measured minus its model's static torque).
        for i in 0..JOINTS {
            if self.tau_ext[i].abs() > s.collision.upper_torque_nominal[i] {
                wire::log_line!(
                    "franka-emulator: joint_reflex: joint {} external torque {:.2} Nm, above the collision threshold {:.2} Nm",
                    i + 1,
                    self.tau_ext[i],
                    s.collision.upper_torque_nominal[i]
                );
                self.reflex(s, command_id, error::JOINT_REFLEX);
                return;
            }
        }
        if started && self.window_len > 0 {
            let rate = self.rate();
            s.stats.min_success_rate = s.stats.min_success_rate.min(rate);
        }
    }

    fn record(&mut self, ok: bool) {
        self.window[self.window_next] = ok;
        self.window_next = (self.window_next + 1) % RATE_WINDOW;
        self.window_len = (self.window_len + 1).min(RATE_WINDOW);
    }

    fn rate(&self) -> f64 {
        if self.window_len == 0 {
            return 0.0;
        }
        let ok = self.window[..self.window_len]
            .iter()
            .filter(|x| **x)
            .count();
        ok as f64 / self.window_len as f64
    }

    fn reflex(&mut self, s: &mut Shared, command_id: u32, flag: usize) {
        s.errors[flag] = true;
        s.reflex_reason = [false; ERRORS];
        s.reflex_reason[flag] = true;
        s.stats.reflexes += 1;
        self.end(s, command_id, MoveStatus::ReflexAborted);
        s.motion = Motion::Reflex;
    }

    fn end(&mut self, s: &mut Shared, command_id: u32, how: MoveStatus) {
        s.motion = Motion::Idle;
        self.tau_d = [0.0; JOINTS];
        let msg = services::status_response(
            Command::Move.code(self.v).unwrap_or(1),
            command_id,
            how.code(self.v).unwrap_or(0),
        );
        if let Some(c) = &mut s.client {
            let _ = c.writer.write_all(&msg);
        }
    }

    /// g(q) of the robot's model at the arm's present position.
    fn update_gravity(&mut self) {
        self.arm.q(&mut self.q_link);
        self.arm.qd(&mut self.qd_link);
        self.q.as_mut_slice().copy_from_slice(&self.q_link);
        let g = model::gravity(&self.model, &mut self.data, &self.q);
        self.g.copy_from_slice(g.as_slice());
    }

    /// One period of the arm: torque motion, τ_J,d + g(q) + τ_f(θ̇) as
    /// current; otherwise the brakes.
    fn step(&mut self, running: bool) -> Result<(), String> {
        if !running {
            return self.arm.step(&[0.0; JOINTS], true);
        }
        let theta_dot = self.arm.theta_dot();
        for (i, &w) in theta_dot.iter().enumerate().take(JOINTS) {
            let tau_f = compensation(w, &self.friction[i]);
            self.current[i] = (self.tau_d[i] + self.g[i] + tau_f) / self.k_t[i];
        }
        self.arm.step(&self.current, false)
    }

    fn fill_state(&mut self, k: u64, s: &mut Shared) {
        let rate = self.rate();
        self.arm.q(&mut self.q_link);
        self.arm.qd(&mut self.qd_link);
        let st = &mut self.state;
        let (theta, theta_dot, tau_s) = (self.arm.theta(), self.arm.theta_dot(), self.arm.tau_s());
        st.message_id = k;
        for i in 0..JOINTS {
            st.q[i] = self.q_link[i];
            st.dq[i] = self.qd_link[i];
            st.theta[i] = theta[i];
            st.dtheta[i] = theta_dot[i];
            st.tau_j[i] = tau_s[i];
            st.tau_j_d[i] = self.tau_d[i];
            self.tau_ext[i] = tau_s[i] - self.g[i];
            st.tau_ext_hat_filtered[i] = self.tau_ext[i];
            s.true_q[i] = self.q_link[i];
        }
        st.errors = s.errors;
        st.reflex_reason = s.reflex_reason;
        if let Some(l) = self.arm.link_stats() {
            s.stats.plant_port_busy = l.port_busy;
            s.stats.plant_late = l.late;
        }
        match s.motion {
            Motion::Running { state_mgm, .. } => {
                st.robot_mode = robot_mode::MOVE;
                st.motion_generator_mode = state_mgm;
                st.controller_mode = controller_mode::EXTERNAL_CONTROLLER as u8;
                st.control_command_success_rate = rate;
            }
            Motion::Idle => {
                st.robot_mode = robot_mode::IDLE;
                st.motion_generator_mode = motion_mode::IDLE;
                st.controller_mode = 3;
                st.control_command_success_rate = 0.0;
            }
            Motion::Reflex => {
                st.robot_mode = robot_mode::REFLEX;
                st.motion_generator_mode = motion_mode::IDLE;
                st.controller_mode = 3;
                st.control_command_success_rate = 0.0;
            }
        }
    }
}

/// SCHED_FIFO priority of the clock thread: a robot's clock is hard real
/// time, and above a client's usual 40..80 would make the client's
/// lateness the emulator's.
const FIFO_PRIORITY: i32 = 80;

/// Puts this thread at SCHED_FIFO where permitted; whether it is.
pub(crate) fn realtime() -> bool {
    let param = libc::sched_param {
        sched_priority: FIFO_PRIORITY,
    };
    // SAFETY: sched_setscheduler on the calling thread (pid 0) with a
    // valid parameter block; no memory is shared.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: sim_plant::FrictionParams = sim_plant::FrictionParams {
        coulomb: 0.4,
        breakaway: 0.5,
        viscous: 0.1,
        stribeck_velocity: 0.02,
        stick_velocity: 1e-3,
    };

    #[test]
    fn the_compensation_is_the_slip_friction_outside_the_stick_band() {
        assert_eq!(compensation(0.0, &P), 0.0);
        // Beyond the band: the plant's own slip curve, both signs.
        for w in [2e-3, 0.01, 0.05, 1.0, -0.3] {
            assert_eq!(compensation(w, &P), sim_plant::slip(w, &P), "{w}");
        }
        // Inside: a linear fade, no step at the band's edge.
        let half = compensation(5e-4, &P);
        assert!((half - 0.5 * sim_plant::slip(5e-4, &P)).abs() < 1e-12);
        let edge = sim_plant::slip(1e-3, &P);
        assert!((compensation(1e-3 - 1e-9, &P) - edge).abs() < 1e-5);
        // Nowhere does the net friction fall with speed beyond the band.
        let net = |w: f64| sim_plant::slip(w, &P) - compensation(w, &P);
        assert!(
            [2e-3, 0.01, 0.02, 0.1]
                .iter()
                .all(|&w| net(w).abs() < 1e-12)
        );
    }
}
