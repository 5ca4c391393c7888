//! The 1 kHz calls allocate nothing once `Data` exists (counting allocator).

use model::math::{Jacobian, JointVector};
use model::{
    Data, Model, ReferenceFrame, aba, crba, forward_kinematics, frame_jacobian, frame_placement,
    gravity, nonlinear_effects, rnea,
};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Counts allocations made on threads that switched counting on, so that the
/// test harness's own threads do not count.
struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);
thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNTING.with(|c| c.get()) {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn algorithms_do_not_allocate() {
    let m = Model::gen3();
    let mut d = Data::new(&m);
    let q = JointVector::from_element(7, 0.3);
    let qd = JointVector::from_element(7, -0.2);
    let tau = JointVector::from_element(7, 0.5);
    let mut j = Jacobian::zeros(7);
    let frame = m.end_frame();
    let before = ALLOCS.load(Ordering::Relaxed);
    COUNTING.with(|c| c.set(true));
    let mut sink = 0.0;
    for _ in 0..1000 {
        sink += gravity(&m, &mut d, &q)[1];
        sink += rnea(&m, &mut d, &q, &qd, &tau)[1];
        sink += nonlinear_effects(&m, &mut d, &q, &qd)[1];
        sink += crba(&m, &mut d, &q)[(1, 1)];
        sink += aba(&m, &mut d, &q, &qd, &tau)[1];
        forward_kinematics(&m, &mut d, &q);
        sink += frame_placement(&m, &d, frame).translation.vector.z;
        frame_jacobian(&m, &d, frame, ReferenceFrame::LocalWorldAligned, &mut j);
        frame_jacobian(&m, &d, frame, ReferenceFrame::Local, &mut j);
        sink += j[(0, 0)];
    }
    COUNTING.with(|c| c.set(false));
    let after = ALLOCS.load(Ordering::Relaxed);
    assert!(sink.is_finite());
    assert_eq!(
        after - before,
        0,
        "{} allocations in 1000 cycles",
        after - before
    );
    // The counter itself works: a Vec made while counting is seen.
    COUNTING.with(|c| c.set(true));
    let v = std::hint::black_box(vec![1u8; 16]);
    COUNTING.with(|c| c.set(false));
    assert_eq!(v.len(), 16);
    assert!(
        ALLOCS.load(Ordering::Relaxed) > after,
        "the counting allocator missed an allocation"
    );
}
