//! The frozen pair at a window's origin and its drift rates, with error
//! bounds: what the learned second-order composite needs of each end.
//!
//! The pair regression with a linear drift, `x(t_{k+1}) − x(t_k) =
//! A₀∫x + B₀∫u + A₁∫s x + B₁∫s u` (s from the origin), gives the pair
//! `(A₀, B₀)` and the rates `(A₁, B₁) = (dA/ds, dB/ds)` at the origin. Each
//! estimate is bounded as the gain's is (`accuracy.rs`):
//! `SAFETY · (STATISTICAL_FACTOR · se + embedded)`, with `se` the i.i.d.
//! standard errors of the coefficients and `embedded` their change under the
//! next drift order (the bias of a linear drift model is the curvature the
//! quadratic one sees), and at least the least-squares first-order bound
//! `κ·(‖r‖/‖Δx‖ + ε)` of the coefficients' scale (κ the column-scaled
//! regressor's condition number, ‖r‖/‖Δx‖ the relative residual; a rate's
//! scale is the pair's over the window), as the gain's floor is. The rates need longer windows than the gain (their
//! variance falls like w⁻³, their bias grows like w), so the window is chosen
//! for them: the doubling prefixes of the rows, the one with the smallest bound.
use super::accuracy::{SAFETY, STATISTICAL_FACTOR};
use super::frozen_pair::{regress_lean_with, regress_with, GrowingFactor, PairFactor};
use super::window::Window;
use crate::explore::Rows;
use nalgebra::DMatrix;

/// A pair and its rates at a window's origin, in the rows' own time, with
/// max-abs error bounds (absolute, in the entries' units).
#[derive(Debug, Clone)]
pub struct PairRates {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub a_rate: DMatrix<f64>,
    pub b_rate: DMatrix<f64>,
    /// Bounds on `max|[A B] − [A B]*|` and `max|[Ȧ Ḃ] − [Ȧ Ḃ]*|`.
    pub pair_error: f64,
    pub rate_error: f64,
    /// The window used: rows and physical length.
    pub rows: usize,
    pub window: f64,
}

/// The rows per window shortest tried: the linear-drift fit has 2(n + m)
/// unknowns, the quadratic one 3(n + m), with this many rows per unknown.
const ROWS_PER_UNKNOWN: usize = 4;

/// The pair and rates of `rows` from their origin, on the prefix with the
/// smallest rate bound; `None` when no prefix identifies the quadratic drift
/// model (too few rows, or excitation too weak to separate the drift).
pub fn pair_rates(rows: &Rows) -> Option<PairRates> {
    let (n, m) = (rows.n, rows.m);
    let shortest = ROWS_PER_UNKNOWN * 3 * (n + m);
    let sizes = std::iter::successors(Some(shortest), |s| Some(s * 2))
        .take_while(|&s| s < rows.len())
        .chain(std::iter::once(rows.len()))
        .filter(|&s| s >= shortest);
    // A prefix's blocks are the leading rows of all the rows' (the drift blocks are measured from the
    // origin), and each prefix's factorization extends the last one's.
    let window = Window::new(rows);
    let blocks = window.pair_blocks(2);
    let mut growing = GrowingFactor::new();
    sizes
        .filter_map(|size| {
            let factor = growing.extend(n, &rows.x, &blocks, size)?;
            on_window(rows, size, &factor, &blocks)
        })
        .min_by(|x, y| x.rate_error.total_cmp(&y.rate_error))
}

/// The pair and rates of the first `size` rows, from their factorization.
fn on_window(rows: &Rows, size: usize, factor: &PairFactor, blocks: &[(&[f64], usize)]) -> Option<PairRates> {
    let (n, m) = (rows.n, rows.m);
    let leading = |order: usize| -> Vec<(&[f64], usize)> {
        blocks[..2 * (order + 1)].iter().map(|&(data, w)| (&data[..size * w], w)).collect()
    };
    let (linear_blocks, quadratic_blocks) = (leading(1), leading(2));
    // The linear drift's fit and the quadratic's comparison share the factorization.
    let linear = regress_lean_with(factor, &linear_blocks)?;
    let quadratic = regress_with(factor, &quadratic_blocks, 0)?;
    let length = rows.t[size] - rows.origin;
    let c = &linear.coefficients;
    // Standard errors of the coefficients in columns [lo, hi): sqrt(Σ_ii (Z'Z)⁻¹_cc).
    let se = |lo: usize, hi: usize| {
        (lo..hi)
            .flat_map(|col| (0..n).map(move |i| (i, col)))
            .map(|(i, col)| (linear.sigma[(i, i)] * linear.gram_inverse[(col, col)]).max(0.0).sqrt())
            .fold(0.0, f64::max)
    };
    let moved = |j: usize| (&c[j] - &quadratic.coefficients[j]).abs().max();
    let scale = c[0].abs().max().max(c[1].abs().max());
    let rounding = linear.condition * (linear.relative_residual + f64::EPSILON) * scale;
    let bound = |se: f64, moved: f64, floor: f64| SAFETY * (STATISTICAL_FACTOR * se + moved + floor);
    let (p, r) = (n + m, 2 * (n + m));
    let out = PairRates {
        pair_error: bound(se(0, p), moved(0).max(moved(1)), rounding),
        rate_error: bound(se(p, r), moved(2).max(moved(3)), rounding / length.max(f64::MIN_POSITIVE)),
        a: c[0].clone(),
        b: c[1].clone(),
        a_rate: c[2].clone(),
        b_rate: c[3].clone(),
        rows: size,
        window: length,
    };
    let finite = [&out.a, &out.b, &out.a_rate, &out.b_rate].iter().all(|x| x.iter().all(|v| v.is_finite()));
    (finite && out.rate_error.is_finite() && out.pair_error.is_finite()).then_some(out)
}
