//! A counting global allocator for the no-allocation tests: install it in
//! one test file and wrap the code under test in [`count`].
//!
//! Only the calling thread counts, and only inside [`count`], so the test
//! harness's own threads and set-up do not disturb the figure.
//!
//! ```ignore
//! #[global_allocator]
//! static GLOBAL: alloc_count::Counting = alloc_count::Counting;
//!
//! let (n, ()) = alloc_count::count(|| { /* the per-cycle code */ });
//! assert_eq!(n, 0);
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn note() {
    // try_with: the allocator also runs while thread-locals are torn down.
    let _ = COUNTING.try_with(|on| {
        if on.get() {
            let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
        }
    });
}

/// The system allocator, counting allocations and reallocations made on a
/// thread inside [`count`].
pub struct Counting;

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Run `f` on this thread and return how many allocations it made (with
/// [`Counting`] installed as the global allocator; 0 otherwise).
pub fn count<R>(f: impl FnOnce() -> R) -> (usize, R) {
    ALLOCATIONS.with(|n| n.set(0));
    COUNTING.with(|on| on.set(true));
    let r = f();
    COUNTING.with(|on| on.set(false));
    (ALLOCATIONS.with(|n| n.get()), r)
}

#[cfg(test)]
mod tests {
    #[global_allocator]
    static GLOBAL: super::Counting = super::Counting;

    #[test]
    fn counts_inside_only() {
        let (n, v) = super::count(|| std::hint::black_box(vec![1u8; 32]));
        assert!(n >= 1 && v.len() == 32);
        let (n, x) = super::count(|| std::hint::black_box(3 + 4));
        assert_eq!((n, x), (0, 7));
        // Outside `count` nothing is recorded for the next call.
        drop(std::hint::black_box(vec![0u8; 8]));
        assert_eq!(super::count(|| ()).0, 0);
    }
}
