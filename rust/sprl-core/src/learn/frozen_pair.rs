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
    Ok(regress_increments(n, x, &[(ix, n), (iu, m)]).map(|mut c| {
        let b = c.pop().expect("two blocks");
        (c.pop().expect("two blocks"), b)
    }))
}

/// The least-squares coefficients `C_j` (n × w_j) of
/// `x(t_{k+1}) − x(t_k) = Σ_j C_j z_j(k)` over rows k, where each block
/// `(z_j, w_j)` is N × w_j row-major; `None` when the blocks are numerically
/// rank deficient. Inputs are already checked.
pub(crate) fn regress_increments(n: usize, x: &[f64], blocks: &[(&[f64], usize)]) -> Option<Vec<DMatrix<f64>>> {
    let cols: usize = blocks.iter().map(|b| b.1).sum();
    let nr = x.len() / n - 1;
    if nr < cols {
        return None;
    }
    let mut starts = Vec::with_capacity(blocks.len());
    let mut acc = 0;
    for &(_, w) in blocks {
        starts.push(acc);
        acc += w;
    }
    let mut z = Mat::<f64>::from_fn(nr, cols, |r, c| {
        let j = starts.iter().rposition(|&s| s <= c).expect("a block starts at 0");
        let (data, w) = blocks[j];
        data[r * w + (c - starts[j])]
    });
    let scales = normalize_columns(&mut z);
    let dx = Mat::<f64>::from_fn(nr, n, |r, i| x[(r + 1) * n + i] - x[r * n + i]);
    let qr = z.col_piv_qr();
    let (dmax, dmin) = pivot_range((0..cols).map(|i| qr.R()[(i, i)]));
    if !(dmax > 0.0 && dmin > nr.max(cols) as f64 * f64::EPSILON * dmax) {
        crate::simd::clear_upper_state();
        return None;
    }
    let sol = qr.solve_lstsq(&dx); // cols × n: row c is the coefficient of column c
    crate::simd::clear_upper_state();
    Some(
        blocks
            .iter()
            .zip(&starts)
            .map(|(&(_, w), &s)| DMatrix::from_fn(n, w, |i, j| sol[(s + j, i)] / scales[s + j]))
            .collect(),
    )
}
