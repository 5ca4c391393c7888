//! Typed publisher/subscriber pairs, each with the event port that wakes
//! the reader.

use core::cell::Cell;
use core::time::Duration;
use std::time::Instant;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{EventId, ServiceName};
use iceoryx2::service::internal::ServiceInternal;
use iceoryx2::service::messaging_pattern::MessagingPattern;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use super::{IpcNode, PortError, RecvError, SendError, Service};
use crate::WireSample;
use crate::service::{Buffer, ServiceSpec, event_id};

/// A pub/sub service factory and its paired event service factory.
pub type Factories<T> = (
    publish_subscribe::PortFactory<Service, T, ()>,
    event::PortFactory<Service>,
);

/// Tries to repair a service that `open_or_create` reported as
/// `HangsInCreation`, and says whether to try again.
///
/// Why: iceoryx2 0.10 removes a service in the drop of its last user in
/// this order: the user's service tag, the dynamic config, then the static
/// config. A process killed between the last two leaves a static config
/// whose dynamic config is gone; every later open waits the whole creation
/// timeout for the dynamic config and fails with `HangsInCreation`, and the
/// dead node's cleanup no longer finds the service (its tag is gone). The
/// failed open has already waited the creation timeout, so no live creator
/// is still at work: a static config without a dynamic one is a leftover,
/// and iceoryx2's own removal of a corrupted service removes it (the one
/// its dead-node cleanup uses for a dynamic config found missing).
fn remove_half_removed(node: &IpcNode, name: &ServiceName, pattern: MessagingPattern) -> bool {
    use iceoryx2::service::Service as _;
    match Service::details(name, node.config(), pattern) {
        // Gone meanwhile: opening again creates it.
        Ok(None) => true,
        Ok(Some(d)) if d.dynamic_details.is_none() => {
            // SAFETY: nobody uses a service without a dynamic config (no
            // port can be opened on it), and a creator would have finished
            // within the creation timeout the open has just waited.
            let removed =
                unsafe { Service::__internal_force_remove_service(name, node.config(), pattern) }
                    .is_ok();
            // Start-up only: say so once, an operator may wonder what died.
            crate::log_line!(
                "{name} ({pattern:?}): removed the leftover of a process killed while removing the service (static config without dynamic config): {}",
                if removed { "done" } else { "failed" }
            );
            removed
        }
        // In use, or not readable: not ours to remove.
        Ok(Some(_)) | Err(_) => false,
    }
}

/// The pub/sub service and its event service, both opened with the spec's
/// settings. Retries briefly while another process is creating or removing
/// the same service (`SystemInFlux`, `IsMarkedForDestruction`), and once
/// after removing the leftover of a process killed while removing it (see
/// `remove_half_removed`).
///
/// Public for a tool that must hold a service before its publisher exists
/// (`pliant replay` subscribes before it starts the system, so that the
/// first period is not missed); ports are made with [`Sender::create`] and
/// [`Receiver::create`] otherwise.
pub fn open_services<T: WireSample>(
    node: &IpcNode,
    spec: &ServiceSpec<T>,
) -> Result<Factories<T>, PortError> {
    use iceoryx2::service::builder::publish_subscribe::{
        PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError as E,
    };
    let name = ServiceName::new(&spec.name).map_err(|_| PortError::Name {
        service: spec.name.clone(),
    })?;
    // Bounded: a service being removed is gone within a few ms; a longer wait
    // means something is wrong and the caller should hear about it.
    let mut attempts = 0;
    let mut repaired = false;
    let pubsub = loop {
        let r = node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .history_size(spec.history)
            .subscriber_max_buffer_size(spec.max_buffer)
            .max_publishers(spec.max_publishers)
            .max_subscribers(spec.max_subscribers)
            .max_nodes(spec.max_nodes)
            .enable_safe_overflow(true)
            .open_or_create();
        match r {
            Ok(f) => break f,
            Err(E::PublishSubscribeOpenError(PublishSubscribeOpenError::IncompatibleTypes)) => {
                return Err(PortError::IncompatibleType {
                    service: spec.name.clone(),
                    type_name: T::TYPE_NAME,
                    size: core::mem::size_of::<T>(),
                });
            }
            Err(
                E::SystemInFlux
                | E::PublishSubscribeOpenError(PublishSubscribeOpenError::IsMarkedForDestruction),
            ) if attempts < 50 => {
                attempts += 1;
                std::thread::sleep(Duration::from_millis(2));
            }
            Err(E::PublishSubscribeOpenError(PublishSubscribeOpenError::HangsInCreation))
                if !repaired
                    && remove_half_removed(node, &name, MessagingPattern::PublishSubscribe) =>
            {
                repaired = true;
            }
            Err(source) => {
                return Err(PortError::PubSub {
                    service: spec.name.clone(),
                    source,
                });
            }
        }
    };
    let mut attempts = 0;
    let mut repaired = false;
    let ev = loop {
        let r = node
            .service_builder(&name)
            .event()
            // Our ids are 0..=3. Every listener call resets one counter per
            // possible id (iceoryx2's default is 256 of them, 2–3 µs per call
            // on the reference VM); opening a service created with more still
            // works (the check is "at least").
            .event_id_max_value(event_id::PUBLISHER_DEAD)
            .max_notifiers(spec.max_publishers)
            .max_listeners(spec.max_subscribers)
            .max_nodes(spec.max_nodes)
            .notifier_created_event(EventId::new(event_id::PUBLISHER_JOINED))
            .notifier_dropped_event(EventId::new(event_id::PUBLISHER_LEFT))
            .notifier_dead_event(EventId::new(event_id::PUBLISHER_DEAD))
            .open_or_create();
        use iceoryx2::service::builder::event::{EventOpenError, EventOpenOrCreateError as V};
        match r {
            Ok(f) => break f,
            Err(V::SystemInFlux | V::EventOpenError(EventOpenError::IsMarkedForDestruction))
                if attempts < 50 =>
            {
                attempts += 1;
                std::thread::sleep(Duration::from_millis(2));
            }
            Err(V::EventOpenError(EventOpenError::HangsInCreation))
                if !repaired && remove_half_removed(node, &name, MessagingPattern::Event) =>
            {
                repaired = true;
            }
            Err(source) => {
                return Err(PortError::Event {
                    service: spec.name.clone(),
                    source,
                });
            }
        }
    };
    Ok((pubsub, ev))
}

