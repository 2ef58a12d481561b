//! One dg9 epoch: discretisation alone, and a full forward step (discretise, predict, update).
use criterion::{criterion_group, criterion_main, Criterion};
use dgkf_core::Epoch;
use dgkf_filter::dg9::{Dg9, DgParams};
use dgkf_filter::disc::discretize;
use dgkf_filter::model::{ForwardFilter, Model};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let model = Dg9 {
        params: DgParams::default(),
    };
    let e = Epoch::at_operating_point(0.86f64.to_degrees(), [14.0, 14.0], 0.1);
    let a = model.system_matrix(&e);
    let w = model.noise_intensity();
    c.bench_function("dg9_discretize_0.1s", |b| {
        b.iter(|| discretize(black_box(&a), black_box(&w), black_box(0.1)).unwrap())
    });
    c.bench_function("dg9_forward_step", |b| {
        let mut kf = ForwardFilter::new(&model, None);
        let mut k = 0i64;
        b.iter(|| {
            k += 1;
            let e = Epoch {
                time_ns: k * 100_000_000,
                ..e
            };
            kf.step(black_box(&e)).unwrap()
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
