//! The scenario engine, a running system driven through a scheduled
//! scenario: `pliant demo`, `pliant compare` and `pliant sim
//! batch` each run a [`Scenario`] through it.
//!
//! A scenario is a list of [`Phase`]s, each with its inputs at fixed device
//! times ([`Input`]: setpoints for the controller, wrenches on the plant,
//! changes of the controller's configuration such as gains, the law or the
//! friction observer's K_l) and what it measures ([`Measure`]: figures and
//! their bounds, read from the run's samples at fixed device times). The
//! inputs reach the processes as schedules ([`wire::schedule`]:
//! `controller --setpoints`, `controller --changes`, `sim-plant
//! --wrenches`) written before anything starts, and the run ([`run()`]) is
//! a lockstep session that keeps every truth and status sample
//! ([`Log`]). So a run is a function of its configuration, seed and inputs
//! alone: the same scenario gives the same figures bit for bit, unless the
//! HAL gave up waiting for a late controller ([`Outcome::hal_misses`]).
//! Nothing in a figure is wall-clock time.
//!
//! The engine knows no phase: each tool's list (`tools::demo::phases`,
//! `tools::compare::phases`, `tools::batch::scenario`) computes its goals from the robot package
//! before the run and its figures from the [`Reader`] after it. The engine
//! depends on the session, the configuration, `wire` and `model` only.

pub mod log;
pub mod measure;
mod run;

use anyhow::{Result, bail};
use wire::schedule::{ScheduledChange, ScheduledSetpoint, ScheduledWrench};
use wire::{Setpoint, Wrench};

pub use log::{Log, SamplesLost};
pub use measure::{Metric, Reader, observer_bound};
pub use run::{MAX_ATTEMPTS, Outcome, Target, run};

/// One nanosecond-per-millisecond factor, for device times written in ms.
pub const MS: u64 = 1_000_000;

