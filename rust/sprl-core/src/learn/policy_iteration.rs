//! Off-policy policy iteration: Kleinman's iteration with the Lyapunov
//! equation replaced by a least-squares fit to measured rows.
use super::excitation::{check_rtol, DEFAULT_RANK_RTOL};
use super::regressor::FactoredData;
use super::{normalize_columns, pivot_range, Triangle};
use crate::error::{check_matrix, invalid, Result, SprlError};
use crate::explore::Regressors;
use crate::linalg::vech_len;
use crate::problem::{check_weight_pd, check_weight_psd};
use faer::linalg::solvers::SolveLstsq;
use faer::Mat;
use nalgebra::DMatrix;

/// Default relative stopping tolerance of policy iteration.
pub const DEFAULT_TOL: f64 = 1e-10;

/// Default largest number of least-squares solves.
pub const DEFAULT_MAX_ITER: usize = 50;

/// Options of [`policy_iteration`].
#[derive(Debug, Clone, Copy, PartialEq)]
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
        PiOptions { tol: DEFAULT_TOL, max_iter: DEFAULT_MAX_ITER, rank_rtol: DEFAULT_RANK_RTOL }
    }
}

impl PiOptions {
    /// `tol` finite and > 0, `max_iter >= 2`, `rank_rtol` in (0, 1).
    pub fn validate(&self) -> Result<()> {
        if !(self.tol.is_finite() && self.tol > 0.0) {
            return Err(invalid("tol", format!("must be finite and > 0, got {}", self.tol)));
        }
        if self.max_iter < 2 {
            return Err(invalid("max_iter", "must be >= 2: the stopping test compares two successive P"));
        }
        check_rtol(self.rank_rtol)
    }
}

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
    /// Least-squares standard errors of the entries of `k`, m × n: the
    /// residual's variance `‖Θz − Γ‖²/(N − p)` through `(Θ'Θ)⁻¹` at the last
    /// solve (a first-order estimate of the noise part of the gain's error,
    /// for row errors independent from row to row). With instruments, the
    /// lag-1 Newey–West sandwich instead (neighbouring rows' errors share a
    /// ramp).
    pub k_std_error: DMatrix<f64>,
    /// The same from the batch-means sandwich `(Θ'Θ)⁻¹ (Σ_b s_b s_b') (Θ'Θ)⁻¹`
    /// over [`BATCHES`] contiguous batches of rows, `s_b` the batch's score:
    /// it keeps errors that are correlated over up to N/BATCHES rows.
    pub k_std_error_batch: DMatrix<f64>,
    /// `‖Θz − Γ‖ / ‖Γ‖` at the last solve: how well the rows fit the model.
    pub relative_residual: f64,
    /// Data rows N and unknowns p of each solve.
    pub rows: usize,
    pub unknowns: usize,
    /// Singular values of the column-normalized `[Ixx, Ixu(, Sxx, Sxu)]`, descending; empty when
    /// its full rank at `rank_rtol` was proven without them (`FactoredData::surely_full_rank`).
    pub excitation_sv: Vec<f64>,
    /// With refined rows (the same episode at another step): the gain's
    /// first-order change from them, `K(refined) − K`, m × n. The step-
    /// doubling estimate of the discretization error is `Rows::refined_factor` of it.
    pub k_discretization: Option<DMatrix<f64>>,
}

/// One least-squares solve: the evaluated P_k, the improved K_{k+1}, the
/// column scales of the regressor and its QR's triangle, right-hand side and
/// solution (in scaled coordinates), and its pivot ratio.
struct Step {
    p: DMatrix<f64>,
    k_next: DMatrix<f64>,
    triangle: Triangle,
    scales: Vec<f64>,
    /// The raw `D_k` and `g_k`.
    d: Mat<f64>,
    g: Mat<f64>,
    z: Mat<f64>,
    pivot_ratio: f64,
}

/// Contiguous batches of rows of the batch-means standard errors.
pub const BATCHES: usize = 16;

/// Runs off-policy policy iteration on recorded rows.
///
/// Each iteration solves, in the least-squares sense over all rows,
/// `δ(x'P_k x) − 2∫(u + K_k x)' R K_{k+1} x dt = −∫x'(Q + K_k'RK_k)x dt`
/// for vech(P_k) and K_{k+1}.
pub fn policy_iteration(
    data: &Regressors<'_>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k0: &DMatrix<f64>,
    opts: &PiOptions,
) -> Result<PiResult> {
    policy_iteration_refined(data, None, q, r, k0, opts)
}

