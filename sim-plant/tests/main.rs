//! The integration tests of this crate, one test binary: each file of
//! `tests/` is a module (one binary links once instead of once per file).

// The no-allocation tests count the allocations of their own thread only
// (alloc_count), so one counting allocator serves every module.
#[global_allocator]
static GLOBAL: alloc_count::Counting = alloc_count::Counting;

mod alloc;
mod behaviour;
mod common;
mod contact;
mod energy;
