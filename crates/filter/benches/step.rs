//! One epoch of the dg9 model and of the software DG's 12-state `ins` model: discretisation
//! alone, and a full forward step (discretise, predict, update).
use criterion::{criterion_group, criterion_main, Criterion};
use dgkf_core::{Epoch, Platform};
use dgkf_filter::dg9::{Dg9, DgParams};
use dgkf_filter::disc::discretize;
use dgkf_filter::ins::Ins;
use dgkf_filter::kalman::cholesky_solve_t;
use dgkf_filter::model::{ForwardFilter, Model};
use nalgebra::{Matrix3, SMatrix};
use std::hint::black_box;

/// A forward step (discretise, predict, update) of `model` at epoch `e`, 0.1 s after the last.
fn forward_step<Mo: Model<N, M> + Clone, const N: usize, const M: usize>(
    c: &mut Criterion,
    name: &str,
    model: &Mo,
    e: Epoch,
) {
    c.bench_function(name, |b| {
        let mut kf = ForwardFilter::new(model, None);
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
    forward_step(c, "dg9_forward_step", &model, e);

    // The software DG at speed, heading 30°, level, accelerating a little.
    let ins = Ins {
        params: Default::default(),
    };
    let mut e = Epoch::at_operating_point(40.0, [10.4, 6.0], 0.05);
    e.accel_en_mps2 = [0.4, -0.3];
    let (sin, cos) = 30f64.to_radians().sin_cos();
    e.platform = Some(Platform {
        body_to_platform: Matrix3::new(sin, -cos, 0.0, cos, sin, 0.0, 0.0, 0.0, 1.0),
        zero_rate: None,
        levelled_attitude: None,
        heading_aid: None,
    });
    let a = ins.interval_system_matrix(&e, &e, 0.1);
    let w = ins.noise_intensity_at(&e);
    c.bench_function("ins_discretize_0.1s", |b| {
        b.iter(|| discretize(black_box(&a), black_box(&w), black_box(0.1)).unwrap())
    });
    // The smoother's gain, C_kᵀ from P⁻ C_kᵀ = Phi P⁺ (12 right-hand sides), by nalgebra's
    // Cholesky solve and by ours (the same operations, all right-hand sides together).
    let d = discretize(&a, &w, 0.1).unwrap();
    let p_post = SMatrix::<f64, 12, 12>::identity() * 1e-4 + d.qd;
    let p_prior = d.phi * p_post * d.phi.transpose() + d.qd;
    let chol = p_prior.cholesky().unwrap();
    let rhs = d.phi * p_post;
    c.bench_function("rts_gain_nalgebra", |b| {
        b.iter(|| black_box(&chol).solve(black_box(&rhs)).transpose())
    });
    c.bench_function("rts_gain", |b| {
        b.iter(|| cholesky_solve_t(black_box(&chol).l_dirty(), &black_box(&rhs).transpose()))
    });
    forward_step(c, "ins_forward_step", &ins, e);
}

criterion_group!(benches, bench);
criterion_main!(benches);
