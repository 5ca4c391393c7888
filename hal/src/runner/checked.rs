//! The HAL loop's side of every command, whatever the backend: the checks
//! (instance id, control mode, joint count, finiteness, torque and current
//! limits), the counters, and the sample's identity and counters. Made once
//! here, so a backend only talks to its device.
//!
//! [`Checked`] wraps a backend; its [`Checked::write_command`] turns a
//! [`Torques`] sample into a [`ValidCommand`] (the only way to make one)
//! or a counted [`CommandRejected`], and hands the backend only the valid
//! one. A rejected command changes nothing: the backend is not called, its
//! previous command stays for [`Hal::hold`]; nothing is clamped.
//!
//! Allocation: none (a [`ValidCommand`] is a fixed-size copy).

use core::time::Duration;

use crate::actuator::{Actuators, CommandRejected, torque_to_current};
use crate::backend::{CommandError, DeviceError, Hal, HalIdentity, HalStats};
use wire::{ControlMode, MAX_JOINTS, Sensors, Torques};

/// A joint torque command the HAL loop has checked: it answers this HAL
/// instance, its mode is known, and it has one finite torque per joint
/// within the joint's limit (torque constant × current limit). Only
/// [`Checked::write_command`] makes one, so a backend's
/// [`Hal::write_command`] checks and converts nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValidCommand {
    n: usize,
    tau_c: [f64; MAX_JOINTS],
    current: [f64; MAX_JOINTS],
    mode: ControlMode,
    sensor_seq: u64,
    stamp_ns: u64,
    arrival_ns: u64,
}

impl ValidCommand {
    /// Checks `command` for the HAL `instance_id` driving `actuators`, in
    /// the order the rejection causes are reported: instance, mode, joint
    /// count, then per joint finiteness and limit (the first offending
    /// joint).
    fn check(
        command: &Torques,
        instance_id: u64,
        actuators: &Actuators,
        arrival_ns: u64,
    ) -> Result<Self, CommandRejected> {
        if command.hal_instance_id != instance_id {
            return Err(CommandRejected::OtherInstance {
                expected: instance_id,
                got: command.hal_instance_id,
            });
        }
        let mode = command.control_mode()?;
        let tau = command.tau_c();
        let mut valid = Self {
            n: tau.len(),
            tau_c: [0.0; MAX_JOINTS],
            current: [0.0; MAX_JOINTS],
            mode,
            sensor_seq: command.sensor_seq,
            stamp_ns: command.stamp_ns,
            arrival_ns,
        };
        // Checks length, finiteness and limits before it writes anything.
        torque_to_current(actuators, tau, &mut valid.current[..tau.len()])?;
        valid.tau_c[..tau.len()].copy_from_slice(tau);
        Ok(valid)
    }

    /// Commanded joint torque tau_c, Nm, about each joint axis: finite and
    /// within ± the joint's torque limit.
    pub fn tau_c(&self) -> &[f64] {
        &self.tau_c[..self.n]
    }

    /// The motor current per joint for tau_c, A: tau_c / k_t (joint-side
    /// torque constant), within ± the joint's current limit up to rounding.
    pub fn current(&self) -> &[f64] {
        &self.current[..self.n]
    }

    /// The control mode of the law that produced it.
    pub fn mode(&self) -> ControlMode {
        self.mode
    }

    /// [`Torques::sensor_seq`]: the sensor sample it answers.
    pub fn sensor_seq(&self) -> u64 {
        self.sensor_seq
    }

    /// [`Torques::stamp_ns`]: CLOCK_MONOTONIC when the controller's law
    /// finished it, ns.
    pub fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }

    /// CLOCK_MONOTONIC when it reached the HAL, ns.
    pub fn arrival_ns(&self) -> u64 {
        self.arrival_ns
    }
}

/// A backend behind the HAL loop's checks and counters: what the loop
/// ([`super::HalLoop`]) and the conformance suite drive. Its per-period
/// methods are the backend's, plus the bookkeeping every backend shares.
#[derive(Debug)]
pub struct Checked<H: Hal> {
    hal: H,
    stats: HalStats,
    /// The last of write/safe state was the safe state.
    in_safe_state: bool,
}

