//! A learning window: rows in the regulator's own time (forward for the
//! initial regulator, reversed for the terminal one) that start at the
//! endpoint whose regulator is wanted, with the drift blocks measured from
//! that start.
use super::frozen_pair::{regress, regress_increments, regress_with, PairFactor, Regression};
use crate::explore::{DriftBlocks, Rows, MAX_DRIFT_ORDER};
use nalgebra::DMatrix;
use std::cell::OnceCell;

/// The window's rows and `S_j = ∫ s^j (·) dt` per row (j = 1, 2), `s = t − t_0`,
/// each order's blocks computed when first asked for (a frozen fit, or a
/// window's length, needs none).
pub struct Window<'a> {
    pub rows: &'a Rows,
    /// Per order j - 1: Sxx_j, Sxu_j (policy iteration's), apart from Sx_j, Su_j (the pair
    /// regression's, an (n + m) / (n(n+1)/2 + nm) share of the work that certainty equivalence needs alone).
    quadratic_blocks: [OnceCell<[Vec<f64>; 2]>; MAX_DRIFT_ORDER],
    pair_drift_blocks: [OnceCell<[Vec<f64>; 2]>; MAX_DRIFT_ORDER],
    /// The instruments' Sxx_j, Sxu_j, when the rows carry instruments.
    instrument_blocks: [OnceCell<[Vec<f64>; 2]>; MAX_DRIFT_ORDER],
    /// The pair regressions' shared factorization, of drift order `pair_top` (`None`: too few rows).
    pair_factor: OnceCell<Option<PairFactor>>,
    pair_top: usize,
}

/// `S1_k = J_k + c_k I_k` (`order` 1) or `S2_k = J2_k + 2 c_k J_k + c_k² I_k` (2) per row of width `w`,
/// with `c_k = t_k − t_0`.
fn shift(rows: &Rows, [i, j, j2]: [&[f64]; 3], w: usize, order: usize) -> Vec<f64> {
    let w = w.max(1);
    let mut out = Vec::with_capacity(i.len());
    let rows_k = i.chunks_exact(w).zip(j.chunks_exact(w)).zip(j2.chunks_exact(w)).zip(&rows.t);
    for (((ik, jk), j2k), &tk) in rows_k {
        let c = tk - rows.origin;
        out.extend(ik.iter().zip(jk).zip(j2k).map(
            |((&i, &j), &j2)| {
                if order == 1 {
                    j + c * i
                } else {
                    j2 + 2.0 * c * j + c * c * i
                }
            },
        ));
    }
    out
}

impl<'a> Window<'a> {
    /// From each row's own moments, with `c_k = t_k − t_0` measured from the
    /// rows' origin (the regulator's endpoint, so the drift model's pair is the
    /// endpoint's even when the first row starts after it):
    /// `S1_k = J_k + c_k I_k` and `S2_k = J2_k + 2 c_k J_k + c_k² I_k`.
    pub fn new(rows: &'a Rows) -> Self {
        Window {
            rows,
            quadratic_blocks: Default::default(),
            pair_drift_blocks: Default::default(),
            instrument_blocks: Default::default(),
            pair_factor: OnceCell::new(),
            pair_top: 0,
        }
    }

    /// A window whose pair regressions of drift orders up to `top` share one factorization (a fit and
    /// its next order's comparison).
    pub fn nested(rows: &'a Rows, top: usize) -> Self {
        Window { pair_top: top.min(MAX_DRIFT_ORDER), ..Window::new(rows) }
    }

    /// The shared factorization, when it covers drift order `order`.
    fn factor_for(&self, order: usize) -> Option<&PairFactor> {
        if order > self.pair_top {
            return None;
        }
        let factor = self
            .pair_factor
            .get_or_init(|| PairFactor::new(self.rows.n, &self.rows.x, &self.pair_blocks(self.pair_top)));
        factor.as_ref()
    }

