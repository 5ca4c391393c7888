//! iceoryx2 plumbing for the binaries: a node with an explicit config,
//! typed publisher/subscriber pairs with their wake-up events, dead-node
//! clean-up.
//!
//! A reader blocks on the paired event (here [`Receiver::recv_timeout`], or a
//! WaitSet over [`Receiver::listener`]) instead of polling:
//!
//! ```no_run
//! use core::time::Duration;
//! use wire::{ipc, service, Sensors};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let robot = service::Namespace::new("gen3")?;
//! let node = ipc::open_node("controller", &ipc::config(None)?)?;
//! let sensors = ipc::Receiver::create(&node, &service::sensors(&robot), service::Buffer::Latest)?;
//! match sensors.recv_timeout(Duration::from_millis(5))? {
//!     Some(s) => println!("q_s = {:?} from HAL {}", s.q_s(), s.hal_instance_id),
//!     None => println!("no sensor sample within 5 ms"),
//! }
//! # Ok(())
//! # }
//! ```
//!
//! Ordering rule, kept by every call here: a writer sends the sample
//! *before* it notifies, and a reader sleeps only after it found the queue
//! empty. Then every sample is either taken or still has an event pending,
//! so a wake-up is never lost (at worst one is spurious).
//!
//! iceoryx2 `ipc::Service` ports must stay on the thread that created them:
//! create senders and receivers on the loop's thread.

mod error;
mod port;

pub use error::{PortError, RecvError, SendError};
pub use port::{Factories, Receiver, Sender, Wake, open_services};

use iceoryx2::config::Config;
use iceoryx2::node::{CleanupState, Node, NodeBuilder};
use iceoryx2::prelude::{FilePath, NodeName, SemanticString, SignalHandlingMode, ipc};

/// The iceoryx2 service flavour used everywhere: inter-process, ports bound
/// to their thread.
pub type Service = ipc::Service;

/// An iceoryx2 node of this flavour.
pub type IpcNode = Node<Service>;

/// Why the iceoryx2 config could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The path is not a valid iceoryx2 file path.
    #[error("iceoryx2 config path {path:?} is not a valid file path")]
    Path {
        /// The path given.
        path: String,
    },
    /// The prefix is not a valid file name.
    #[error("iceoryx2 prefix {prefix:?} is not a valid file name")]
    Prefix {
        /// The prefix given.
        prefix: String,
    },
    /// iceoryx2 could not read or parse the file.
    #[error("iceoryx2 config {path:?} could not be loaded: {source}")]
    Load {
        /// The path given.
        path: String,
        /// What iceoryx2 said.
        source: iceoryx2::config::ConfigCreationError,
    },
}

/// The iceoryx2 config for a binary: the file at `path` if given, otherwise
/// iceoryx2's built-in defaults. Never looks at `$PWD/config/iceoryx2.toml`
/// or the user's config directory, so behaviour does not depend on where a
/// process was started.
pub fn config(path: Option<&std::path::Path>) -> Result<Config, ConfigError> {
    let Some(path) = path else {
        return Ok(Config::default());
    };
    let text = path.to_string_lossy().into_owned();
    let file =
        FilePath::new(text.as_bytes()).map_err(|_| ConfigError::Path { path: text.clone() })?;
    Config::from_file(&file).map_err(|source| ConfigError::Load { path: text, source })
}

/// Gives a config its own file prefix (default `iox2_`): processes that use
/// it see only each other, and every file they create in /dev/shm and under
/// /tmp/iceoryx2 starts with `prefix`. Tests use one prefix per test.
pub fn set_prefix(config: &mut Config, prefix: &str) -> Result<(), ConfigError> {
    config.global.prefix =
        iceoryx2::prelude::FileName::new(prefix.as_bytes()).map_err(|_| ConfigError::Prefix {
            prefix: prefix.to_owned(),
        })?;
    Ok(())
}

/// Removes the one file iceoryx2 0.10 keeps after the last node of a prefix
/// is gone: the 16-byte global management segment
/// (`/dev/shm/<prefix><hash>_node.0_10_0.global_mgmt`, a node counter, mode
/// 0666). Returns whether it existed.
///
/// # Safety
///
/// No process (of any user) may be using a node with this config's prefix;
/// a running one would lose its node-id counter.
pub unsafe fn remove_global_segment(config: &Config) -> bool {
    // SAFETY: forwarded to the caller.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<Service>(config) }.unwrap_or(false)
}

/// What [`release_prefix`] found and did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Release {
    /// Nodes of the prefix still alive (then nothing global was removed).
    pub alive: usize,
    /// Dead nodes (killed processes) whose resources were removed.
    pub dead_removed: usize,
    /// Nodes that could not be classified or cleaned (other user, broken).
    pub unknown: usize,
    /// Whether the global management segment was removed.
    pub global_removed: bool,
}

