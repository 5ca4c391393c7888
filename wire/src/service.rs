//! The service graph in one place: for each sample, its iceoryx2 service
//! name under `pliant/<ns>/…` and the settings both sides open it with.
//!
//! | service | sample | publisher → subscribers | history | max buffer | max pub | max sub |
//! |---|---|---|---|---|---|---|
//! | `pliant/<ns>/plant/readings` | [`Readings`] | sim-plant → hal | 0 | 256 | 1 | 8 |
//! | `pliant/<ns>/plant/truth` | [`Truth`] | sim-plant → tools | 0 | 256 | 1 | 8 |
//! | `pliant/<ns>/hal/currents` | [`Currents`] | hal → sim-plant | 0 | 256 | 1 | 8 |
//! | `pliant/<ns>/hal/sensors` | [`Sensors`] | hal → controller | 0 | 256 | 2 | 8 |
//! | `pliant/<ns>/controller/torques` | [`Torques`] | controller → hal | 0 | 256 | 1 | 8 |
//! | `pliant/<ns>/controller/status` | [`Status`] | controller → tools | 0 | 256 | 1 | 8 |
//! | `pliant/<ns>/tools/setpoint` | [`Setpoint`] | tools → controller | 1 | 256 | 4 | 8 |
//! | `pliant/<ns>/controller/setpoint_reply` | [`SetpointReply`] | controller → tools | 0 | 256 | 1 | 8 |
//! | `pliant/<ns>/tools/wrench` | [`Wrench`] | tools → sim-plant | 0 | 256 | 4 | 8 |
//! | `pliant/<ns>/hal/control` | [`HalControl`] | tools → hal | 0 | 256 | 4 | 8 |
//! | `pliant/<ns>/hal/owner` | [`HalOwner`] | hal → tools | 1 | 256 | 1 | 8 |
//! | `pliant/<ns>/tools/supervisor` | [`SupervisorRequest`] | tools → `pliant up` | 0 | 256 | 4 | 8 |
//! | `pliant/<ns>/tools/config_request` | [`ConfigRequest`] | tools → controller | 0 | 8 | 4 | 8 |
//! | `pliant/<ns>/controller/config_reply` | [`ConfigReply`] | controller → tools | 0 | 8 | 1 | 8 |
//! | `pliant/<ns>/gripper/state` | [`GripperState`] | gripper → tools | 1 | 256 | 1 | 8 |
//! | `pliant/<ns>/plant/contacts` | [`Contact`] | sim-plant → tools | 0 | 256 | 1 | 8 |
//!
//! Why these settings:
//! - Commands (`currents`, `torques`) and measurements keep **no history**: a
//!   late-joining HAL or plant must never act on a stale command.
//! - `setpoint` keeps the last one (history 1) so a controller that starts
//!   while a setpoint publisher is alive gets the current goal.
//!   iceoryx2 delivers history from the publisher side (on its next send or
//!   [`Sender::update_connections`](crate::ipc::Sender::update_connections)),
//!   so a tool that published and exited leaves no history: `pliant set`
//!   should publish until [`Status::setpoint_seq`] confirms the goal.
//!   [`Setpoint::stamp_ns`] tells a replayed goal's age.
//! - **One publisher** on `currents` and `torques`: a second controller (or
//!   HAL) is refused by iceoryx2 itself, and the first keeps control.
//!   `sensors` allows two so an old and a new HAL overlap during a hot swap.
//!   `hal/owner` (one publisher) is the arm's ownership token, held by
//!   whichever HAL drives it, sim or real: the currents service guards only
//!   the simulated plant, the token guards every device.
//! - Safe overflow everywhere: a slow subscriber loses its oldest samples; a
//!   publisher on the loop never blocks. The service buffer maximum (256) is
//!   large so a recorder can ask for every sample
//!   ([`Buffer::All`]); loop readers ask for [`Buffer::Latest`].
//! - Each pub/sub service has an **event service of the same name** (iceoryx2
//!   keeps the two apart by messaging pattern) that wakes readers:
//!   [`event_id::DATA`] after every sample, and publisher join / leave / death
//!   events so a reader notices a swap or a crash without polling.
//! - The configuration services carry 16 KiB samples and a handful of
//!   requests: their buffers are 8 deep (a publisher reserves buffer ×
//!   subscribers samples), and no history, so a controller never acts on an
//!   old change and a tool waits for the reply to its own request.

