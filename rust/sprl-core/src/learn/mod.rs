//! Model-free learning from recorded rows.
//!
//! * `policy_iteration`: off-policy policy iteration (Jiang & Jiang 2012; the
//!   paper's eqs. iterationeq1–compacted2) on the n(n+1)/2 distinct entries of P;
//! * `excitation`: the rank test of Assumption 3;
//! * `frozen_pair`: the least-squares frozen pair (A, B) of a window;
//! * `certainty`: the certainty-equivalent gain of that pair and its errors;
//! * `regressor`: the one QR of the fixed data that every iteration reuses;
//! * `window`: a window's rows with its drift blocks and frozen pair;
//! * `accuracy`: one fit with its error estimate, the automatic windows, acceptance;
//! * `rates`: the pair and its drift rates at the endpoint, with bounds (second-order composite);
//! * `policy`: the drift models and windows fitted, the stability and
//!   consistency checks, and which fit is returned.
mod accuracy;
mod certainty;
mod excitation;
mod frozen_pair;
mod policy;
mod policy_iteration;
mod rates;
mod regressor;
mod window;

pub use accuracy::{
    accept, auto_sizes, fit_window, fit_windows, learn_window, ErrorEstimate, FitOptions, Learned, Limit, Method,
    Trial, ALONE_LIMIT, RANK_NOISE_FACTOR, STATISTICAL_FACTOR,
};
pub use excitation::{excitation_rank, require_excitation, DEFAULT_RANK_RTOL};
pub use frozen_pair::frozen_pair;
pub use policy::{
    fits_policy_iteration, learn_regulator, rows_within, Drift, GainChoice, GainSource, LearnOptions, Learning,
    WindowChoice, DEFAULT_MAX_ERROR, FROZEN_PREFERENCE,
};
pub use policy_iteration::{policy_iteration, PiOptions, PiResult};
pub use rates::{pair_rates, PairRates};
pub use window::Window;

use faer::Mat;
use nalgebra::DMatrix;

/// Scales each column to unit 2-norm and returns the scales (zero columns keep scale 1).
pub(crate) fn normalize_columns(a: &mut Mat<f64>) -> Vec<f64> {
    let cols = a.ncols();
    normalize_leading_columns(a, cols)
}

/// [`normalize_columns`] of the first `cols` columns only.
pub(crate) fn normalize_leading_columns(a: &mut Mat<f64>, cols: usize) -> Vec<f64> {
    let mut scales = vec![1.0; cols];
    for (c, scale) in scales.iter_mut().enumerate() {
        let norm = (0..a.nrows()).map(|r| a[(r, c)] * a[(r, c)]).sum::<f64>().sqrt();
        if norm > 0.0 && norm.is_finite() {
            *scale = norm;
            for r in 0..a.nrows() {
                a[(r, c)] /= norm;
            }
        }
    }
    scales
}

/// `a`'s Householder QR computed in `a`'s own storage, which is left holding the
/// Householder basis (the unit lower trapezoid); returns the coefficients.
/// The same kernel, block size and parallelism as faer's `Mat::qr`, whose
/// factors it reproduces bit for bit without that method's copy of `a`.
fn qr_in_place(a: &mut Mat<f64>) -> Mat<f64> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::qr::no_pivoting::factor;
    let (rows, cols) = a.shape();
    let par = faer::get_global_parallelism();
    let block = factor::recommended_block_size::<f64>(rows, cols);
    let mut coefficients = Mat::<f64>::zeros(block, rows.min(cols));
    let scratch = factor::qr_in_place_scratch::<f64>(rows, cols, block, par, Default::default());
    factor::qr_in_place(
        a.as_mut(),
        coefficients.as_mut(),
        par,
        MemStack::new(&mut MemBuffer::new(scratch)),
        Default::default(),
    );
    coefficients
}

