//! Criterion benches of the core: RK4 collection, one PI solve, a whole learning run.
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use sprl_core::nalgebra::DMatrix;
use sprl_core::*;

fn setup(n: usize, m: usize, seconds: f64) -> (Plant, Exploration, Vec<f64>, Sampling) {
    let mut state = 12345u64;
    let mut rnd = move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    // A stable, well-mixed plant (-1.5 I plus a random perturbation) with a dense input matrix.
    let a = DMatrix::from_fn(n, n, |i, j| if i == j { -1.5 } else { 0.0 } + (rnd() - 0.5) / (n as f64).sqrt());
    let b = DMatrix::from_fn(n, m, |_, _| 2.0 * rnd() - 1.0);
    let plant = Plant::new(Coefficient::constant(a).unwrap(), Coefficient::constant(b).unwrap(), 100.0).unwrap();
    let f = DMatrix::from_fn(m, 100, |_, _| 100.0 * rnd() - 50.0);
    let p = DMatrix::from_fn(m, 100, |_, _| std::f64::consts::TAU * rnd());
    let exp = Exploration::new(DMatrix::zeros(m, n), f, p, vec![1.0; m]).unwrap();
    (plant, exp, vec![0.1; n], Sampling::over(0.0, seconds, 0.01, 10).unwrap())
}

fn benches(c: &mut Criterion) {
    let (plant, exp, x0, s) = setup(1, 1, 2.0);
    c.bench_function("collect_paper_2s", |b| b.iter(|| collect(&plant, &exp, black_box(&x0), &s).unwrap()));
    let rows = collect(&plant, &exp, &x0, &s).unwrap();
    let id = DMatrix::identity(1, 1);
    c.bench_function("learn_paper_2s", |b| {
        b.iter(|| policy_iteration(&rows.regressors(), &id, &id, &DMatrix::zeros(1, 1), &PiOptions::default()).unwrap())
    });
    let (plant, exp, x0, s) = setup(6, 2, 10.0);
    c.bench_function("collect_n6_m2_10s", |b| b.iter(|| collect(&plant, &exp, black_box(&x0), &s).unwrap()));
    let rows = collect(&plant, &exp, &x0, &s).unwrap();
    let (q, r) = (DMatrix::identity(6, 6), DMatrix::identity(2, 2));
    c.bench_function("collect_and_learn_n6_m2_10s", |b| {
        b.iter(|| {
            let rows = collect(&plant, &exp, black_box(&x0), &s).unwrap();
            policy_iteration(&rows.regressors(), &q, &r, &DMatrix::zeros(2, 6), &PiOptions::default()).unwrap()
        })
    });
    let one = PiOptions { max_iter: 2, tol: 1e300, ..PiOptions::default() };
    c.bench_function("pi_two_solves_n6_m2", |b| {
        b.iter(|| policy_iteration(&rows.regressors(), &q, &r, &DMatrix::zeros(2, 6), &one).unwrap())
    });
}

criterion_group! {
    name = core;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(2));
    targets = benches
}
criterion_main!(core);
