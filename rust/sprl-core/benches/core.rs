//! Criterion benches of the core: RK4 collection, one PI solve, a whole learning run.
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use sprl_core::nalgebra::DMatrix;
use sprl_core::*;

fn setup(n: usize, m: usize, seconds: f64) -> (Plant, Exploration, Vec<f64>, Sampling) {
    // A stable chain with a stabilizing diagonal so any n works.
    let a = DMatrix::from_fn(n, n, |i, j| if i == j { -1.0 } else if j == i + 1 { 0.5 } else { 0.0 });
    let b = DMatrix::from_fn(n, m, |i, j| if i % m == j { 1.0 } else { 0.1 });
    let plant = Plant::new(Coefficient::constant(a).unwrap(), Coefficient::constant(b).unwrap(), 100.0).unwrap();
    let mut s = 12345u64;
    let mut rnd = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let f = DMatrix::from_fn(m, 100, |_, _| 100.0 * rnd() - 50.0);
    let p = DMatrix::from_fn(m, 100, |_, _| 6.283 * rnd());
    let exp = Exploration::new(DMatrix::zeros(m, n), f, p, vec![0.1; m]).unwrap();
    (plant, exp, vec![0.1; n], Sampling::over(0.0, seconds, 0.01, 10).unwrap())
}

fn benches(c: &mut Criterion) {
    let (plant, exp, x0, s) = setup(1, 1, 2.0);
    c.bench_function("collect_paper_2s", |b| b.iter(|| collect(&plant, &exp, black_box(&x0), &s).unwrap()));
    let rows = collect(&plant, &exp, &x0, &s).unwrap();
    let id = DMatrix::identity(1, 1);
    c.bench_function("learn_paper_2s", |b| {
        b.iter(|| policy_iteration(&rows, &id, &id, &DMatrix::zeros(1, 1), &PiOptions::default()).unwrap())
    });
    let (plant, exp, x0, s) = setup(6, 2, 4.0);
    c.bench_function("collect_n6_m2_4s", |b| b.iter(|| collect(&plant, &exp, black_box(&x0), &s).unwrap()));
    let rows = collect(&plant, &exp, &x0, &s).unwrap();
    let (q, r) = (DMatrix::identity(6, 6), DMatrix::identity(2, 2));
    let one = PiOptions { max_iter: 2, tol: 1e300, ..PiOptions::default() };
    c.bench_function("pi_two_solves_n6_m2", |b| {
        b.iter(|| policy_iteration(&rows, &q, &r, &DMatrix::zeros(2, 6), &one).unwrap())
    });
}

criterion_group! {
    name = core;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(2));
    targets = benches
}
criterion_main!(core);