/// The upper trapezoid (min(N, p) × p) of a factored `a`.
fn upper(a: &Mat<f64>) -> Mat<f64> {
    Mat::from_fn(a.nrows().min(a.ncols()), a.ncols(), |i, j| if i <= j { a[(i, j)] } else { 0.0 })
}

/// The thin R factor of `a`'s Householder QR: `a.qr().thin_R()`, in `a`'s
/// storage (a tall regressor is not held twice).
pub(crate) fn thin_r(mut a: Mat<f64>) -> Mat<f64> {
    qr_in_place(&mut a);
    upper(&a)
}

/// A Householder QR held as its basis (in the factored matrix's own storage)
/// and coefficients, for the thin Q when it is needed.
pub(crate) struct Householder {
    basis: Mat<f64>,
    coefficients: Mat<f64>,
}

/// The thin R factor of `a` (N × p, N ≥ p) and its Householder Q, from `a`'s
/// storage: `a.qr()`'s `thin_R()` and, by [`Householder::thin_q`],
/// `compute_thin_Q()` bit for bit, with two N × p matrices at once, not three.
pub(crate) fn thin_qr(mut a: Mat<f64>) -> (Mat<f64>, Householder) {
    let coefficients = qr_in_place(&mut a);
    (upper(&a), Householder { basis: a, coefficients })
}

impl Householder {
    /// The thin Q (N × min(N, p)).
    pub(crate) fn thin_q(self) -> Mat<f64> {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::linalg::householder;
        let mut a = self.basis;
        let (rows, size) = (a.nrows(), a.nrows().min(a.ncols()));
        // The unit lower trapezoid, as faer's factorization object keeps it.
        for j in 0..size {
            for i in 0..j {
                a[(i, j)] = 0.0;
            }
            a[(j, j)] = 1.0;
        }
        let mut q = Mat::<f64>::identity(rows, size);
        let scratch = householder::apply_block_householder_sequence_on_the_left_in_place_scratch::<f64>(
            rows,
            self.coefficients.nrows(),
            size,
        );
        householder::apply_block_householder_sequence_on_the_left_in_place_with_conj(
            a.as_ref().get(.., ..size),
            self.coefficients.as_ref(),
            faer::Conj::No,
            q.as_mut(),
            faer::get_global_parallelism(),
            MemStack::new(&mut MemBuffer::new(scratch)),
        );
        q
    }
}

/// The diagonal of a pivoted QR's R factor: (largest, smallest) magnitude.
pub(crate) fn pivot_range(rdiag: impl Iterator<Item = f64>) -> (f64, f64) {
    rdiag.fold((0.0f64, f64::INFINITY), |(hi, lo), d| (hi.max(d.abs()), lo.min(d.abs())))
}

/// The triangle of faer's column-pivoted QR `Z Π = Q R` of a column-scaled
/// regressor: R (p × p) and Π's forward array. It is what a regression's
/// covariance and condition need; Q (N × p) is never formed.
pub(crate) struct Triangle {
    r: DMatrix<f64>,
    forward: Vec<usize>,
}

impl Triangle {
    pub(crate) fn of(qr: &faer::linalg::solvers::ColPivQr<f64>, cols: usize) -> Triangle {
        let r = DMatrix::from_fn(cols, cols, |i, j| if i <= j { qr.R()[(i, j)] } else { 0.0 });
        Triangle { r, forward: qr.P().arrays().0.to_vec() }
    }