impl<H: Hal> Checked<H> {
    /// `hal` behind the checks, with zero counters.
    pub fn new(hal: H) -> Self {
        Self {
            hal,
            stats: HalStats::default(),
            in_safe_state: false,
        }
    }

    /// The backend (for its own API, e.g. its link counters).
    pub fn backend(&self) -> &H {
        &self.hal
    }

    /// The backend, mutably (for its own API; its [`Hal`] methods called
    /// here bypass the counters, and a command still needs
    /// [`Checked::write_command`]).
    pub fn backend_mut(&mut self) -> &mut H {
        &mut self.hal
    }

    /// The backend, unwrapped.
    pub fn into_inner(self) -> H {
        self.hal
    }

    /// [`Hal::identity`].
    pub fn identity(&self) -> HalIdentity {
        self.hal.identity()
    }

    /// [`Hal::actuators`].
    pub fn actuators(&self) -> &Actuators {
        self.hal.actuators()
    }

    /// [`Hal::n_joints`].
    pub fn n_joints(&self) -> usize {
        self.hal.n_joints()
    }

    /// [`Hal::start`].
    pub fn start(&mut self) -> Result<(), DeviceError> {
        self.hal.start()
    }

    /// [`Hal::stop`].
    pub fn stop(&mut self) -> Result<(), DeviceError> {
        self.hal.stop()
    }

    /// [`Hal::device_seq`].
    pub fn device_seq(&self) -> Option<u64> {
        self.hal.device_seq()
    }

    /// [`Hal::read_sensors`]; a measurement (new or repeat) is counted and
    /// stamped with the HAL's identity (`n_joints`, `hal_instance_id`,
    /// `backend_kind`), [`Sensors::SAFE_STATE`] while in the safe state,
    /// and the counters (`commands_rejected`, `deadline_misses`, the last
    /// applied command's `sensor_seq` and arrival).
    pub fn read_sensors(
        &mut self,
        timeout: Duration,
        out: &mut Sensors,
    ) -> Result<bool, DeviceError> {
        // The backend writes the joint slices, whose length this is.
        out.n_joints = self.hal.n_joints() as u32;
        if !self.hal.read_sensors(timeout, out)? {
            return Ok(false);
        }
        self.stats.readings += 1;
        let id = self.hal.identity();
        out.hal_instance_id = id.instance_id;
        out.backend_kind = id.backend.code();
        if self.in_safe_state {
            out.flags |= Sensors::SAFE_STATE;
        } else {
            out.flags &= !Sensors::SAFE_STATE;
        }
        let st = &self.stats;
        out.commands_rejected = st.commands_rejected;
        out.deadline_misses = st.deadline_misses;
        out.last_command_sensor_seq = st.last_command_sensor_seq;
        out.last_command_arrival_ns = st.last_command_arrival_ns;
        Ok(true)
    }

    /// Checks `command` (it answers this instance, its mode is known, one
    /// finite torque per joint within the limits of [`Hal::actuators`]),
    /// then has the backend drive it; `arrival_ns` is when it reached the
    /// HAL (CLOCK_MONOTONIC). A rejected command is counted by cause
    /// ([`HalStats::count_rejection`]) and changes nothing: the backend is
    /// not called, its previous command stays for [`Checked::hold`].
    pub fn write_command(
        &mut self,
        command: &Torques,
        arrival_ns: u64,
    ) -> Result<(), CommandError> {
        let id = self.hal.identity().instance_id;
        let valid = match ValidCommand::check(command, id, self.hal.actuators(), arrival_ns) {
            Ok(v) => v,
            Err(why) => {
                self.stats.count_rejection(&why);
                return Err(why.into());
            }
        };
        self.hal.write_command(&valid)?;
        self.in_safe_state = false;
        self.stats.commands += 1;
        self.stats.last_command_sensor_seq = valid.sensor_seq;
        self.stats.last_command_arrival_ns = arrival_ns;
        Ok(())
    }

    /// [`Hal::hold`], counted as a deadline miss.
    pub fn hold(&mut self) -> Result<(), DeviceError> {
        self.stats.deadline_misses += 1;
        self.hal.hold()
    }

