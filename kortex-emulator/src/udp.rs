//! The cyclic server: `BaseCyclic.Refresh` on UDP, the arm's active state,
//! the following-error safety and the injected faults.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::Instant;

use hal_kortex::messages::{
    ActuatorFeedback, ArmState, BaseFeedback, Command, ControlMode, ServoingMode,
};
use hal_kortex::{FrameType, decode_frame, decode_payload, rpc};

use super::arm::Arm;
use super::session::Transport;
use super::tcp::{refuse, respond};
use super::{Inner, LoggedRefresh, lock};

impl Inner {
    pub(super) fn n(&self) -> usize {
        self.k_t.len()
    }

    /// Brakes off only in low-level servoing with every actuator in an
    /// effort mode, no fault, and a session open.
    pub(super) fn active(&self) -> bool {
        self.stats.servoing_mode == Some(ServoingMode::LowLevel)
            && !self.stats.faulted
            && !self.sessions.is_empty()
            && self
                .stats
                .control_modes
                .iter()
                .all(|m| matches!(m, ControlMode::Current | ControlMode::Torque))
    }

    /// Rebuilds the feedback from the arm's readings.
    pub(super) fn update_feedback(&mut self, frame_id: u32, arm: &Arm) {
        let low = self.stats.servoing_mode == Some(ServoingMode::LowLevel);
        let fault = u32::from(self.stats.faulted);
        self.feedback.frame_id = frame_id;
        self.feedback.base = Some(BaseFeedback {
            active_state: if self.stats.faulted {
                ArmState::InFault
            } else if low {
                ArmState::ServoingLowLevel
            } else {
                ArmState::ServoingReady
            } as i32,
            arm_voltage: 24.0,
            fault_bank_a: fault,
            ..Default::default()
        });
        let (theta, theta_dot, tau_s, current) =
            (arm.theta(), arm.theta_dot(), arm.tau_s(), arm.current());
        for (j, a) in self.feedback.actuators.iter_mut().enumerate() {
            *a = ActuatorFeedback {
                command_id: frame_id,
                position: deg_0_360(theta[j]),
                velocity: theta_dot[j].to_degrees() as f32,
                // The robot reports the joint torque with the opposite sign.
                torque: -(tau_s[j] as f32),
                current_motor: current[j] as f32,
                voltage: 24.0,
                temperature_motor: 30.0,
                temperature_core: 35.0,
                fault_bank_a: fault,
                ..Default::default()
            };
        }
    }

    /// The checks of one refresh: fills `current` (A; zero when braked) and
    /// returns whether the brakes are released for this period.
    fn prepare(&mut self, cmd: &Command, current: &mut [f64]) -> Result<bool, String> {
        let n = self.n();
        if cmd.actuators.len() != n {
            return Err(format!(
                "Command.actuators has {} entries, the arm has {n}",
                cmd.actuators.len()
            ));
        }
        let mut active = self.active();
        if active {
            for (j, (c, fb)) in cmd
                .actuators
                .iter()
                .zip(&self.feedback.actuators)
                .enumerate()
            {
                let i = match self.stats.control_modes[j] {
                    ControlMode::Torque => f64::from(c.torque_joint) / self.k_t[j],
                    _ => f64::from(c.current_motor),
                };
                let err = (c.position - fb.position + 540.0).rem_euclid(360.0) - 180.0;
                let following = err.abs() <= self.follow_limit_deg; // false for NaN
                if !i.is_finite() || !following {
                    // Following error or garbage: the actuator faults.
                    self.stats.faulted = true;
                    active = false;
                }
                current[j] = i;
            }
        }
        if !active {
            current.fill(0.0);
        }
        Ok(active)
    }

    /// After the period: counters, position, feedback.
    fn finish(&mut self, frame_id: u32, arm: &Arm, commanded: bool) {
        if commanded {
            self.stats.active_periods += 1;
        }
        arm.sync(self);
        self.update_feedback(frame_id, arm);
    }

    /// Appends `cmd` to the log, reusing the oldest entry once it is full.
    fn log_refresh(&mut self, cmd: &Command, spoiled: bool) {
        if self.log_capacity == 0 {
            return;
        }
        let mut e = if self.log.len() >= self.log_capacity {
            self.log.pop_front().expect("a full log has entries")
        } else {
            LoggedRefresh {
                frame_id: 0,
                torque_joint: Vec::with_capacity(cmd.actuators.len()),
                current_motor: Vec::with_capacity(cmd.actuators.len()),
                spoiled,
            }
        };
        e.frame_id = cmd.frame_id;
        e.spoiled = spoiled;
        e.torque_joint.clear();
        e.torque_joint
            .extend(cmd.actuators.iter().map(|a| a.torque_joint));
        e.current_motor.clear();
        e.current_motor
            .extend(cmd.actuators.iter().map(|a| a.current_motor));
        self.log.push_back(e);
    }
}

