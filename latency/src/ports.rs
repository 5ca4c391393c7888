//! The two transports of the bench side by side: Pliant's own ports
//! ([`wire::ipc::Sender`] / [`wire::ipc::Receiver`] on services opened with
//! Pliant's settings) and a plain iceoryx2 publisher/subscriber plus event
//! pair with iceoryx2's defaults, carrying the same sample types.

use core::time::Duration;
use std::time::Instant;

use wire::iceoryx2::port::listener::Listener;
use wire::iceoryx2::port::notifier::Notifier;
use wire::iceoryx2::port::publisher::Publisher;
use wire::iceoryx2::port::subscriber::Subscriber;
use wire::iceoryx2::prelude::ServiceName;
use wire::iceoryx2::service::port_factory::{event, publish_subscribe};
use wire::ipc::{IpcNode, Receiver, Sender, Service};
use wire::service::{self, Buffer, Namespace};
use wire::{Sensors, Torques, WireSample};

/// Which implementation carries a ping-pong.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Transport {
    /// `wire::ipc` on Pliant's service settings.
    Pliant,
    /// Plain iceoryx2 API, default service settings.
    Raw,
}

/// Why a bench port failed.
#[derive(Debug, thiserror::Error)]
pub enum PortsError {
    /// A Pliant port failed to open.
    #[error(transparent)]
    Port(#[from] wire::ipc::PortError),
    /// A Pliant send failed.
    #[error(transparent)]
    Send(#[from] wire::ipc::SendError),
    /// A Pliant receive failed.
    #[error(transparent)]
    Recv(#[from] wire::ipc::RecvError),
    /// The raw iceoryx2 side failed.
    #[error("raw iceoryx2 {what} on {service}: {reason}")]
    Raw {
        /// The operation.
        what: &'static str,
        /// The service.
        service: String,
        /// What iceoryx2 said.
        reason: String,
    },
}

/// The Pliant service names of the bench (in a robot namespace of their own).
pub fn pliant_specs() -> (
    wire::service::ServiceSpec<Sensors>,
    wire::service::ServiceSpec<Torques>,
) {
    let robot = Namespace::new("bench").expect("a valid robot name");
    (
        service::sensors(&robot).with_name_and_type("pliant/bench/pliant/ping"),
        service::torques(&robot).with_name_and_type("pliant/bench/pliant/pong"),
    )
}

/// Raw service names.
pub const RAW_PING: &str = "pliant/bench/raw/ping";
/// Raw service names.
pub const RAW_PONG: &str = "pliant/bench/raw/pong";

/// A raw publisher + notifier, or subscriber + listener, with their factories.
struct RawEnd<T: WireSample> {
    name: String,
    publisher: Option<Publisher<Service, T, ()>>,
    notifier: Option<Notifier<Service>>,
    subscriber: Option<Subscriber<Service, T, ()>>,
    listener: Option<Listener<Service>>,
    _ps: publish_subscribe::PortFactory<Service, T, ()>,
    _ev: event::PortFactory<Service>,
}

impl<T: WireSample> RawEnd<T> {
    fn open(node: &IpcNode, name: &str, writer: bool) -> Result<Self, PortsError> {
        let raw = |what: &'static str, reason: String| PortsError::Raw {
            what,
            service: name.to_owned(),
            reason,
        };
        let sn = ServiceName::new(name).map_err(|e| raw("service name", format!("{e:?}")))?;
        let ps = node
            .service_builder(&sn)
            .publish_subscribe::<T>()
            .open_or_create()
            .map_err(|e| raw("pub/sub service", format!("{e:?}")))?;
        let ev = node
            .service_builder(&sn)
            .event()
            .open_or_create()
            .map_err(|e| raw("event service", format!("{e:?}")))?;
        let mut end = Self {
            name: name.to_owned(),
            publisher: None,
            notifier: None,
            subscriber: None,
            listener: None,
            _ps: ps,
            _ev: ev,
        };
        if writer {
            end.publisher = Some(
                end._ps
                    .publisher_builder()
                    .create()
                    .map_err(|e| raw("publisher", format!("{e:?}")))?,
            );
            end.notifier = Some(
                end._ev
                    .notifier_builder()
                    .create()
                    .map_err(|e| raw("notifier", format!("{e:?}")))?,
            );
        } else {
            end.subscriber = Some(
                end._ps
                    .subscriber_builder()
                    .create()
                    .map_err(|e| raw("subscriber", format!("{e:?}")))?,
            );
            end.listener = Some(
                end._ev
                    .listener_builder()
                    .create()
                    .map_err(|e| raw("listener", format!("{e:?}")))?,
            );
        }
        Ok(end)
    }

    fn err(&self, what: &'static str, e: impl core::fmt::Debug) -> PortsError {
        PortsError::Raw {
            what,
            service: self.name.clone(),
            reason: format!("{e:?}"),
        }
    }
}

/// One side of the ping-pong: it writes `Out` and reads `In`, on both
/// transports.
pub struct Ports<Out: WireSample, In: WireSample> {
    pliant_tx: Sender<Out>,
    pliant_rx: Receiver<In>,
    raw_tx: RawEnd<Out>,
    raw_rx: RawEnd<In>,
}

/// Spins between clock reads while busy-polling.
const SPINS_PER_CLOCK_READ: u32 = 1024;

impl<Out: WireSample, In: WireSample> Ports<Out, In> {
    /// Opens the ports: readers first, so that a peer's first write finds them.
    pub fn open(
        node: &IpcNode,
        out_spec: &wire::service::ServiceSpec<Out>,
        in_spec: &wire::service::ServiceSpec<In>,
        raw_out: &str,
        raw_in: &str,
    ) -> Result<Self, PortsError> {
        // The controller and HAL read with Buffer::Latest: the same here.
        let pliant_rx = Receiver::create(node, in_spec, Buffer::Latest)?;
        let raw_rx = RawEnd::open(node, raw_in, false)?;
        let pliant_tx = Sender::create(node, out_spec)?;
        let raw_tx = RawEnd::open(node, raw_out, true)?;
        Ok(Self {
            pliant_tx,
            pliant_rx,
            raw_tx,
            raw_rx,
        })
    }

    /// Sends `v`. Pliant always wakes the reader (as its loop does, also
    /// with `--busy-poll`); raw notifies only in event mode.
    #[inline]
    pub fn send(&self, t: Transport, busy: bool, v: &Out) -> Result<(), PortsError> {
        match t {
            Transport::Pliant => {
                self.pliant_tx.send(v)?;
            }
            Transport::Raw => {
                let p = self.raw_tx.publisher.as_ref().expect("writer end");
                p.send_copy(*v).map_err(|e| self.raw_tx.err("send", e))?;
                if !busy {
                    let n = self.raw_tx.notifier.as_ref().expect("writer end");
                    n.notify().map_err(|e| self.raw_tx.err("notify", e))?;
                }
            }
        }
        Ok(())
    }

    /// The next sample within `timeout`: sleeping on the event, or spinning
    /// when `busy` (Pliant spinning as the controller does with
    /// `--busy-poll`: take the latest, events left undrained).
    #[inline]
    pub fn recv(
        &self,
        t: Transport,
        busy: bool,
        timeout: Duration,
    ) -> Result<Option<In>, PortsError> {
        let deadline = Instant::now() + timeout;
        match (t, busy) {
            (Transport::Pliant, false) => Ok(self.pliant_rx.recv_timeout(timeout)?),
            (Transport::Pliant, true) => loop {
                for _ in 0..SPINS_PER_CLOCK_READ {
                    if let Some(s) = self.pliant_rx.take_latest()? {
                        return Ok(Some(s));
                    }
                    core::hint::spin_loop();
                }
                if Instant::now() >= deadline {
                    return Ok(None);
                }
            },
            (Transport::Raw, busy) => {
                let sub = self.raw_rx.subscriber.as_ref().expect("reader end");
                let listener = self.raw_rx.listener.as_ref().expect("reader end");
                loop {
                    if !busy {
                        let left = deadline.saturating_duration_since(Instant::now());
                        listener
                            .timed_wait(|_| {}, left)
                            .map_err(|e| self.raw_rx.err("wait", e))?;
                    }
                    for _ in 0..if busy { SPINS_PER_CLOCK_READ } else { 1 } {
                        match sub.receive() {
                            Ok(Some(s)) => return Ok(Some(*s.payload())),
                            Ok(None) => core::hint::spin_loop(),
                            Err(e) => return Err(self.raw_rx.err("receive", e)),
                        }
                    }
                    if Instant::now() >= deadline {
                        return Ok(None);
                    }
                }
            }
        }
    }
}