/// [`policy_iteration`] with, optionally, the rows of the same episode at
/// half the simulator step, whose effect on the converged gain (to first
/// order: Kleinman's iteration is Newton's, so only the last solve's
/// response counts) gives [`PiResult::k_discretization`].
pub fn policy_iteration_refined(
    data: &Regressors<'_>,
    refined: Option<&Regressors<'_>>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k0: &DMatrix<f64>,
    opts: &PiOptions,
) -> Result<PiResult> {
    let (n, m) = (data.n(), data.m());
    check_matrix("Q", q, n, n)?;
    check_matrix("R", r, m, m)?;
    check_matrix("K0", k0, m, n)?;
    check_weight_psd("Q", q)?;
    check_weight_pd("R", r)?;
    opts.validate()?;
    let needed = data.unknowns();
    let rank_deficient = |rank: usize| SprlError::RankDeficient {
        rank,
        needed,
        rows: data.rows(),
        rtol: opts.rank_rtol,
        regressor: crate::error::Regressor::PolicyIteration,
        unexcited: None,
    };
    if data.rows() < needed {
        let (rank, _) = super::excitation_rank(&data.integrals, opts.rank_rtol)?;
        return Err(rank_deficient(rank.min(data.rows())));
    }
    let factored = FactoredData::new(data, opts.rank_rtol)?;
    // The singular values only when the cheap bound cannot settle the rank: they are read again only to
    // explain a failure (`blame_excitation`, `accept`), where a proven full rank decides the same.
    let (rank, excitation_sv) = if factored.surely_full_rank(opts.rank_rtol) {
        (needed, Vec::new())
    } else {
        factored.excitation_rank(opts.rank_rtol)?
    };
    if rank < needed {
        return Err(rank_deficient(rank));
    }
    let singular_values = || {
        if excitation_sv.is_empty() {
            factored.excitation_rank(opts.rank_rtol).map(|(_, sv)| sv).unwrap_or_default()
        } else {
            excitation_sv.clone()
        }
    };

    let mut k = k0.clone();
    let mut p_prev: Option<DMatrix<f64>> = None;
    let mut history = Vec::new();
    for iteration in 1..=opts.max_iter {
        crate::interrupt::poll()?;
        let step = solve_step(&factored, q, r, &k, n, m, iteration)
            .map_err(|e| blame_excitation(e, &singular_values(), data, opts, None))?;
        check_value_matrix(&step.p, iteration).map_err(|e| {
            let residual = fit_residual(&factored, data, &step).relative;
            blame_excitation(e, &singular_values(), data, opts, Some(residual))
        })?;
        let effective_tol = opts.tol.max(100.0 * f64::EPSILON / step.pivot_ratio);
        let converged = p_prev.as_ref().is_some_and(|prev| {
            let change = (&step.p - prev).norm() / step.p.norm().max(f64::MIN_POSITIVE);
            history.push(change);
            change <= effective_tol
        });
        if converged {
            let gram_inv = step.triangle.gram_inverse(&step.scales);
            let errors = standard_errors(&factored, data, &step, gram_inv.as_ref(), n, m);
            let k_discretization = refined
                .filter(|f| f.rows() == data.rows())
                .map(|f| first_order_change(&factored, data, f, &step, gram_inv.as_ref(), n, m));
            return Ok(PiResult {
                k: step.k_next,
                p: step.p,
                iterations: iteration,
                history,
                rank,
                condition: step.triangle.condition(),
                effective_tol,
                k_std_error: errors.iid,
                k_std_error_batch: errors.batch,
                relative_residual: errors.relative_residual,
                rows: data.rows(),
                unknowns: factored.unknowns(),
                excitation_sv,
                k_discretization,
            });
        }
        k = step.k_next;
        if iteration == opts.max_iter {
            return Err(SprlError::NoConvergence {
                iterations: opts.max_iter,
                last_change: history.last().copied().unwrap_or(f64::NAN),
                tol: effective_tol,
            });
        }
        p_prev = Some(step.p);
    }
    unreachable!("max_iter >= 2 is validated")
}

