//! The machine as a shared resource of one test binary's tests.
//!
//! Each crate's integration tests are one binary whose tests run two at a
//! time (libtest's default on this 2-core machine kind). A lockstep system
//! keeps both CPUs busy while it runs (its processes spin for their input
//! before they sleep), which is fine next to another lockstep system but
//! makes a real-time system miss its 1 kHz deadlines and a recorder fall
//! behind. So a test that needs the machine to itself (a real-time loop, a
//! benchmark, a recorder that must keep up) holds [`exclusive`], and a test
//! that only loads the machine holds [`shared`]: two shared holders run side
//! by side, an exclusive holder runs alone.

use std::sync::{RwLock, RwLockReadGuard, RwLockWriteGuard};

static MACHINE: RwLock<()> = RwLock::new(());

/// Hold the machine alone until the guard drops (a panicking holder does
/// not poison it for the other tests).
pub fn exclusive() -> RwLockWriteGuard<'static, ()> {
    MACHINE.write().unwrap_or_else(|e| e.into_inner())
}

/// Share the machine with other [`shared`] holders until the guard drops;
/// waits while an [`exclusive`] holder runs.
pub fn shared() -> RwLockReadGuard<'static, ()> {
    MACHINE.read().unwrap_or_else(|e| e.into_inner())
}

#[cfg(test)]
mod tests {
    #[test]
    fn shared_holders_overlap_and_exclusive_waits_for_them() {
        let a = super::shared();
        let b = super::shared();
        assert!(super::MACHINE.try_write().is_err(), "exclusive must wait");
        drop((a, b));
        let w = super::exclusive();
        assert!(super::MACHINE.try_read().is_err(), "shared must wait");
        drop(w);
    }
}
