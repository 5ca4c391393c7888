//! Inputs taken at given device times: setpoints for the controller
//! (`controller --setpoints FILE`), changes of its configuration
//! (`controller --changes FILE`) and wrenches for the simulated plant
//! (`sim-plant --wrenches FILE`).
//!
//! A lockstep system is deterministic in everything but *when* a tool's
//! sample arrives: a setpoint published by `pliant set` is taken in
//! whichever period the controller happens to be in. A schedule names the
//! period instead (by its device time), so a run can be repeated exactly:
//! `pliant replay` writes the schedules of a recording, and a scripted
//! experiment can use them directly.
//!
//! Format: JSON Lines, one entry per line, device times non-decreasing.
//! ```text
//! {"at_device_time_ns":500000000,"seq":7,"mode":"joint","q_d":[0.1,0.2],"qd_d":[0,0]}
//! {"at_device_time_ns":533333333,"seq":8,"mode":"joint","q_d":[0.11,0.2],"qd_d":[0.3,0],"reach_in":0.0333}
//! {"at_device_time_ns":900000000,"seq":9,"mode":"task","x_d_position":[0.5,0,0.4],"x_d_orientation":[1,0,0,0]}
//! {"at_device_time_ns":700000000,"seq":1,"link":"end_effector_link","force":[0,0,-20],"torque":[0,0,0],"duration_ns":200000000}
//! {"at_device_time_ns":800000000,"controller":"[gains]\nkl = 0.0\n"}
//! ```
//! Floats are written with enough digits to read back bit for bit.
//!
//! When an entry is taken:
//! - a setpoint in the controller period whose sensor sample has device
//!   time ≥ `at_device_time_ns`, before that sample is answered, exactly as
//!   if it had arrived on `tools/setpoint` then (checked, answered on
//!   `controller/setpoint_reply`, counted in the status);
//! - a wrench by the plant just before the step that starts at device time
//!   ≥ `at_device_time_ns`, as if it had arrived on `tools/wrench` then;
//! - a configuration change at the same point as a setpoint (before it, when
//!   both are due), handed over as a live change (`pliant set gains`) is:
//!   the new law takes over at that period and is blended in.
//!
//! At most one entry is taken per period; entries with equal times go in
//! consecutive periods.

use std::path::Path;

use serde::{Deserialize, Serialize, de::DeserializeOwned};

use crate::{ControlMode, Setpoint, Wrench};

/// A setpoint and the device time it is taken at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduledSetpoint {
    /// Device time of the controller period that takes it, ns.
    pub at_device_time_ns: u64,
    /// `Setpoint::seq` (what the status reports as `setpoint_seq`).
    pub seq: u64,
    /// `joint` or `task`.
    pub mode: ScheduledMode,
    /// q_d, rad (joint mode: one per active joint).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub q_d: Vec<f64>,
    /// qd_d, rad/s (joint mode: one per active joint).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub qd_d: Vec<f64>,
    /// x_d position in the base frame, m (task mode).
    #[serde(default)]
    pub x_d_position: [f64; 3],
    /// x_d orientation, unit quaternion w, x, y, z (task mode).
    #[serde(default = "identity")]
    pub x_d_orientation: [f64; 4],
    /// Linear velocity to arrive at x_d with, m/s, base axes (task mode).
    #[serde(default)]
    pub x_d_linear_velocity: [f64; 3],
    /// Angular velocity to arrive at x_d with, rad/s, base axes (task mode).
    #[serde(default)]
    pub x_d_angular_velocity: [f64; 3],
    /// Time to reach the goal in, s (0: as soon as the limits allow).
    #[serde(default)]
    pub reach_in: f64,
}

fn identity() -> [f64; 4] {
    [1.0, 0.0, 0.0, 0.0]
}

/// The mode of a [`ScheduledSetpoint`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ScheduledMode {
    /// A joint-space goal.
    Joint,
    /// A task-space goal of the end frame.
    Task,
}

/// A wrench and the device time it is taken at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduledWrench {
    /// Device time of the plant step it acts in from, ns.
    pub at_device_time_ns: u64,
    /// `Wrench::seq`.
    pub seq: u64,
    /// The link (URDF link or frame name).
    pub link: String,
    /// Force at the link frame's origin, base axes, N.
    pub force: [f64; 3],
    /// Torque, base axes, Nm.
    pub torque: [f64; 3],
    /// How long it acts, ns of device time (0 releases a push).
    pub duration_ns: u64,
}

