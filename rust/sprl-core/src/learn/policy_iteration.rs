//! Off-policy policy iteration: Kleinman's iteration with the Lyapunov
//! equation replaced by a least-squares fit to measured rows.
use super::excitation::{check_rtol, deficient, DEFAULT_RANK_RTOL};
use super::regressor::FactoredData;
use super::{normalize_columns, pivot_range};
use crate::error::{check_matrix, invalid, Result, SprlError};
use crate::explore::Regressors;
use crate::linalg::{unknowns, vech_len};
use crate::problem::{check_weight_pd, check_weight_psd};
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
        PiOptions { tol: 1e-10, max_iter: 50, rank_rtol: DEFAULT_RANK_RTOL }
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
}

/// One least-squares solve: the evaluated P_k, the improved K_{k+1}, the
/// column-scaled regressor and its pivot ratio.
struct Step {
    p: DMatrix<f64>,
    k_next: DMatrix<f64>,
    scaled: Mat<f64>,
    pivot_ratio: f64,
}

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
    let (n, m) = (data.n(), data.m());
    check_matrix("Q", q, n, n)?;
    check_matrix("R", r, m, m)?;
    check_matrix("K0", k0, m, n)?;
    check_weight_psd("Q", q)?;
    check_weight_pd("R", r)?;
    opts.validate()?;
    if data.rows() < unknowns(n, m) {
        let (rank, _) = super::excitation_rank(&data.integrals, opts.rank_rtol)?;
        deficient(rank, &data.integrals, opts.rank_rtol)?;
    }
    let factored = FactoredData::new(data);
    let rank = deficient(factored.excitation_rank(opts.rank_rtol)?, &data.integrals, opts.rank_rtol)?;

    let mut k = k0.clone();
    let mut p_prev: Option<DMatrix<f64>> = None;
    let mut history = Vec::new();
    for iteration in 1..=opts.max_iter {
        let step = solve_step(&factored, q, r, &k, n, m, iteration)?;
        check_value_matrix(&step.p, iteration)?;
        let effective_tol = opts.tol.max(100.0 * f64::EPSILON / step.pivot_ratio);
        let converged = p_prev.as_ref().is_some_and(|prev| {
            let change = (&step.p - prev).norm() / step.p.norm().max(f64::MIN_POSITIVE);
            history.push(change);
            change <= effective_tol
        });
        k = step.k_next;
        if converged {
            return Ok(PiResult {
                k,
                p: step.p,
                iterations: iteration,
                history,
                rank,
                condition: condition_number(&step.scaled),
                effective_tol,
            });
        }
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
    let (theta, rhs) = factored.system(q, r, k);
    let mut scaled = theta;
    let scales = normalize_columns(&mut scaled);
    let qr = scaled.col_piv_qr();
    let (dmax, dmin) = pivot_range((0..unknowns(n, m)).map(|i| qr.R()[(i, i)]));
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
    Ok(Step { p, k_next, scaled, pivot_ratio: dmin / dmax })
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

fn condition_number(a: &Mat<f64>) -> f64 {
    let sv = a.singular_values();
    crate::simd::clear_upper_state();
    match sv {
        Ok(sv) if !sv.is_empty() && sv[sv.len() - 1] > 0.0 => sv[0] / sv[sv.len() - 1],
        _ => f64::INFINITY,
    }
}
