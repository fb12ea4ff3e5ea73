//! The frozen pair `(A, B)` that best explains a window's rows.
use super::{normalize_columns, pivot_range};
use crate::error::{check_finite, check_len, invalid, Result};
use faer::linalg::solvers::SolveLstsq;
use faer::Mat;
use nalgebra::DMatrix;

/// The least-squares solution of `x(t_{k+1}) − x(t_k) = A ∫x dt + B ∫u dt`
/// over rows k, by one column-pivoted faer QR of the column-scaled
/// `Z = [∫x, ∫u]` (N × (n+m)). `x` is (N+1) × n, `ix` N × n and `iu` N × m,
/// row-major. Returns `None` when Z is numerically rank deficient (pivot
/// ratio at or below max(N, n+m)·ε, numpy's `lstsq` default): the data
/// cannot identify the pair.
#[allow(clippy::type_complexity)]
pub fn frozen_pair(
    n: usize,
    m: usize,
    x: &[f64],
    ix: &[f64],
    iu: &[f64],
) -> Result<Option<(DMatrix<f64>, DMatrix<f64>)>> {
    if n == 0 || m == 0 || !ix.len().is_multiple_of(n) {
        return Err(invalid("frozen pair data", "need n >= 1, m >= 1 and whole rows"));
    }
    let nr = ix.len() / n;
    check_len("x", x, (nr + 1) * n)?;
    check_len("iu", iu, nr * m)?;
    for (what, v) in [("x", x), ("ix", ix), ("iu", iu)] {
        check_finite(what, v)?;
    }
    let cols = n + m;
    if nr < cols {
        return Ok(None);
    }
    let mut z = Mat::<f64>::from_fn(nr, cols, |r, c| if c < n { ix[r * n + c] } else { iu[r * m + (c - n)] });
    let scales = normalize_columns(&mut z);
    let dx = Mat::<f64>::from_fn(nr, n, |r, i| x[(r + 1) * n + i] - x[r * n + i]);
    let qr = z.col_piv_qr();
    let (dmax, dmin) = pivot_range((0..cols).map(|i| qr.R()[(i, i)]));
    if !(dmax > 0.0 && dmin > nr.max(cols) as f64 * f64::EPSILON * dmax) {
        crate::simd::clear_upper_state();
        return Ok(None);
    }
    let sol = qr.solve_lstsq(&dx); // cols × n: row c is the coefficient of column c
    crate::simd::clear_upper_state();
    let a = DMatrix::from_fn(n, n, |i, j| sol[(j, i)] / scales[j]);
    let b = DMatrix::from_fn(n, m, |i, j| sol[(n + j, i)] / scales[n + j]);
    Ok(Some((a, b)))
}
