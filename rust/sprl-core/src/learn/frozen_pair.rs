//! The frozen pair `(A, B)` that best explains a window's rows.
use super::{normalize_leading_columns, pivot_range, thin_r, Triangle};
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
    regress(n, x, blocks, 0).map(|fit| fit.coefficients)
}

/// A pair regression with what its error estimate needs.
pub(crate) struct Regression {
    /// `C_j` per block, n × w_j.
    pub coefficients: Vec<DMatrix<f64>>,
    /// `(Z'Z)⁻¹` of the raw regressors, p × p.
    pub gram_inverse: DMatrix<f64>,
    /// The residuals' covariance `E'E/(N − p)`, n × n.
    pub sigma: DMatrix<f64>,
    /// The coefficients' response `E_b' Z_b (Z'Z)⁻¹` (n × p) to each batch
    /// b's residuals: the batch-means error of the coefficients.
    pub batch_errors: Vec<DMatrix<f64>>,
    /// The residuals E (N × n) and `Z (Z'Z)⁻¹` (N × p): row k moves the
    /// coefficients by `e_k (z_k'(Z'Z)⁻¹)`.
    pub residuals: DMatrix<f64>,
    pub leverage: DMatrix<f64>,
    /// `‖E‖/‖ΔX‖` and the column-scaled regressor's 2-norm condition number.
    pub relative_residual: f64,
    pub condition: f64,
}

/// The columns of a regression's blocks, side by side: `Z[r, c]` is read from
/// the block holding column c.
struct Layout<'a> {
    blocks: &'a [(&'a [f64], usize)],
    starts: Vec<usize>,
    cols: usize,
}

impl<'a> Layout<'a> {
    fn new(blocks: &'a [(&'a [f64], usize)]) -> Self {
        let mut starts = Vec::with_capacity(blocks.len());
        let mut acc = 0;
        for &(_, w) in blocks {
            starts.push(acc);
            acc += w;
        }
        Layout { blocks, starts, cols: acc }
    }

    /// Row `r` of Z into `out` (`cols` long), block by block.
    fn row_into(&self, r: usize, out: &mut [f64]) {
        for (&(data, w), &s) in self.blocks.iter().zip(&self.starts) {
            out[s..s + w].copy_from_slice(&data[r * w..(r + 1) * w]);
        }
    }

    /// Writes `Z[r, c]` through `put`, block by block (Z is N × cols).
    fn for_each(&self, nr: usize, put: impl FnMut(usize, usize, f64)) {
        self.for_each_of(0..nr, put)
    }

    /// [`Layout::for_each`] of rows `range`, `put` given the row less `range.start`.
    fn for_each_of(&self, range: std::ops::Range<usize>, mut put: impl FnMut(usize, usize, f64)) {
        for (&(data, w), &s) in self.blocks.iter().zip(&self.starts) {
            for c in 0..w {
                for r in range.clone() {
                    put(r - range.start, s + c, data[r * w + c]);
                }
            }
        }
    }

    /// The coefficients (n × cols) split per block.
    fn split(&self, coef: &DMatrix<f64>) -> Vec<DMatrix<f64>> {
        let n = coef.nrows();
        self.blocks.iter().zip(&self.starts).map(|(&(_, w), &s)| coef.view((0, s), (n, w)).clone_owned()).collect()
    }
}

/// The blocked Householder QR of the column-scaled `[Z ΔX]`, its top rows: `R₁` and `Qᵀ ΔX`. A QR's
/// first columns do not depend on the later ones, so the least squares of any leading blocks of Z is
/// read from it: the fits of drift orders 0..=d share the factorization of order d's blocks.
#[derive(Clone)]
pub(crate) struct PairFactor {
    /// Z's columns, their scales, and ΔX (N × n).
    cols: usize,
    scales: Vec<f64>,
    dx: Mat<f64>,
    /// The top `min(N, cols + n)` rows of the factored `[Z ΔX]`.
    top: Mat<f64>,
}

