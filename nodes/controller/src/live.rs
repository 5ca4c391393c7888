//! Live configuration: the controller process's second thread, which
//! answers `pliant set gains`, `pliant set law` and `pliant config show
//! --live` ([`wire::ConfigRequest`] in, [`wire::ConfigReply`] out) without
//! touching the loop's thread. Its iceoryx2 node is `controller.live@<ns>`
//! (`pliant status` folds it into the controller's line).
//!
//! A change is the TOML of the `[controller]` keys to replace. This thread
//! merges it over the configuration running now, validates it by the code
//! that validates a file (building the law does: `ControllerConfig::validate`
//! against the model), and builds the new law, all of which allocates, here.
//! The built law crosses to the loop through a wait-free single-slot ring
//! (`rtrb`), the loop takes it at a period boundary
//! ([`crate::ControlNode::offer_law`]: take-over, goal, blend) and hands
//! the previous law back the same way, to be dropped here, with the
//! handover's torque figures for the reply. The loop never waits for this
//! thread and this thread never touches the loop's ports.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use controller::{ControllerConfig, Law};
use model::Model;
use rtrb::{Consumer, Producer, RingBuffer};
use wire::ipc::{IpcNode, Receiver, RecvError, Sender};
use wire::service::{self, Buffer, Namespace};
use wire::{ConfigReply, ConfigRequest, monotonic_ns};

use crate::{HandoverReport, LawOutcome};

/// How long the thread waits for a request before it looks at the stop flag.
const POLL: Duration = Duration::from_millis(50);

/// How long a change may wait for the loop to take it over (a loop that
/// does not cycle for this long has stopped).
const HANDOVER_TIMEOUT: Duration = Duration::from_secs(30);

/// The loop's ends of the two rings.
pub(crate) struct LoopLanes<L> {
    /// Laws built by the worker, to offer at the next period.
    pub(crate) offers: Consumer<Box<L>>,
    /// What became of them (the old law, to drop off the loop's thread).
    pub(crate) outcomes: Producer<LawOutcome<L>>,
}

impl<L: Law> LoopLanes<L> {
    /// Once per cycle, before the sample is handled: offer a law that
    /// arrived (a period boundary).
    pub(crate) fn offer(&mut self, cn: &mut crate::ControlNode<L>) {
        if cn.handover_pending() {
            return;
        }
        if let Ok(new) = self.offers.pop()
            && let Err(new) = cn.offer_law(new)
        {
            // Only when an outcome is still waiting to be sent: hand it back.
            let _ = self.outcomes.push(LawOutcome::Refused {
                new,
                reason: crate::HandoverRefusal::Busy,
            });
        }
    }

    /// Once per cycle, after the command is sent: pass on an outcome.
    pub(crate) fn collect(&mut self, cn: &mut crate::ControlNode<L>) {
        if self.outcomes.slots() > 0
            && let Some(o) = cn.take_law_outcome()
        {
            let _ = self.outcomes.push(o);
        }
    }
}

/// The worker's ends of the two rings.
struct WorkerLanes<L> {
    offers: Producer<Box<L>>,
    outcomes: Consumer<LawOutcome<L>>,
}

/// The two rings, one slot each way plus one for a refusal.
pub(crate) fn lanes<L>() -> (LoopLanes<L>, WorkerLanesHandle<L>) {
    let (offer_tx, offer_rx) = RingBuffer::new(1);
    let (outcome_tx, outcome_rx) = RingBuffer::new(2);
    (
        LoopLanes {
            offers: offer_rx,
            outcomes: outcome_tx,
        },
        WorkerLanesHandle(WorkerLanes {
            offers: offer_tx,
            outcomes: outcome_rx,
        }),
    )
}

/// The worker's ends, to move into its thread.
pub(crate) struct WorkerLanesHandle<L>(WorkerLanes<L>);

/// What the worker needs besides the rings.
pub(crate) struct Worker<L, F> {
    /// Builds a law from a configuration (the process's constructor).
    pub(crate) make: F,
    /// The model every law is built for.
    pub(crate) model: Model,
    /// The configuration running now.
    pub(crate) config: ControllerConfig,
    /// The law names `controller.law` may take (empty: this binary runs
    /// one law, the one whose name `config.law` holds).
    pub(crate) laws: &'static [&'static str],
    /// Set when the process stops.
    pub(crate) stop: Arc<AtomicBool>,
    pub(crate) _law: core::marker::PhantomData<fn() -> L>,
}

/// The worker's ports, opened on its own thread and node.
struct Ports {
    requests: Receiver<ConfigRequest>,
    replies: Sender<ConfigReply>,
}

impl Ports {
    fn open(node: &IpcNode, robot: &Namespace) -> anyhow::Result<Self> {
        let replies = Sender::create(node, &service::config_reply(robot))?;
        let requests = Receiver::create(node, &service::config_request(robot), Buffer::All)?;
        Ok(Self { requests, replies })
    }
}