/// Serves UDP requests until the emulator stops; owns the arm, runs the
/// watchdog on every wake.
pub(super) fn serve_udp(socket: UdpSocket, inner: &Mutex<Inner>, stop: &AtomicBool, mut arm: Arm) {
    let mut buf = vec![0u8; 65_536];
    let mut out = Vec::with_capacity(2048);
    let mut cmd = Command::default();
    let mut current = vec![0.0; arm.n()];
    let _ = socket.set_read_timeout(Some(arm.poll_interval()));
    {
        let mut g = lock(inner);
        arm.sync(&mut g);
        g.update_feedback(0, &arm);
    }
    while !stop.load(Ordering::Relaxed) {
        let received = socket.recv_from(&mut buf);
        {
            // On every wake (at least every poll interval): the connection
            // inactivity watchdog, then (bridge) a publisher no longer
            // entitled goes now.
            let mut g = lock(inner);
            g.check_watchdog(Instant::now());
            if arm.is_bridge() {
                let active = g.active();
                if arm.poll(active).is_err() {
                    g.stats.plant_errors += 1;
                }
                arm.sync(&mut g);
            }
        }
        let (len, peer) = match received {
            Ok(x) => x,
            Err(_) => continue, // timeout: check the stop flag
        };
        out.clear();
        let mut g = lock(inner);
        let Ok((req, payload)) = decode_frame(&buf[..len]) else {
            g.stats.malformed_requests += 1;
            continue;
        };
        if req.frame_type != FrameType::Request {
            g.stats.malformed_requests += 1;
            continue;
        }
        if req.rpc == rpc::CREATE_SESSION || req.rpc == rpc::CLOSE_SESSION {
            g.session_call(&req, payload, Transport::Udp, &mut out);
        } else if !g.sessions.contains(req.session_id) {
            g.stats.refused += 1;
            refuse(&req, "no such session", false, &mut out);
        } else if req.rpc == rpc::REFRESH_FEEDBACK {
            let _ = respond(&req, &g.feedback, false, &mut out);
        } else if req.rpc == rpc::REFRESH {
            if decode_payload(payload, "BaseCyclic.Command", &mut cmd).is_err() {
                g.stats.malformed_requests += 1;
                continue;
            }
            let stepped;
            (g, stepped) = step_arm(inner, g, &mut arm, &cmd, &mut current);
            if let Err(why) = stepped {
                g.stats.refused += 1;
                refuse(&req, &why, false, &mut out);
            } else {
                g.stats.refreshes += 1;
                let _ = respond(&req, &g.feedback, false, &mut out);
                let spoiled = g.spoil(&mut out, &socket, peer);
                g.log_refresh(&cmd, spoiled);
            }
        } else {
            g.stats.refused += 1;
            refuse(&req, "method not served on UDP", false, &mut out);
        }
        drop(g);
        if !out.is_empty() {
            let _ = socket.send_to(&out, peer);
        }
    }
    arm.shutdown();
    arm.sync(&mut lock(inner));
}

/// Steps the arm with a refresh's command (`g` unlocked while the physics
/// run: the bridge waits for the plant, and the TCP side keeps answering);
/// the guard back, and why the refresh is refused, if it is.
fn step_arm<'a>(
    inner: &'a Mutex<Inner>,
    mut g: MutexGuard<'a, Inner>,
    arm: &mut Arm,
    cmd: &Command,
    current: &mut [f64],
) -> (MutexGuard<'a, Inner>, Result<(), String>) {
    let active = match g.prepare(cmd, current) {
        Ok(active) => active,
        Err(why) => return (g, Err(why)),
    };
    drop(g);
    let r = arm.step(current, !active);
    g = lock(inner);
    let stepped = match r {
        Ok(commanded) => {
            g.finish(cmd.frame_id, arm, commanded);
            Ok(())
        }
        Err(why) => {
            g.stats.plant_errors += u64::from(arm.is_bridge());
            Err(why)
        }
    };
    (g, stepped)
}

impl Inner {
    /// The injected faults on the reply in `out` to refresh number
    /// `stats.refreshes`: dropped, held back as late (sent before the next
    /// whole reply), or truncated; counted. A whole reply first sends the
    /// late one held back, if any, to `peer`. Returns whether it was spoiled.
    fn spoil(&mut self, out: &mut Vec<u8>, socket: &UdpSocket, peer: SocketAddr) -> bool {
        let k = self.stats.refreshes;
        let f = self.faults;
        if f.stop_after.is_some_and(|s| k > s) || hits(f.drop_every, k) {
            self.stats.dropped += 1;
            out.clear();
            true
        } else if hits(f.late_every, k) {
            self.stats.delayed += 1;
            self.late = Some(std::mem::take(out));
            true
        } else if hits(f.corrupt_every, k) {
            self.stats.corrupted += 1;
            out.truncate(out.len() / 2);
            true
        } else {
            self.stats.replies += 1;
            if let Some(late) = self.late.take() {
                let _ = socket.send_to(&late, peer);
            }
            false
        }
    }
}

fn hits(every: Option<u64>, k: u64) -> bool {
    every.is_some_and(|e| e > 0 && k.is_multiple_of(e))
}

/// Degrees wrapped to [0, 360), as the robot reports positions.
fn deg_0_360(rad: f64) -> f32 {
    (rad.to_degrees().rem_euclid(360.0)) as f32
}