use core::marker::PhantomData;

use crate::{
    ConfigReply, ConfigRequest, Contact, Currents, GripperState, HalControl, HalOwner, Readings,
    Sensors, Setpoint, SetpointReply, Status, SupervisorRequest, Torques, Truth, Wrench,
};

/// Event ids used on every event service.
pub mod event_id {
    /// A new sample was published on the paired pub/sub service.
    pub const DATA: usize = 0;
    /// A publisher (its notifier) joined the service.
    pub const PUBLISHER_JOINED: usize = 1;
    /// A publisher left the service cleanly.
    pub const PUBLISHER_LEFT: usize = 2;
    /// A publisher's process died (found by dead-node clean-up).
    pub const PUBLISHER_DEAD: usize = 3;
}

/// Longest accepted namespace, bytes.
pub const NAMESPACE_MAX_LEN: usize = 64;

/// A validated service namespace (`pliant/<ns>/...`, by default the robot
/// package's name): 1..=64 characters of `A-Z a-z 0-9 _ -`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Namespace(String);

/// A name that cannot be used as a namespace. (The messages say "robot
/// name", as they always have: the default namespace is the robot's name.)
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NamespaceError {
    /// Empty, or longer than [`NAMESPACE_MAX_LEN`].
    #[error(
        "robot name {value:?} has {len} characters: 1..={NAMESPACE_MAX_LEN} are accepted (A-Z a-z 0-9 _ -)"
    )]
    Length {
        /// The name given.
        value: String,
        /// Its length in bytes.
        len: usize,
    },
    /// Contains a character outside the accepted set.
    #[error("robot name {value:?} contains {bad:?}: only A-Z a-z 0-9 _ - are accepted")]
    Character {
        /// The name given.
        value: String,
        /// The first offending character.
        bad: char,
    },
}

impl Namespace {
    /// Validates a namespace.
    pub fn new(value: &str) -> Result<Self, NamespaceError> {
        if value.is_empty() || value.len() > NAMESPACE_MAX_LEN {
            return Err(NamespaceError::Length {
                value: value.to_owned(),
                len: value.len(),
            });
        }
        if let Some(bad) = value
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
        {
            return Err(NamespaceError::Character {
                value: value.to_owned(),
                bad,
            });
        }
        Ok(Self(value.to_owned()))
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The prefix of every service in this namespace: `pliant/<ns>/`.
    pub fn prefix(&self) -> String {
        format!("pliant/{}/", self.0)
    }
}

impl core::fmt::Display for Namespace {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(&self.0)
    }
}

impl core::str::FromStr for Namespace {
    type Err = NamespaceError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

/// How many samples a subscriber keeps queued.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Buffer {
    /// 2 samples: a loop reader that wants the newest measurement or command.
    Latest,
    /// The service maximum: a recorder or the latency tool that wants every
    /// sample (it still loses the oldest when more than this many pile up).
    All,
    /// An explicit size, 1..=the service maximum.
    Exactly(usize),
}

/// Everything both sides need to open one pub/sub service and its wake-up
/// event service. Typed by the sample, so a publisher and a subscriber made
/// from the same spec cannot disagree on the payload.
#[derive(Debug)]
pub struct ServiceSpec<T> {
    /// Service name, `pliant/<ns>/<owner>/<sample>`; the event service has
    /// the same name.
    pub name: String,
    /// Samples a late subscriber receives on connecting.
    pub history: usize,
    /// Largest subscriber queue the service supports.
    pub max_buffer: usize,
    /// Queue of a [`Buffer::Latest`] subscriber.
    pub latest_buffer: usize,
    /// Publishers the service admits at once.
    pub max_publishers: usize,
    /// Subscribers the service admits at once.
    pub max_subscribers: usize,
    /// Processes (iceoryx2 nodes) that may open it at once.
    pub max_nodes: usize,
    /// Who publishes, for messages (`"sim-plant"`, `"hal"`, …).
    pub publisher_role: &'static str,
    _sample: PhantomData<fn() -> T>,
}

impl<T> Clone for ServiceSpec<T> {
    fn clone(&self) -> Self {
        Self {
            name: self.name.clone(),
            _sample: PhantomData,
            ..*self
        }
    }
}

