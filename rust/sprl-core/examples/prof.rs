//! Ad-hoc profiling driver: `cargo run --release --example prof -- <sines> [pi]`
//! times 1000 collections of the paper-sized episode (or 1000 policy
//! iterations on one), for `perf record`. `AMP` sets the amplitude.
use sprl_core::nalgebra::DMatrix;
use sprl_core::*;
fn main() {
    // PROF_LTV=1: A(τ) = -1 - τ² (polynomial), the time-varying path.
    let a = if std::env::var_os("PROF_LTV").is_some() {
        Coefficient::polynomial(vec![
            DMatrix::from_element(1, 1, -1.0),
            DMatrix::zeros(1, 1),
            DMatrix::from_element(1, 1, -1.0),
        ])
        .unwrap()
    } else {
        Coefficient::constant(DMatrix::from_element(1, 1, -1.0)).unwrap()
    };
    let plant = Plant::new(a, Coefficient::constant(DMatrix::from_element(1, 1, 1.0)).unwrap(), 10.0).unwrap();
    let sines: usize = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(0);
    let mode = std::env::args().nth(2).unwrap_or_default();
    let pi = mode == "pi";
    let exp = Exploration::new(
        DMatrix::zeros(1, 1),
        DMatrix::from_fn(1, sines, |_, l| l as f64 * 0.37),
        DMatrix::zeros(1, sines),
        vec![std::env::var("AMP").map(|s| s.parse().unwrap()).unwrap_or(0.1)],
    )
    .unwrap();
    let s = Sampling::over(0.0, 2.0, 0.01, 10).unwrap();
    let rows = collect(&plant, &exp, &[0.5], &s).unwrap();
    let id = DMatrix::identity(1, 1);
    let t = std::time::Instant::now();
    let mut acc = 0.0;
    for _ in 0..1000 {
        if mode == "rank" {
            acc += excitation_rank(&rows.regressors().integrals, 1e-6).unwrap().1[0];
        } else if pi {
            acc += policy_iteration(&rows.regressors(), &id, &id, &DMatrix::zeros(1, 1), &PiOptions::default())
                .unwrap()
                .k[0];
        } else {
            acc += collect(&plant, &exp, &[0.5], &s).unwrap().ixx[5];
        }
    }
    println!("{} us per {} ({acc})", t.elapsed().as_secs_f64() * 1e3, if pi { "policy iteration" } else { "collect" });
}
