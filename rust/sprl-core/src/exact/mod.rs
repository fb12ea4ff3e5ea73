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
//!
//! * `model`: the frozen matrices A, S = BR⁻¹B', Q, R⁻¹B' at one time;
//! * `riccati`: the Riccati RK4 step, chunks and checkpoints;
//! * `grid`: the step control (fine in the layers, coarse between);
//! * `constant`: constant coefficients in closed form, by matrix exponentials;
//! * here: the two transition passes (one function, run in either direction)
//!   and the assembly of the trajectory from the layer split.
mod constant;
mod grid;
mod model;
mod riccati;

pub use constant::solve_constant;
pub use grid::{exact_grid, layer_decay, MAX_EXACT_STEPS, RHO_TAUS};

use crate::error::{check_matrix, invalid, try_with_capacity, Result, SprlError};
use crate::layers::solve_split;
use crate::problem::LqProblem;
use model::Model;
use nalgebra::DMatrix;
use riccati::{checkpoints, hermite_mid, riccati_chunk, riccati_rhs, Chunks};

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

/// Bytes one pass may keep before the solver switches to checkpoints
/// (n = 10, m = 5: about 50 000 steps; n = 1: about 530 000).
const MEMORY_BUDGET: usize = 256 << 20;

/// Solves the fixed-endpoint LQ problem with RK4 on `grid` (0 = t_0 < ... <
/// t_N = T; any spacing, e.g. fine in the boundary layers and coarse
/// between). `pa_end` is P_a(T) (the stabilizing ARE root at τ = 1),
/// `pb_start` is P_b(0) (the anti-stabilizing root at τ = 0).
pub fn solve_dichotomy(
    problem: &LqProblem,
    pa_end: &DMatrix<f64>,
    pb_start: &DMatrix<f64>,
    grid: &[f64],
    record_every: usize,
) -> Result<ExactTrajectory> {
    dichotomy_within(problem, pa_end, pb_start, grid, record_every, MEMORY_BUDGET)
}

fn check_grid(grid: &[f64], horizon: f64, record_every: usize) -> Result<()> {
    let steps = grid.len().saturating_sub(1);
    let ends_ok = steps >= 2 && grid[0] == 0.0 && (grid[steps] - horizon).abs() <= 1e-12 * horizon;
    if !ends_ok || steps > 50_000_000 || record_every == 0 {
        return Err(invalid(
            "exact solver grid",
            format!(
                "needs 3 to 5e7 + 1 points from 0 to T = {horizon} and record_every >= 1 (got {} points, record_every {record_every})",
                grid.len()
            ),
        ));
    }
    crate::error::check_finite("exact solver grid", grid)?;
    if grid.windows(2).any(|w| w[1] <= w[0]) {
        return Err(invalid("exact solver grid", "must be strictly increasing"));
    }
    Ok(())
}

/// Transitions and value matrices at the recorded grid points of one pass.
struct PassRecord {
    transition: Vec<DMatrix<f64>>,
    value: Vec<DMatrix<f64>>,
}

/// Integrates the transition of `z' = (A - S P) z` from one end of the grid
/// to the other (`forward`: Φ(t, 0) under P_a; otherwise Ψ(t, T) under
/// P_b), chunk by chunk. In each chunk P is recomputed against the
/// transition's direction (the Riccati equation's stable direction) from
/// its checkpoint, and the model evaluations of that recomputation serve
/// the transition too.
fn transition_pass(
    model: &Model<'_>,
    ts: &[f64],
    chunks: Chunks,
    checkpoints: &[DMatrix<f64>],
    forward: bool,
    recorded: &[usize],
) -> Result<(DMatrix<f64>, PassRecord)> {
    let n = model.states();
    let slot = |k: usize| recorded.binary_search(&k).ok();
    let mut rec = PassRecord {
        transition: vec![DMatrix::<f64>::zeros(n, n); recorded.len()],
        value: vec![DMatrix::<f64>::zeros(n, n); recorded.len()],
    };
    let mut z = DMatrix::<f64>::identity(n, n);
    if let Some(s) = slot(if forward { 0 } else { chunks.steps }) {
        rec.transition[s] = z.clone();
    }
    let order: Vec<usize> = if forward { (0..chunks.count()).collect() } else { (0..chunks.count()).rev().collect() };
    for j in order {
        crate::interrupt::poll()?;
        let (lo, hi) = chunks.bounds(j);
        let start = if forward { hi } else { lo };
        let (p, fr) = riccati_chunk(model, ts, (lo, hi), start, &checkpoints[chunks.checkpoint(start)], true)?;
        let mats: Vec<DMatrix<f64>> = fr.iter().zip(&p).map(|(f, p)| &f.a - &f.s * p).collect();
        let ders: Vec<DMatrix<f64>> = fr.iter().zip(&p).map(|(f, p)| riccati_rhs(f, p)).collect();
        for k in lo..=hi {
            if let Some(s) = slot(k) {
                rec.value[s] = p[k - lo].clone();
            }
        }
        let moves: Vec<(usize, usize)> = if forward {
            (lo..hi).map(|k| (k, k + 1)).collect()
        } else {
            (lo + 1..=hi).rev().map(|k| (k, k - 1)).collect()
        };
        for (from, to) in moves {
            let (i, l) = (from.min(to) - lo, from.max(to) - lo);
            let width = ts[l + lo] - ts[i + lo];
            let fm = model.at(0.5 * (ts[i + lo] + ts[l + lo]))?;
            let mm = &fm.a - &fm.s * hermite_mid(&p[i], &ders[i], &p[l], &ders[l], width);
            z = transition_step(&mats[from - lo], &mm, &mats[to - lo], &z, ts[to] - ts[from]);
            if let Some(s) = slot(to) {
                rec.transition[s] = z.clone();
            }
        }
    }
    if !z.iter().all(|v| v.is_finite()) {
        return Err(SprlError::NonFinite { what: "layer transition matrices (the problem is too stiff for this grid: pass a smaller step to solve_exact, or use method='solve_ivp')".into() });
    }
    Ok((z, rec))
}