impl<T> ServiceSpec<T> {
    /// The same settings under another service name and payload type: for
    /// benchmarks that must use Pliant's settings on their own services, and
    /// for tests.
    pub fn with_name_and_type<U>(&self, name: impl Into<String>) -> ServiceSpec<U> {
        ServiceSpec {
            name: name.into(),
            history: self.history,
            max_buffer: self.max_buffer,
            latest_buffer: self.latest_buffer,
            max_publishers: self.max_publishers,
            max_subscribers: self.max_subscribers,
            max_nodes: self.max_nodes,
            publisher_role: self.publisher_role,
            _sample: PhantomData,
        }
    }
}

impl<T: crate::WireSample> ServiceSpec<T> {
    /// The subscriber queue length for `buffer`.
    pub fn buffer_size(&self, buffer: Buffer) -> usize {
        match buffer {
            Buffer::Latest => self.latest_buffer,
            Buffer::All => self.max_buffer,
            Buffer::Exactly(n) => n,
        }
    }

    /// The untyped description, for listings (`pliant status`).
    pub fn info(&self) -> ServiceInfo {
        ServiceInfo {
            name: self.name.clone(),
            type_name: T::TYPE_NAME,
            size: core::mem::size_of::<T>(),
            publisher_role: self.publisher_role,
            max_publishers: self.max_publishers,
            max_subscribers: self.max_subscribers,
            history: self.history,
        }
    }
}

/// Untyped description of one service.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceInfo {
    /// Service name.
    pub name: String,
    /// Payload type name with layout version.
    pub type_name: &'static str,
    /// Payload size, bytes.
    pub size: usize,
    /// Who publishes.
    pub publisher_role: &'static str,
    /// Publishers admitted.
    pub max_publishers: usize,
    /// Subscribers admitted.
    pub max_subscribers: usize,
    /// History kept.
    pub history: usize,
}

/// Defaults shared by every service; the table in the module doc.
const MAX_BUFFER: usize = 256;
const LATEST_BUFFER: usize = 2;
const MAX_SUBSCRIBERS: usize = 8;
const MAX_NODES: usize = 20;

fn spec<T>(
    ns: &Namespace,
    path: &str,
    history: usize,
    max_publishers: usize,
    publisher_role: &'static str,
) -> ServiceSpec<T> {
    ServiceSpec {
        name: format!("pliant/{}/{}", ns.as_str(), path),
        history,
        max_buffer: MAX_BUFFER,
        latest_buffer: LATEST_BUFFER,
        max_publishers,
        max_subscribers: MAX_SUBSCRIBERS,
        max_nodes: MAX_NODES,
        publisher_role,
        _sample: PhantomData,
    }
}

/// `pliant/<ns>/plant/readings`: device readings, sim-plant → HAL.
pub fn readings(ns: &Namespace) -> ServiceSpec<Readings> {
    spec(ns, "plant/readings", 0, 1, "sim-plant")
}

/// `pliant/<ns>/plant/contacts`: the simulated arm's contacts with its
/// scene, one sample per contact of a step, sim-plant → tools.
pub fn contacts(ns: &Namespace) -> ServiceSpec<Contact> {
    spec(ns, "plant/contacts", 0, 1, "sim-plant")
}

/// `pliant/<ns>/plant/truth`: true plant state, sim-plant → tools.
pub fn truth(ns: &Namespace) -> ServiceSpec<Truth> {
    spec(ns, "plant/truth", 0, 1, "sim-plant")
}

/// `pliant/<ns>/hal/currents`: motor currents, HAL → sim-plant. One
/// publisher: the HAL that holds it drives the arm.
pub fn currents(ns: &Namespace) -> ServiceSpec<Currents> {
    spec(ns, "hal/currents", 0, 1, "hal")
}

/// `pliant/<ns>/hal/sensors`: sensor samples, HAL → controller. Two
/// publishers so that two HAL instances overlap during a hot swap.
pub fn sensors(ns: &Namespace) -> ServiceSpec<Sensors> {
    spec(ns, "hal/sensors", 0, 2, "hal")
}

/// `pliant/<ns>/controller/torques`: torque commands, controller → HAL.
/// One publisher: a second controller is refused.
pub fn torques(ns: &Namespace) -> ServiceSpec<Torques> {
    spec(ns, "controller/torques", 0, 1, "controller")
}

/// `pliant/<ns>/controller/status`: controller status, controller → tools.
pub fn status(ns: &Namespace) -> ServiceSpec<Status> {
    spec(ns, "controller/status", 0, 1, "controller")
}