    /// `(Z'Z)⁻¹` of the raw regressor, `diag(1/c) Π R⁻¹R⁻ᵀ Πᵀ diag(1/c)` for the column
    /// scales c (never by inverting Z'Z, which squares the condition); `None` if R is singular.
    /// R⁻¹ by faer's blocked triangular inverse (nalgebra's column-by-column back substitution was a
    /// tenth of learning at n = 20, where policy iteration has 660 unknowns).
    pub(crate) fn gram_inverse(&self, scales: &[f64]) -> Option<DMatrix<f64>> {
        let p = self.r.ncols();
        if (0..p).any(|i| self.r[(i, i)] == 0.0) {
            return None;
        }
        let r = Mat::<f64>::from_fn(p, p, |i, j| self.r[(i, j)]);
        let mut rinv = Mat::<f64>::zeros(p, p);
        let par = faer::get_global_parallelism();
        faer::linalg::triangular_inverse::invert_upper_triangular(rinv.as_mut(), r.as_ref(), par);
        let g = &rinv * rinv.transpose();
        crate::simd::clear_upper_state();
        let f = &self.forward;
        let mut out = DMatrix::zeros(p, p);
        for i in 0..p {
            for j in 0..p {
                out[(f[i], f[j])] = g[(i, j)] / (scales[f[i]] * scales[f[j]]);
            }
        }
        Some(out)
    }

    /// The scaled regressor's 2-norm condition number (R has Z's singular values; faer's
    /// SVD, several times nalgebra's speed at the hundreds of unknowns of n = 20).
    pub(crate) fn condition(&self) -> f64 {
        let p = self.r.ncols();
        let sv = Mat::<f64>::from_fn(p, p, |i, j| self.r[(i, j)]).singular_values();
        crate::simd::clear_upper_state();
        match sv {
            Ok(sv) if !sv.is_empty() && sv[sv.len() - 1] > 0.0 => sv[0] / sv[sv.len() - 1],
            _ => f64::INFINITY,
        }
    }
}

/// Seeded uniform numbers in [-0.5, 0.5) for the learning modules' tests (a 64-bit LCG: no rand crate).
#[cfg(test)]
pub(crate) fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `(Z'Z)⁻¹` from the pivoted triangle and the column scales is the inverse of the raw Gram matrix
    /// (inverted directly: Z is well conditioned here), and a singular triangle has none.
    #[test]
    fn gram_inverse_is_the_raw_grams_inverse() {
        let (rows, cols) = (300usize, 7usize);
        let mut rand = uniform(99);
        let z = DMatrix::from_fn(rows, cols, |_, j| rand() * 10f64.powi(j as i32 - 3));
        let mut scaled = Mat::<f64>::from_fn(rows, cols, |i, j| z[(i, j)]);
        let scales = normalize_columns(&mut scaled);
        let triangle = Triangle::of(&scaled.col_piv_qr(), cols);
        let got = triangle.gram_inverse(&scales).unwrap();
        let want = (z.transpose() * &z).try_inverse().unwrap();
        // Z's scaled condition is ~10, so both routes agree to a few hundred ε of the entries' scale.
        let worst = (0..cols)
            .flat_map(|i| (0..cols).map(move |j| (i, j)))
            .map(|(i, j)| (got[(i, j)] - want[(i, j)]).abs() / (want[(i, i)] * want[(j, j)]).sqrt())
            .fold(0.0f64, f64::max);
        assert!(worst < 1e-12, "{worst}");
        let mut singular = triangle;
        singular.r[(cols - 1, cols - 1)] = 0.0;
        assert!(singular.gram_inverse(&scales).is_none());
    }

    /// The in-place factors are faer's `Mat::qr` factors bit for bit, tall and wide (the learned gains'
    /// rounding, and so their bit-for-bit reproducibility, must not depend on which is used).
    #[test]
    fn in_place_qr_is_faers_qr_bit_for_bit() {
        for (rows, cols) in [(2000, 13), (37, 37), (5, 9), (300, 1)] {
            let a =
                Mat::<f64>::from_fn(rows, cols, |i, j| ((i * 31 + j * 17) as f64 * 0.37).sin() + (i == j) as u8 as f64);
            let qr = a.qr();
            let (r, householder) = thin_qr(a.clone());
            assert_eq!(r, qr.thin_R().to_owned(), "R of {rows} x {cols}");
            assert_eq!(thin_r(a.clone()), r);
            assert_eq!(householder.thin_q(), qr.compute_thin_Q(), "Q of {rows} x {cols}");
        }
    }
}