/// The shortest wait handed to iceoryx2 (see [`Receiver::wait_event`]).
const MIN_WAIT: Duration = Duration::from_micros(1);

/// The writing side of one service: a publisher plus the notifier that wakes
/// the readers.
pub struct Sender<T: WireSample> {
    name: String,
    // Field order = drop order: ports before their service factories.
    publisher: Publisher<Service, T, ()>,
    notifier: Notifier<Service>,
    _pubsub: publish_subscribe::PortFactory<Service, T, ()>,
    _event: event::PortFactory<Service>,
}

impl<T: WireSample> core::fmt::Debug for Sender<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Sender")
            .field("service", &self.name)
            .finish()
    }
}

impl<T: WireSample> Sender<T> {
    /// Opens (or creates) the service of `spec` and its event service and
    /// makes a publisher and a notifier on them. Fails with
    /// [`PortError::PublisherTaken`] when all publisher slots are in use.
    pub fn create(node: &IpcNode, spec: &ServiceSpec<T>) -> Result<Self, PortError> {
        let (pubsub, ev) = open_services(node, spec)?;
        let publisher = pubsub.publisher_builder().create().map_err(|source| {
            use iceoryx2::port::publisher::PublisherCreateError as P;
            match source {
                P::ExceedsMaxSupportedPublishers => PortError::PublisherTaken {
                    service: spec.name.clone(),
                    max: spec.max_publishers,
                    role: spec.publisher_role,
                },
                source => PortError::Publisher {
                    service: spec.name.clone(),
                    source,
                },
            }
        })?;
        // A predecessor that released the service drops its publisher
        // before its notifier (field order): a successor that took the
        // publisher slot at once can find the notifier slot still held for
        // a moment, so it waits for it (at most 200 ms) as it waited for
        // the publisher.
        let mut waited = 0;
        let notifier = loop {
            use iceoryx2::port::notifier::NotifierCreateError as N;
            match ev
                .notifier_builder()
                .default_event_id(EventId::new(event_id::DATA))
                .create()
            {
                Ok(n) => break n,
                Err(N::ExceedsMaxSupportedNotifiers) if waited < 200 => {
                    waited += 1;
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(source) => {
                    return Err(PortError::Notifier {
                        service: spec.name.clone(),
                        source,
                    });
                }
            }
        };
        Ok(Self {
            name: spec.name.clone(),
            publisher,
            notifier,
            _pubsub: pubsub,
            _event: ev,
        })
    }

    /// Publishes a copy of `sample` and wakes the readers. Returns how many
    /// subscribers received it. The sample is written into a preallocated
    /// shared-memory slot; iceoryx2 0.10 itself makes one small heap
    /// allocation per loan (measured in the no-allocation tests).
    pub fn send(&self, sample: &T) -> Result<usize, SendError> {
        let slot = self
            .publisher
            .loan_uninit()
            .map_err(|source| SendError::Loan {
                service: self.name.clone(),
                source,
            })?;
        let delivered = slot
            .write_payload(*sample)
            .send()
            .map_err(|source| SendError::Send {
                service: self.name.clone(),
                source,
            })?;
        self.notifier.notify().map_err(|source| SendError::Notify {
            service: self.name.clone(),
            source,
        })?;
        Ok(delivered)
    }

    /// Connects subscribers that joined since the last send and delivers the
    /// service history to them. iceoryx2 pushes history from the publisher
    /// side, on a send or on this call: a subscriber that joins after the
    /// last send gets nothing until the publisher calls one of them, and
    /// nothing at all once the publisher is gone.
    pub fn update_connections(&self) -> Result<(), SendError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher
            .update_connections()
            .map_err(|source| SendError::Connections {
                service: self.name.clone(),
                source,
            })
    }

