//! The exact fixed-endpoint optimum by the Riccati dichotomy, with fixed-step RK4.
//!
//! `P_a` solves `-dP/dt = A'P + PA - PSP + Q` backward from T and `P_b` the
//! same equation forward from 0; both directions are stable. The transitions
//! `Φ(t, 0)` of `x_a' = (A - SP_a) x_a` (forward, decaying) and `Ψ(t, T)` of
//! `x_b' = (A - SP_b) x_b` (backward, decaying) are integrated with the same
//! steps that later give the trajectory, so the endpoint conditions hold to
//! rounding. P at the RK4 midpoints is the cubic Hermite interpolant. When a
//! whole pass fits a memory budget it is kept; beyond that memory stays
//! O(√N n²): the Riccati passes keep checkpoints and each chunk is recomputed
//! when the transitions need it.
use crate::coeff::Coefficient;
use crate::error::{check_finite, Result, SprlError};
use crate::plant::{dmatrix_check, Plant};
use nalgebra::DMatrix;
use std::borrow::Cow;

/// The optimum sampled every `record_every` steps.
#[derive(Debug, Clone)]
pub struct ExactTrajectory {
    pub t: Vec<f64>,
    /// row-major len(t) × n
    pub x: Vec<f64>,
    pub p: Vec<f64>,
    /// row-major len(t) × m
    pub u: Vec<f64>,
    /// `x_a(0)` and `x_b(T)`.
    pub a: Vec<f64>,
    pub b: Vec<f64>,
    /// `½(p(0)'x(0) - p(T)'x(T))`.
    pub cost: f64,
}

#[derive(Clone)]
struct Frozen {
    a: DMatrix<f64>,
    s: DMatrix<f64>,
    q: DMatrix<f64>,
    ribt: DMatrix<f64>,
}

struct Model<'a> {
    plant: &'a Plant,
    q: &'a Coefficient,
    r: &'a Coefficient,
    /// The frozen matrices when every coefficient is constant.
    constant: Option<Frozen>,
}

impl<'a> Model<'a> {
    fn new(plant: &'a Plant, q: &'a Coefficient, r: &'a Coefficient) -> Result<Self> {
        let mut model = Model { plant, q, r, constant: None };
        let all_constant = [&plant.a, &plant.b, q, r].iter().all(|c| matches!(c, Coefficient::Constant(_)));
        if all_constant {
            model.constant = Some(model.evaluate(0.0)?);
        }
        Ok(model)
    }

    fn at(&self, t: f64) -> Result<std::borrow::Cow<'_, Frozen>> {
        match &self.constant {
            Some(f) => Ok(std::borrow::Cow::Borrowed(f)),
            None => self.evaluate(t).map(std::borrow::Cow::Owned),
        }
    }

    fn evaluate(&self, t: f64) -> Result<Frozen> {
        let tau = t / self.plant.horizon;
        let a = self.plant.a.eval(tau);
        let b = self.plant.b.eval(tau);
        let q = self.q.eval(tau);
        let r = self.r.eval(tau);
        let chol = r.cholesky().ok_or_else(|| SprlError::NotPositiveDefinite {
            what: "R(tau)".into(),
            detail: format!("Cholesky failed at tau = {tau:.6}"),
        })?;
        let ribt = chol.solve(&b.transpose());
        let s = &b * &ribt;
        Ok(Frozen { a, s, q, ribt })
    }
}

fn riccati_rhs(f: &Frozen, p: &DMatrix<f64>) -> DMatrix<f64> {
    let ap = f.a.transpose() * p;
    -(&ap + ap.transpose() - p * &f.s * p + &f.q)
}

/// One RK4 step of the Riccati equation from `t` with signed step `h`;
/// returns P(t + h). The three coefficient evaluations are passed in.
fn riccati_step(fr: [&Frozen; 3], p: &DMatrix<f64>, h: f64) -> DMatrix<f64> {
    let k1 = riccati_rhs(fr[0], p);
    let k2 = riccati_rhs(fr[1], &(p + &k1 * (0.5 * h)));
    let k3 = riccati_rhs(fr[1], &(p + &k2 * (0.5 * h)));
    let k4 = riccati_rhs(fr[2], &(p + &k3 * h));
    let mut next = p + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    // Keep the iterate exactly symmetric.
    next = (&next + next.transpose()) * 0.5;
    next
}