/// A change of the controller's configuration and the device time it is
/// taken at. The controller builds every entry's law when it starts (a bad
/// entry stops it there, naming the line), so taking one costs the loop
/// what a live change costs it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduledChange {
    /// Device time of the controller period that takes it, ns.
    pub at_device_time_ns: u64,
    /// The `[controller]` keys to replace, TOML text as `pliant set gains`
    /// sends it (`"[gains]\nkl = 0.0\n"`), merged over the configuration
    /// the controller started with (not over the previous entry): an empty
    /// text goes back to that configuration.
    pub controller: String,
}

/// Why a schedule could not be read or an entry not be used.
#[derive(Debug, thiserror::Error)]
pub enum ScheduleError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Read {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A line is not an entry of the expected kind.
    #[error("{path}:{line}: {message}")]
    Entry {
        /// The file.
        path: String,
        /// Line number, from 1.
        line: usize,
        /// What is wrong (field, value, accepted).
        message: String,
    },
    /// Device times go backwards.
    #[error(
        "{path}:{line}: at_device_time_ns = {value} is before the previous entry's {previous}: entries must be in time order"
    )]
    Order {
        /// The file.
        path: String,
        /// Line number, from 1.
        line: usize,
        /// The entry's time, ns.
        value: u64,
        /// The previous entry's time, ns.
        previous: u64,
    },
}

/// An entry that carries a device time.
pub trait Timed {
    /// When it is taken, ns of device time.
    fn at_ns(&self) -> u64;
    /// Checks the entry (the message names field, value and what is accepted).
    fn check(&self) -> Result<(), String>;
}

impl Timed for ScheduledSetpoint {
    fn at_ns(&self) -> u64 {
        self.at_device_time_ns
    }
    fn check(&self) -> Result<(), String> {
        self.to_setpoint().map(|_| ())
    }
}

impl Timed for ScheduledWrench {
    fn at_ns(&self) -> u64 {
        self.at_device_time_ns
    }
    fn check(&self) -> Result<(), String> {
        self.to_wrench().map(|_| ())
    }
}

impl Timed for ScheduledChange {
    fn at_ns(&self) -> u64 {
        self.at_device_time_ns
    }
    /// The TOML is checked by the controller, which knows the keys.
    fn check(&self) -> Result<(), String> {
        Ok(())
    }
}

impl ScheduledSetpoint {
    /// The entry of `sp` taken at `at_device_time_ns`.
    pub fn from_setpoint(at_device_time_ns: u64, sp: &Setpoint) -> Result<Self, String> {
        let mode = match sp.control_mode().map_err(|e| e.to_string())? {
            ControlMode::Joint => ScheduledMode::Joint,
            ControlMode::Task => ScheduledMode::Task,
        };
        let joint = mode == ScheduledMode::Joint;
        Ok(Self {
            at_device_time_ns,
            seq: sp.seq,
            mode,
            q_d: if joint { sp.q_d().to_vec() } else { Vec::new() },
            qd_d: if joint {
                sp.qd_d().to_vec()
            } else {
                Vec::new()
            },
            x_d_position: sp.x_d_position,
            x_d_orientation: sp.x_d_orientation,
            x_d_linear_velocity: sp.x_d_linear_velocity,
            x_d_angular_velocity: sp.x_d_angular_velocity,
            reach_in: sp.reach_in,
        })
    }

    /// The wire setpoint (stamp 0: it never came over the wire), checked
    /// like one from a tool.
    pub fn to_setpoint(&self) -> Result<Setpoint, String> {
        let mut sp = match self.mode {
            ScheduledMode::Joint => {
                if self.qd_d.len() != self.q_d.len() {
                    return Err(format!(
                        "qd_d has {} values: one per joint of q_d ({}) is accepted",
                        self.qd_d.len(),
                        self.q_d.len()
                    ));
                }
                let mut sp =
                    Setpoint::joint(&self.q_d, Some(&self.qd_d)).map_err(|e| e.to_string())?;
                sp.x_d_position = self.x_d_position;
                sp.x_d_orientation = self.x_d_orientation;
                sp
            }
            ScheduledMode::Task => {
                if !self.q_d.is_empty() || !self.qd_d.is_empty() {
                    return Err(
                        "q_d / qd_d given with mode = task: accepted only with mode = joint".into(),
                    );
                }
                let mut sp = Setpoint::pose(self.x_d_position, self.x_d_orientation)
                    .map_err(|e| e.to_string())?;
                sp.x_d_linear_velocity = self.x_d_linear_velocity;
                sp.x_d_angular_velocity = self.x_d_angular_velocity;
                sp
            }
        };
        sp.reach_in = self.reach_in;
        sp.validate(sp.n_joints as usize)
            .map_err(|e| e.to_string())?;
        sp.seq = self.seq;
        Ok(sp)
    }
}