    /// The service name.
    pub fn service_name(&self) -> &str {
        &self.name
    }

    /// Subscribers the service has now (any process), from its dynamic
    /// config: tells whether anybody listens, even before a connection to
    /// them exists (a send delivers only to connected subscribers).
    pub fn subscriber_count(&self) -> usize {
        use iceoryx2::service::port_factory::PortFactory as _;
        self._pubsub.dynamic_config().number_of_subscribers()
    }
}

/// What the event notifications drained by one wait said.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Wake {
    /// Samples announced.
    pub data: u64,
    /// Publishers that joined.
    pub joined: u64,
    /// Publishers that left cleanly.
    pub left: u64,
    /// Publishers whose process died.
    pub dead: u64,
}

impl Wake {
    /// True when nothing was drained (the wait timed out).
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }
}

/// The reading side of one service: a subscriber plus the listener that
/// blocks until a writer signals.
pub struct Receiver<T: WireSample> {
    name: String,
    subscriber: Subscriber<Service, T, ()>,
    listener: Listener<Service>,
    skipped: Cell<u64>,
    _pubsub: publish_subscribe::PortFactory<Service, T, ()>,
    _event: event::PortFactory<Service>,
}

impl<T: WireSample> core::fmt::Debug for Receiver<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Receiver")
            .field("service", &self.name)
            .finish()
    }
}

impl<T: WireSample> Receiver<T> {
    /// Opens (or creates) the service of `spec` and its event service and
    /// makes a subscriber with the queue `buffer` and a listener. A
    /// subscriber receives the service's history (setpoints) on connecting.
    pub fn create(
        node: &IpcNode,
        spec: &ServiceSpec<T>,
        buffer: Buffer,
    ) -> Result<Self, PortError> {
        let size = spec.buffer_size(buffer);
        if size == 0 || size > spec.max_buffer {
            return Err(PortError::BufferSize {
                service: spec.name.clone(),
                value: size,
                max: spec.max_buffer,
            });
        }
        let (pubsub, ev) = open_services(node, spec)?;
        let subscriber = pubsub
            .subscriber_builder()
            .buffer_size(size)
            .history_request(spec.history.min(size))
            .create()
            .map_err(|source| PortError::Subscriber {
                service: spec.name.clone(),
                source,
            })?;
        let listener = ev
            .listener_builder()
            .create()
            .map_err(|source| PortError::Listener {
                service: spec.name.clone(),
                source,
            })?;
        Ok(Self {
            name: spec.name.clone(),
            subscriber,
            listener,
            skipped: Cell::new(0),
            _pubsub: pubsub,
            _event: ev,
        })
    }