/// The model at consecutive grid points (borrowed when it is constant).
type ModelAlong<'m> = Vec<Cow<'m, Frozen>>;

/// `P` at grid points `k0..=k1` (ascending index), integrating from `p_start`
/// at `start` (either end) toward the other; with `keep`, also the model at
/// those points (ascending; borrowed when it is constant), so the
/// transitions need not evaluate it again.
fn riccati_chunk<'m>(
    model: &'m Model<'_>,
    ts: &[f64],
    k0: usize,
    k1: usize,
    start: usize,
    p_start: &DMatrix<f64>,
    keep: bool,
) -> Result<(Vec<DMatrix<f64>>, ModelAlong<'m>)> {
    let len = k1 - k0 + 1;
    let mut out = vec![DMatrix::<f64>::zeros(0, 0); len];
    let mut kept = Vec::with_capacity(if keep { len } else { 0 });
    let forward = start == k0;
    let mut p = p_start.clone();
    out[start - k0] = p.clone();
    let mut k = start;
    let mut f0 = model.at(ts[k])?;
    for _ in 0..len - 1 {
        let next = if forward { k + 1 } else { k - 1 };
        let (t, t1) = (ts[k], ts[next]);
        let fm = model.at(0.5 * (t + t1))?;
        let f1 = model.at(t1)?;
        p = riccati_step([&f0, &fm, &f1], &p, t1 - t);
        if !p.iter().all(|v| v.is_finite()) {
            return Err(SprlError::NonFinite {
                what: format!("Riccati solution at t = {t1:.6} (use a smaller step)"),
            });
        }
        out[next - k0] = p.clone();
        if keep {
            kept.push(std::mem::replace(&mut f0, f1));
        } else {
            f0 = f1;
        }
        k = next;
    }
    if keep {
        kept.push(f0);
        if !forward {
            kept.reverse();
        }
    }
    Ok((out, kept))
}

/// Riccati checkpoints every `chunk` steps over the whole grid.
fn checkpoints(model: &Model<'_>, ts: &[f64], chunk: usize, forward: bool, p_end: &DMatrix<f64>) -> Result<Vec<DMatrix<f64>>> {
    let steps = ts.len() - 1;
    let count = steps.div_ceil(chunk) + 1;
    let mut cps = vec![DMatrix::<f64>::zeros(0, 0); count];
    let idx = |k: usize| if k == steps { count - 1 } else { k / chunk };
    let mut p = p_end.clone();
    let mut k = if forward { 0 } else { steps };
    cps[idx(k)] = p.clone();
    while (forward && k < steps) || (!forward && k > 0) {
        let (lo, hi) = if forward {
            (k, (k + chunk).min(steps))
        } else {
            let lo = if k == steps { (steps - 1) / chunk * chunk } else { k - chunk };
            (lo, k)
        };
        let (vals, _) = riccati_chunk(model, ts, lo, hi, k, &p, false)?;
        k = if forward { hi } else { lo };
        p = vals[k - lo].clone();
        cps[idx(k)] = p.clone();
    }
    Ok(cps)
}

/// Cubic Hermite midpoint of P between grid values with derivatives.
fn hermite_mid(p0: &DMatrix<f64>, d0: &DMatrix<f64>, p1: &DMatrix<f64>, d1: &DMatrix<f64>, h: f64) -> DMatrix<f64> {
    (p0 + p1) * 0.5 + (d0 - d1) * (h / 8.0)
}