impl PairFactor {
    /// `None` when the rows are fewer than Z's columns.
    pub(crate) fn new(n: usize, x: &[f64], blocks: &[(&[f64], usize)]) -> Option<Self> {
        let layout = Layout::new(blocks);
        let cols = layout.cols;
        let nr = x.len() / n - 1;
        if nr < cols {
            return None;
        }
        // One blocked Householder QR, then (per fit) the pivoted QR of the small R₁: R₁'s columns have
        // Z's norms, so its pivots and rank decision are Z's, without a pivoted QR of the tall Z (at 10 000
        // rows a fifth of learning's time, n = 20).
        let mut aug = stacked(&layout, n, x, 0..nr, None);
        let scales = normalize_leading_columns(&mut aug, cols);
        Some(PairFactor { cols, scales, dx: increments(n, x, nr), top: thin_r(aug) })
    }
}

/// `x(t_{k+1}) − x(t_k)` of the first `rows` rows (rows × n).
fn increments(n: usize, x: &[f64], rows: usize) -> Mat<f64> {
    Mat::<f64>::from_fn(rows, n, |r, i| x[(r + 1) * n + i] - x[r * n + i])
}

/// `[Z ΔX]` of rows `range`, below the rows of `head` when given.
fn stacked(
    layout: &Layout<'_>,
    n: usize,
    x: &[f64],
    range: std::ops::Range<usize>,
    head: Option<&Mat<f64>>,
) -> Mat<f64> {
    let cols = layout.cols;
    let held = head.map_or(0, |h| h.nrows());
    let mut aug = Mat::<f64>::zeros(held + range.len(), cols + n);
    if let Some(head) = head {
        aug.get_mut(..held, ..).copy_from(head);
    }
    layout.for_each_of(range.clone(), |r, c, v| aug[(held + r, c)] = v);
    for i in 0..n {
        for r in range.clone() {
            aug[(held + r - range.start, cols + i)] = x[(r + 1) * n + i] - x[r * n + i];
        }
    }
    aug
}

/// The factorization of `[Z ΔX]` over a growing prefix of the rows: each [`GrowingFactor::extend`]
/// factors the last triangle stacked on the new rows only, so every row is factored once (the drift
/// rates' doubling windows had factored each row twice). Unscaled: Householder QR is backward stable
/// column by column, and the column scaling `D` of a fit only scales its triangle, `QR(Z D) = Q (R D)`.
pub(crate) struct GrowingFactor {
    rows: usize,
    top: Option<Mat<f64>>,
}

impl GrowingFactor {
    pub(crate) fn new() -> Self {
        GrowingFactor { rows: 0, top: None }
    }

    /// The [`PairFactor`] of the first `upto` rows of `blocks` (all the rows' blocks, N × w_j), `x`
    /// their states; `None` while the rows are fewer than the columns.
    pub(crate) fn extend(
        &mut self,
        n: usize,
        x: &[f64],
        blocks: &[(&[f64], usize)],
        upto: usize,
    ) -> Option<PairFactor> {
        let layout = Layout::new(blocks);
        let cols = layout.cols;
        if upto < cols || upto < self.rows {
            return None;
        }
        let top = thin_r(stacked(&layout, n, x, self.rows..upto, self.top.as_ref()));
        // Z's column norms are its triangle's.
        let scales: Vec<f64> = (0..cols)
            .map(|c| {
                let norm = (0..=c.min(top.nrows() - 1)).map(|i| top[(i, c)] * top[(i, c)]).sum::<f64>().sqrt();
                if norm > 0.0 && norm.is_finite() {
                    norm
                } else {
                    1.0
                }
            })
            .collect();
        let mut scaled = top.clone();
        for (c, &scale) in scales.iter().enumerate() {
            for i in 0..scaled.nrows() {
                scaled[(i, c)] /= scale;
            }
        }
        (self.rows, self.top) = (upto, Some(top));
        Some(PairFactor { cols, scales, dx: increments(n, x, upto), top: scaled })
    }
}

/// The least squares of `ΔX = Z Cᵀ` for the leading blocks of a [`PairFactor`], by the column-pivoted
/// QR `R₁ Π = Q₂ R` of its triangle; `None` when Z is numerically rank deficient (pivot ratio at or below
/// max(N, p)·ε).
struct ScaledFit<'a> {
    layout: Layout<'a>,
    factor: std::borrow::Cow<'a, PairFactor>,
    /// The raw coefficients (n × p) and the QR's triangle.
    coef: DMatrix<f64>,
    triangle: Triangle,
}