    /// The oldest queued sample, if any (for readers that want every sample).
    pub fn take_next(&self) -> Result<Option<T>, RecvError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => {
                let value = *sample.payload();
                value.check().map_err(|source| RecvError::Malformed {
                    service: self.name.clone(),
                    source,
                })?;
                Ok(Some(value))
            }
            Ok(None) => Ok(None),
            Err(source) => Err(RecvError::Receive {
                service: self.name.clone(),
                source,
            }),
        }
    }

    /// The newest queued sample, if any; older queued samples are dropped and
    /// counted in [`Receiver::skipped`] (for loop readers that act on the
    /// latest measurement or command only).
    pub fn take_latest(&self) -> Result<Option<T>, RecvError> {
        let mut latest = None;
        while let Some(s) = self.take_next()? {
            if latest.is_some() {
                self.skipped.set(self.skipped.get() + 1);
            }
            latest = Some(s);
        }
        Ok(latest)
    }

    /// Samples dropped by [`Receiver::take_latest`] because a newer one was queued.
    pub fn skipped(&self) -> u64 {
        self.skipped.get()
    }

    fn collect(&self, wait: Option<Duration>) -> Result<Wake, RecvError> {
        let mut wake = Wake::default();
        let on_event = |e: iceoryx2::prelude::EventActivation| match e.id.as_value() {
            event_id::DATA => wake.data += e.count,
            event_id::PUBLISHER_JOINED => wake.joined += e.count,
            event_id::PUBLISHER_LEFT => wake.left += e.count,
            event_id::PUBLISHER_DEAD => wake.dead += e.count,
            _ => {}
        };
        let wait_err = |source| RecvError::Wait {
            service: self.name.clone(),
            source,
        };
        self.listener.try_wait(on_event).map_err(wait_err)?;
        let Some(timeout) = wait.filter(|t| *t >= MIN_WAIT) else {
            return Ok(wake);
        };
        if !wake.is_empty() {
            return Ok(wake);
        }
        self.sleep_on_socket(timeout);
        let mut wake = Wake::default();
        let on_event = |e: iceoryx2::prelude::EventActivation| match e.id.as_value() {
            event_id::DATA => wake.data += e.count,
            event_id::PUBLISHER_JOINED => wake.joined += e.count,
            event_id::PUBLISHER_LEFT => wake.left += e.count,
            event_id::PUBLISHER_DEAD => wake.dead += e.count,
            _ => {}
        };
        self.listener.try_wait(on_event).map_err(wait_err)?;
        Ok(wake)
    }

    /// Sleeps until the listener's socket is readable (a notification is
    /// pending) or `timeout` passes, in `ppoll`, whose timeout is a
    /// high-resolution timer (exact at SCHED_FIFO; within the timer slack,
    /// 50 µs by default, otherwise). iceoryx2 0.10's own `timed_wait` is a
    /// socket receive timeout, which Linux rounds up to whole scheduler
    /// ticks: a 100 µs wait took 5.5–12 ms on the reference VM. A signal
    /// (EINTR) ends the sleep like a timeout; the caller looks for a stop
    /// request and waits again. No allocation.
    fn sleep_on_socket(&self, timeout: Duration) {
        use iceoryx2::prelude::FileDescriptorBased;
        // SAFETY: the descriptor belongs to the listener, which `self` keeps
        // open for the whole call; ppoll only reads its readiness.
        let fd = unsafe { self.listener.file_descriptor().native_handle() };
        let mut pfd = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
        let ts = libc::timespec {
            tv_sec: timeout.as_secs().min(i32::MAX as u64) as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: one valid pollfd and a valid timespec; no signal mask.
        unsafe { libc::ppoll(&mut pfd, 1, &ts, core::ptr::null()) };
    }

    /// Drains pending event notifications without blocking. Call it after a
    /// WaitSet woke on [`Receiver::listener`]: the WaitSet does not consume
    /// the notification, and a listener left undrained wakes it forever.
    pub fn drain_events(&self) -> Result<Wake, RecvError> {
        self.collect(None)
    }

    /// Blocks until an event arrives or `timeout` passes, draining what
    /// arrived; returns at once with what is pending. Returns an empty
    /// [`Wake`] on timeout, and on a signal (the caller checks for a stop
    /// request). The timeout ends on time (see `sleep_on_socket`): iceoryx2's
    /// own timed wait oversleeps by scheduler ticks.
    pub fn wait_event(&self, timeout: Duration) -> Result<Wake, RecvError> {
        self.collect(Some(timeout))
    }

    /// The newest sample, waiting up to `timeout` for one to arrive. Returns
    /// `None` when the timeout passes without a sample.
    ///
    /// Takes first and sleeps only on an empty queue: a sample is always
    /// taken before the reader sleeps, so no wake-up is lost, and in the
    /// steady state one listener call per sample is made (a notification
    /// left from a sample taken earlier costs at most one spurious wake).
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<T>, RecvError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(s) = self.take_latest()? {
                return Ok(Some(s));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left < MIN_WAIT {
                return Ok(None);
            }
            self.wait_event(left)?;
        }
    }

    /// The listener, to attach to a WaitSet (`waitset.attach_notification(rx.listener())`).
    pub fn listener(&self) -> &Listener<Service> {
        &self.listener
    }

    /// The service name.
    pub fn service_name(&self) -> &str {
        &self.name
    }
}
