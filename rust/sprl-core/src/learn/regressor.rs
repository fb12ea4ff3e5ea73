//! The fixed data of policy iteration, factored once.
//!
//! Each iteration's regressor and right-hand side are linear in the data
//! `W = [Ixx, Ixu, w∘δxx]` (w = 1 on the diagonal of P, 2 off it):
//! `Θ_k = W D_k` and `Γ_k = W g_k`. With the thin QR `W = Q R`,
//! `min‖Θ_k z − Γ_k‖ = min‖R D_k z − R g_k‖`, so one QR of the tall data
//! serves every iteration and each solve costs nothing per row. The
//! leading block of R is the factor of the normalized `[Ixx, Ixu]`, which
//! also gives the rank test.
use super::excitation::rank_of;
use super::normalize_columns;
use crate::error::Result;
use crate::explore::Regressors;
use crate::linalg::{unknowns, vech_index, vech_len, vech_pair};
use faer::Mat;
use nalgebra::DMatrix;

pub(super) struct FactoredData {
    n: usize,
    m: usize,
    /// The thin R factor of the column-normalized W.
    r_w: Mat<f64>,
    /// The column norms of W.
    scales: Vec<f64>,
}

/// Weight of a vech entry in `x'Px = Σ w_ij P_ij x_i x_j`.
fn vech_weight(n: usize, idx: usize) -> f64 {
    let (i, j) = vech_pair(n, idx);
    if i == j {
        1.0
    } else {
        2.0
    }
}

impl FactoredData {
    /// Column offsets of the Ixx, Ixu and δxx blocks of W.
    fn offsets(&self) -> (usize, usize, usize) {
        let nv = vech_len(self.n);
        (0, nv, unknowns(self.n, self.m))
    }

    pub(super) fn new(data: &Regressors<'_>) -> Self {
        let (n, m, ixx, ixu) = (data.n(), data.m(), data.integrals.ixx, data.integrals.ixu);
        let nv = vech_len(n);
        let (off_xu, off_dxx) = (nv, unknowns(n, m));
        let mut w = Mat::<f64>::from_fn(data.rows(), 2 * nv + n * m, |row, c| {
            if c < off_xu {
                ixx[row * nv + c]
            } else if c < off_dxx {
                ixu[row * n * m + (c - off_xu)]
            } else {
                vech_weight(n, c - off_dxx) * data.dxx[row * nv + (c - off_dxx)]
            }
        });
        let scales = normalize_columns(&mut w);
        let r_w = w.qr().thin_R().to_owned();
        crate::simd::clear_upper_state();
        FactoredData { n, m, r_w, scales }
    }

    /// Rank of the normalized `[Ixx, Ixu]` at `rtol`.
    pub(super) fn excitation_rank(&self, rtol: f64) -> Result<usize> {
        let k = unknowns(self.n, self.m);
        Ok(rank_of(self.r_w.as_ref().submatrix(0, 0, k, k), rtol)?.0)
    }

    /// The compressed system `(R D_k, R g_k)` of the iteration with gain K_k:
    /// `δ(x'P x) − 2∫(u + K_k x)' R K_{k+1} x dt = −∫x'(Q + K_k'RK_k)x dt`
    /// in the unknowns `z = [vech P_k; vec K_{k+1}]` (K row-major).
    pub(super) fn system(&self, q: &DMatrix<f64>, r: &DMatrix<f64>, k: &DMatrix<f64>) -> (Mat<f64>, Mat<f64>) {
        let (n, m) = (self.n, self.m);
        let nv = vech_len(n);
        let (off_xx, off_xu, off_dxx) = self.offsets();
        let cols = self.scales.len();
        let mut d = Mat::<f64>::zeros(cols, unknowns(n, m));
        let mut g = Mat::<f64>::zeros(cols, 1);
        let rk = r * k; // m × n
        let qk = q + k.transpose() * &rk;
        for idx in 0..nv {
            d[(off_dxx + idx, idx)] = 1.0;
            let (i, j) = vech_pair(n, idx);
            g[(off_xx + idx, 0)] = -vech_weight(n, idx) * qk[(i, j)];
        }
        for a in 0..m {
            for b in 0..n {
                let col = nv + a * n + b;
                for c in 0..m {
                    d[(off_xu + b * m + c, col)] -= 2.0 * r[(a, c)];
                }
                for c in 0..n {
                    d[(off_xx + vech_index(n, c, b), col)] -= 2.0 * rk[(a, c)];
                }
            }
        }
        for (row, &sw) in self.scales.iter().enumerate() {
            for col in 0..d.ncols() {
                d[(row, col)] *= sw;
            }
            g[(row, 0)] *= sw;
        }
        (&self.r_w * &d, &self.r_w * &g)
    }
}
