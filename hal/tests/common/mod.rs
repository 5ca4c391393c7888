//! Shared test scaffolding: a unique iceoryx2 namespace per test and a check
//! that it left nothing behind.

#![allow(dead_code)]

use std::path::Path;

use wire::iceoryx2::config::Config;
use wire::service::RobotName;

/// One test's private iceoryx2 world: its own file prefix (so its shared
/// memory and files are recognisable and cannot collide with a parallel
/// test) and its own robot namespace.
pub struct TestEnv {
    pub config: Config,
    pub robot: RobotName,
    pub prefix: String,
    /// Gives the prefix back when the test ends, failing or not (declare the
    /// env before the test's nodes and children, so it drops after them).
    _owned: wire::ipc::PrefixGuard,
}

impl TestEnv {
    pub fn new(test: &str) -> Self {
        let pid = std::process::id();
        let prefix = format!("pliant_{test}_{pid}_");
        let mut config = wire::ipc::config(None).expect("built-in config");
        wire::ipc::set_prefix(&mut config, &prefix).expect("valid prefix");
        let robot = RobotName::new(&format!("{test}-{pid}")).expect("valid robot name");
        Self {
            _owned: wire::ipc::PrefixGuard::new(&config),
            config,
            robot,
            prefix,
        }
    }

    /// Files that carry this test's prefix in /dev/shm or under the iceoryx2
    /// root (/tmp/iceoryx2). Empty once every node of the test is dropped.
    pub fn leftovers(&self) -> Vec<String> {
        let mut found = Vec::new();
        scan(Path::new("/dev/shm"), &self.prefix, &mut found);
        scan(Path::new("/tmp/iceoryx2"), &self.prefix, &mut found);
        found
    }

    /// Call after every node of the test is dropped: removes the global
    /// management segment iceoryx2 keeps per prefix (it is never removed by
    /// iceoryx2 itself), then asserts nothing else of the test is left.
    pub fn assert_clean(&self) {
        // SAFETY: the prefix is unique to this test, whose nodes are all dropped.
        let existed = unsafe { wire::ipc::remove_global_segment(&self.config) };
        assert!(existed, "the test created no iceoryx2 node");
        let left = self.leftovers();
        assert!(left.is_empty(), "iceoryx2 resources left behind: {left:?}");
    }
}

fn scan(dir: &Path, prefix: &str, found: &mut Vec<String>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with(prefix) {
            found.push(path.display().to_string());
        } else if path.is_dir() {
            scan(&path, prefix, found);
        }
    }
}