    /// [`Hal::safe_state`], counted; the samples are flagged
    /// [`Sensors::SAFE_STATE`] until the next valid command.
    pub fn safe_state(&mut self) -> Result<(), DeviceError> {
        self.stats.safe_states += 1;
        self.in_safe_state = true;
        self.hal.safe_state()
    }

    /// Counters since start.
    pub fn stats(&self) -> HalStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    //! The loop's command checks and counters, once for every backend: a
    //! backend that records what it is asked to do (no device).

    use super::*;
    use wire::BackendKind;

    /// Records every call; its device always has a measurement.
    struct Recorder {
        actuators: Actuators,
        writes: Vec<ValidCommand>,
        holds: u32,
        safe_states: u32,
        reads: u64,
    }

    impl Hal for Recorder {
        fn identity(&self) -> HalIdentity {
            HalIdentity {
                instance_id: 42,
                backend: BackendKind::Sim,
            }
        }
        fn actuators(&self) -> &Actuators {
            &self.actuators
        }
        fn read_sensors(&mut self, _: Duration, out: &mut Sensors) -> Result<bool, DeviceError> {
            self.reads += 1;
            out.device_time_ns = self.reads;
            out.flags = Sensors::BRAKES_ENGAGED;
            out.q_s_mut().fill(0.5);
            Ok(true)
        }
        fn device_seq(&self) -> Option<u64> {
            Some(self.reads)
        }
        fn write_command(&mut self, command: &ValidCommand) -> Result<(), DeviceError> {
            self.writes.push(*command);
            Ok(())
        }
        fn hold(&mut self) -> Result<(), DeviceError> {
            self.holds += 1;
            Ok(())
        }
        fn safe_state(&mut self) -> Result<(), DeviceError> {
            self.safe_states += 1;
            Ok(())
        }
    }

    fn gen3() -> Checked<Recorder> {
        Checked::new(Recorder {
            actuators: Actuators::gen3(),
            writes: Vec::new(),
            holds: 0,
            safe_states: 0,
            reads: 0,
        })
    }

    const TAU: [f64; 7] = [11.0, -22.0, 0.0, 5.5, 7.6, 0.0, -3.8];

    fn command(sensor_seq: u64, tau: [f64; 7]) -> Torques {
        let mut t = Torques::new(7, ControlMode::Joint).unwrap();
        t.seq = sensor_seq;
        t.stamp_ns = 1_000 + sensor_seq;
        t.sensor_seq = sensor_seq;
        t.hal_instance_id = 42;
        t.tau_c_mut().copy_from_slice(&tau);
        t
    }

