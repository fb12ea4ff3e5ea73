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
//! by the adjoint equation, one Lyapunov solve per gain entry (`gain_jacobian`). The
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
    let refined = rows.refined.as_deref().map(Window::new);
    certainty_equivalent_on(&Window::new(rows), refined.as_ref(), q, r, k_start, order)
}

/// [`certainty_equivalent`] on `window` and the window of its refined rows (windows whose pair
/// regressions share a factorization across drift orders, [`Window::nested`]).
pub(crate) fn certainty_equivalent_on(
    window: &Window<'_>,
    refined: Option<&Window<'_>>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k_start: &DMatrix<f64>,
    order: usize,
) -> Option<CertaintyEquivalent> {
    let mut ce = solve(window, q, r, k_start, order, true)?;
    if let Some(refined) = refined {
        let fine = solve(refined, q, r, &ce.stats.k, order, false);
        ce.stats.discretization = fine.map(|f| &f.stats.k - &ce.stats.k);
        ce.stats.discretization_factor = window.rows.refined_factor;
    }
    Some(ce)
}

fn solve(
    window: &Window<'_>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k_start: &DMatrix<f64>,
    order: usize,
    errors: bool,
) -> Option<CertaintyEquivalent> {
    let rows = window.rows;
    let (n, m) = (rows.n, rows.m);
    let reg = window.pair_regression(order, if errors { BATCHES } else { 0 })?;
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
    let width = n + m;
    let jac = gain_jacobian(a, b, &k, &p, r)?;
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
            let mm = &jac[ka * n + kb];
            let iid = if sampled {
                // g_k = e_k' M w_k with w_k row k of Z(Z'Z)⁻¹: row k's move of K_ab.
                let em = &reg.residuals * mm;
                let g: Vec<f64> = (0..em.nrows()).map(|k| em.row(k).dot(&leverage.row(k))).collect();
                let lag0: f64 = g.iter().map(|v| v * v).sum();
                let lag1: f64 = g.windows(2).map(|w| w[0] * w[1]).sum();
                lag0 + 2.0 * lag1
            } else {
                (&reg.sigma * mm * &g).component_mul(mm).sum()
            };
            se_iid[(ka, kb)] = iid.max(0.0).sqrt();
            let batch: f64 =
                reg.batch_errors.iter().map(|e| e.view((0, 0), (n, width)).component_mul(mm).sum().powi(2)).sum();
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

/// The Jacobian of the stabilizing root's gain with respect to the pair: for each
/// entry K_ab (at `a * n + b`), the n × (n + m) matrix of `∂K_ab/∂[A, B]_ic`.
///
/// By the adjoint of the Lyapunov operator, one solve per gain entry (m n of
/// them) instead of one per pair entry (n (n + m)): with `F = A − BK`,
/// `dP = L⁻¹(−C)` for `L(X) = F'X + XF` and `C = dF'P + P dF`, the entry
/// `[R⁻¹B'dP]_ab = ⟨dP, G_ab⟩ = −⟨C, Y_ab⟩` where `FY + YF' = G_ab = g_a e_b'`,
/// `g_a = B R⁻ᵀ e_a`. A unit `A_ic` has `C = e_c p_i' + p_i e_c'` (p_i = P e_i);
/// a unit `B_ij` has `dF = −e_i k_j'` (k_j' row j of K), so
/// `C = −(k_j p_i' + p_i k_j')`, plus the direct term `R⁻¹_aj P_ib`.
///
/// Both read Y only through `S = P (Y + Y')` (P is symmetric): `∂K_ab/∂A_ic = −S_ic` and
/// `∂K_ab/∂B_ij = R⁻¹_aj P_ib + (S k_j)_i`, and `Z = Y + Y'` solves the same equation with
/// `G + G'`, whose image in the Schur basis `F' = U T U'` is the rank-2 `ĝ û' + û ĝ'` (`ĝ = U'g_a`,
/// `û = U'e_b`): per entry one triangular solve and `S = (P U) Z̃ U'`, two products.
fn gain_jacobian(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    k: &DMatrix<f64>,
    p: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Option<Vec<DMatrix<f64>>> {
    let (n, m) = (a.nrows(), b.ncols());
    let f = a - b * k;
    // F Y + Y F' = G is the Lyapunov operator of F'.
    let adjoint = Lyapunov::new(&f.transpose())?;
    let u = adjoint.schur_basis();
    let pu = p * u;
    let rinv = r.clone().try_inverse()?;
    let g_hat = u.transpose() * (b * rinv.transpose()); // column a is U'g_a
    let mut out = Vec::with_capacity(m * n);
    let mut rhs = DMatrix::<f64>::zeros(n, n);
    for ka in 0..m {
        for kb in 0..n {
            // Row b of U is U'e_b.
            let (gh, uh) = (g_hat.column(ka), u.row(kb));
            for j in 0..n {
                for i in 0..n {
                    rhs[(i, j)] = gh[i] * uh[j] + uh[i] * gh[j];
                }
            }
            let z = adjoint.solve_schur(&rhs)?;
            let s = &pu * z * u.transpose();
            let mut mm = DMatrix::<f64>::zeros(n, n + m);
            mm.columns_mut(0, n).copy_from(&(-&s));
            let moved = &s * k.transpose(); // column j: S k_j
            for j in 0..m {
                for i in 0..n {
                    mm[(i, n + j)] = rinv[(ka, j)] * p[(i, kb)] + moved[(i, j)];
                }
            }
            out.push(mm);
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The adjoint Jacobian against central differences of the Riccati root (an independent route: `care`
    /// on perturbed pairs), on a random pair with a non-diagonal R.
    #[test]
    fn gain_jacobian_matches_finite_differences() {
        let a = DMatrix::from_row_slice(3, 3, &[-1.0, 0.4, 0.1, 0.3, -0.5, 0.7, -0.2, 0.1, 0.2]);
        let b = DMatrix::from_row_slice(3, 2, &[1.0, 0.2, -0.3, 0.8, 0.5, -0.4]);
        let q = DMatrix::from_row_slice(3, 3, &[2.0, 0.3, 0.0, 0.3, 1.0, 0.1, 0.0, 0.1, 0.5]);
        let r = DMatrix::from_row_slice(2, 2, &[1.5, 0.2, 0.2, 0.7]);
        let root = care(&a, &b, &q, &r).unwrap();
        let jac = gain_jacobian(&a, &b, &root.k, &root.p, &r).unwrap();
        let (n, m, h) = (3, 2, 1e-6);
        let mut worst = 0.0f64;
        for i in 0..n {
            for c in 0..n + m {
                let moved = |d: f64| {
                    let (mut a2, mut b2) = (a.clone(), b.clone());
                    if c < n {
                        a2[(i, c)] += d;
                    } else {
                        b2[(i, c - n)] += d;
                    }
                    care(&a2, &b2, &q, &r).unwrap().k
                };
                let fd = (moved(h) - moved(-h)) / (2.0 * h);
                for ka in 0..m {
                    for kb in 0..n {
                        worst = worst.max((jac[ka * n + kb][(i, c)] - fd[(ka, kb)]).abs());
                    }
                }
            }
        }
        // Central differences at h = 1e-6: truncation ~h², rounding of the roots ~1e-15/h (measured 2.3e-9).
        assert!(worst < 1e-7, "{worst}");
    }
}
