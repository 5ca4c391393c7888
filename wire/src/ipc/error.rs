//! One error enum per IPC operation: opening a port, sending, receiving.

use crate::WireError;

/// Why a publisher or subscriber could not be opened. Every variant names
/// the service.
#[derive(Debug, thiserror::Error)]
pub enum PortError {
    /// The spec's name is not a valid iceoryx2 service name.
    #[error("service name {service:?} is invalid for iceoryx2")]
    Name {
        /// The service name.
        service: String,
    },
    /// Another build with a different layout (type name, size or alignment)
    /// created the service.
    #[error(
        "service {service:?} exists with a different payload type: this build uses {type_name} ({size} bytes); rebuild all Pliant processes from one tree"
    )]
    IncompatibleType {
        /// The service name.
        service: String,
        /// The type name of this build.
        type_name: &'static str,
        /// The payload size of this build.
        size: usize,
    },
    /// The pub/sub service could not be opened or created.
    #[error("service {service:?} could not be opened: {source:?}")]
    PubSub {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        source: iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError,
    },
    /// The event service could not be opened or created.
    #[error("event service {service:?} could not be opened: {source:?}")]
    Event {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        source: iceoryx2::service::builder::event::EventOpenOrCreateError,
    },
    /// All publisher slots are taken: another process already publishes.
    #[error(
        "service {service:?} already has its {max} publisher(s): another {role} is running for this robot; it keeps control"
    )]
    PublisherTaken {
        /// The service name.
        service: String,
        /// Publishers the service admits.
        max: usize,
        /// Who normally publishes.
        role: &'static str,
    },
    /// The publisher could not be created for another reason.
    #[error("publisher on {service:?} could not be created: {source:?}")]
    Publisher {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        source: iceoryx2::port::publisher::PublisherCreateError,
    },
    /// The subscriber could not be created.
    #[error("subscriber on {service:?} could not be created: {source:?}")]
    Subscriber {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        source: iceoryx2::port::subscriber::SubscriberCreateError,
    },
    /// The notifier could not be created.
    #[error("notifier on {service:?} could not be created: {source:?}")]
    Notifier {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        source: iceoryx2::port::notifier::NotifierCreateError,
    },
    /// The listener could not be created.
    #[error("listener on {service:?} could not be created: {source:?}")]
    Listener {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        source: iceoryx2::port::listener::ListenerCreateError,
    },
    /// The subscriber asked for a queue larger than the service allows.
    #[error("subscriber buffer {value} on {service:?} is out of range: accepted 1..={max}")]
    BufferSize {
        /// The service name.
        service: String,
        /// The size asked for.
        value: usize,
        /// The service maximum.
        max: usize,
    },
}

/// Why a send failed.
#[derive(Debug, thiserror::Error)]
pub enum SendError {
    /// No sample memory could be loaned.
    #[error("send on {service:?}: sample loan failed: {source:?}")]
    Loan {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        source: iceoryx2::port::LoanError,
    },
    /// The sample could not be delivered.
    #[error("send on {service:?} failed: {source:?}")]
    Send {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        source: iceoryx2::port::SendError,
    },
    /// Connecting new subscribers failed.
    #[error("connecting subscribers of {service:?} failed: {source:?}")]
    Connections {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        source: iceoryx2::port::update_connections::ConnectionFailure,
    },
    /// The wake-up event could not be signalled (the sample was delivered).
    #[error("notify on {service:?} failed: {source:?}")]
    Notify {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        source: iceoryx2::port::notifier::NotifierNotifyError,
    },
}

/// Why a receive failed.
#[derive(Debug, thiserror::Error)]
pub enum RecvError {
    /// iceoryx2 could not deliver a sample.
    #[error("receive on {service:?} failed: {source:?}")]
    Receive {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        source: iceoryx2::port::ReceiveError,
    },
    /// The sample breaks the wire contract (see [`WireSample::check`](crate::WireSample::check)).
    #[error("receive on {service:?}: {source}")]
    Malformed {
        /// The service name.
        service: String,
        /// What is wrong with it.
        source: WireError,
    },
    /// Waiting on the event failed.
    #[error("waiting on {service:?} failed: {source:?}")]
    Wait {
        /// The service name.
        service: String,
        /// What iceoryx2 said.
        source: iceoryx2::port::listener::ListenerWaitError,
    },
}