/// Gives back what a command or test created under its own prefix, when it
/// is the last user: removes the resources of dead nodes of `config`'s
/// prefix, then, if no node of the prefix is alive (and none is of unknown
/// state), the global management segment (see [`remove_global_segment`]).
/// Call after dropping every node of this process that uses the prefix.
///
/// A node that another process creates between the check and the removal
/// would lose its node counter; its id stays unique anyway (iceoryx2 builds
/// it from pid, counter and creation time), and the segment is created
/// again by the next node. Meant for prefixes one command or test owns.
pub fn release_prefix(config: &Config) -> Release {
    use iceoryx2::node::NodeState;
    use iceoryx2::prelude::CallbackProgression;
    let mut r = Release::default();
    let listed = Node::<Service>::list(config, |state| {
        match state {
            NodeState::Alive(_) => r.alive += 1,
            NodeState::Dead(view) => match view.try_remove_stale_resources() {
                Ok(()) => r.dead_removed += 1,
                Err(_) => r.unknown += 1,
            },
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => r.unknown += 1,
        }
        CallbackProgression::Continue
    });
    if listed.is_ok() && r.alive == 0 && r.unknown == 0 {
        // SAFETY: no node of this prefix is alive (checked just above); see
        // the race noted in the doc comment.
        r.global_removed = unsafe { remove_global_segment(config) };
    }
    r
}

/// Calls [`release_prefix`] when dropped: a test or command that owns a
/// prefix holds one, so the prefix is given back even when it fails
/// (panics unwind through the guard). Drop it after every node and child
/// process of the prefix is gone.
#[derive(Debug)]
pub struct PrefixGuard {
    config: Config,
}

impl PrefixGuard {
    /// Guards `config`'s prefix.
    pub fn new(config: &Config) -> Self {
        Self {
            config: config.clone(),
        }
    }

    /// The guarded config.
    pub fn config(&self) -> &Config {
        &self.config
    }
}

impl Drop for PrefixGuard {
    fn drop(&mut self) {
        release_prefix(&self.config);
    }
}

/// Why a node could not be created.
#[derive(Debug, thiserror::Error)]
pub enum NodeOpenError {
    /// The node name is not accepted by iceoryx2.
    #[error("node name {name:?} is invalid for iceoryx2")]
    Name {
        /// The name given.
        name: String,
    },
    /// iceoryx2 refused to create the node.
    #[error("iceoryx2 node {name:?} could not be created: {source}")]
    Create {
        /// The name given.
        name: String,
        /// What iceoryx2 said.
        source: iceoryx2::node::NodeCreationFailure,
    },
}

/// Creates the process's node with an explicit config. iceoryx2 installs
/// SIGINT/SIGTERM handlers for it, so waits return on Ctrl-C. Creating a node
/// also removes the resources of dead nodes (iceoryx2's
/// `cleanup_dead_nodes_on_creation`, on by default); [`cleanup_dead_nodes`]
/// does it explicitly and reports counts.
pub fn open_node(name: &str, config: &Config) -> Result<IpcNode, NodeOpenError> {
    open_node_with(name, config, SignalHandlingMode::HandleTerminationRequests)
}

/// [`open_node`] with an explicit signal handling mode (e.g. `Disabled` in a
/// process that installs its own handlers).
pub fn open_node_with(
    name: &str,
    config: &Config,
    signals: SignalHandlingMode,
) -> Result<IpcNode, NodeOpenError> {
    let node_name = NodeName::new(name).map_err(|_| NodeOpenError::Name {
        name: name.to_owned(),
    })?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(config)
        .signal_handling_mode(signals)
        .create::<Service>()
        .map_err(|source| NodeOpenError::Create {
            name: name.to_owned(),
            source,
        })?;
    restrict_global_segment(config);
    Ok(node)
}

/// Makes this user's iceoryx2 global management segment of `config`'s
/// prefix owner-only (0600); returns how many files were changed.
///
/// Why: every other file iceoryx2 0.10 creates (service static/dynamic
/// storage, data segments, zero-copy connections, event sockets, node
/// monitors) is owner-only already, but the global management segment (a
/// 16-byte node-id counter, `/dev/shm/<prefix>…​.global_mgmt`) is created
/// with `enable_global_access(true)`, i.e. 0666, hard-coded and not set by
/// the config. iceoryx2 never changes the mode of an existing segment, and
/// the owner keeps read/write, so narrowing it after creation is safe for
/// every process of this user; another user then cannot open the prefix at
/// all. Files of other users are left alone (chmod would fail anyway).
pub fn restrict_global_segment(config: &Config) -> usize {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let prefix = String::from_utf8_lossy(config.global.prefix.as_bytes()).into_owned();
    let suffix =
        String::from_utf8_lossy(config.global.node.global_mgmt_suffix.as_bytes()).into_owned();
    // SAFETY: geteuid has no preconditions.
    let me = unsafe { libc::geteuid() };
    let Ok(dir) = std::fs::read_dir("/dev/shm") else {
        return 0;
    };
    let mut changed = 0;
    for entry in dir.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if !(name.starts_with(&prefix) && name.ends_with(&suffix)) {
            continue;
        }
        let path = entry.path();
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        if meta.is_file() && meta.uid() == me && meta.mode() & 0o077 != 0 {
            let perms = std::fs::Permissions::from_mode(0o600);
            if std::fs::set_permissions(&path, perms).is_ok() {
                changed += 1;
            }
        }
    }
    changed
}

/// Removes the shared memory and service registrations of every dead node
/// (a process killed with SIGKILL). Call at start-up, and when a peer is
/// suspected dead. A parent must have reaped (waited for) a killed child, or
/// its lock is still held and it is not seen as dead.
pub fn cleanup_dead_nodes(node: &IpcNode) -> CleanupState {
    node.try_cleanup_dead_nodes()
}