impl<L, F, E> Worker<L, F>
where
    L: Law + Send + 'static,
    F: Fn(&ControllerConfig, Model) -> Result<L, E> + Send + 'static,
    E: std::fmt::Display,
{
    /// Runs the worker on a thread of its own: opens its node (`open`)
    /// and ports there, reports start-up through the returned result, then
    /// answers requests until the stop flag is set.
    pub(crate) fn spawn(
        self,
        lanes: WorkerLanesHandle<L>,
        open: impl FnOnce() -> anyhow::Result<(IpcNode, Namespace)> + Send + 'static,
    ) -> anyhow::Result<std::thread::JoinHandle<()>> {
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), String>>();
        let handle = std::thread::Builder::new()
            .name("controller-config".into())
            .spawn(move || {
                let opened = open().and_then(|(node, robot)| {
                    let ports = Ports::open(&node, &robot)?;
                    Ok((node, ports))
                });
                let (node, ports) = match opened {
                    Ok(x) => {
                        let _ = ready_tx.send(Ok(()));
                        x
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(format!("{e:#}")));
                        return;
                    }
                };
                let mut me = self;
                let mut lanes = lanes.0;
                me.serve(&ports, &mut lanes);
                drop(ports);
                drop(node);
            })?;
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(handle),
            Ok(Err(e)) => anyhow::bail!("live configuration service: {e}"),
            Err(_) => anyhow::bail!("live configuration service: its thread ended at start"),
        }
    }

    fn serve(&mut self, ports: &Ports, lanes: &mut WorkerLanes<L>) {
        let mut reply = Box::new(ConfigReply::default());
        while !self.stop.load(Ordering::Relaxed) {
            match ports.requests.take_next() {
                Ok(Some(req)) => {
                    self.answer(&req, lanes, &mut reply);
                    reply.seq += 1;
                    reply.stamp_ns = monotonic_ns();
                    if let Err(e) = ports.replies.send(&reply) {
                        wire::log_line!("controller: live configuration reply not sent: {e}");
                    }
                }
                Ok(None) => match ports.requests.wait_event(POLL) {
                    Ok(_) | Err(RecvError::Wait { .. }) => {}
                    Err(e) => {
                        wire::log_line!("controller: live configuration service stopped: {e}");
                        return;
                    }
                },
                // A request that breaks the contract has no client to answer.
                Err(RecvError::Malformed { .. }) => {}
                Err(e) => {
                    wire::log_line!("controller: live configuration service stopped: {e}");
                    return;
                }
            }
        }
    }

    /// Fills `reply` for `req`.
    fn answer(&mut self, req: &ConfigRequest, lanes: &mut WorkerLanes<L>, reply: &mut ConfigReply) {
        let seq = reply.seq;
        *reply = ConfigReply {
            seq,
            client_id: req.client_id,
            request_seq: req.seq,
            ..ConfigReply::default()
        };
        let result = match req.op {
            ConfigRequest::SHOW => Ok(None),
            _ => match req.text() {
                Ok(text) => self.change(text, lanes).map(Some),
                Err(e) => Err(e.to_string()),
            },
        };
        match result {
            Ok(outcome) => {
                let text = self
                    .config
                    .to_toml_string()
                    .unwrap_or_else(|e| format!("# cannot be written as TOML: {e}\n"));
                reply.set(ConfigReply::ACCEPTED, &text);
                match outcome {
                    None => {}
                    Some(None) => reply.applied = ConfigReply::DEFERRED,
                    Some(Some(r)) => {
                        reply.applied = ConfigReply::APPLIED;
                        reply.sensor_seq = r.sensor_seq;
                        reply.blend_periods = r.blend_periods;
                        reply.tau_gap = r.tau_gap;
                        reply.tau_step_max = r.tau_step_max;
                        reply.tau_step_normal = r.tau_step_normal;
                        reply.window_periods = r.window_periods;
                    }
                }
            }
            Err(why) => reply.set(ConfigReply::REFUSED, &why),
        }
    }

    /// Validates and builds the change, hands it to the loop and waits for
    /// the outcome: `Some(report)` applied while running, `None` deferred.
    fn change(
        &mut self,
        text: &str,
        lanes: &mut WorkerLanes<L>,
    ) -> Result<Option<HandoverReport>, String> {
        let new_config = self
            .config
            .merged_with_toml(text)
            .map_err(|e| e.to_string())?;
        if new_config.dt != self.config.dt {
            return Err(format!(
                "controller.dt = {} s: fixed while the controller runs (it is the system's control period); accepted {} s (restart the system to change it)",
                new_config.dt, self.config.dt
            ));
        }
        if new_config.law != self.config.law {
            if self.laws.is_empty() {
                return Err(format!(
                    "controller.law = {:?}: this controller binary runs one law, {:?}; accepted {:?}",
                    new_config.law, self.config.law, self.config.law
                ));
            }
            if !self.laws.contains(&new_config.law.as_str()) {
                return Err(format!(
                    "controller.law = {:?}: accepted {}",
                    new_config.law,
                    self.laws
                        .iter()
                        .map(|l| format!("{l:?}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            }
        }
        let law = (self.make)(&new_config, self.model.clone()).map_err(|e| {
            let text = e.to_string();
            // The validation's messages start with the field's path within
            // [controller]; name the table as a file's check does.
            let top = toml::Table::try_from(&self.config).unwrap_or_default();
            let field = text.split(['.', '[', ' ', ':']).next().unwrap_or("");
            if top.contains_key(field) {
                format!("controller.{text}")
            } else {
                text
            }
        })?;
        if lanes.offers.push(Box::new(law)).is_err() {
            return Err("a change is being handed over; try again when it is done".into());
        }
        let deadline = Instant::now() + HANDOVER_TIMEOUT;
        let outcome = loop {
            if let Ok(o) = lanes.outcomes.pop() {
                break o;
            }
            if self.stop.load(Ordering::Relaxed) || Instant::now() > deadline {
                return Err(
                    "the control loop did not take the change over (is it stopping?)".into(),
                );
            }
            std::thread::sleep(Duration::from_millis(1));
        };
        // Old laws are dropped here, off the loop's thread.
        match outcome {
            LawOutcome::Applied { old, report } => {
                drop(old);
                self.config = new_config;
                Ok(Some(report))
            }
            LawOutcome::Deferred { old } => {
                drop(old);
                self.config = new_config;
                Ok(None)
            }
            LawOutcome::Refused { new, reason } => {
                drop(new);
                Err(reason.to_string())
            }
        }
    }
}
