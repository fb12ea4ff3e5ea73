use sprl_core::nalgebra::DMatrix;
use sprl_core::*;
fn main() {
    let plant = Plant::new(Coefficient::constant(DMatrix::from_element(1, 1, -1.0)).unwrap(), Coefficient::constant(DMatrix::from_element(1, 1, 1.0)).unwrap(), 10.0).unwrap();
    let sines: usize = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(0);
    let exp = Exploration::new(DMatrix::zeros(1, 1), DMatrix::from_fn(1, sines, |_, l| l as f64 * 0.37), DMatrix::zeros(1, sines), vec![0.1]).unwrap();
    let s = Sampling::over(0.0, 2.0, 0.01, 10).unwrap();
    let t = std::time::Instant::now();
    let mut acc = 0.0;
    for _ in 0..1000 { acc += collect(&plant, &exp, &[0.5], &s).unwrap().ixx[5]; }
    println!("{} us per collect ({acc})", t.elapsed().as_secs_f64() * 1e3);
}
