//! The 1 kHz calls allocate nothing once `Data` exists (counting allocator).

use model::math::{Jacobian, JointVector};
use model::{
    Data, Model, ReferenceFrame, aba, crba, forward_kinematics, frame_jacobian, frame_placement,
    gravity, nonlinear_effects, rnea,
};

#[test]
fn algorithms_do_not_allocate() {
    let m = Model::gen3();
    let mut d = Data::new(&m);
    let q = JointVector::from_element(7, 0.3);
    let qd = JointVector::from_element(7, -0.2);
    let tau = JointVector::from_element(7, 0.5);
    let mut j = Jacobian::zeros(7);
    let frame = m.end_frame();
    let (allocations, sink) = alloc_count::count(|| {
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
        sink
    });
    assert!(sink.is_finite());
    assert_eq!(allocations, 0, "{allocations} allocations in 1000 cycles");
    // The counter itself works: a Vec made while counting is seen.
    let (seen, v) = alloc_count::count(|| std::hint::black_box(vec![1u8; 16]));
    assert_eq!(v.len(), 16);
    assert!(seen > 0, "the counting allocator missed an allocation");
}
