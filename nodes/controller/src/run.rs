//! The controller's loop as a [`Node`] of [`node::run()`]: it moves samples
//! between iceoryx2 ports and a [`ControlNode`] (state machine and law,
//! IPC-free): one [`Torques`] answering each new [`Sensors`] sample, one
//! [`Status`] per command, setpoints taken without blocking once per cycle,
//! a lost stream detected on the sensor deadline (the controller's input
//! watchdog, kept by the [`ControlNode`]).
//!
//! Waiting for sensors (see `wait`): real time with `--spin-us` S > 0
//! sleeps on the event until S/2 before the next expected sample and polls
//! until S/2 after it (a poll window of the run loop); otherwise it waits
//! on the event until the sensor deadline (at most a slice), or spins with
//! --busy-poll. The per-cycle path allocates nothing beyond iceoryx2's own
//! work per send.

use core::convert::Infallible;
use std::time::Duration;

use controller::Law;

use crate::live::LoopLanes;
use crate::{ControlNode, Cycle, NodeFault};
use node::{Input, Next, Node, Woke};
use recording::black_box::{BlackBox, FaultKind, Period};
use wire::ipc::{IpcNode, Receiver, RecvError, SendError, Sender};
use wire::monotonic_ns;
use wire::schedule::Schedule;
use wire::service::{self, Buffer};
use wire::{ControllerState, Sensors, Setpoint, SetpointReply, Status, Torques};

use crate::wait::{MIN_WAIT, TickGrid, WaitPlan};

/// Longest single wait while no sensor deadline is near: bounds how late a
/// termination request or a lost stream is seen.
const MAX_WAIT: Duration = Duration::from_millis(10);

/// The ports of the controller process, created on the loop's thread.
pub(crate) struct Ports {
    torques: Sender<Torques>,
    status: Sender<Status>,
    pub(crate) sensors: Receiver<Sensors>,
    setpoint: Receiver<Setpoint>,
    setpoint_reply: Sender<SetpointReply>,
}

impl Ports {
    pub(crate) fn open(node: &IpcNode, robot: &service::Namespace) -> anyhow::Result<Ports> {
        // Torques first: a second controller for this robot is refused here
        // (one publisher), before it subscribes to anything.
        let torques = Sender::create(node, &service::torques(robot))?;
        let status = Sender::create(node, &service::status(robot))?;
        let sensors = Receiver::create(node, &service::sensors(robot), Buffer::Latest)?;
        let setpoint = Receiver::create(node, &service::setpoint(robot), Buffer::Latest)?;
        let setpoint_reply = Sender::create(node, &service::setpoint_reply(robot))?;
        Ok(Ports {
            torques,
            status,
            sensors,
            setpoint,
            setpoint_reply,
        })
    }
}

/// Why the loop stopped on a fault (exit code 3).
pub(crate) enum Fault {
    /// The law failed.
    Law(NodeFault),
    /// iceoryx2 failed (receive or send).
    Ipc(anyhow::Error),
    /// The HAL ticks at another period than the law's `dt`: the law would
    /// integrate the wrong step (the system has one control period).
    Period {
        /// The sample's `period_ns`.
        sensor_period_ns: u64,
        /// The law's dt, ns.
        dt_ns: u64,
        /// The HAL instance that sent it.
        hal_instance_id: u64,
    },
}

impl From<RecvError> for Fault {
    fn from(e: RecvError) -> Self {
        Fault::Ipc(e.into())
    }
}

impl From<SendError> for Fault {
    fn from(e: SendError) -> Self {
        Fault::Ipc(e.into())
    }
}

/// Counts the loop keeps besides the node's.
#[derive(Default, Clone, Copy)]
pub(crate) struct LoopStats {
    pub(crate) malformed_sensors: u64,
    pub(crate) malformed_setpoints: u64,
}

/// How the current cycle waits for its sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Wait {
    /// A cycle begins: choose how to wait.
    Begin,
    /// Spin-then-block around the expected sample (ns).
    Window { from: u64, until: u64 },
    /// One wait on the event, of at most `wait`; `waited` once it was slept.
    Event { wait: Duration, waited: bool },
    /// --busy-poll: only look.
    Look,
}

/// The loop state: ports, the control node, the tick grid.
pub(crate) struct Loop<L: Law> {
    pub(crate) ports: Ports,
    pub(crate) cn: ControlNode<L>,
    /// Laws from the live-configuration thread, and what became of them.
    lanes: LoopLanes<L>,
    plan: WaitPlan,
    grid: TickGrid,
    wait: Wait,
    pub(crate) ls: LoopStats,
    /// The last periods answered, written on a fault (`--black-box-*`).
    pub(crate) black_box: BlackBox,
    /// Setpoints due at given device times (`--setpoints`).
    schedule: Schedule<Setpoint>,
    /// The law's control period, ns: a sensor sample stamped with another
    /// period stops the loop ([`Fault::Period`]).
    dt_ns: u64,
}

