//! The fixed data of policy iteration, factored once.
//!
//! Each iteration's regressor and right-hand side are linear in the data
//! `W = [Ixx, Ixu, w∘δxx, Sxx, Sxu]` (w = 1 on the diagonal of P, 2 off it;
//! the drift blocks S only with drift; stored in the order
//! `[Ixx, Ixu, Sxx, Sxu, w∘δxx]`): `Θ_k = W D_k` and `Γ_k = W g_k`.
//! With the thin QR `W = Q R`, `min‖Θ_k z − Γ_k‖ = min‖R D_k z − R g_k‖`,
//! so one QR of the tall data serves every iteration and each solve costs
//! nothing per row. The leading block of R is the factor of the normalized
//! `[Ixx, Ixu(, Sxx, Sxu)]`, which also gives the rank test.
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
    drift: bool,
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

/// Column offsets of the blocks of W: Ixx, Ixu, Sxx, Sxu, δxx.
#[derive(Clone, Copy)]
struct Offsets {
    xx: usize,
    xu: usize,
    dxx: usize,
    sxx: usize,
    sxu: usize,
    end: usize,
}

impl Offsets {
    fn new(n: usize, m: usize, drift: bool) -> Self {
        let (nv, nm) = (vech_len(n), n * m);
        let dxx = if drift { 2 * (nv + nm) } else { nv + nm };
        Offsets { xx: 0, xu: nv, sxx: nv + nm, sxu: 2 * nv + nm, dxx, end: dxx + nv }
    }
}

/// Entry `c` of row `row` of the raw W.
fn w_entry(data: &Regressors<'_>, off: &Offsets, row: usize, c: usize) -> f64 {
    let (n, nm) = (data.n(), data.n() * data.m());
    let nv = vech_len(n);
    if c < off.xu {
        data.integrals.ixx[row * nv + c]
    } else if c < off.sxx {
        data.integrals.ixu[row * nm + (c - off.xu)]
    } else if c >= off.dxx {
        vech_weight(n, c - off.dxx) * data.dxx[row * nv + (c - off.dxx)]
    } else {
        let d = data.drift.expect("drift blocks lie between Ixu and δxx");
        if c < off.sxu {
            d.sxx[row * nv + (c - off.sxx)]
        } else {
            d.sxu[row * nm + (c - off.sxu)]
        }
    }
}

/// One iteration's least-squares system: `D_k` and `g_k` on the raw data,
/// and the compressed, scaled `(R D_k, R g_k)` that is solved.
pub(super) struct System {
    pub d: Mat<f64>,
    pub g: Mat<f64>,
    pub theta: Mat<f64>,
    pub rhs: Mat<f64>,
}

impl FactoredData {
    pub(super) fn new(data: &Regressors<'_>) -> Self {
        let (n, m) = (data.n(), data.m());
        let off = Offsets::new(n, m, data.drift.is_some());
        let mut w = Mat::<f64>::from_fn(data.rows(), off.end, |row, c| w_entry(data, &off, row, c));
        let scales = normalize_columns(&mut w);
        let r_w = w.qr().thin_R().to_owned();
        crate::simd::clear_upper_state();
        FactoredData { n, m, drift: data.drift.is_some(), r_w, scales }
    }

    /// The number of unknowns of one solve.
    pub(super) fn unknowns(&self) -> usize {
        unknowns(self.n, self.m) * if self.drift { 2 } else { 1 }
    }

    /// Rank of the normalized `[Ixx, Ixu(, Sxx, Sxu)]` at `rtol`, and its singular values.
    pub(super) fn excitation_rank(&self, rtol: f64) -> Result<(usize, Vec<f64>)> {
        let k = self.unknowns();
        rank_of(self.r_w.as_ref().submatrix(0, 0, k, k), rtol)
    }

