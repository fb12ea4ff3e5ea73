//! The fixed data of policy iteration, factored once.
//!
//! Each iteration's regressor and right-hand side are linear in the data
//! `W = [Ixx, Ixu, (Sxx_j, Sxu_j)_j, w∘δxx]` (w = 1 on the diagonal of P, 2
//! off it; the drift blocks S_j = ∫ s^j (·) only with a drift model of order
//! d >= j): `Θ_k = W D_k` and `Γ_k = W g_k`.
//! With the thin QR `W = Q R`, `min‖Θ_k z − Γ_k‖ = min‖R D_k z − R g_k‖`,
//! so one QR of the tall data serves every iteration and each solve costs
//! nothing per row. The leading block of R is the factor of the normalized
//! `[Ixx, Ixu, (Sxx_j, Sxu_j)_j]`, which also gives the rank test.
//!
//! With instruments Z (one per unknown: the exactly identified IV fit of
//! noisy rows, see `explore::samples`), the fit solves `Z'(Θ_k z − Γ_k) = 0`.
//! With the thin QR `Z = Q_Z R_Z` that is `M D_k z = M g_k` for
//! `M = Q_Z' W`, so M takes the place of R: the same compressed solve, and
//! `(Θ'Θ)⁻¹` of the compressed system is the IV covariance's
//! `(Z'X)⁻¹ Z'Z (X'Z)⁻¹`.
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
    /// Drift order d: A(s), B(s) polynomials of degree d across the window.
    order: usize,
    /// The thin R factor of the column-normalized W, or `Q_Z' W` with instruments.
    r_w: Mat<f64>,
    /// The column norms of W.
    scales: Vec<f64>,
    /// `Q_Z` (N × unknowns) of the normalized instruments, if any.
    q_z: Option<Mat<f64>>,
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

/// Column offsets of the blocks of W: Ixx, Ixu, then (Sxx_j, Sxu_j) for each
/// drift order j = 1..=d, then δxx.
#[derive(Clone, Copy)]
struct Offsets {
    nv: usize,
    nm: usize,
    order: usize,
}

impl Offsets {
    fn new(n: usize, m: usize, order: usize) -> Self {
        Offsets { nv: vech_len(n), nm: n * m, order }
    }

    const XX: usize = 0;

    fn xu(&self) -> usize {
        self.nv
    }

    /// Sxx_j and Sxu_j of drift order j >= 1.
    fn sxx(&self, j: usize) -> usize {
        j * (self.nv + self.nm)
    }

    fn sxu(&self, j: usize) -> usize {
        self.sxx(j) + self.nv
    }

    fn dxx(&self) -> usize {
        (self.order + 1) * (self.nv + self.nm)
    }

    fn end(&self) -> usize {
        self.dxx() + self.nv
    }
}

/// Entry `c` (< `off.dxx()`) of row `row` of the raw instrument matrix Z.
fn z_entry(data: &Regressors<'_>, off: &Offsets, row: usize, c: usize) -> f64 {
    let z = data.instruments.as_ref().expect("instruments are present");
    let (nv, nm) = (off.nv, off.nm);
    let (j, within) = (c / (nv + nm), c % (nv + nm));
    let (xx, xu) = if j == 0 {
        (z.ixx, z.ixu)
    } else {
        let d = z.drift[j - 1].expect("instrument drift blocks up to the order in use");
        (d.sxx, d.sxu)
    };
    if within < nv {
        xx[row * nv + within]
    } else {
        xu[row * nm + (within - nv)]
    }
}