impl ScheduledWrench {
    /// The entry of `w` taken at `at_device_time_ns`.
    pub fn from_wrench(at_device_time_ns: u64, w: &Wrench) -> Result<Self, String> {
        Ok(Self {
            at_device_time_ns,
            seq: w.seq,
            link: w.link().map_err(|e| e.to_string())?.to_owned(),
            force: w.force,
            torque: w.torque,
            duration_ns: w.duration_ns,
        })
    }

    /// The wire wrench (stamp 0), checked like one from a tool.
    pub fn to_wrench(&self) -> Result<Wrench, String> {
        let mut w = Wrench::new(&self.link, self.force, self.torque, self.duration_ns)
            .map_err(|e| e.to_string())?;
        w.seq = self.seq;
        Ok(w)
    }
}

/// Reads a schedule (JSON Lines; empty lines skipped), checking every entry
/// and the time order.
pub fn load<T: DeserializeOwned + Timed>(path: &Path) -> Result<Vec<T>, ScheduleError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ScheduleError::Read {
        path: shown.clone(),
        source,
    })?;
    parse(&shown, &text)
}

/// [`load`] on text; `path` names it in errors.
pub fn parse<T: DeserializeOwned + Timed>(path: &str, text: &str) -> Result<Vec<T>, ScheduleError> {
    let mut out: Vec<T> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        if raw.trim().is_empty() {
            continue;
        }
        let entry: T = serde_json::from_str(raw).map_err(|e| ScheduleError::Entry {
            path: path.to_owned(),
            line,
            message: e.to_string(),
        })?;
        entry.check().map_err(|message| ScheduleError::Entry {
            path: path.to_owned(),
            line,
            message,
        })?;
        if let Some(prev) = out.last()
            && entry.at_ns() < prev.at_ns()
        {
            return Err(ScheduleError::Order {
                path: path.to_owned(),
                line,
                value: entry.at_ns(),
                previous: prev.at_ns(),
            });
        }
        out.push(entry);
    }
    Ok(out)
}

/// Writes entries as JSON Lines.
pub fn to_lines<T: Serialize>(entries: &[T]) -> String {
    let mut s = String::new();
    for e in entries {
        s.push_str(&serde_json::to_string(e).expect("schedule entries serialise"));
        s.push('\n');
    }
    s
}

/// Hands out the entries of a schedule as device time passes (no
/// allocation: the entries are converted to wire samples once, at start).
#[derive(Debug, Clone)]
pub struct Schedule<T> {
    entries: Vec<(u64, T)>,
    next: usize,
}

impl<T: Copy> Schedule<T> {
    /// A schedule of wire samples at device times (ns), in time order.
    pub fn new(entries: Vec<(u64, T)>) -> Self {
        Self { entries, next: 0 }
    }

    /// The next entry if it is due at `device_time_ns` (at most one per call).
    pub fn due(&mut self, device_time_ns: u64) -> Option<T> {
        let (at, sample) = *self.entries.get(self.next)?;
        if at <= device_time_ns {
            self.next += 1;
            Some(sample)
        } else {
            None
        }
    }

    /// Entries not yet taken.
    pub fn remaining(&self) -> usize {
        self.entries.len() - self.next
    }
}

/// Loads a setpoint schedule as wire setpoints.
pub fn load_setpoints(path: &Path) -> Result<Schedule<Setpoint>, ScheduleError> {
    let entries: Vec<ScheduledSetpoint> = load(path)?;
    Ok(Schedule::new(
        entries
            .iter()
            .map(|e| {
                (
                    e.at_device_time_ns,
                    e.to_setpoint().expect("checked by load"),
                )
            })
            .collect(),
    ))
}