/// `pliant/<ns>/controller/setpoint_reply`: the answer to each setpoint
/// (accepted, or refused and why), controller → tools. No history: a tool
/// subscribes before it publishes its setpoint and waits for its own `seq`.
pub fn setpoint_reply(ns: &Namespace) -> ServiceSpec<SetpointReply> {
    spec(ns, "controller/setpoint_reply", 0, 1, "controller")
}

/// `pliant/<ns>/tools/setpoint`: goals, tools → controller (history 1).
pub fn setpoint(ns: &Namespace) -> ServiceSpec<Setpoint> {
    spec(ns, "tools/setpoint", 1, 4, "tools")
}

/// `pliant/<ns>/tools/wrench`: external pushes, tools → sim-plant.
pub fn wrench(ns: &Namespace) -> ServiceSpec<Wrench> {
    spec(ns, "tools/wrench", 0, 4, "tools")
}

/// `pliant/<ns>/hal/control`: requests to a HAL instance (release its
/// ports for a hot swap), tools → HAL. No history: a HAL that starts later
/// must never act on an old release. The requester re-publishes until the
/// HAL has gone.
pub fn hal_control(ns: &Namespace) -> ServiceSpec<HalControl> {
    spec(ns, "hal/control", 0, 4, "tools")
}

/// `pliant/<ns>/hal/owner`: the HAL that drives the arm, hal → tools.
/// One publisher, whatever the backend: a HAL holds it from before it first
/// drives the device until after it stopped driving, so two HALs (sim and
/// sim, sim and kortex, kortex and kortex) never drive one arm at once. A
/// swapped-in HAL waits for it (`hal --wait-for-port`). History 1: the
/// one sample names the owner.
pub fn hal_owner(ns: &Namespace) -> ServiceSpec<HalOwner> {
    spec(ns, "hal/owner", 1, 1, "hal")
}

/// `pliant/<ns>/tools/supervisor`: requests to the supervising `pliant
/// up` (replace the HAL), tools → supervisor. No history, for the same reason.
pub fn supervisor(ns: &Namespace) -> ServiceSpec<SupervisorRequest> {
    spec(ns, "tools/supervisor", 0, 4, "tools")
}

/// Buffer depth of the configuration services (their samples are 16 KiB).
const CONFIG_BUFFER: usize = 8;

/// `pliant/<ns>/tools/config_request`: live configuration requests
/// (`pliant set gains`, `pliant set law`, `pliant config show --live`),
/// tools → controller. No history: a controller that starts later must not
/// act on an old change.
pub fn config_request(ns: &Namespace) -> ServiceSpec<ConfigRequest> {
    let mut s = spec(ns, "tools/config_request", 0, 4, "tools");
    s.max_buffer = CONFIG_BUFFER;
    s.latest_buffer = s.latest_buffer.min(CONFIG_BUFFER);
    s
}

/// `pliant/<ns>/controller/config_reply`: the answer to each
/// configuration request, controller → tools. No history: a tool subscribes
/// before it sends and waits for its own `client_id` and `seq`.
pub fn config_reply(ns: &Namespace) -> ServiceSpec<ConfigReply> {
    let mut s = spec(ns, "controller/config_reply", 0, 1, "controller");
    s.max_buffer = CONFIG_BUFFER;
    s.latest_buffer = s.latest_buffer.min(CONFIG_BUFFER);
    s
}

/// `pliant/<ns>/gripper/state`: the hand's width and grasp, `pliant
/// gripper serve` → tools. One publisher (one hand per namespace); history
/// 1, so a tool that opens it has the newest state (and the hand's
/// address) with the node's next sample.
pub fn gripper(ns: &Namespace) -> ServiceSpec<GripperState> {
    spec(ns, "gripper/state", 1, 1, "gripper")
}

/// Every service of the control loop in a namespace, in loop order, for
/// listings (the request services [`hal_control`] and [`supervisor`] exist
/// only while a requester or a HAL/supervisor has them open).
pub fn all(ns: &Namespace) -> Vec<ServiceInfo> {
    vec![
        readings(ns).info(),
        currents(ns).info(),
        sensors(ns).info(),
        torques(ns).info(),
        setpoint(ns).info(),
        setpoint_reply(ns).info(),
        status(ns).info(),
        wrench(ns).info(),
        truth(ns).info(),
        hal_owner(ns).info(),
    ]
}