impl<L: Law> Loop<L> {
    pub(crate) fn new(
        ports: Ports,
        cn: ControlNode<L>,
        lanes: LoopLanes<L>,
        plan: WaitPlan,
        black_box: BlackBox,
        schedule: Schedule<Setpoint>,
    ) -> Self {
        let dt_ns = (cn.controller().dt() * 1e9).round() as u64;
        Self {
            dt_ns,
            ports,
            cn,
            lanes,
            plan,
            grid: TickGrid::default(),
            wait: Wait::Begin,
            ls: LoopStats::default(),
            black_box,
            schedule,
        }
    }

    /// Takes the newest setpoint, if one arrived, into the node.
    fn take_setpoint(&mut self) -> Result<(), Fault> {
        match self.ports.setpoint.take_latest() {
            Ok(Some(sp)) => {
                self.cn.on_setpoint(&sp);
                // Its wake-up event is not waited on: drain it so the listener
                // never fills.
                drain(&self.ports.setpoint)
            }
            Ok(None) => Ok(()),
            Err(RecvError::Malformed { source, .. }) => {
                self.ls.malformed_setpoints += 1;
                self.cn.on_malformed_setpoint(source);
                Ok(())
            }
            Err(e) => Err(e.into()),
        }
    }

    /// Publishes the command (if `command`) and the status. With `yield_cpu`
    /// the CPU is offered between the two: a HAL spinning for the command on
    /// this CPU takes it before the status is written (see `--spin-us`).
    fn publish(&mut self, command: bool, yield_cpu: bool) -> Result<(), Fault> {
        if command {
            self.cn.stamp_sent(monotonic_ns());
            self.ports.torques.send(self.cn.torques())?;
            if yield_cpu {
                std::thread::yield_now();
            }
        }
        self.ports.status.send(self.cn.status())?;
        Ok(())
    }

    /// The cycle after the wait: answer the sample (if one came), detect a
    /// lost stream, take a setpoint, reply to it.
    fn finish(
        &mut self,
        got: Result<Option<Sensors>, RecvError>,
    ) -> Result<Next<'_, Infallible>, Fault> {
        self.wait = Wait::Begin;
        let sample = match got {
            Ok(s) => s,
            // Interrupted by a signal: the run loop looks for a stop.
            Err(RecvError::Wait { .. }) => return Ok(Next::Again),
            Err(RecvError::Malformed { .. }) => {
                self.ls.malformed_sensors += 1;
                None
            }
            Err(e) => return Err(e.into()),
        };
        // The take stamp (Torques::sensor_taken_ns), read before the
        // setpoint queue is looked at so that it is the sensor hop's alone.
        let taken_ns = if sample.is_some() { monotonic_ns() } else { 0 };
        // A period boundary: a law built by the live-configuration thread
        // is offered before this sample is answered.
        self.lanes.offer(&mut self.cn);
        self.take_setpoint()?;
        if let Some(s) = &sample
            && let Some(sp) = self.schedule.due(s.device_time_ns)
        {
            self.cn.on_setpoint(&sp);
        }
        if let Some(s) = &sample {
            // 0: a HAL that stamps no period (an older or a custom one).
            if s.period_ns != 0 && s.period_ns != self.dt_ns {
                let _ = self.publish(false, false);
                return Err(Fault::Period {
                    sensor_period_ns: s.period_ns,
                    dt_ns: self.dt_ns,
                    hal_instance_id: s.hal_instance_id,
                });
            }
            self.grid
                .on_sample(s.stamp_ns, s.period_ns, s.hal_instance_id);
        }
        let commanded = match sample {
            Some(s) => match self.cn.on_sensors(&s, taken_ns) {
                Ok(Cycle::Command) => true,
                Ok(Cycle::Ignored(_)) => false,
                Err(fault) => {
                    // Tell tools why the commands stopped, then exit.
                    let _ = self.publish(false, false);
                    return Err(Fault::Law(fault));
                }
            },
            None => false,
        };
        if commanded {
            self.publish(true, self.plan.spin_ns > 0)?;
            if let Some(s) = &sample {
                // After the command went out: the copy never delays it.
                self.black_box.push(&Period {
                    sensors: *s,
                    torques: Some(*self.cn.torques()),
                    status: Some(*self.cn.status()),
                });
            }
        } else {
            // Samples that are all ignored (a retired HAL) must not hide a
            // lost stream: check the deadline whenever nothing was answered.
            drain(&self.ports.setpoint)?;
            if self.cn.on_idle(monotonic_ns()) {
                self.publish(false, false)?;
                if self.cn.state() == ControllerState::SensorsLost {
                    // The loop goes on (sensors may return): the writer
                    // thread takes the frozen periods.
                    let t = self.cn.status().device_time_ns;
                    self.black_box.trigger(
                        FaultKind::SensorsLost,
                        t,
                        "no sensor sample for the sensor timeout",
                    );
                }
            }
        }
        // After the command: a setpoint's answer never delays the loop's
        // output. At most one per setpoint taken.
        if let Some(reply) = self.cn.take_reply() {
            self.ports.setpoint_reply.send(reply)?;
        }
        self.lanes.collect(&mut self.cn);
        Ok(Next::Again)
    }

    /// How this cycle waits: a poll window around the expected sample in
    /// real time, one from now on in lockstep, else one event wait up to the
    /// sensor deadline.
    fn begin(&self) -> Wait {
        let WaitPlan {
            busy_poll, spin_ns, ..
        } = self.plan;
        if let Some((from, until)) = self.grid.window(spin_ns)
            && self.plan.realtime
            && spin_ns > 0
            && monotonic_ns() < until
        {
            return Wait::Window { from, until };
        }
        if !self.plan.realtime && spin_ns > 0 {
            // Lockstep: the next sample follows as soon as the HAL and the
            // plant have answered this command, a few µs of work each;
            // polling for it from now on beats a wake-up (wait.rs docs).
            let now = monotonic_ns();
            return Wait::Window {
                from: now,
                until: now.saturating_add(spin_ns),
            };
        }
        if busy_poll {
            return Wait::Look;
        }
        let wait = match self.cn.sensor_deadline_ns() {
            // Wake just after the deadline so the loss is seen on time.
            Some(d) => {
                (Duration::from_nanos(d.saturating_sub(monotonic_ns())) + MIN_WAIT).min(MAX_WAIT)
            }
            None => MAX_WAIT,
        };
        Wait::Event {
            wait,
            waited: false,
        }
    }
}