/// Loads a wrench schedule as wire wrenches.
pub fn load_wrenches(path: &Path) -> Result<Schedule<Wrench>, ScheduleError> {
    let entries: Vec<ScheduledWrench> = load(path)?;
    Ok(Schedule::new(
        entries
            .iter()
            .map(|e| (e.at_device_time_ns, e.to_wrench().expect("checked by load")))
            .collect(),
    ))
}

/// Loads a schedule of configuration changes, in time order.
pub fn load_changes(path: &Path) -> Result<Vec<ScheduledChange>, ScheduleError> {
    load(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changes_round_trip_and_keep_their_order() {
        let e = vec![
            ScheduledChange {
                at_device_time_ns: 5,
                controller: "[gains]\nkl = 0.0\n".into(),
            },
            ScheduledChange {
                at_device_time_ns: 9,
                controller: String::new(),
            },
        ];
        let back: Vec<ScheduledChange> = parse("c", &to_lines(&e)).unwrap();
        assert_eq!(back, e);
        let err = parse::<ScheduledChange>("c.jsonl", &to_lines(&[e[1].clone(), e[0].clone()]))
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("c.jsonl:2:") && err.contains("= 5 is before"),
            "{err}"
        );
    }

    #[test]
    fn setpoints_round_trip_bit_for_bit() {
        let mut sp =
            Setpoint::joint(&[0.1, -1.0 / 3.0, 2.5e-17], Some(&[0.0, 1e-9, -0.7])).unwrap();
        sp.seq = 42;
        let e = ScheduledSetpoint::from_setpoint(5_000_000, &sp).unwrap();
        let text = to_lines(std::slice::from_ref(&e));
        let back: Vec<ScheduledSetpoint> = parse("t", &text).unwrap();
        assert_eq!(back, vec![e]);
        let sp2 = back[0].to_setpoint().unwrap();
        assert_eq!(sp2.q_d(), sp.q_d());
        assert_eq!(sp2.qd_d(), sp.qd_d());
        assert_eq!(sp2.seq, 42);
        let mut pose = Setpoint::pose([0.5, 0.0, 0.4], [1.0, 0.0, 0.0, 0.0]).unwrap();
        pose.seq = 3;
        let e = ScheduledSetpoint::from_setpoint(1, &pose).unwrap();
        let back: Vec<ScheduledSetpoint> = parse("t", &to_lines(&[e])).unwrap();
        assert_eq!(back[0].to_setpoint().unwrap(), pose);
    }

    #[test]
    fn bad_entries_name_line_and_field() {
        let err = parse::<ScheduledSetpoint>(
            "f.jsonl",
            "{\"at_device_time_ns\":1,\"seq\":1,\"mode\":\"task\",\"x_d_position\":[0,0,0],\"x_d_orientation\":[2,0,0,0]}\n",
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.starts_with("f.jsonl:1:") && err.contains("norm 2"),
            "{err}"
        );
        let err = parse::<ScheduledWrench>(
            "w.jsonl",
            "{\"at_device_time_ns\":5,\"seq\":1,\"link\":\"a\",\"force\":[0,0,0],\"torque\":[0,0,0],\"duration_ns\":1}\n\n{\"at_device_time_ns\":4,\"seq\":2,\"link\":\"a\",\"force\":[0,0,0],\"torque\":[0,0,0],\"duration_ns\":1}\n",
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.starts_with("w.jsonl:3:") && err.contains("= 4 is before"),
            "{err}"
        );
        let err = parse::<ScheduledWrench>("w", "{\"at_device_time_ns\":5,\"sq\":1}").unwrap_err();
        assert!(err.to_string().contains("unknown field `sq`"), "{err}");
    }

    #[test]
    fn one_due_entry_per_call() {
        let mut s = Schedule::new(vec![(10, 1u8), (10, 2), (30, 3)]);
        assert_eq!(s.due(9), None);
        assert_eq!(s.due(10), Some(1));
        assert_eq!(s.due(10), Some(2));
        assert_eq!(s.due(29), None);
        assert_eq!(s.due(100), Some(3));
        assert_eq!(s.due(100), None);
        assert_eq!(s.remaining(), 0);
    }
}
