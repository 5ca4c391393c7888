//! The integration tests of this crate, one test binary: each file of
//! `tests/` is a module. The emulator on loopback sockets with the
//! `franka` backend driving it (both protocol versions): the backend's
//! conformance suite, a held arm and a moved joint, the version check, the
//! late-command reflex and recovery, the allocation-free period. Franka's
//! own libfranka is run against the same emulator by
//! `python/tests/test_franka.py`.

// The no-allocation test counts the allocations of its own thread only
// (alloc_count), so one counting allocator serves every module.
#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

mod backend;
mod common;
mod conformance;
mod no_alloc;
