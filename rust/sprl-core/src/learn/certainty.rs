//! The certainty-equivalent (CE) gain: the stabilizing Riccati root of the
//! frozen pair fitted to the same rows as policy iteration, with the pair's
//! errors propagated to it.
//!
//! The pair regression `x(t_{k+1}) − x(t_k) = Σ_j (A_j ∫s^j x + B_j ∫s^j u)`
//! is linear in the state where policy iteration's is quadratic (x⊗x,
//! δ(x⊗x)), so its condition number is about the square root of PI's, and
//! under measurement noise its dependent variable carries the noise only
//! linearly (Tu & Recht 2019: a plug-in estimate needs n× fewer samples). A
//! gain error follows from the pair's through the Riccati derivative: with
//! `F = A − BK`, `dF = dA − dB K`,
//!
//! `F'dP + dP F = −(dF'P + P dF)`, `dK = R⁻¹(dB'P + B'dP)`,
//!
//! one Lyapunov solve per pair entry (F's Schur form is computed once). The
//! pair's standard errors are the i.i.d. ones (residual covariance through
//! `(Z'Z)⁻¹`) and the batch means (each batch's residuals through the fit);
//! the gain's are their images through that Jacobian.
use super::accuracy::GainStats;
use super::policy_iteration::BATCHES;
use super::window::Window;
use crate::explore::Rows;
use crate::riccati::{care, kleinman, Lyapunov};
use nalgebra::DMatrix;

/// A certainty-equivalent gain and what its estimate reads.
pub(crate) struct CertaintyEquivalent {
    pub p: DMatrix<f64>,
    pub stats: GainStats,
    /// Standard errors of K's entries: i.i.d. and batch means.
    pub se_iid: DMatrix<f64>,
    pub se_batch: DMatrix<f64>,
}

/// The CE gain of `rows` (a window starting at its endpoint) at drift
/// `order`, polished by Newton–Kleinman from `k_start`, with the refined
/// rows' change when the rows carry them. `None` when the data do not
/// identify the pair or it has no stabilizing root.
pub(crate) fn certainty_equivalent(
    rows: &Rows,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k_start: &DMatrix<f64>,
    order: usize,
) -> Option<CertaintyEquivalent> {
    let mut ce = solve(rows, q, r, k_start, order, true)?;
    if let Some(refined) = rows.refined.as_deref() {
        let fine = solve(refined, q, r, &ce.stats.k, order, false);
        ce.stats.discretization = fine.map(|f| &f.stats.k - &ce.stats.k);
        ce.stats.discretization_factor = rows.refined_factor;
    }
    Some(ce)
}

fn solve(
    rows: &Rows,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k_start: &DMatrix<f64>,
    order: usize,
    errors: bool,
) -> Option<CertaintyEquivalent> {
    let (n, m) = (rows.n, rows.m);
    let reg = Window::new(rows).pair_regression(order, if errors { BATCHES } else { 0 })?;
    let (a, b) = (&reg.coefficients[0], &reg.coefficients[1]);
    let (k, p) = kleinman(a, b, q, r, k_start, 30).or_else(|| care(a, b, q, r).ok().map(|c| (c.k, c.p)))?;
    if !k.iter().chain(p.iter()).all(|v| v.is_finite()) {
        return None;
    }
    let zeros = DMatrix::<f64>::zeros(m, n);
    if !errors {
        let stats = GainStats {
            k,
            std: 0.0,
            discretization: None,
            discretization_factor: rows.refined_factor,
            condition: f64::NAN,
            relative_residual: f64::NAN,
        };
        return Some(CertaintyEquivalent { p, stats, se_iid: zeros.clone(), se_batch: zeros });
    }
    let f = a - b * &k;
    let lyap = Lyapunov::new(&f)?;
    let rinv = r.clone().try_inverse()?;
    let width = n + m;
    // jac[i * width + c] = dK for a unit change of the pair's entry (i, c): A for c < n, B after.
    let mut jac = Vec::with_capacity(n * width);
    for i in 0..n {
        for c in 0..width {
            let mut df = DMatrix::<f64>::zeros(n, n);
            let mut db = DMatrix::<f64>::zeros(n, m);
            if c < n {
                df[(i, c)] = 1.0;
            } else {
                db[(i, c - n)] = 1.0;
                for j in 0..n {
                    df[(i, j)] = -k[(c - n, j)];
                }
            }
            let rhs = -(df.transpose() * &p + &p * &df);
            let dp = lyap.solve(&rhs)?;
            jac.push(&rinv * (db.transpose() * &p + b.transpose() * dp));
        }
    }
    let g = reg.gram_inverse.view((0, 0), (width, width)).clone_owned();
    let mut se_iid = DMatrix::<f64>::zeros(m, n);
    let mut se_batch = DMatrix::<f64>::zeros(m, n);
    // Rows from samples share a boundary sample (or ramp average) with their
    // neighbours, with opposite signs in x(t_{k+1}) − x(t_k): the residuals are
    // MA(1), and their long-run variance is the lag-1 sum over the rows' own
    // contributions (the i.i.d. formula overstates it tenfold).
    let sampled = rows.sampled.is_some();
    let leverage = reg.leverage.columns(0, width);
    for ka in 0..m {
        for kb in 0..n {
            // M[i, c] = ∂K_ab/∂(pair)_ic.
            let mm = DMatrix::from_fn(n, width, |i, c| jac[i * width + c][(ka, kb)]);
            let iid = if sampled {
                // g_k = e_k' M w_k with w_k row k of Z(Z'Z)⁻¹: row k's move of K_ab.
                let em = &reg.residuals * &mm;
                let g: Vec<f64> = (0..em.nrows()).map(|k| em.row(k).dot(&leverage.row(k))).collect();
                let lag0: f64 = g.iter().map(|v| v * v).sum();
                let lag1: f64 = g.windows(2).map(|w| w[0] * w[1]).sum();
                lag0 + 2.0 * lag1
            } else {
                (&reg.sigma * &mm * &g).component_mul(&mm).sum()
            };
            se_iid[(ka, kb)] = iid.max(0.0).sqrt();
            let batch: f64 =
                reg.batch_errors.iter().map(|e| e.view((0, 0), (n, width)).component_mul(&mm).sum().powi(2)).sum();
            se_batch[(ka, kb)] = batch.sqrt();
        }
    }
    let std = se_iid.abs().max().max(se_batch.abs().max());
    let stats = GainStats {
        k,
        std,
        discretization: None,
        discretization_factor: rows.refined_factor,
        condition: reg.condition,
        relative_residual: reg.relative_residual,
    };
    Some(CertaintyEquivalent { p, stats, se_iid, se_batch })
}
