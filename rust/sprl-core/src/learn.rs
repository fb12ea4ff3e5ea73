//! Off-policy policy iteration (Jiang & Jiang 2012; the paper's
//! eqs. iterationeq1–compacted2) on the n(n+1)/2 distinct entries of P.
use crate::collect::{vech_index, vech_len, Rows};
use crate::error::{check_finite, Result, SprlError};
use crate::plant::dmatrix_check;
use faer::linalg::solvers::SolveLstsq;
use faer::Mat;
use nalgebra::DMatrix;

/// Options of [`policy_iteration`].
#[derive(Debug, Clone, Copy)]
pub struct PiOptions {
    /// Relative stopping test `‖P_k − P_{k−1}‖_F ≤ tol ‖P_k‖_F`. It is raised
    /// to the regressor's rounding floor `100 ε cond` when that is larger, so
    /// it always can fire.
    pub tol: f64,
    /// Largest number of least-squares solves.
    pub max_iter: usize,
    /// Relative singular-value tolerance of the rank test (Assumption 3) on
    /// the column-normalized `[Ixx, Ixu]`.
    pub rank_rtol: f64,
}

impl Default for PiOptions {
    fn default() -> Self {
        PiOptions {
            tol: 1e-10,
            max_iter: 50,
            rank_rtol: DEFAULT_RANK_RTOL,
        }
    }
}

/// Default rank tolerance. RK4 integrals at the default step carry relative
/// errors of about 1e-9 to 1e-8 (one sinusoid in steady state, which excites
/// only 3 of 9 directions for n = 3, shows its "missing" singular values at
/// 3e-9). A normalized singular value below 1e-6 would leave the gain with
/// fewer than about two correct digits, so it does not count toward the rank.
pub const DEFAULT_RANK_RTOL: f64 = 1e-6;

/// What policy iteration learned.
#[derive(Debug, Clone)]
pub struct PiResult {
    /// The last improved gain K_{k+1}, m × n.
    pub k: DMatrix<f64>,
    /// The last evaluated value matrix P_k, n × n, symmetric.
    pub p: DMatrix<f64>,
    /// Least-squares solves performed.
    pub iterations: usize,
    /// Relative change ‖P_k − P_{k−1}‖_F / ‖P_k‖_F after each solve from the second on.
    pub history: Vec<f64>,
    /// rank[Ixx, Ixu] found by the excitation test.
    pub rank: usize,
    /// 2-norm condition number of the final column-scaled regressor.
    pub condition: f64,
    /// The stopping tolerance actually applied.
    pub effective_tol: f64,
}

/// Singular values of the column-normalized excitation matrix `[Ixx, Ixu]`
/// and its numerical rank at `rtol`.
pub fn excitation_rank(rows: &Rows, rtol: f64) -> Result<(usize, Vec<f64>)> {
    let (n, m) = (rows.n, rows.m);
    let nv = vech_len(n);
    let cols = nv + n * m;
    let nr = rows.len();
    if nr == 0 {
        return Ok((0, vec![]));
    }
    let mut x = Mat::<f64>::from_fn(nr, cols, |r, c| {
        if c < nv {
            rows.ixx[r * nv + c]
        } else {
            rows.ixu[r * n * m + (c - nv)]
        }
    });
    normalize_columns(&mut x);
    // The singular values of the small triangular factor are those of the
    // tall matrix, at a fraction of the cost of its SVD.
    let r = if nr > cols { x.qr().thin_R().to_owned() } else { x };
    rank_of(r.as_ref(), rtol)
}

/// Singular values of `a` and its numerical rank at relative tolerance `rtol`.
fn rank_of(a: faer::MatRef<'_, f64>, rtol: f64) -> Result<(usize, Vec<f64>)> {
    let sv = a.singular_values().map_err(|_| SprlError::NonFinite {
        what: "excitation matrix [Ixx, Ixu] (its SVD did not converge)".into(),
    })?;
    crate::simd::clear_upper_state();
    let top = sv.first().copied().unwrap_or(0.0);
    let rank = if top > 0.0 {
        sv.iter().filter(|&&s| s > rtol * top).count()
    } else {
        0
    };
    Ok((rank, sv))
}