    /// Moved from the backends' own tests, where each repeated them: the
    /// sim backend's (`hal/tests/sim.rs`: the same commands, causes and
    /// counts) and the kortex backend's (`tools/tests/kortex.rs`
    /// `invalid_commands_are_rejected_and_counted`: 88 Nm is joint 0's
    /// limit, a rejected command sends the device nothing).
    #[test]
    fn bad_commands_are_rejected_by_cause_counted_and_never_reach_the_backend() {
        let mut hal = gen3();
        hal.write_command(&command(1, TAU), 123).unwrap();
        let mut nan = TAU;
        nan[3] = f64::NAN;
        let err = hal.write_command(&command(2, nan), 0).unwrap_err();
        assert!(matches!(
            err,
            CommandError::Rejected(CommandRejected::NonFinite { joint: 3, .. })
        ));
        let mut big = TAU;
        big[5] = 40.0;
        assert!(matches!(
            hal.write_command(&command(2, big), 0),
            Err(CommandError::Rejected(CommandRejected::OutOfLimit {
                joint: 5,
                ..
            }))
        ));
        let mut foreign = command(2, TAU);
        foreign.hal_instance_id = 7;
        assert!(matches!(
            hal.write_command(&foreign, 0),
            Err(CommandError::Rejected(CommandRejected::OtherInstance {
                expected: 42,
                got: 7
            }))
        ));
        let mut short = command(2, TAU);
        short.n_joints = 6;
        assert!(matches!(
            hal.write_command(&short, 0),
            Err(CommandError::Rejected(CommandRejected::WrongLength {
                expected: 7,
                got: 6
            }))
        ));
        assert_eq!(
            hal.backend().writes.len(),
            1,
            "a rejected command reaches no backend"
        );
        let st = hal.stats();
        assert_eq!((st.commands, st.commands_rejected), (1, 4));
        assert_eq!(
            (
                st.rejected_non_finite,
                st.rejected_out_of_limit,
                st.rejected_wrong_length,
                st.rejected_other
            ),
            (1, 1, 1, 1)
        );
        assert_eq!(
            (st.last_command_sensor_seq, st.last_command_arrival_ns),
            (1, 123)
        );
        let mut s = Sensors::default();
        assert!(hal.read_sensors(Duration::ZERO, &mut s).unwrap());
        assert_eq!(s.commands_rejected, 4, "the next sample reports them");
        // An unknown mode code: malformed, counted as "other".
        let mut odd = command(3, TAU);
        odd.mode = 7;
        assert!(matches!(
            hal.write_command(&odd, 0),
            Err(CommandError::Rejected(CommandRejected::Malformed(_)))
        ));
        assert_eq!(hal.stats().rejected_other, 2);
        // Exactly at the limit is valid, a hair beyond is not: nothing
        // clamped (k_t × i_max = 11 × 8 = 88 Nm on joint 0).
        let mut edge = TAU;
        edge[0] = 88.0;
        hal.write_command(&command(4, edge), 0).unwrap();
        edge[0] = 88.0 + 1e-9;
        assert!(matches!(
            hal.write_command(&command(5, edge), 0),
            Err(CommandError::Rejected(CommandRejected::OutOfLimit {
                joint: 0,
                limit: 88.0,
                ..
            }))
        ));
        assert_eq!(hal.backend().writes.len(), 2);
        assert_eq!(hal.backend().writes[1].tau_c()[0], 88.0);
    }

    #[test]
    fn a_valid_command_carries_its_currents_and_the_samples_carry_the_counters() {
        let mut hal = gen3();
        let mut s = Sensors::default();
        assert!(hal.read_sensors(Duration::ZERO, &mut s).unwrap());
        assert_eq!(
            (s.n_joints, s.hal_instance_id, s.backend_kind),
            (7, 42, BackendKind::Sim.code())
        );
        assert_eq!(s.q_s(), &[0.5; 7]);
        assert!(s.has(Sensors::BRAKES_ENGAGED) && !s.has(Sensors::SAFE_STATE));

        // current = tau / k_t, in the command the backend gets.
        hal.write_command(&command(1, TAU), 123).unwrap();
        let sent = hal.backend().writes[0];
        assert_eq!(sent.tau_c(), &TAU);
        assert_eq!(sent.current(), &[1.0, -2.0, 0.0, 0.5, 1.0, 0.0, -0.5]);
        assert_eq!(
            (
                sent.sensor_seq(),
                sent.stamp_ns(),
                sent.arrival_ns(),
                sent.mode()
            ),
            (1, 1_001, 123, ControlMode::Joint)
        );
        let _ = hal.write_command(&command(2, [f64::INFINITY; 7]), 0);

        // A hold is a deadline miss; the safe state is counted and flagged
        // on the samples until the next valid command.
        hal.hold().unwrap();
        hal.safe_state().unwrap();
        assert!(hal.read_sensors(Duration::ZERO, &mut s).unwrap());
        assert!(s.has(Sensors::SAFE_STATE) && s.has(Sensors::BRAKES_ENGAGED));
        assert_eq!((s.commands_rejected, s.deadline_misses), (1, 1));
        assert_eq!(
            (s.last_command_sensor_seq, s.last_command_arrival_ns),
            (1, 123)
        );
        hal.write_command(&command(3, TAU), 456).unwrap();
        assert!(hal.read_sensors(Duration::ZERO, &mut s).unwrap());
        assert!(!s.has(Sensors::SAFE_STATE));
        let st = hal.stats();
        assert_eq!(
            (st.readings, st.commands, st.deadline_misses, st.safe_states),
            (3, 2, 1, 1)
        );
        let b = hal.backend();
        assert_eq!((b.writes.len(), b.holds, b.safe_states), (2, 1, 1));
    }
}
