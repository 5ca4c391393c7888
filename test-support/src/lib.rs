//! The harness every process test of the workspace shares: find the real
//! binaries in the target directory ([`bin`]), start them as guarded child
//! processes that never outlive the test ([`ChildGuard`], [`run_with_timeout`]),
//! give each test its own service namespace and iceoryx2 prefix
//! ([`TestNamespace`]), check what it left in /dev/shm and /tmp/iceoryx2
//! ([`leftovers`], [`TestNamespace::assert_clean`]), and wait for a condition with
//! a watchdog ([`wait_until`]) rather than a timing assertion.
//!
//! It depends on `wire` only (for prefixes and their release), so any crate
//! of the workspace can take it as a dev-dependency without a cycle.

#![warn(missing_docs)]

mod bin;
mod child;
mod machine;
mod namespace;
mod wait;

pub use bin::{bin, bin_dir};
pub use child::{ChildGuard, run_command_with_timeout, run_with_timeout};
pub use machine::{exclusive, shared};
pub use namespace::{TestNamespace, assert_clean_prefix, leftovers};
pub use wait::{wait_for, wait_until};

/// Turn `&str` arguments into owned ones.
pub fn args(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}