/// The frozen pair `(A, B)` that best explains the rows in the least-squares
/// sense: `x(t_{k+1}) − x(t_k) = A ∫x dt + B ∫u dt` for every row k, solved
/// with one column-pivoted faer QR of the column-scaled `Z = [∫x, ∫u]`
/// (N × (n+m)). `x` is (N+1) × n, `ix` N × n and `iu` N × m, row-major.
/// Returns `None` when Z is numerically rank deficient (pivot ratio at or
/// below max(N, n+m)·ε, numpy's `lstsq` default): the data cannot identify
/// the pair.
pub fn frozen_pair(n: usize, m: usize, x: &[f64], ix: &[f64], iu: &[f64]) -> Result<Option<(DMatrix<f64>, DMatrix<f64>)>> {
    if n == 0 || m == 0 || !ix.len().is_multiple_of(n) {
        return Err(SprlError::InvalidArgument {
            what: "frozen pair data".into(),
            reason: "need n >= 1, m >= 1 and whole rows".into(),
        });
    }
    let nr = ix.len() / n;
    crate::error::check_len("x", x, (nr + 1) * n)?;
    crate::error::check_len("iu", iu, nr * m)?;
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
    let rdiag: Vec<f64> = (0..cols).map(|i| qr.R()[(i, i)].abs()).collect();
    let (dmax, dmin) = rdiag.iter().fold((0.0f64, f64::INFINITY), |(a, b), &d| (a.max(d), b.min(d)));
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

/// Inverse of [`vech_index`]: the (i, j), i <= j, of a vech position.
fn vech_pair(n: usize, idx: usize) -> (usize, usize) {
    let mut i = 0;
    let mut start = 0;
    while idx >= start + (n - i) {
        start += n - i;
        i += 1;
    }
    (i, i + (idx - start))
}

/// Scales each column to unit 2-norm and returns the scales (zero columns keep scale 1).
fn normalize_columns(a: &mut Mat<f64>) -> Vec<f64> {
    let mut scales = vec![1.0; a.ncols()];
    for c in 0..a.ncols() {
        let norm = (0..a.nrows()).map(|r| a[(r, c)] * a[(r, c)]).sum::<f64>().sqrt();
        if norm > 0.0 && norm.is_finite() {
            scales[c] = norm;
            for r in 0..a.nrows() {
                a[(r, c)] /= norm;
            }
        }
    }
    scales
}

/// Validates R ≻ 0 (symmetric, Cholesky succeeds).
pub fn check_weight_pd(what: &str, r: &DMatrix<f64>) -> Result<()> {
    let scale = r.abs().max().max(f64::MIN_POSITIVE);
    if (r - r.transpose()).abs().max() > 1e-12 * scale {
        return Err(SprlError::NotPositiveDefinite {
            what: what.into(),
            detail: "it is not symmetric".into(),
        });
    }
    if r.clone().cholesky().is_none() {
        return Err(SprlError::NotPositiveDefinite {
            what: what.into(),
            detail: "its Cholesky factorization failed: an eigenvalue is <= 0".into(),
        });
    }
    Ok(())
}

/// Validates Q = Q' ⪰ 0 up to rounding.
pub fn check_weight_psd(what: &str, q: &DMatrix<f64>) -> Result<()> {
    let scale = q.abs().max().max(f64::MIN_POSITIVE);
    if (q - q.transpose()).abs().max() > 1e-12 * scale {
        return Err(SprlError::InvalidArgument {
            what: what.into(),
            reason: "must be symmetric".into(),
        });
    }
    let ev = q.clone().symmetric_eigenvalues();
    if ev.min() < -1e-12 * scale {
        return Err(SprlError::InvalidArgument {
            what: what.into(),
            reason: format!("must be positive semidefinite; smallest eigenvalue {:.3e}", ev.min()),
        });
    }
    Ok(())
}

/// Runs off-policy policy iteration on recorded rows.
///
/// Each iteration solves, in the least-squares sense over all rows,
/// `δ(x'P_k x) − 2∫(u + K_k x)' R K_{k+1} x dt = −∫x'(Q + K_k'RK_k)x dt`
/// for vech(P_k) and K_{k+1}, with one column-pivoted faer QR of the
/// column-scaled regressor.
pub fn policy_iteration(
    rows: &Rows,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k0: &DMatrix<f64>,
    opts: &PiOptions,
) -> Result<PiResult> {
    let (n, m) = (rows.n, rows.m);
    dmatrix_check("Q", q, n, n)?;
    dmatrix_check("R", r, m, m)?;
    dmatrix_check("K0", k0, m, n)?;
    check_weight_psd("Q", q)?;
    check_weight_pd("R", r)?;
    for (what, v) in [("dxx", &rows.dxx), ("ixx", &rows.ixx), ("ixu", &rows.ixu)] {
        check_finite(what, v)?;
    }
    if !(opts.tol.is_finite() && opts.tol > 0.0) {
        return Err(SprlError::InvalidArgument {
            what: "tol".into(),
            reason: format!("must be finite and > 0, got {}", opts.tol),
        });
    }
    if opts.max_iter < 2 {
        return Err(SprlError::InvalidArgument {
            what: "max_iter".into(),
            reason: "must be >= 2: the stopping test compares two successive P".into(),
        });
    }
    if !(opts.rank_rtol.is_finite() && opts.rank_rtol > 0.0 && opts.rank_rtol < 1.0) {
        return Err(SprlError::InvalidArgument {
            what: "rank_rtol".into(),
            reason: format!("must lie in (0, 1), got {}", opts.rank_rtol),
        });
    }

    let nv = vech_len(n);
    let unknowns = nv + n * m;
    let nr = rows.len();
    if nr < unknowns {
        let (rank, _) = excitation_rank(rows, opts.rank_rtol)?;
        return Err(SprlError::RankDeficient { rank, needed: unknowns, rows: nr, rtol: opts.rank_rtol });
    }

    // One QR of the fixed data W = [Ixx, Ixu, w∘δxx] serves every iteration:
    // Θ_k = W D_k and Γ_k = W g_k, so min‖Θ_k z − Γ_k‖ = min‖R D_k z − R g_k‖
    // with R the (column-scaled) QR factor of W. The per-iteration cost no
    // longer grows with the number of rows. The leading block of R is the
    // factor of the normalized [Ixx, Ixu], so it also gives the rank test.
    let weight = |idx: usize| -> f64 {
        let (i, j) = vech_pair(n, idx);
        if i == j { 1.0 } else { 2.0 }
    };
    // Row offsets of the Ixx, Ixu and δxx blocks in R (columns of W).
    let (off_xx, off_xu, off_dxx) = (0, nv, unknowns);
    let p_cols = 2 * nv + n * m;
    let mut w_mat = Mat::<f64>::from_fn(nr, p_cols, |row, c| {
        if c < off_xu {
            rows.ixx[row * nv + c]
        } else if c < off_dxx {
            rows.ixu[row * n * m + (c - off_xu)]
        } else {
            weight(c - off_dxx) * rows.dxx[row * nv + (c - off_dxx)]
        }
    });
    let w_scales = normalize_columns(&mut w_mat);
    let r_w = w_mat.qr().thin_R().to_owned();
    drop(w_mat);
    crate::simd::clear_upper_state();
    let (rank, _) = rank_of(r_w.as_ref().submatrix(0, 0, unknowns, unknowns), opts.rank_rtol)?;
    if rank < unknowns {
        return Err(SprlError::RankDeficient { rank, needed: unknowns, rows: nr, rtol: opts.rank_rtol });
    }

    let mut k = k0.clone();
    let mut p_prev: Option<DMatrix<f64>> = None;
    let mut history = Vec::new();
    let mut d = Mat::<f64>::zeros(p_cols, unknowns);
    let mut g = Mat::<f64>::zeros(p_cols, 1);
    let mut effective_tol = opts.tol;

    for iteration in 1..=opts.max_iter {
        let rk = r * &k; // m × n
        let qk = q + k.transpose() * &rk;
        d.fill(0.0);
        g.fill(0.0);
        for idx in 0..nv {
            d[(off_dxx + idx, idx)] = 1.0;
            let (i, j) = vech_pair(n, idx);
            g[(off_xx + idx, 0)] = -weight(idx) * qk[(i, j)];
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
        for row in 0..p_cols {
            let sw = w_scales[row];
            for col in 0..unknowns {
                d[(row, col)] *= sw;
            }
            g[(row, 0)] *= sw;
        }
        let theta = &r_w * &d;
        let rhs = &r_w * &g;
        let mut scaled = theta.clone();
        let scales = normalize_columns(&mut scaled);
        let qr = scaled.col_piv_qr();
        let rdiag: Vec<f64> = (0..unknowns).map(|i| qr.R()[(i, i)].abs()).collect();
        let (dmax, dmin) = rdiag
            .iter()
            .fold((0.0f64, f64::INFINITY), |(a, b), &d| (a.max(d), b.min(d)));
        if !(dmax.is_finite() && dmin > 1e-13 * dmax) {
            return Err(SprlError::Divergence {
                iteration,
                reason: format!(
                    "the policy-evaluation regressor is singular (pivoted-QR diagonal ratio {:.1e}): \
                     A - B K_k has eigenvalues mirrored about the imaginary axis",
                    if dmax > 0.0 { dmin / dmax } else { 0.0 }
                ),
            });
        }
        effective_tol = opts.tol.max(100.0 * f64::EPSILON * dmax / dmin);
        let z = qr.solve_lstsq(&rhs);
        crate::simd::clear_upper_state();
        let mut p = DMatrix::<f64>::zeros(n, n);
        let mut idx = 0;
        for i in 0..n {
            for j in i..n {
                let v = z[(idx, 0)] / scales[idx];
                p[(i, j)] = v;
                p[(j, i)] = v;
                idx += 1;
            }
        }
        let mut k_next = DMatrix::<f64>::zeros(m, n);
        for a in 0..m {
            for b in 0..n {
                let c = nv + a * n + b;
                k_next[(a, b)] = z[(c, 0)] / scales[c];
            }
        }
        if !(p.iter().all(|v| v.is_finite()) && k_next.iter().all(|v| v.is_finite())) {
            return Err(SprlError::Divergence {
                iteration,
                reason: "P or K became non-finite".into(),
            });
        }
        let ev = p.clone().symmetric_eigenvalues();
        let pscale = ev.abs().max();
        if ev.min() < -1e-6 * pscale.max(f64::MIN_POSITIVE) {
            return Err(SprlError::Divergence {
                iteration,
                reason: format!(
                    "P_k is not positive semidefinite (eigenvalues from {:.3e} to {:.3e})",
                    ev.min(),
                    ev.max()
                ),
            });
        }
        let converged = if let Some(prev) = &p_prev {
            let change = (&p - prev).norm() / p.norm().max(f64::MIN_POSITIVE);
            history.push(change);
            change <= effective_tol
        } else {
            false
        };
        k = k_next;
        if converged {
            let condition = condition_number(&scaled);
            return Ok(PiResult {
                k,
                p,
                iterations: iteration,
                history,
                rank,
                condition,
                effective_tol,
            });
        }
        p_prev = Some(p);
    }
    Err(SprlError::NoConvergence {
        iterations: opts.max_iter,
        last_change: history.last().copied().unwrap_or(f64::NAN),
        tol: effective_tol,
    })
}

fn condition_number(a: &Mat<f64>) -> f64 {
    let sv = a.singular_values();
    crate::simd::clear_upper_state();
    match sv {
        Ok(sv) if !sv.is_empty() && sv[sv.len() - 1] > 0.0 => sv[0] / sv[sv.len() - 1],
        _ => f64::INFINITY,
    }
}