/// What a phase measures: its figures (with their bounds) from the run.
pub type Measure = Box<dyn Fn(&Reader<'_>) -> Result<Vec<Metric>> + Send + Sync>;

/// An input at a fixed device time.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)] // A few per scenario, built once.
pub enum Input {
    /// A goal for the controller; every scheduled goal must be accepted
    /// (a refused one fails the run: its figures would measure nothing).
    Setpoint {
        /// Device time of the period that takes it, ns.
        at_ns: u64,
        /// The goal (its `seq` is given by the engine).
        setpoint: Setpoint,
        /// The joint goal the trace shows while it is in force (NaN: a
        /// pose goal), rad.
        goal: Vec<f64>,
    },
    /// A wrench on the plant (its `seq` is given by the engine).
    Wrench {
        /// Device time of the plant step it acts in from, ns.
        at_ns: u64,
        /// Link, force (N), torque (Nm), duration (ns).
        wrench: Wrench,
    },
    /// A change of the controller's configuration, taken over and blended
    /// in as a live change is.
    Change {
        /// Device time of the period that takes it, ns.
        at_ns: u64,
        /// TOML of the `[controller]` keys to replace, over the
        /// configuration the run started with (empty: back to it).
        controller: String,
    },
}

impl Input {
    /// A joint goal `q_d` (rad, q̇_d = 0) at `at_ns`.
    pub fn joint(at_ns: u64, q_d: &[f64]) -> Result<Input> {
        Ok(Input::Setpoint {
            at_ns,
            setpoint: Setpoint::joint(q_d, None)?,
            goal: q_d.to_vec(),
        })
    }

    /// A pose goal of the end frame at `at_ns`: position (m, base frame),
    /// orientation (unit quaternion w, x, y, z); `n` joints.
    pub fn pose(at_ns: u64, position: [f64; 3], orientation: [f64; 4], n: usize) -> Result<Input> {
        Ok(Input::Setpoint {
            at_ns,
            setpoint: Setpoint::pose(position, orientation)?,
            goal: vec![f64::NAN; n],
        })
    }

    /// A force (N, base axes) on `link` for `duration_ns` from `at_ns`.
    pub fn push(at_ns: u64, link: &str, force: [f64; 3], duration_ns: u64) -> Result<Input> {
        Ok(Input::Wrench {
            at_ns,
            wrench: Wrench::new(link, force, [0.0; 3], duration_ns)?,
        })
    }

    /// A change of `[controller]` keys (TOML) at `at_ns`.
    pub fn change(at_ns: u64, controller: &str) -> Input {
        Input::Change {
            at_ns,
            controller: controller.to_string(),
        }
    }

    /// When it is taken, ns of device time.
    pub fn at_ns(&self) -> u64 {
        match self {
            Input::Setpoint { at_ns, .. }
            | Input::Wrench { at_ns, .. }
            | Input::Change { at_ns, .. } => *at_ns,
        }
    }
}

/// A phase: a name (in tables and on the plot), where it begins, its
/// inputs and what it measures.
pub struct Phase {
    /// Its name.
    pub name: &'static str,
    /// Where it begins, ns of device time (marks the plot).
    pub at_ns: u64,
    /// Its inputs, each at or after `at_ns`.
    pub inputs: Vec<Input>,
    /// Its figures (None: the tool reads the run itself).
    pub measure: Option<Measure>,
}

impl Phase {
    /// A phase without inputs or figures yet.
    pub fn new(name: &'static str, at_ns: u64) -> Phase {
        Phase {
            name,
            at_ns,
            inputs: Vec::new(),
            measure: None,
        }
    }

    /// With `input`.
    pub fn with(mut self, input: Input) -> Phase {
        self.inputs.push(input);
        self
    }

    /// With its figures.
    pub fn measuring(
        mut self,
        m: impl Fn(&Reader<'_>) -> Result<Vec<Metric>> + Send + Sync + 'static,
    ) -> Phase {
        self.measure = Some(Box::new(m));
        self
    }
}

/// The phases of a run and its end.
pub struct Scenario {
    /// In time order.
    pub phases: Vec<Phase>,
    /// The run ends here, ns of device time (its last figures' period).
    pub end_ns: u64,
}

/// A scenario's inputs as the processes' schedules.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedules {
    /// `controller --setpoints`, seq 1, 2, ... in time order.
    pub setpoints: Vec<ScheduledSetpoint>,
    /// `sim-plant --wrenches`, seq 1, 2, ... in time order.
    pub wrenches: Vec<ScheduledWrench>,
    /// `controller --changes`, in time order.
    pub changes: Vec<ScheduledChange>,
    /// The joint goal in force per setpoint seq (seq 0: none, NaN), rad.
    pub goals: Vec<Vec<f64>>,
    /// The phase of each setpoint seq (seq 0: none).
    pub goal_phases: Vec<&'static str>,
}

impl Scenario {
    /// `phases` ending at `end_ns`, checked: phases in time order, every
    /// input within its phase's time and before the end.
    pub fn new(phases: Vec<Phase>, end_ns: u64) -> Result<Scenario> {
        let mut from = 0;
        for p in &phases {
            if p.at_ns < from {
                bail!(
                    "phase {:?} begins at {} ns, before the phase ahead of it ({from} ns)",
                    p.name,
                    p.at_ns
                );
            }
            from = p.at_ns;
            for i in &p.inputs {
                if i.at_ns() < p.at_ns || i.at_ns() > end_ns {
                    bail!(
                        "phase {:?}: an input at {} ns: accepted {}..={end_ns} ns",
                        p.name,
                        i.at_ns(),
                        p.at_ns
                    );
                }
            }
        }
        if from > end_ns {
            bail!("the scenario ends at {end_ns} ns, before its last phase ({from} ns)");
        }
        Ok(Scenario { phases, end_ns })
    }

    /// The inputs as schedules for `n` joints: each kind numbered in time
    /// order (inputs at equal times in phase order).
    pub fn schedules(&self, n: usize) -> Result<Schedules> {
        let mut inputs: Vec<(&'static str, &Input)> = self
            .phases
            .iter()
            .flat_map(|p| p.inputs.iter().map(move |i| (p.name, i)))
            .collect();
        inputs.sort_by_key(|(_, i)| i.at_ns());
        let mut s = Schedules {
            setpoints: Vec::new(),
            wrenches: Vec::new(),
            changes: Vec::new(),
            goals: vec![vec![f64::NAN; n]],
            goal_phases: vec![""],
        };
        for (phase, i) in inputs {
            match i {
                Input::Setpoint {
                    at_ns,
                    setpoint,
                    goal,
                } => {
                    let mut sp = *setpoint;
                    sp.seq = s.setpoints.len() as u64 + 1;
                    s.setpoints.push(
                        ScheduledSetpoint::from_setpoint(*at_ns, &sp)
                            .map_err(|e| anyhow::anyhow!("phase {phase:?}: {e}"))?,
                    );
                    s.goals.push(goal.clone());
                    s.goal_phases.push(phase);
                }
                Input::Wrench { at_ns, wrench } => {
                    let mut w = *wrench;
                    w.seq = s.wrenches.len() as u64 + 1;
                    s.wrenches.push(
                        ScheduledWrench::from_wrench(*at_ns, &w)
                            .map_err(|e| anyhow::anyhow!("phase {phase:?}: {e}"))?,
                    );
                }
                Input::Change { at_ns, controller } => s.changes.push(ScheduledChange {
                    at_device_time_ns: *at_ns,
                    controller: controller.clone(),
                }),
            }
        }
        Ok(s)
    }

    /// Every phase's figures, in phase order. An error first when the
    /// controller refused a scheduled goal.
    pub fn measure(&self, r: &Reader<'_>) -> Result<Vec<Metric>> {
        r.check_goals()?;
        let mut out = Vec::new();
        for p in &self.phases {
            if let Some(m) = &p.measure {
                out.extend(m(r)?);
            }
        }
        Ok(out)
    }

    /// Where each phase begins (s of device time) and its name, for a plot.
    pub fn marks(&self) -> Vec<(f64, String)> {
        self.phases
            .iter()
            .map(|p| (p.at_ns as f64 * 1e-9, p.name.to_string()))
            .collect()
    }
}

/// A run of `sc` in which nothing moved, every `dt_ns`: the arm at `q`
/// (links and motors), the controller's nominal motors there too, each
/// scheduled goal taken at its time: what a tool's phase list reads from
/// an arm that stays put, for the tests of its figures.
pub fn still_outcome(sc: &Scenario, q: &[f64], dt_ns: u64) -> Outcome {
    let n = q.len();
    let schedules = sc.schedules(n).unwrap();
    let (mut truth, mut status) = (Vec::new(), Vec::new());
    for k in 0..=sc.end_ns / dt_ns {
        let t = k * dt_ns;
        let mut tr = wire::Truth::new(n).unwrap();
        tr.device_time_ns = t;
        tr.q[..n].copy_from_slice(q);
        tr.theta[..n].copy_from_slice(q);
        truth.push(tr);
        let mut st =
            wire::Status::new(n, wire::ControllerState::Running, wire::ControlMode::Joint).unwrap();
        st.seq = k + 1;
        st.device_time_ns = t;
        st.q_n[..n].copy_from_slice(q);
        st.setpoint_seq = schedules
            .setpoints
            .iter()
            .filter(|e| e.at_device_time_ns <= t)
            .count() as u64;
        status.push(st);
    }
    Outcome {
        log: Log::new(dt_ns, &truth, &status, sc.end_ns).unwrap(),
        schedules,
        end_ns: sc.end_ns,
        hal_misses: 0,
        sim_s: sc.end_ns as f64 * 1e-9,
        wall_s: 0.0,
        attempts: 1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inputs_are_numbered_in_time_order_per_kind() {
        let sc = Scenario::new(
            vec![
                Phase::new("a", 0)
                    .with(Input::joint(20 * MS, &[0.1, 0.2]).unwrap())
                    .with(Input::push(10 * MS, "tool", [1.0, 0.0, 0.0], MS).unwrap()),
                Phase::new("b", 10 * MS)
                    .with(Input::change(15 * MS, "[gains]\nkl = 0.0\n"))
                    .with(Input::pose(10 * MS, [0.5, 0.0, 0.4], [1.0, 0.0, 0.0, 0.0], 2).unwrap()),
            ],
            30 * MS,
        )
        .unwrap();
        let s = sc.schedules(2).unwrap();
        let at: Vec<(u64, u64)> = s
            .setpoints
            .iter()
            .map(|e| (e.at_device_time_ns, e.seq))
            .collect();
        assert_eq!(at, vec![(10 * MS, 1), (20 * MS, 2)]);
        assert_eq!(s.goal_phases, vec!["", "b", "a"]);
        assert!(s.goals[1][0].is_nan() && s.goals[2] == vec![0.1, 0.2]);
        assert_eq!(
            (s.wrenches[0].seq, s.wrenches[0].at_device_time_ns),
            (1, 10 * MS)
        );
        assert_eq!(s.changes.len(), 1);
        assert_eq!(sc.marks()[1], (0.01, "b".to_string()));
    }

    #[test]
    fn inputs_outside_their_phase_or_the_run_are_refused() {
        let early = Scenario::new(
            vec![Phase::new("late", 10 * MS).with(Input::change(5 * MS, ""))],
            20 * MS,
        );
        assert!(
            early
                .err()
                .unwrap()
                .to_string()
                .contains("accepted 10000000..=")
        );
        let after = Scenario::new(
            vec![Phase::new("a", 0).with(Input::change(30 * MS, ""))],
            20 * MS,
        );
        assert!(after.is_err());
        let order = Scenario::new(vec![Phase::new("a", 5), Phase::new("b", 1)], 20);
        assert!(
            order
                .err()
                .unwrap()
                .to_string()
                .contains("before the phase ahead")
        );
    }
}
