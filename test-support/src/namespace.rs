use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use wire::iceoryx2::config::Config;
use wire::iceoryx2::prelude::SignalHandlingMode;
use wire::ipc::{self, IpcNode, PrefixGuard};
use wire::service::Namespace;

static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// A service namespace and iceoryx2 prefix unique to one test in this run
/// (process id and a counter): parallel tests, and tests of parallel test
/// binaries, never see each other's services or files. When the last clone
/// drops (a passing or a failing test), the prefix is given back
/// ([`wire::ipc::release_prefix`]: dead nodes' files, then the global
/// segment if no node is alive), so a failed test leaves nothing either.
/// Declare it before the nodes and children of the test, so it drops after
/// them.
#[derive(Debug, Clone)]
pub struct TestNamespace {
    /// The namespace of the test's services (`pliant/<ns>/...`), as the
    /// processes' `--ns` takes it.
    pub ns: String,
    /// iceoryx2 file prefix, as `--iceoryx2-prefix` and `PLIANT_IOX2_PREFIX` take it.
    pub prefix: String,
    /// iceoryx2's built-in config with [`TestNamespace::prefix`] set.
    pub config: Config,
    _owned: Arc<PrefixGuard>,
}

impl TestNamespace {
    /// A fresh namespace tagged with `tag` (the test's name; letters,
    /// digits, `_` and `-`).
    pub fn new(tag: &str) -> Self {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let id = format!("{}_{n}", std::process::id());
        let prefix = format!("pt{id}_");
        let mut config = ipc::config(None).expect("iceoryx2 default config");
        ipc::set_prefix(&mut config, &prefix).expect("valid prefix");
        let ns = format!("t{id}_{tag}");
        Namespace::new(&ns).unwrap_or_else(|e| panic!("tag {tag:?}: {e}"));
        TestNamespace {
            ns,
            prefix,
            _owned: Arc::new(PrefixGuard::new(&config)),
            config,
        }
    }

    /// The namespace as the service table takes it.
    pub fn namespace(&self) -> Namespace {
        Namespace::new(&self.ns).expect("checked in TestNamespace::new")
    }

    /// A node of this test in the namespace. Signal handling is left to
    /// the test harness (iceoryx2's SIGINT/SIGTERM handlers are not installed).
    pub fn node(&self, name: &str) -> IpcNode {
        ipc::open_node_with(name, &self.config, SignalHandlingMode::Disabled)
            .unwrap_or_else(|e| panic!("test node {name}: {e}"))
    }

    /// `--ns <ns> --iceoryx2-prefix <prefix>`: the arguments that put a
    /// Pliant process in this namespace.
    pub fn process_args(&self) -> Vec<String> {
        crate::args(&["--ns", &self.ns, "--iceoryx2-prefix", &self.prefix])
    }

    /// Files in /dev/shm and /tmp/iceoryx2 (recursively) whose name starts
    /// with the prefix.
    pub fn leftovers(&self) -> Vec<PathBuf> {
        leftovers(&self.prefix)
    }

    /// Call once every node and child process of the test is gone: only
    /// iceoryx2's global management segment (which outlives every node by
    /// design) may be left; it is removed and the tree re-checked empty.
    /// Returns whether that segment existed (some node was created).
    pub fn assert_clean(&self) -> bool {
        assert_clean_prefix(&self.prefix)
    }

    /// [`TestNamespace::assert_clean`], and some iceoryx2 node must have been
    /// created under the prefix (else the test checked nothing).
    pub fn assert_used_and_clean(&self) {
        assert!(
            self.assert_clean(),
            "no iceoryx2 node was created under {}",
            self.prefix
        );
    }
}

/// Files in /dev/shm and /tmp/iceoryx2 (recursively) whose name starts with
/// `prefix`.
pub fn leftovers(prefix: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    collect(Path::new("/dev/shm"), prefix, &mut out);
    collect(Path::new("/tmp/iceoryx2"), prefix, &mut out);
    out
}

fn collect(dir: &Path, prefix: &str, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if e.file_name().to_string_lossy().starts_with(prefix) {
            out.push(p.clone());
        }
        if p.is_dir() {
            collect(&p, prefix, out);
        }
    }
}

/// [`TestNamespace::assert_clean`] for a prefix given by name (e.g. one a
/// command chose itself). Returns whether the global segment existed.
pub fn assert_clean_prefix(prefix: &str) -> bool {
    let left: Vec<PathBuf> = leftovers(prefix)
        .into_iter()
        .filter(|p| !p.to_string_lossy().ends_with(".global_mgmt"))
        .collect();
    assert!(left.is_empty(), "iceoryx2 files left behind: {left:?}");
    let existed = !leftovers(prefix).is_empty();
    let mut cfg = ipc::config(None).expect("iceoryx2 default config");
    ipc::set_prefix(&mut cfg, prefix).expect("valid prefix");
    // Every process of this prefix has stopped: no node is alive.
    ipc::release_prefix(&cfg);
    let left = leftovers(prefix);
    assert!(
        left.is_empty(),
        "left after removing the global segment: {left:?}"
    );
    existed
}