/// Solves iteration `iteration`'s least squares with a column-pivoted faer
/// QR of the column-scaled compressed regressor.
fn solve_step(
    factored: &FactoredData,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k: &DMatrix<f64>,
    n: usize,
    m: usize,
    iteration: usize,
) -> Result<Step> {
    let system = factored.system(q, r, k);
    let (rhs, d, g) = (system.rhs, system.d, system.g);
    let mut scaled = system.theta;
    let scales = normalize_columns(&mut scaled);
    let qr = scaled.col_piv_qr();
    let (dmax, dmin) = pivot_range((0..factored.unknowns()).map(|i| qr.R()[(i, i)]));
    // faer's solve_lstsq does not guard rank: refuse a singular regressor first.
    if !(dmax.is_finite() && dmin > 1e-13 * dmax) {
        crate::simd::clear_upper_state();
        return Err(SprlError::Divergence {
            iteration,
            reason: format!(
                "the policy-evaluation regressor is singular (pivoted-QR diagonal ratio {:.1e}): \
                 A - B K_k has eigenvalues mirrored about the imaginary axis",
                if dmax > 0.0 { dmin / dmax } else { 0.0 }
            ),
        });
    }
    let z = qr.solve_lstsq(&rhs);
    let triangle = Triangle::of(&qr, factored.unknowns());
    crate::simd::clear_upper_state();
    let nv = vech_len(n);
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
    let k_next = DMatrix::from_fn(m, n, |a, b| z[(nv + a * n + b, 0)] / scales[nv + a * n + b]);
    if !(p.iter().all(|v| v.is_finite()) && k_next.iter().all(|v| v.is_finite())) {
        return Err(SprlError::Divergence { iteration, reason: "P or K became non-finite".into() });
    }
    Ok(Step { p, k_next, triangle, scales, d, g, z, pivot_ratio: dmin / dmax })
}

/// The standard errors of K_{k+1} at the last solve.
struct StdErrors {
    iid: DMatrix<f64>,
    batch: DMatrix<f64>,
    relative_residual: f64,
}

/// The raw `c = D z − g` of a step (z unscaled).
fn raw_residual_map(step: &Step) -> (Vec<f64>, Vec<f64>) {
    let p = step.scales.len();
    let z_raw: Vec<f64> = (0..p).map(|j| step.z[(j, 0)] / step.scales[j]).collect();
    let c = (0..step.d.nrows())
        .map(|row| (0..p).map(|j| step.d[(row, j)] * z_raw[j]).sum::<f64>() - step.g[(row, 0)])
        .collect();
    let g = (0..step.g.nrows()).map(|row| step.g[(row, 0)]).collect();
    (c, g)
}

/// `K(refined) − K` to first order: `Δz = −(Θ'Θ)⁻¹ D' v` with v the score
/// of the rows' change `(w̃_k − w_k)·(Dz − g)`.
fn first_order_change(
    factored: &FactoredData,
    data: &Regressors<'_>,
    refined: &Regressors<'_>,
    step: &Step,
    gram_inv: Option<&DMatrix<f64>>,
    n: usize,
    m: usize,
) -> DMatrix<f64> {
    let (c, _) = raw_residual_map(step);
    let y = factored.row_change(data, refined, &c);
    let v = factored.score(data, &y);
    let p = step.scales.len();
    let s: Vec<f64> = (0..p).map(|j| (0..v.len()).map(|row| step.d[(row, j)] * v[row]).sum()).collect();
    let nv = vech_len(n);
    DMatrix::from_fn(m, n, |a, b| {
        let idx = nv + a * n + b;
        -(0..p).map(|l| gram_inv.map_or(f64::NAN, |g| g[(idx, l)]) * s[l]).sum::<f64>()
    })
}

/// A step's residual over the rows, with the per-batch score vectors.
struct FitResidual {
    per_batch: Vec<Vec<f64>>,
    norm: f64,
    relative: f64,
    lag1: Option<Mat<f64>>,
}

fn fit_residual(factored: &FactoredData, data: &Regressors<'_>, step: &Step) -> FitResidual {
    let (c, g) = raw_residual_map(step);
    let moments = factored.batch_moments(data, &c, &g, BATCHES);
    FitResidual {
        relative: moments.residual / moments.scale.max(f64::MIN_POSITIVE),
        norm: moments.residual,
        per_batch: moments.per_batch,
        lag1: moments.lag1,
    }
}