    /// The compressed system `(R D_k, R g_k)` of the iteration with gain K_k.
    ///
    /// Without drift: `δ(x'P x) − 2∫(u + K_k x)' R K_{k+1} x dt = −∫x'(Q + K_k'RK_k)x dt`
    /// in the unknowns `z = [vech P_k; vec K_{k+1}]` (K row-major).
    ///
    /// With drift, for `A(s) = A_0 + s A_1`, `B(s) = B_0 + s B_1` across the
    /// window (s the time since its start), `d(x'Px)/ds` gains
    /// `s x'N x + 2 s (u + K_k x)' L x` with `N = A_1'P + PA_1 − K_k'B_1'P − PB_1K_k`
    /// and `L = B_1'P`. Kleinman's step at the frozen pair `(A_0, B_0)` then
    /// holds row by row with the unknowns `z = [vech P_k; vec K_{k+1}; vech N; vec L]`:
    /// the iteration converges to the ARE gain at the window's start, with
    /// an O(s²) remainder instead of the O(s) drift bias.
    pub(super) fn system(&self, q: &DMatrix<f64>, r: &DMatrix<f64>, k: &DMatrix<f64>) -> System {
        let (n, m) = (self.n, self.m);
        let (nv, nm) = (vech_len(n), n * m);
        let off = Offsets::new(n, m, self.drift);
        let mut d = Mat::<f64>::zeros(off.end, self.unknowns());
        let mut g = Mat::<f64>::zeros(off.end, 1);
        let rk = r * k; // m × n
        let qk = q + k.transpose() * &rk;
        for idx in 0..nv {
            d[(off.dxx + idx, idx)] = 1.0;
            let (i, j) = vech_pair(n, idx);
            g[(off.xx + idx, 0)] = -vech_weight(n, idx) * qk[(i, j)];
        }
        // -2∫(u + K_k x)' M Y x with (M, Y) = (R, K_{k+1}) over (Ixu, Ixx), or
        // (I, L) over (Sxu, Sxx): the columns of Y's entries.
        let mut cross = |xu: usize, xx: usize, first_col: usize, weight: &DMatrix<f64>, weight_k: &DMatrix<f64>| {
            for a in 0..m {
                for b in 0..n {
                    let col = first_col + a * n + b;
                    for c in 0..m {
                        d[(xu + b * m + c, col)] -= 2.0 * weight[(a, c)];
                    }
                    for c in 0..n {
                        d[(xx + vech_index(n, c, b), col)] -= 2.0 * weight_k[(a, c)];
                    }
                }
            }
        };
        cross(off.xu, off.xx, nv, r, &rk);
        if self.drift {
            cross(off.sxu, off.sxx, 2 * nv + nm, &DMatrix::identity(m, m), k);
            for idx in 0..nv {
                d[(off.sxx + idx, nv + nm + idx)] = -vech_weight(n, idx);
            }
        }
        let (mut ds, mut gs) = (d.clone(), g.clone());
        for (row, &sw) in self.scales.iter().enumerate() {
            for col in 0..ds.ncols() {
                ds[(row, col)] *= sw;
            }
            gs[(row, 0)] *= sw;
        }
        let (theta, rhs) = (&self.r_w * &ds, &self.r_w * &gs);
        System { d, g, theta, rhs }
    }

    /// `Σ_{k∈b} w_k (w_k · c)` for each of `batches` contiguous batches of
    /// rows, w_k the raw rows of W: with `c = D z − g`, `w_k · c` is row k's
    /// residual, and `D' Σ_{k∈b} w_k e_k` the batch's least-squares score.
    pub(super) fn batch_moments(&self, data: &Regressors<'_>, c: &[f64], batches: usize) -> Vec<Vec<f64>> {
        let off = Offsets::new(self.n, self.m, self.drift);
        let rows = data.rows();
        let batches = batches.clamp(1, rows.max(1));
        let mut row_buf = vec![0.0; off.end];
        (0..batches)
            .map(|b| {
                let mut v = vec![0.0; off.end];
                for row in b * rows / batches..(b + 1) * rows / batches {
                    for (col, w) in row_buf.iter_mut().enumerate() {
                        *w = w_entry(data, &off, row, col);
                    }
                    let e = crate::linalg::dot(&row_buf, c);
                    for (vi, w) in v.iter_mut().zip(&row_buf) {
                        *vi += w * e;
                    }
                }
                v
            })
            .collect()
    }
}