impl<'a> ScaledFit<'a> {
    fn new(n: usize, x: &[f64], blocks: &'a [(&'a [f64], usize)]) -> Option<Self> {
        let factor = PairFactor::new(n, x, blocks)?;
        Self::of(std::borrow::Cow::Owned(factor), blocks)
    }

    /// The fit of `blocks`, the leading blocks of `factor`'s.
    fn of(factor: std::borrow::Cow<'a, PairFactor>, blocks: &'a [(&'a [f64], usize)]) -> Option<Self> {
        let layout = Layout::new(blocks);
        let (cols, n, nr) = (layout.cols, factor.dx.ncols(), factor.dx.nrows());
        assert!(cols <= factor.cols, "the blocks lead the factor's");
        let qr = factor.top.get(..cols, ..cols).to_owned().col_piv_qr();
        let (dmax, dmin) = pivot_range((0..cols).map(|i| qr.R()[(i, i)]));
        if !(dmax > 0.0 && dmin > nr.max(cols) as f64 * f64::EPSILON * dmax) {
            crate::simd::clear_upper_state();
            return None;
        }
        // cols × n: row c is the coefficient of column c.
        let sol = qr.solve_lstsq(factor.top.get(..cols, factor.cols..factor.cols + n));
        let triangle = Triangle::of(&qr, cols);
        crate::simd::clear_upper_state();
        let coef = DMatrix::from_fn(n, cols, |i, c| sol[(c, i)] / factor.scales[c]);
        Some(ScaledFit { layout, factor, coef, triangle })
    }

    fn scales(&self) -> &[f64] {
        &self.factor.scales[..self.layout.cols]
    }
}

/// A pair regression's coefficients with what their i.i.d. standard errors
/// need, in O(p²) memory beyond the rows.
pub(crate) struct LeanRegression {
    /// `C_j` per block, n × w_j.
    pub coefficients: Vec<DMatrix<f64>>,
    /// `(Z'Z)⁻¹` of the raw regressors, p × p.
    pub gram_inverse: DMatrix<f64>,
    /// The residuals' covariance `E'E/(N − p)`, n × n.
    pub sigma: DMatrix<f64>,
    /// `‖E‖/‖ΔX‖` and the column-scaled regressor's 2-norm condition number.
    pub relative_residual: f64,
    pub condition: f64,
}

/// [`regress`]'s coefficients, `(Z'Z)⁻¹`, residual covariance, relative
/// residual and condition without its N-row copies (for the drift rates,
/// which need no batch means): `(Z'Z)⁻¹ = Π R⁻¹R⁻ᵀ Πᵀ` from the pivoted QR
/// `Z Π = Q R` of the column-scaled regressor, κ from R's singular values
/// (Z's), and the residuals accumulated row by row.
#[cfg(test)]
pub(crate) fn regress_lean(n: usize, x: &[f64], blocks: &[(&[f64], usize)]) -> Option<LeanRegression> {
    lean_of(ScaledFit::new(n, x, blocks)?)
}

/// [`regress_lean`] of the leading `blocks` of `factor`.
pub(crate) fn regress_lean_with(factor: &PairFactor, blocks: &[(&[f64], usize)]) -> Option<LeanRegression> {
    lean_of(ScaledFit::of(std::borrow::Cow::Borrowed(factor), blocks)?)
}

fn lean_of(fit: ScaledFit<'_>) -> Option<LeanRegression> {
    let n = fit.factor.dx.ncols();
    let (cols, nr, coef) = (fit.layout.cols, fit.factor.dx.nrows(), &fit.coef);
    let gram_inverse = fit.triangle.gram_inverse(fit.scales())?;
    let condition = fit.triangle.condition();
    let (mut sigma, mut e2, mut d2) = (DMatrix::<f64>::zeros(n, n), 0.0, 0.0);
    let (mut e, mut z) = (vec![0.0; n], vec![0.0; cols]);
    for row in 0..nr {
        fit.layout.row_into(row, &mut z);
        for (i, ei) in e.iter_mut().enumerate() {
            let d = fit.factor.dx[(row, i)];
            *ei = d - (0..cols).map(|c| coef[(i, c)] * z[c]).sum::<f64>();
            d2 += d * d;
        }
        for a in 0..n {
            e2 += e[a] * e[a];
            for b in 0..n {
                sigma[(a, b)] += e[a] * e[b];
            }
        }
    }
    sigma /= (nr - cols).max(1) as f64;
    Some(LeanRegression {
        coefficients: fit.layout.split(coef),
        gram_inverse,
        sigma,
        relative_residual: e2.sqrt() / d2.sqrt().max(f64::MIN_POSITIVE),
        condition,
    })
}

/// [`regress_increments`] with the residual covariance, `(Z'Z)⁻¹` and the
/// coefficients' batch-means errors over `batches` contiguous batches (none
/// when 0).
pub(crate) fn regress(n: usize, x: &[f64], blocks: &[(&[f64], usize)], batches: usize) -> Option<Regression> {
    regression_of(ScaledFit::new(n, x, blocks)?, batches)
}

/// [`regress`] of the leading `blocks` of `factor`.
pub(crate) fn regress_with(factor: &PairFactor, blocks: &[(&[f64], usize)], batches: usize) -> Option<Regression> {
    regression_of(ScaledFit::of(std::borrow::Cow::Borrowed(factor), blocks)?, batches)
}

fn regression_of(fit: ScaledFit<'_>, batches: usize) -> Option<Regression> {
    let n = fit.factor.dx.ncols();
    let (cols, nr, coef, scales, dx) =
        (fit.layout.cols, fit.factor.dx.nrows(), &fit.coef, fit.scales(), &fit.factor.dx);
    let coefficients = fit.layout.split(coef);
    if batches == 0 {
        let empty = DMatrix::zeros(0, 0);
        return Some(Regression {
            coefficients,
            gram_inverse: empty.clone(),
            sigma: empty.clone(),
            batch_errors: Vec::new(),
            residuals: empty.clone(),
            leverage: empty,
            relative_residual: f64::NAN,
            condition: f64::NAN,
        });
    }
    // Residuals E (N × n) and (Z'Z)⁻¹ of the raw regressors.
    let mut zraw = DMatrix::<f64>::zeros(nr, cols);
    fit.layout.for_each(nr, |r, c, v| zraw[(r, c)] = v);
    let dxm = DMatrix::from_fn(nr, n, |r, i| dx[(r, i)]);
    let resid = &dxm - &zraw * coef.transpose();
    let gram_inverse = fit.triangle.gram_inverse(scales)?;
    let dof = (nr - cols).max(1) as f64;
    let sigma = resid.transpose() * &resid / dof;
    let batches = batches.clamp(1, nr);
    let batch_errors = (0..batches)
        .map(|b| {
            let (lo, hi) = (b * nr / batches, (b + 1) * nr / batches);
            let zb = zraw.rows(lo, hi - lo);
            let eb = resid.rows(lo, hi - lo);
            eb.transpose() * zb * &gram_inverse
        })
        .collect();
    let relative_residual = resid.norm() / dxm.norm().max(f64::MIN_POSITIVE);
    let leverage = &zraw * &gram_inverse;
    Some(Regression {
        coefficients,
        gram_inverse,
        sigma,
        batch_errors,
        residuals: resid,
        leverage,
        relative_residual,
        condition: fit.triangle.condition(),
    })
}

#[cfg(test)]
mod lean_tests {
    use super::*;

    /// The lean statistics are the full regression's (to rounding), on a random ill-scaled regressor.
    #[test]
    fn lean_regression_matches_the_full_one() {
        let (n, nr) = (2usize, 300usize);
        let mut rand = crate::learn::uniform(12345);
        let a: Vec<f64> = (0..nr * 3).map(|k| rand() * if k % 3 == 2 { 1e-3 } else { 1.0 }).collect();
        let b: Vec<f64> = (0..nr * 2).map(|k| rand() * if k % 2 == 0 { 50.0 } else { 1.0 }).collect();
        let x: Vec<f64> = (0..(nr + 1) * n).map(|_| rand()).collect();
        let blocks: [(&[f64], usize); 2] = [(&a, 3), (&b, 2)];
        let full = regress(n, &x, &blocks, 1).unwrap();
        let lean = regress_lean(n, &x, &blocks).unwrap();
        let rel = |p: &DMatrix<f64>, q: &DMatrix<f64>| (p - q).abs().max() / q.abs().max();
        for (p, q) in lean.coefficients.iter().zip(&full.coefficients) {
            assert!(rel(p, q) < 1e-12);
        }
        assert!(rel(&lean.gram_inverse, &full.gram_inverse) < 1e-9, "{}", rel(&lean.gram_inverse, &full.gram_inverse));
        // Both read the pivoted QR's triangle: against (Z'Z)⁻¹ of the raw columns by nalgebra's unpivoted QR
        // (which catches a wrong permutation or scaling), and κ against Z's own singular values.
        let z = DMatrix::from_fn(nr, 5, |r, c| if c < 3 { a[r * 3 + c] } else { b[r * 2 + c - 3] });
        let rinv = z.clone().qr().r().solve_upper_triangular(&DMatrix::identity(5, 5)).unwrap();
        let direct = &rinv * rinv.transpose();
        assert!(rel(&lean.gram_inverse, &direct) < 1e-9, "{}", rel(&lean.gram_inverse, &direct));
        let norms: Vec<f64> = (0..5).map(|c| z.column(c).norm()).collect();
        let scaled = DMatrix::from_fn(nr, 5, |r, c| z[(r, c)] / norms[c]);
        let sv = scaled.singular_values();
        assert!((lean.condition / (sv.max() / sv.min()) - 1.0).abs() < 1e-8);
        assert!(rel(&lean.sigma, &full.sigma) < 1e-9);
        assert!((lean.relative_residual / full.relative_residual - 1.0).abs() < 1e-9);
        assert!((lean.condition / full.condition - 1.0).abs() < 1e-8);
    }

    /// A fit of leading blocks read from a wider factorization is the fit of those blocks alone (to
    /// rounding): coefficients, (Z'Z)⁻¹, residual covariance, batch errors, residual and condition.
    #[test]
    fn a_shared_factor_fits_its_leading_blocks() {
        let (n, nr) = (2usize, 400usize);
        let mut rand = crate::learn::uniform(777);
        let a: Vec<f64> = (0..nr * 3).map(|_| rand()).collect();
        let b: Vec<f64> = (0..nr * 2).map(|k| rand() * if k % 2 == 0 { 30.0 } else { 1.0 }).collect();
        let c: Vec<f64> = (0..nr * 3).map(|_| rand() * 1e-2).collect();
        let x: Vec<f64> = (0..(nr + 1) * n).map(|_| rand()).collect();
        let wide: [(&[f64], usize); 3] = [(&a, 3), (&b, 2), (&c, 3)];
        let factor = PairFactor::new(n, &x, &wide).unwrap();
        let rel = |p: &DMatrix<f64>, q: &DMatrix<f64>| (p - q).abs().max() / q.abs().max();
        for lead in 1..=3 {
            let alone = regress(n, &x, &wide[..lead], 4).unwrap();
            let shared = regress_with(&factor, &wide[..lead], 4).unwrap();
            for (p, q) in shared.coefficients.iter().zip(&alone.coefficients) {
                assert!(rel(p, q) < 1e-12, "{lead} blocks: {}", rel(p, q));
            }
            assert!(rel(&shared.gram_inverse, &alone.gram_inverse) < 1e-10);
            assert!(rel(&shared.sigma, &alone.sigma) < 1e-10);
            for (p, q) in shared.batch_errors.iter().zip(&alone.batch_errors) {
                assert!(rel(p, q) < 1e-10);
            }
            assert!((shared.relative_residual / alone.relative_residual - 1.0).abs() < 1e-10);
            assert!((shared.condition / alone.condition - 1.0).abs() < 1e-10);
            let lean = regress_lean_with(&factor, &wide[..lead]).unwrap();
            assert!(rel(&lean.coefficients[0], &alone.coefficients[0]) < 1e-12);
        }
        // A growing factorization's prefixes are the prefixes' own fits (to rounding).
        let mut growing = GrowingFactor::new();
        assert!(growing.extend(n, &x, &wide, 5).is_none(), "fewer rows than columns");
        for upto in [40usize, 100, 250, 400] {
            let factor = growing.extend(n, &x, &wide, upto).unwrap();
            let prefix: Vec<(&[f64], usize)> = wide.iter().map(|&(d, w)| (&d[..upto * w], w)).collect();
            let alone = regress(n, &x[..(upto + 1) * n], &prefix, 4).unwrap();
            let grown = regress_with(&factor, &prefix, 4).unwrap();
            for (p, q) in grown.coefficients.iter().zip(&alone.coefficients) {
                assert!(rel(p, q) < 1e-11, "{upto} rows: {}", rel(p, q));
            }
            assert!(rel(&grown.sigma, &alone.sigma) < 1e-10);
            assert!((grown.condition / alone.condition - 1.0).abs() < 1e-10);
        }
    }
}