/// RK4 step of the matrix ODE `Z' = M(t) Z`, `M = A - S P`, signed step `h`.
fn transition_step(m0: &DMatrix<f64>, mm: &DMatrix<f64>, m1: &DMatrix<f64>, z: &DMatrix<f64>, h: f64) -> DMatrix<f64> {
    let k1 = m0 * z;
    let k2 = mm * (z + &k1 * (0.5 * h));
    let k3 = mm * (z + &k2 * (0.5 * h));
    let k4 = m1 * (z + &k3 * h);
    z + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

/// Solves the fixed-endpoint LQ problem with RK4 on `grid` (0 = t_0 < ... <
/// t_N = T; any spacing, e.g. fine in the boundary layers and coarse between). `pa_end` is P_a(T) (the stabilizing ARE root at τ = 1), `pb_start`
/// is P_b(0) (the anti-stabilizing root at τ = 0).
#[allow(clippy::too_many_arguments)]
pub fn solve_dichotomy(
    plant: &Plant,
    q: &Coefficient,
    r: &Coefficient,
    pa_end: &DMatrix<f64>,
    pb_start: &DMatrix<f64>,
    x0: &[f64],
    xt: &[f64],
    grid: &[f64],
    record_every: usize,
) -> Result<ExactTrajectory> {
    dichotomy_within(plant, q, r, pa_end, pb_start, x0, xt, grid, record_every, MEMORY_BUDGET)
}

/// Bytes one pass may keep before the solver switches to checkpoints
/// (n = 10, m = 5: about 50 000 steps; n = 1: about 530 000).
const MEMORY_BUDGET: usize = 256 << 20;

#[allow(clippy::too_many_arguments)]
fn dichotomy_within(
    plant: &Plant,
    q: &Coefficient,
    r: &Coefficient,
    pa_end: &DMatrix<f64>,
    pb_start: &DMatrix<f64>,
    x0: &[f64],
    xt: &[f64],
    grid: &[f64],
    record_every: usize,
    memory_budget: usize,
) -> Result<ExactTrajectory> {
    let (n, m) = (plant.states(), plant.inputs());
    dmatrix_check("P_a(T)", pa_end, n, n)?;
    dmatrix_check("P_b(0)", pb_start, n, n)?;
    crate::error::check_len("x0", x0, n)?;
    crate::error::check_len("xT", xt, n)?;
    check_finite("x0", x0)?;
    check_finite("xT", xt)?;
    plant.check_weights(q, r)?;
    let steps = grid.len().saturating_sub(1);
    let horizon = plant.horizon;
    let ends_ok = steps >= 2 && grid[0] == 0.0 && (grid[steps] - horizon).abs() <= 1e-12 * horizon;
    if !ends_ok || steps > 50_000_000 || record_every == 0 {
        return Err(SprlError::InvalidArgument {
            what: "exact solver grid".into(),
            reason: format!(
                "needs 3 to 5e7 + 1 points from 0 to T = {horizon} and record_every >= 1 (got {} points, record_every {record_every})",
                grid.len()
            ),
        });
    }
    check_finite("exact solver grid", grid)?;
    if grid.windows(2).any(|w| w[1] <= w[0]) {
        return Err(SprlError::InvalidArgument {
            what: "exact solver grid".into(),
            reason: "must be strictly increasing".into(),
        });
    }
    let model = Model::new(plant, q, r)?;
    let ts = grid;
    // Checkpoint (O(√N n²) memory, every Riccati step taken twice) only when
    // keeping a whole pass (P, its derivative, A - SP and the model at each
    // point: seven matrices, each with its heap block's overhead) would exceed
    // the budget; otherwise one chunk, whose only checkpoints are the given
    // end values.
    let per_point = (6 * n * n + n * m) * std::mem::size_of::<f64>() + 7 * 64;
    let (chunk, cp_a, cp_b) = if (steps + 1).saturating_mul(per_point) <= memory_budget {
        (steps, vec![pa_end.clone()], vec![pb_start.clone()])
    } else {
        let chunk = ((steps as f64).sqrt().ceil() as usize).max(1);
        (chunk, checkpoints(&model, ts, chunk, false, pa_end)?, checkpoints(&model, ts, chunk, true, pb_start)?)
    };
    let cp_index = |k: usize| if k == steps { cp_a.len() - 1 } else { k / chunk };

    let recorded: Vec<usize> = (0..=steps).filter(|k| k % record_every == 0 || *k == steps).collect();
    let slot = |k: usize| recorded.binary_search(&k).ok();
    let mut phi_rec = vec![DMatrix::<f64>::zeros(n, n); recorded.len()];
    let mut psi_rec = vec![DMatrix::<f64>::zeros(n, n); recorded.len()];
    let mut pa_rec = vec![DMatrix::<f64>::zeros(n, n); recorded.len()];
    let mut pb_rec = vec![DMatrix::<f64>::zeros(n, n); recorded.len()];

    // Forward: Φ(t, 0) under M_a, chunk by chunk, recomputing P_a backward in each chunk.
    let mut phi = DMatrix::<f64>::identity(n, n);
    let mut lo = 0;
    while lo < steps {
        let hi = (lo + chunk).min(steps);
        let (pa, fr) = riccati_chunk(&model, ts, lo, hi, hi, &cp_a[cp_index(hi)], true)?;
        let mats: Vec<DMatrix<f64>> = fr.iter().zip(&pa).map(|(f, p)| &f.a - &f.s * p).collect();
        let ders: Vec<DMatrix<f64>> = fr.iter().zip(&pa).map(|(f, p)| riccati_rhs(f, p)).collect();
        for k in lo..=hi {
            if let Some(s) = slot(k) {
                pa_rec[s] = pa[k - lo].clone();
                if k == lo {
                    phi_rec[s] = phi.clone();
                }
            }
            if k == hi {
                break;
            }
            let i = k - lo;
            let h = ts[k + 1] - ts[k];
            let fm = model.at(0.5 * (ts[k] + ts[k + 1]))?;
            let pm = hermite_mid(&pa[i], &ders[i], &pa[i + 1], &ders[i + 1], h);
            let mm = &fm.a - &fm.s * pm;
            phi = transition_step(&mats[i], &mm, &mats[i + 1], &phi, h);
            if let Some(s) = slot(k + 1) {
                phi_rec[s] = phi.clone();
            }
        }
        lo = hi;
    }
    // Backward: Ψ(t, T) under M_b, recomputing P_b forward in each chunk.
    let mut psi = DMatrix::<f64>::identity(n, n);
    let mut hi = steps;
    while hi > 0 {
        let lo = if hi == steps { (steps - 1) / chunk * chunk } else { hi - chunk };
        let (pb, fr) = riccati_chunk(&model, ts, lo, hi, lo, &cp_b[lo / chunk], true)?;
        let mats: Vec<DMatrix<f64>> = fr.iter().zip(&pb).map(|(f, p)| &f.a - &f.s * p).collect();
        let ders: Vec<DMatrix<f64>> = fr.iter().zip(&pb).map(|(f, p)| riccati_rhs(f, p)).collect();
        if let Some(s) = slot(hi) {
            pb_rec[s] = pb[hi - lo].clone();
            if hi == steps {
                psi_rec[s] = psi.clone();
            }
        }
        for k in (lo + 1..=hi).rev() {
            let i = k - lo;
            let h = ts[k] - ts[k - 1];
            let fm = model.at(0.5 * (ts[k - 1] + ts[k]))?;
            let pm = hermite_mid(&pb[i - 1], &ders[i - 1], &pb[i], &ders[i], h);
            let mm = &fm.a - &fm.s * pm;
            psi = transition_step(&mats[i], &mm, &mats[i - 1], &psi, -h);
            if let Some(s) = slot(k - 1) {
                psi_rec[s] = psi.clone();
                pb_rec[s] = pb[i - 1].clone();
            }
        }
        hi = lo;
    }
    if !(phi.iter().all(|v| v.is_finite()) && psi.iter().all(|v| v.is_finite())) {
        return Err(SprlError::NonFinite { what: "layer transition matrices (use a smaller step)".into() });
    }
    // Boundary system [[I, Ψ(0,T)], [Φ(T,0), I]] [a; b] = [x0; xT].
    let mut big = DMatrix::<f64>::identity(2 * n, 2 * n);
    big.view_mut((0, n), (n, n)).copy_from(&psi_rec[0]);
    big.view_mut((n, 0), (n, n)).copy_from(&phi);
    let mut rhs = DMatrix::<f64>::zeros(2 * n, 1);
    for i in 0..n {
        rhs[(i, 0)] = x0[i];
        rhs[(n + i, 0)] = xt[i];
    }
    let ab = big.lu().solve(&rhs).ok_or_else(|| SprlError::InvalidArgument {
        what: "boundary system".into(),
        reason: "singular: the layers do not separate (check the Hamiltonian assumption)".into(),
    })?;
    let a = DMatrix::from_column_slice(n, 1, &ab.as_slice()[..n]);
    let b = DMatrix::from_column_slice(n, 1, &ab.as_slice()[n..]);

    let mut out = ExactTrajectory {
        t: Vec::with_capacity(recorded.len()),
        x: Vec::with_capacity(recorded.len() * n),
        p: Vec::with_capacity(recorded.len() * n),
        u: Vec::with_capacity(recorded.len() * m),
        a: a.as_slice().to_vec(),
        b: b.as_slice().to_vec(),
        cost: 0.0,
    };
    for (s, &k) in recorded.iter().enumerate() {
        let t = ts[k];
        let xa = &phi_rec[s] * &a;
        let xb = &psi_rec[s] * &b;
        let x = &xa + &xb;
        let p = &pa_rec[s] * &xa + &pb_rec[s] * &xb;
        let u = -(&model.at(t)?.ribt * &p);
        out.t.push(t);
        out.x.extend(x.iter());
        out.p.extend(p.iter());
        out.u.extend(u.iter());
    }
    let last = recorded.len() - 1;
    let dot = |v: &[f64], w: &[f64]| v.iter().zip(w).map(|(a, b)| a * b).sum::<f64>();
    out.cost = 0.5 * (dot(&out.p[..n], &out.x[..n]) - dot(&out.p[last * n..], &out.x[last * n..]));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The checkpointed passes (forced by a zero budget) take the same RK4
    /// steps from the same values as the kept ones, so both give the same
    /// trajectory to rounding; the grid is non-uniform and A varies in τ.
    #[test]
    fn checkpointed_and_kept_passes_agree() {
        let a = Coefficient::polynomial(vec![
            DMatrix::from_row_slice(2, 2, &[-1.0, 0.4, 0.0, 0.5]),
            DMatrix::from_row_slice(2, 2, &[0.3, 0.0, -0.2, 0.1]),
        ])
        .unwrap();
        let plant = Plant::new(a, Coefficient::constant(DMatrix::from_row_slice(2, 1, &[0.0, 1.0])).unwrap(), 6.0).unwrap();
        let (q, r) = (Coefficient::constant(DMatrix::identity(2, 2)).unwrap(), Coefficient::constant(DMatrix::identity(1, 1)).unwrap());
        let grid: Vec<f64> = (0..=600).map(|k| 6.0 * (k as f64 / 600.0).powf(1.3)).collect();
        let (pa, pb) = (DMatrix::identity(2, 2) * 2.0, DMatrix::identity(2, 2) * -3.0);
        let run = |budget| dichotomy_within(&plant, &q, &r, &pa, &pb, &[1.0, -1.0], &[0.5, 0.2], &grid, 7, budget).unwrap();
        let (kept, checkpointed) = (run(MEMORY_BUDGET), run(0));
        assert_eq!(kept.t, checkpointed.t);
        for (what, u, v) in [("x", &kept.x, &checkpointed.x), ("p", &kept.p, &checkpointed.p), ("u", &kept.u, &checkpointed.u)] {
            let diff = u.iter().zip(v).fold(0.0f64, |s, (a, b)| s.max((a - b).abs()));
            assert!(diff <= 1e-13, "{what}: {diff:e}");
        }
        let last = kept.x.len() - 2;
        assert!((kept.x[last] - 0.5).abs() < 1e-12 && (kept.x[last + 1] - 0.2).abs() < 1e-12);
    }
}
