//! A learning window: rows in the regulator's own time (forward for the
//! initial regulator, reversed for the terminal one) that start at the
//! endpoint whose regulator is wanted, with the drift blocks measured from
//! that start.
use super::frozen_pair::regress_increments;
use crate::explore::{DriftBlocks, Rows};
use nalgebra::DMatrix;

/// The window's rows and `S = ∫ s (·) dt` per row, `s = t − t_0`.
pub struct Window<'a> {
    pub rows: &'a Rows,
    sxx: Vec<f64>,
    sxu: Vec<f64>,
    sx: Vec<f64>,
    su: Vec<f64>,
}

impl<'a> Window<'a> {
    /// `S_k = J_k + (t_k − t_0) I_k` from each row's own time-weighted integrals.
    pub fn new(rows: &'a Rows) -> Self {
        let t0 = rows.t.first().copied().unwrap_or(0.0);
        let shift = |j: &[f64], i: &[f64], w: usize| -> Vec<f64> {
            j.chunks_exact(w.max(1))
                .zip(i.chunks_exact(w.max(1)))
                .zip(&rows.t)
                .flat_map(|((jk, ik), &tk)| jk.iter().zip(ik).map(move |(jv, iv)| jv + (tk - t0) * iv))
                .collect()
        };
        let (n, m, nv) = (rows.n, rows.m, crate::linalg::vech_len(rows.n));
        Window {
            rows,
            sxx: shift(&rows.jxx, &rows.ixx, nv),
            sxu: shift(&rows.jxu, &rows.ixu, n * m),
            sx: shift(&rows.jx, &rows.ix, n),
            su: shift(&rows.ju, &rows.iu, m),
        }
    }

    /// Physical length of the window.
    pub fn length(&self) -> f64 {
        self.rows.t.last().copied().unwrap_or(0.0) - self.rows.t.first().copied().unwrap_or(0.0)
    }

    /// The regressor blocks, with the drift blocks when `drift`.
    pub fn regressors(&self, drift: bool) -> crate::explore::Regressors<'_> {
        let mut r = self.rows.regressors();
        if drift {
            r.drift = Some(DriftBlocks { sxx: &self.sxx, sxu: &self.sxu });
        }
        r
    }

    /// The frozen pair `(A_0, B_0)` at the window's start: the least squares of
    /// `x(t_{k+1}) − x(t_k) = A_0 ∫x + B_0 ∫u (+ A_1 ∫s x + B_1 ∫s u)`, the
    /// bracket with drift (which removes its O(window) bias). `None` when the
    /// data do not identify it.
    pub fn frozen_pair(&self, drift: bool) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
        let (n, m, r) = (self.rows.n, self.rows.m, self.rows);
        let mut blocks = vec![(&r.ix[..], n), (&r.iu[..], m)];
        if drift {
            blocks.extend([(&self.sx[..], n), (&self.su[..], m)]);
        }
        let mut c = regress_increments(n, &r.x, &blocks)?;
        c.truncate(2);
        let b0 = c.pop()?;
        Some((c.pop()?, b0))
    }
}
