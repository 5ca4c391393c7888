//! Timings of the 1 kHz algorithms on the embedded Gen3 (`cargo bench -p model`).

use criterion::{Criterion, criterion_group, criterion_main};
use model::math::{Jacobian, JointVector};
use model::{
    Data, Model, ReferenceFrame, aba, crba, forward_kinematics, frame_jacobian, gravity, rnea,
};
use std::hint::black_box;

fn gen3(c: &mut Criterion) {
    let m = Model::gen3();
    let mut d = Data::new(&m);
    let q = JointVector::from_vec(vec![0.1, 0.5, -0.3, 1.2, 0.4, -0.8, 0.9]);
    let qd = JointVector::from_vec(vec![0.2, -0.1, 0.3, 0.1, -0.4, 0.2, 0.5]);
    let qdd = JointVector::from_vec(vec![0.5, 0.3, -0.2, 0.1, 0.4, -0.6, 0.2]);
    let tau = JointVector::from_vec(vec![1.0, -20.0, 2.0, -8.0, 0.5, -1.0, 0.1]);
    let frame = m.end_frame();
    let mut j = Jacobian::zeros(7);
    let mut g = c.benchmark_group("gen3");
    g.bench_function("gravity", |b| {
        b.iter(|| gravity(&m, &mut d, black_box(&q))[0])
    });
    g.bench_function("fk_jacobian", |b| {
        b.iter(|| {
            forward_kinematics(&m, &mut d, black_box(&q));
            frame_jacobian(&m, &d, frame, ReferenceFrame::LocalWorldAligned, &mut j);
            j[(0, 0)]
        })
    });
    g.bench_function("rnea", |b| {
        b.iter(|| rnea(&m, &mut d, black_box(&q), &qd, &qdd)[0])
    });
    g.bench_function("crba", |b| {
        b.iter(|| crba(&m, &mut d, black_box(&q))[(0, 0)])
    });
    g.bench_function("aba", |b| {
        b.iter(|| aba(&m, &mut d, black_box(&q), &qd, &tau)[0])
    });
    g.finish();
}

criterion_group!(benches, gen3);
criterion_main!(benches);