/// RK4 step of the matrix ODE `Z' = M(t) Z`, `M = A - S P`, signed step `h`.
fn transition_step(m0: &DMatrix<f64>, mm: &DMatrix<f64>, m1: &DMatrix<f64>, z: &DMatrix<f64>, h: f64) -> DMatrix<f64> {
    let k1 = m0 * z;
    let k2 = mm * (z + &k1 * (0.5 * h));
    let k3 = mm * (z + &k2 * (0.5 * h));
    let k4 = m1 * (z + &k3 * h);
    z + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

fn dichotomy_within(
    problem: &LqProblem,
    pa_end: &DMatrix<f64>,
    pb_start: &DMatrix<f64>,
    grid: &[f64],
    record_every: usize,
    memory_budget: usize,
) -> Result<ExactTrajectory> {
    let (n, m) = (problem.states(), problem.inputs());
    check_matrix("P_a(T)", pa_end, n, n)?;
    check_matrix("P_b(0)", pb_start, n, n)?;
    check_grid(grid, problem.horizon(), record_every)?;
    let steps = grid.len() - 1;
    // Before any pass: both layers' transition and value matrices at every recorded point, then x, p and u.
    let count = steps / record_every + 1 + usize::from(!steps.is_multiple_of(record_every));
    crate::explore::check_memory_of(
        count as f64 * ((4 * n * n + 2 * n + m + 1) * std::mem::size_of::<f64>()) as f64,
        &format!("the exact solution at {count} grid points of {n} states"),
        "horizon",
        "use a shorter horizon or fewer states (with constant coefficients, method = 'expm' records no grid)",
    )?;
    let recorded: Vec<usize> = (0..=steps).filter(|k| k % record_every == 0 || *k == steps).collect();
    let model = Model::new(problem)?;
    // Checkpoint (O(√N n²) memory, every Riccati step taken twice) only when
    // keeping a whole pass (P, its derivative, A - SP and the model at each
    // point: seven matrices, each with its heap block's overhead) would exceed
    // the budget; otherwise one chunk, whose only checkpoints are the given
    // end values.
    let per_point = (6 * n * n + n * m) * std::mem::size_of::<f64>() + 7 * 64;
    let keep = (steps + 1).saturating_mul(per_point) <= memory_budget;
    let chunks = Chunks { steps, chunk: if keep { steps } else { ((steps as f64).sqrt().ceil() as usize).max(1) } };
    let (cp_a, cp_b) = if keep {
        let zero = DMatrix::<f64>::zeros(n, n);
        (vec![zero.clone(), pa_end.clone()], vec![pb_start.clone(), zero])
    } else {
        (checkpoints(&model, grid, chunks, false, pa_end)?, checkpoints(&model, grid, chunks, true, pb_start)?)
    };
    let (phi_t, fwd) = transition_pass(&model, grid, chunks, &cp_a, true, &recorded)?;
    let (_, bwd) = transition_pass(&model, grid, chunks, &cp_b, false, &recorded)?;
    let (a, b) = solve_split(&phi_t, &bwd.transition[0], &problem.x0, &problem.xt)?;
    assemble(&model, grid, &recorded, &fwd, &bwd, a, b, m)
}

/// `x = Φ a + Ψ b` and `p = P_a Φ a + P_b Ψ b` at the recorded points.
#[allow(clippy::too_many_arguments)]
fn assemble(
    model: &Model<'_>,
    ts: &[f64],
    recorded: &[usize],
    fwd: &PassRecord,
    bwd: &PassRecord,
    a: Vec<f64>,
    b: Vec<f64>,
    m: usize,
) -> Result<ExactTrajectory> {
    let n = a.len();
    let (av, bv) = (DMatrix::from_column_slice(n, 1, &a), DMatrix::from_column_slice(n, 1, &b));
    let len = recorded.len();
    let mut out = ExactTrajectory {
        t: try_with_capacity("the exact solution's times", len)?,
        x: try_with_capacity("the exact solution's states", len * n)?,
        p: try_with_capacity("the exact solution's costates", len * n)?,
        u: try_with_capacity("the exact solution's inputs", len * m)?,
        a,
        b,
        cost: 0.0,
    };
    for (s, &k) in recorded.iter().enumerate() {
        let xa = &fwd.transition[s] * &av;
        let xb = &bwd.transition[s] * &bv;
        let p = &fwd.value[s] * &xa + &bwd.value[s] * &xb;
        let u = -(&model.at(ts[k])?.ribt * &p);
        out.t.push(ts[k]);
        out.x.extend((xa + xb).iter());
        out.p.extend(p.iter());
        out.u.extend(u.iter());
    }
    let last = len - 1;
    let dot = crate::linalg::dot;
    out.cost = 0.5 * (dot(&out.p[..n], &out.x[..n]) - dot(&out.p[last * n..], &out.x[last * n..]));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::coeff::Coefficient;
    use crate::plant::Plant;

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
        let plant =
            Plant::new(a, Coefficient::constant(DMatrix::from_row_slice(2, 1, &[0.0, 1.0])).unwrap(), 6.0).unwrap();
        let (q, r) = (
            Coefficient::constant(DMatrix::identity(2, 2)).unwrap(),
            Coefficient::constant(DMatrix::identity(1, 1)).unwrap(),
        );
        let grid: Vec<f64> = (0..=600).map(|k| 6.0 * (k as f64 / 600.0).powf(1.3)).collect();
        let (pa, pb) = (DMatrix::identity(2, 2) * 2.0, DMatrix::identity(2, 2) * -3.0);
        let problem = LqProblem::new(plant, q, r, vec![1.0, -1.0], vec![0.5, 0.2]).unwrap();
        let run = |budget| dichotomy_within(&problem, &pa, &pb, &grid, 7, budget).unwrap();
        let (kept, checkpointed) = (run(MEMORY_BUDGET), run(0));
        assert_eq!(kept.t, checkpointed.t);
        for (what, u, v) in
            [("x", &kept.x, &checkpointed.x), ("p", &kept.p, &checkpointed.p), ("u", &kept.u, &checkpointed.u)]
        {
            let diff = u.iter().zip(v).fold(0.0f64, |s, (a, b)| s.max((a - b).abs()));
            assert!(diff <= 1e-13, "{what}: {diff:e}");
        }
        let last = kept.x.len() - 2;
        assert!((kept.x[last] - 0.5).abs() < 1e-12 && (kept.x[last + 1] - 0.2).abs() < 1e-12);
    }

    /// A grid whose recorded points would exceed the memory budget is refused before any pass (an
    /// unchecked table of n × n matrices per point aborts the host, or is killed, when memory runs out).
    #[test]
    fn a_grid_beyond_the_memory_budget_is_refused_before_the_work() {
        let n = 8;
        let diag = DMatrix::from_fn(n, n, |i, j| if i == j { -1.0 - i as f64 } else { 0.0 });
        let plant = Plant::new(
            Coefficient::constant(diag).unwrap(),
            Coefficient::constant(DMatrix::from_element(n, 1, 1.0)).unwrap(),
            1.0,
        )
        .unwrap();
        let (q, r) = (
            Coefficient::constant(DMatrix::identity(n, n)).unwrap(),
            Coefficient::constant(DMatrix::identity(1, 1)).unwrap(),
        );
        let problem = LqProblem::new(plant, q, r, vec![1.0; n], vec![0.0; n]).unwrap();
        // 2.5e6 points of 8 states: 2192 bytes each, 5.1 GiB (and no pass taken: its error would differ).
        let steps = 2_500_000;
        let grid: Vec<f64> = (0..=steps).map(|k| k as f64 / steps as f64).collect();
        let pd = DMatrix::identity(n, n);
        match dichotomy_within(&problem, &pd, &(-&pd), &grid, 1, MEMORY_BUDGET) {
            Err(SprlError::InvalidArgument { what, reason }) => {
                assert_eq!(what, "horizon");
                assert!(reason.contains("2500001 grid points") && reason.contains("fewer states"), "{reason}");
            }
            other => panic!("expected a refusal, got {:?}", other.map(|t| t.t.len())),
        }
    }
}
