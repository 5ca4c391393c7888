//! The integration tests of this crate, one test binary: each file of
//! `tests/` is a module (one binary links once instead of once per file).
//! The emulator on loopback sockets with the `kortex` backend driving it:
//! the backend's conformance suite, its allocation-free period, and the
//! emulator's connection watchdog.

// The no-allocation test counts the allocations of its own thread only
// (alloc_count), so one counting allocator serves every module.
#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

mod common;
mod conformance;
mod emulator_no_alloc;
mod emulator_timeout;