    /// Order `j + 1`'s drift blocks of the quadratic regressor, Sxx and Sxu.
    fn quadratic_block(&self, j: usize) -> &[Vec<f64>; 2] {
        self.quadratic_blocks[j].get_or_init(|| {
            let (rows, order) = (self.rows, j + 1);
            let (n, m, nv) = (rows.n, rows.m, crate::linalg::vech_len(rows.n));
            [
                shift(rows, [&rows.ixx, &rows.jxx, &rows.j2xx], nv, order),
                shift(rows, [&rows.ixu, &rows.jxu, &rows.j2xu], n * m, order),
            ]
        })
    }

    /// Order `j + 1`'s drift blocks of the pair regressor, Sx and Su.
    fn pair_drift_block(&self, j: usize) -> &[Vec<f64>; 2] {
        self.pair_drift_blocks[j].get_or_init(|| {
            let (rows, order) = (self.rows, j + 1);
            [
                shift(rows, [&rows.ix, &rows.jx, &rows.j2x], rows.n, order),
                shift(rows, [&rows.iu, &rows.ju, &rows.j2u], rows.m, order),
            ]
        })
    }

    /// Order `j + 1`'s drift blocks of the instruments, when the rows carry them.
    fn instrument_block(&self, j: usize) -> Option<&[Vec<f64>; 2]> {
        let z = self.rows.instruments.as_ref()?;
        Some(self.instrument_blocks[j].get_or_init(|| {
            let (rows, order) = (self.rows, j + 1);
            let (n, m, nv) = (rows.n, rows.m, crate::linalg::vech_len(rows.n));
            [shift(rows, [&z.ixx, &z.jxx, &z.j2xx], nv, order), shift(rows, [&z.ixu, &z.jxu, &z.j2xu], n * m, order)]
        }))
    }

    /// Physical length of the window, from its origin (the endpoint).
    pub fn length(&self) -> f64 {
        self.rows.t.last().copied().unwrap_or(self.rows.origin) - self.rows.origin
    }

    /// The regressor blocks with the drift blocks of orders 1..=`order`.
    pub fn regressors(&self, order: usize) -> crate::explore::Regressors<'_> {
        let mut r = self.rows.regressors();
        for j in 0..order.min(MAX_DRIFT_ORDER) {
            let b = self.quadratic_block(j);
            r.drift[j] = Some(DriftBlocks { sxx: &b[0], sxu: &b[1] });
            if let (Some(z), Some(zb)) = (r.instruments.as_mut(), self.instrument_block(j)) {
                z.drift[j] = Some(DriftBlocks { sxx: &zb[0], sxu: &zb[1] });
            }
        }
        r
    }

    /// The frozen pair `(A_0, B_0)` at the window's start: the least squares of
    /// `x(t_{k+1}) − x(t_k) = Σ_j (A_j ∫s^j x + B_j ∫s^j u)` over j = 0..=`order`
    /// (a drift of that order, which removes the O(window) bias of the frozen
    /// fit). `None` when the data do not identify it.
    pub fn frozen_pair(&self, order: usize) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
        let (n, r) = (self.rows.n, self.rows);
        let blocks = self.pair_blocks(order);
        let mut c = regress_increments(n, &r.x, &blocks)?;
        c.truncate(2);
        let b0 = c.pop()?;
        Some((c.pop()?, b0))
    }

    /// The pair regression's blocks `[∫x, ∫u, (∫s^j x, ∫s^j u)_j]`.
    pub(crate) fn pair_blocks(&self, order: usize) -> Vec<(&[f64], usize)> {
        let (n, m, r) = (self.rows.n, self.rows.m, self.rows);
        let mut blocks = vec![(&r.ix[..], n), (&r.iu[..], m)];
        for j in 0..order.min(MAX_DRIFT_ORDER) {
            let b = self.pair_drift_block(j);
            blocks.extend([(&b[0][..], n), (&b[1][..], m)]);
        }
        blocks
    }

    /// The pair regression at `order` with its error model (residual
    /// covariance, `(Z'Z)⁻¹`, batch-means errors over `batches` batches).
    pub(crate) fn pair_regression(&self, order: usize, batches: usize) -> Option<Regression> {
        let blocks = self.pair_blocks(order);
        match self.factor_for(order) {
            Some(factor) => regress_with(factor, &blocks, batches),
            None => regress(self.rows.n, &self.rows.x, &blocks, batches),
        }
    }
}