/// Entry `c` of row `row` of the raw W.
fn w_entry(data: &Regressors<'_>, off: &Offsets, row: usize, c: usize) -> f64 {
    let (n, nv, nm) = (data.n(), off.nv, off.nm);
    let block = off.nv + off.nm;
    if c >= off.dxx() {
        let idx = c - off.dxx();
        return vech_weight(n, idx) * data.dxx[row * nv + idx];
    }
    let (j, within) = (c / block, c % block);
    let (xx, xu) = if j == 0 {
        (data.integrals.ixx, data.integrals.ixu)
    } else {
        let d = data.drift[j - 1].expect("drift blocks up to the order in use");
        (d.sxx, d.sxu)
    };
    if within < nv {
        xx[row * nv + within]
    } else {
        xu[row * nm + (within - nv)]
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

/// Adds to D the columns of the unknown Y's entries (from `first_col`) of
/// `−2∫(u + K_k x)' M Y x`: `(M, Y) = (R, K_{k+1})` over the blocks (Ixu,
/// Ixx), or `(I, L_j)` over (Sxu_j, Sxx_j). `weight_k` is `M K_k`.
fn cross(
    d: &mut Mat<f64>,
    (n, m): (usize, usize),
    (xu, xx): (usize, usize),
    first_col: usize,
    weight: &DMatrix<f64>,
    weight_k: &DMatrix<f64>,
) {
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
}

impl FactoredData {
    /// Factors the data; with instruments, fails with the instruments' rank
    /// when they cannot identify every unknown.
    pub(super) fn new(data: &Regressors<'_>, rtol: f64) -> Result<Self> {
        let (n, m) = (data.n(), data.m());
        let off = Offsets::new(n, m, data.drift_order());
        let mut w = Mat::<f64>::from_fn(data.rows(), off.end(), |row, c| w_entry(data, &off, row, c));
        let scales = normalize_columns(&mut w);
        let order = data.drift_order();
        let (r_w, q_z) = if data.instruments.is_some() {
            let mut z = Mat::<f64>::from_fn(data.rows(), off.dxx(), |row, c| z_entry(data, &off, row, c));
            normalize_columns(&mut z);
            let (r_z, householder) = super::thin_qr(z);
            let (rank, _) = rank_of(r_z.as_ref(), rtol)?;
            if rank < off.dxx() {
                crate::simd::clear_upper_state();
                return Err(crate::error::SprlError::RankDeficient {
                    rank,
                    needed: off.dxx(),
                    rows: data.rows(),
                    rtol,
                    regressor: crate::error::Regressor::PolicyIteration,
                    unexcited: None,
                });
            }
            let q_z = householder.thin_q();
            (q_z.transpose() * &w, Some(q_z))
        } else {
            (super::thin_r(w), None)
        };
        crate::simd::clear_upper_state();
        Ok(FactoredData { n, m, order, r_w, scales, q_z })
    }

    /// The number of unknowns of one solve.
    pub(super) fn unknowns(&self) -> usize {
        unknowns(self.n, self.m) * (1 + self.order)
    }

    /// Rank of the normalized `[Ixx, Ixu, (Sxx_j, Sxu_j)_j]` at `rtol`, and its singular values.
    pub(super) fn excitation_rank(&self, rtol: f64) -> Result<(usize, Vec<f64>)> {
        let k = self.unknowns();
        rank_of(self.r_w.as_ref().submatrix(0, 0, k, k), rtol)
    }

    /// Whether the normalized `[Ixx, Ixu, (Sxx_j, Sxu_j)_j]` surely has full rank at
    /// `rtol`, without its singular values: for its triangular factor R,
    /// `σ_max/σ_min ≤ ‖R‖_F ‖R⁻¹‖_F`, and R⁻¹ (one triangular solve) costs a small
    /// fraction of an SVD at hundreds of unknowns. `false` decides nothing; with
    /// instruments the leading block is not triangular, so it is never taken.
    pub(super) fn surely_full_rank(&self, rtol: f64) -> bool {
        if self.q_z.is_some() {
            return false;
        }
        let k = self.unknowns();
        let lead = self.r_w.as_ref().submatrix(0, 0, k, k);
        if !(0..k).all(|i| lead[(i, i)].abs() > 0.0) {
            return false;
        }
        let mut inverse = Mat::<f64>::identity(k, k);
        faer::linalg::triangular_solve::solve_upper_triangular_in_place(lead, inverse.as_mut(), faer::Par::Seq);
        let bound = lead.norm_l2() * inverse.norm_l2();
        crate::simd::clear_upper_state();
        // Half the tolerance: room for the rounding of R⁻¹ (relative κε, below 1e-3 where it decides).
        bound.is_finite() && bound * rtol < 0.5
    }

    /// The compressed system `(R D_k, R g_k)` of the iteration with gain K_k.
    ///
    /// Without drift: `δ(x'P x) − 2∫(u + K_k x)' R K_{k+1} x dt = −∫x'(Q + K_k'RK_k)x dt`
    /// in the unknowns `z = [vech P_k; vec K_{k+1}]` (K row-major).
    ///
    /// With a drift of order d, for `A(s) = Σ_j s^j A_j`, `B(s) = Σ_j s^j B_j`
    /// across the window (s the time since its start), `d(x'Px)/ds` gains
    /// `Σ_{j>=1} s^j (x'N_j x + 2 (u + K_k x)' L_j x)` with
    /// `N_j = A_j'P + PA_j − K_k'B_j'P − PB_jK_k` and `L_j = B_j'P`. Kleinman's
    /// step at the frozen pair `(A_0, B_0)` then holds row by row with the
    /// unknowns `z = [vech P_k; vec K_{k+1}; (vech N_j; vec L_j)_j]`: the
    /// iteration converges to the ARE gain at the window's start, with an
    /// O(s^(d+1)) remainder instead of the O(s) drift bias.
    pub(super) fn system(&self, q: &DMatrix<f64>, r: &DMatrix<f64>, k: &DMatrix<f64>) -> System {
        let (n, m) = (self.n, self.m);
        let off = Offsets::new(n, m, self.order);
        let (nv, nm) = (off.nv, off.nm);
        let mut d = Mat::<f64>::zeros(off.end(), self.unknowns());
        let mut g = Mat::<f64>::zeros(off.end(), 1);
        let rk = r * k; // m × n
        let qk = q + k.transpose() * &rk;
        for idx in 0..nv {
            d[(off.dxx() + idx, idx)] = 1.0;
            let (i, j) = vech_pair(n, idx);
            g[(Offsets::XX + idx, 0)] = -vech_weight(n, idx) * qk[(i, j)];
        }
        cross(&mut d, (n, m), (off.xu(), Offsets::XX), nv, r, &rk);
        let identity = DMatrix::identity(m, m);
        for j in 1..=self.order {
            // Unknowns of order j: vech N_j then L_j, after the (j-1)'th block.
            let first = j * (nv + nm);
            cross(&mut d, (n, m), (off.sxu(j), off.sxx(j)), first + nv, &identity, k);
            for idx in 0..nv {
                d[(off.sxx(j) + idx, first + idx)] = -vech_weight(n, idx);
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

    /// The rows' residuals `e_k = w_k · c` for `c = D z − g` (w_k the raw
    /// rows of W) and, for each of `batches` contiguous batches of rows, the
    /// vector v_b whose `D' v_b` is the batch's score: `Σ_{k∈b} w_k e_k` for
    /// least squares, `diag(scales) M' Σ_{k∈b} q_k e_k` with instruments
    /// (q_k the rows of Q_Z). Also `‖W g‖`, the scale of the residual.
    pub(super) fn batch_moments(&self, data: &Regressors<'_>, c: &[f64], g: &[f64], batches: usize) -> Moments {
        let off = Offsets::new(self.n, self.m, self.order);
        let rows = data.rows();
        let batches = batches.clamp(1, rows.max(1));
        let mut row_buf = vec![0.0; off.end()];
        let (mut residual2, mut scale2) = (0.0, 0.0);
        let width = self.q_z.as_ref().map_or(off.end(), |q| q.ncols());
        // Instruments: Σ_k (u_k u_k' + u_k u_{k+1}' + u_{k+1} u_k') of u_k = q_k e_k: the long-run
        // variance of an MA(1) sum (the truncated kernel at lag 1). Neighbouring rows share the ramp
        // between them with opposite signs, and no row shares a sample with the row after next, so the
        // noise is MA(1) exactly; Bartlett's weight ½ kept half the negative covariance and made the
        // standard errors 10x too large (the variances are clamped at 0 where the sum is not PSD).
        let mut lag1 = self.q_z.as_ref().map(|_| Mat::<f64>::zeros(width, width));
        let mut previous: Option<Vec<f64>> = None;
        let mut per_batch = Vec::with_capacity(batches);
        for b in 0..batches {
            let mut v = vec![0.0; width];
            for row in b * rows / batches..(b + 1) * rows / batches {
                for (col, w) in row_buf.iter_mut().enumerate() {
                    *w = w_entry(data, &off, row, col);
                }
                let e = crate::linalg::dot(&row_buf, c);
                let eg = crate::linalg::dot(&row_buf, g);
                residual2 += e * e;
                scale2 += eg * eg;
                match (&self.q_z, lag1.as_mut()) {
                    (Some(q), Some(s)) => {
                        let u: Vec<f64> = (0..width).map(|i| q[(row, i)] * e).collect();
                        for i in 0..width {
                            v[i] += u[i];
                            for j in 0..width {
                                let cross = previous.as_ref().map_or(0.0, |p| p[i] * u[j] + u[i] * p[j]);
                                s[(i, j)] += u[i] * u[j] + cross;
                            }
                        }
                        previous = Some(u);
                    }
                    _ => v.iter_mut().zip(&row_buf).for_each(|(vi, w)| *vi += w * e),
                }
            }
            per_batch.push(self.to_columns(v));
        }
        // The lag-1 sum mapped to W's columns: diag(s) M' S M diag(s).
        let lag1 = lag1.map(|s| {
            let ms = &s * &self.r_w;
            let full = self.r_w.transpose() * &ms;
            Mat::<f64>::from_fn(off.end(), off.end(), |i, j| self.scales[i] * full[(i, j)] * self.scales[j])
        });
        Moments { per_batch, residual: residual2.sqrt(), scale: scale2.sqrt(), lag1 }
    }

    /// `Σ_k w_k y_k` (least squares) or `diag(scales) M' Σ_k q_k y_k`
    /// (instruments) for per-row values y: the vector v whose
    /// `(Θ'Θ)⁻¹ D' v` is the fit's first-order response to row errors y.
    pub(super) fn score(&self, data: &Regressors<'_>, y: &[f64]) -> Vec<f64> {
        let off = Offsets::new(self.n, self.m, self.order);
        match &self.q_z {
            None => {
                let mut v = vec![0.0; off.end()];
                for (row, &yk) in y.iter().enumerate() {
                    for (col, vc) in v.iter_mut().enumerate() {
                        *vc += w_entry(data, &off, row, col) * yk;
                    }
                }
                v
            }
            Some(q) => {
                let sum: Vec<f64> =
                    (0..q.ncols()).map(|i| y.iter().enumerate().map(|(row, &yk)| q[(row, i)] * yk).sum()).collect();
                self.to_columns(sum)
            }
        }
    }

    /// `(w̃_k − w_k) · c` for each row: how much the refined rows `refined`
    /// change each row's residual for the raw coefficients c = D z − g.
    pub(super) fn row_change(&self, data: &Regressors<'_>, refined: &Regressors<'_>, c: &[f64]) -> Vec<f64> {
        let off = Offsets::new(self.n, self.m, self.order);
        (0..data.rows())
            .map(|row| {
                (0..off.end())
                    .map(|col| (w_entry(refined, &off, row, col) - w_entry(data, &off, row, col)) * c[col])
                    .sum()
            })
            .collect()
    }

    /// A sum of `q_k e_k` (instruments) as the vector of W's columns whose
    /// `D'·` is its score, `diag(scales) M' v`; least-squares sums already are.
    fn to_columns(&self, v: Vec<f64>) -> Vec<f64> {
        match &self.q_z {
            None => v,
            Some(_) => (0..self.r_w.ncols())
                .map(|col| self.scales[col] * (0..v.len()).map(|i| self.r_w[(i, col)] * v[i]).sum::<f64>())
                .collect(),
        }
    }
}

/// What [`FactoredData::batch_moments`] returns.
pub(super) struct Moments {
    pub per_batch: Vec<Vec<f64>>,
    /// `‖W(Dz − g)‖`: the fit's residual over the rows (for IV, the
    /// structural one, not the projected one, which is zero).
    pub residual: f64,
    /// `‖W g‖`.
    pub scale: f64,
    /// With instruments, the rows' scores summed with their lag-1 cross
    /// terms at weight 1, the MA(1) long-run variance (the residuals of neighbouring rows share
    /// the ramp between them, with opposite signs), in W's columns: the
    /// Newey–West (lag 1) middle of the IV covariance, for which the i.i.d.
    /// formula is far too large.
    pub lag1: Option<Mat<f64>>,
}