/// The i.i.d. and batch-means standard errors of K_{k+1} and the relative
/// residual of the last solve. The residual is the rows' own, `‖W(Dz − g)‖`
/// (for least squares the compressed residual's norm; for instruments, which
/// fit exactly, the structural residual), and `(Θ'Θ)⁻¹` the covariance map
/// of either fit.
fn standard_errors(
    factored: &FactoredData,
    data: &Regressors<'_>,
    step: &Step,
    gram_inv: Option<&DMatrix<f64>>,
    n: usize,
    m: usize,
) -> StdErrors {
    let p = step.scales.len();
    let fit = fit_residual(factored, data, step);
    let (residual, relative_residual) = (fit.norm, fit.relative);
    let dof = data.rows().saturating_sub(p);
    let nv = vech_len(n);
    let unknown = |a: usize, b: usize| nv + a * n + b;
    let (Some(gram_inv), true) = (gram_inv, dof > 0) else {
        let inf = DMatrix::from_element(m, n, f64::INFINITY);
        return StdErrors { iid: inf.clone(), batch: inf, relative_residual };
    };
    let sigma2 = residual * residual / dof as f64;
    let iid = match &fit.lag1 {
        // Instruments: (Θ'Θ)⁻¹ D' S D (Θ'Θ)⁻¹ with the lag-1 sum S.
        Some(s) => {
            let dm = DMatrix::from_fn(step.d.nrows(), p, |i, j| step.d[(i, j)]);
            let sm = DMatrix::from_fn(s.nrows(), s.ncols(), |i, j| s[(i, j)]);
            let map = gram_inv * dm.transpose();
            let cov = &map * sm * map.transpose();
            DMatrix::from_fn(m, n, |a, b| cov[(unknown(a, b), unknown(a, b))].max(0.0).sqrt())
        }
        None => DMatrix::from_fn(m, n, |a, b| {
            let idx = unknown(a, b);
            (sigma2 * gram_inv[(idx, idx)]).sqrt()
        }),
    };
    // Batch scores s_b = D' v_b.
    let mut var = vec![0.0; p];
    for v in &fit.per_batch {
        let score: Vec<f64> = (0..p).map(|j| (0..v.len()).map(|row| step.d[(row, j)] * v[row]).sum()).collect();
        for (j, var_j) in var.iter_mut().enumerate() {
            let t: f64 = (0..p).map(|l| gram_inv[(j, l)] * score[l]).sum();
            *var_j += t * t;
        }
    }
    let batch = DMatrix::from_fn(m, n, |a, b| var[unknown(a, b)].sqrt());
    StdErrors { iid, batch, relative_residual }
}

/// A divergence caused by data that cannot resolve every direction is an
/// excitation failure, not a sign that K0 does not stabilize: when the
/// excitation matrix is rank deficient at `rank_rtol`, the divergence becomes
/// `RankDeficient`. Directions present but below `RANK_NOISE_FACTOR` times the
/// step's relative residual (1e-10 when no step was solved) are named in the
/// divergence's reason: on a drifting plant that residual is the drift, and
/// the remedy a shorter window (a tolerance raised to it reported rank 0).
fn blame_excitation(
    err: SprlError,
    sv: &[f64],
    data: &Regressors<'_>,
    opts: &PiOptions,
    relative_residual: Option<f64>,
) -> SprlError {
    let SprlError::Divergence { iteration, reason } = err else { return err };
    let top = sv.first().copied().unwrap_or(0.0);
    let rank = sv.iter().filter(|&&v| v > opts.rank_rtol * top).count();
    if rank < sv.len() {
        return SprlError::RankDeficient {
            rank,
            needed: data.unknowns(),
            rows: data.rows(),
            rtol: opts.rank_rtol,
            regressor: crate::error::Regressor::PolicyIteration,
            unexcited: None,
        };
    }
    let residual = relative_residual.unwrap_or(1e-10 / super::RANK_NOISE_FACTOR);
    let hidden = sv.iter().filter(|&&v| v <= super::RANK_NOISE_FACTOR * residual * top).count();
    if hidden == 0 {
        return SprlError::Divergence { iteration, reason };
    }
    // Noise-free rows scatter only by what the model leaves out: the drift beyond it, not noise.
    let cause = if data.noise_free {
        "which on these rows without measurement noise is the plant's drift across the window beyond the \
         drift model (use a shorter window or a longer horizon)"
    } else {
        "which on a drifting plant is the drift across the window (use a shorter window or a longer horizon) \
         and under noise the noise (excite the plant more)"
    };
    SprlError::Divergence {
        iteration,
        reason: format!(
            "{reason}; {hidden} of {} directions of the excitation are below {} times the fit's relative \
             residual {residual:.1e}, {cause}",
            sv.len(),
            super::RANK_NOISE_FACTOR
        ),
    }
}

/// `P_k ⪰ 0`, as it must be when K_k stabilizes (up to 1e-6 relative).
fn check_value_matrix(p: &DMatrix<f64>, iteration: usize) -> Result<()> {
    let ev = p.clone().symmetric_eigenvalues();
    let scale = ev.abs().max();
    if ev.min() < -1e-6 * scale.max(f64::MIN_POSITIVE) {
        return Err(SprlError::Divergence {
            iteration,
            reason: format!("P_k is not positive semidefinite (eigenvalues from {:.3e} to {:.3e})", ev.min(), ev.max()),
        });
    }
    Ok(())
}