fn drain<T: wire::WireSample>(rx: &Receiver<T>) -> Result<(), Fault> {
    match rx.drain_events() {
        Ok(_) | Err(RecvError::Wait { .. }) => Ok(()),
        Err(e) => Err(e.into()),
    }
}

impl<L: Law> Node for Loop<L> {
    type End = Infallible;
    type Fault = Fault;
    type Stats = LoopStats;

    fn start(&mut self, _now_ns: u64) -> Result<(), Fault> {
        Ok(())
    }

    /// Events are drained before samples are taken, so no wake-up is lost.
    /// --busy-poll only looks: nothing sleeps on the event then, so it is
    /// not drained, which spares the spin a system call per look and the
    /// HAL one per send.
    fn step(&mut self, _woke: Woke) -> Result<Next<'_, Infallible>, Fault> {
        if self.wait == Wait::Begin {
            self.wait = self.begin();
            if self.wait != Wait::Look
                && let Err(e) = self.ports.sensors.drain_events()
            {
                return self.finish(Err(e));
            }
        }
        match self.wait {
            Wait::Begin | Wait::Look => {
                let got = self.ports.sensors.take_latest();
                self.finish(got)
            }
            Wait::Window { from, until } => match self.ports.sensors.take_latest() {
                Ok(None) if monotonic_ns() < until => Ok(Next::Wait {
                    on: Input::Event(&self.ports.sensors),
                    until_ns: None,
                    poll: Some((from, until)),
                }),
                got => self.finish(got),
            },
            Wait::Event { wait, waited } => match self.ports.sensors.take_latest() {
                Ok(None) if !waited => {
                    self.wait = Wait::Event { wait, waited: true };
                    let until = monotonic_ns() + wait.max(MIN_WAIT).as_nanos() as u64;
                    Ok(Next::wait(Input::Event(&self.ports.sensors), Some(until)))
                }
                got => self.finish(got),
            },
        }
    }

    /// A failed wait is retried (the run loop looks for a stop first), as a
    /// signal's is.
    fn wait_failed(&mut self, error: RecvError) -> Result<(), Fault> {
        match error {
            RecvError::Wait { .. } => Ok(()),
            e => Err(e.into()),
        }
    }

    fn stats(&self) -> LoopStats {
        self.ls
    }
}
