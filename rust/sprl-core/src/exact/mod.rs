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
//! * `middle`: long horizons, whose middle is carried by the frozen ARE roots
//!   at a cost that does not grow with T ([`solve_layered`]);
//! * here: the two transition passes (one function, run in either direction)
//!   and the assembly of the trajectory from the layer split.
mod constant;
mod grid;
mod middle;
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

impl PassRecord {
    fn zeros(n: usize, len: usize) -> Self {
        PassRecord { transition: vec![DMatrix::<f64>::zeros(n, n); len], value: vec![DMatrix::<f64>::zeros(n, n); len] }
    }

    /// A piece's record at slots `offset..`, its transitions times `right` (the transition into the piece).
    fn put(&mut self, piece: PassRecord, offset: usize, right: Option<&DMatrix<f64>>) {
        for (s, (z, p)) in piece.transition.into_iter().zip(piece.value).enumerate() {
            self.transition[offset + s] = match right {
                Some(r) => z * r,
                None => z,
            };
            self.value[offset + s] = p;
        }
    }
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
    let mut rec = PassRecord::zeros(n, recorded.len());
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

/// The dichotomy's end values and the layer gains: `P_a(T)` (the stabilizing
/// root at τ = 1), `P_b(0)` (the anti-stabilizing root at τ = 0, the reversed
/// pair's root negated), `K_a` at τ = 0 and `K_b` at τ = 1 (the reversed pair's).
#[derive(Debug, Clone)]
pub struct EndpointRoots {
    pub pa_end: DMatrix<f64>,
    pub pb_start: DMatrix<f64>,
    pub ka: DMatrix<f64>,
    pub kb: DMatrix<f64>,
}

/// [`EndpointRoots`] by the core's checked ARE solver: four roots, or two
/// when the coefficients are constant.
pub fn endpoint_roots(problem: &LqProblem) -> Result<EndpointRoots> {
    let frozen = |tau: f64, sign: f64| {
        let (a, b) = (problem.plant.a.eval(tau) * sign, problem.plant.b.eval(tau) * sign);
        crate::riccati::care(&a, &b, &problem.q.eval(tau), &problem.r.eval(tau))
    };
    let (initial_0, reversed_0) = (frozen(0.0, 1.0)?, frozen(0.0, -1.0)?);
    let (initial_1, reversed_1) = if problem.is_constant() {
        (initial_0.clone(), reversed_0.clone())
    } else {
        (frozen(1.0, 1.0)?, frozen(1.0, -1.0)?)
    };
    Ok(EndpointRoots { pa_end: initial_1.p, pb_start: -reversed_0.p, ka: initial_0.k, kb: reversed_1.k })
}

/// The exact optimum by RK4 on the layered grid of long horizons (the
/// middle carried by the frozen roots: `middle`'s docs), or on
/// [`exact_grid`]'s when the horizon is too short for a middle. The layer
/// gains in `roots` size the layers ([`layer_decay`]).
pub fn solve_layered(problem: &LqProblem, roots: &EndpointRoots, record_every: usize) -> Result<ExactTrajectory> {
    let (pa_end, pb_start) = (&roots.pa_end, &roots.pb_start);
    let (mu, steps) = grid::end_steps(problem, &roots.ka, &roots.kb)?;
    match middle::layered(problem, mu, &steps) {
        Some(layered) => {
            let count = (layered.grid.len() - 1) as f64;
            if count > MAX_EXACT_STEPS {
                return Err(grid::over_budget(count, steps.h, steps.rho, problem.horizon()));
            }
            layered_within(problem, pa_end, pb_start, &layered, record_every, MEMORY_BUDGET)
        }
        None => {
            let grid = grid::graded_grid(problem, mu, &steps, None)?;
            dichotomy_within(problem, pa_end, pb_start, &grid, record_every, MEMORY_BUDGET)
        }
    }
}

/// The checks before any pass and the recorded grid indices.
fn prepare(
    problem: &LqProblem,
    pa_end: &DMatrix<f64>,
    pb_start: &DMatrix<f64>,
    grid: &[f64],
    record_every: usize,
) -> Result<Vec<usize>> {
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
    Ok((0..=steps).filter(|k| k % record_every == 0 || *k == steps).collect())
}

/// One transition pass over `ts` by RK4 ([`transition_pass`]), with P given
/// at the pass's far end (`forward`: P_a at the last point) or its start (P_b
/// at the first). Checkpointed (O(√N n²) memory, every Riccati step taken
/// twice) only when keeping the whole pass (P, its derivative, A - SP and the
/// model at each point: seven matrices, each with its heap block's overhead)
/// would exceed the budget.
fn rk4_pass(
    model: &Model<'_>,
    ts: &[f64],
    p_given: &DMatrix<f64>,
    forward: bool,
    recorded: &[usize],
    memory_budget: usize,
) -> Result<(DMatrix<f64>, PassRecord)> {
    let (n, m) = (model.states(), model.inputs());
    let steps = ts.len() - 1;
    let per_point = (6 * n * n + n * m) * std::mem::size_of::<f64>() + 7 * 64;
    let keep = (steps + 1).saturating_mul(per_point) <= memory_budget;
    let chunks = Chunks { steps, chunk: if keep { steps } else { ((steps as f64).sqrt().ceil() as usize).max(1) } };
    let cps = if keep {
        let zero = DMatrix::<f64>::zeros(n, n);
        if forward {
            vec![zero, p_given.clone()]
        } else {
            vec![p_given.clone(), zero]
        }
    } else {
        checkpoints(model, ts, chunks, !forward, p_given)?
    };
    transition_pass(model, ts, chunks, &cps, forward, recorded)
}

fn dichotomy_within(
    problem: &LqProblem,
    pa_end: &DMatrix<f64>,
    pb_start: &DMatrix<f64>,
    grid: &[f64],
    record_every: usize,
    memory_budget: usize,
) -> Result<ExactTrajectory> {
    let recorded = prepare(problem, pa_end, pb_start, grid, record_every)?;
    let model = Model::new(problem)?;
    let (phi_t, fwd) = rk4_pass(&model, grid, pa_end, true, &recorded, memory_budget)?;
    let (_, bwd) = rk4_pass(&model, grid, pb_start, false, &recorded, memory_budget)?;
    let (a, b) = solve_split(&phi_t, &bwd.transition[0], &problem.x0, &problem.xt)?;
    assemble(&model, grid, &recorded, &fwd, &bwd, a, b, problem.inputs())
}

/// [`dichotomy_within`] on a layered grid: RK4 in the two layers, each
/// layer's far Riccati solution started from the quasi-static root at its
/// inner edge, and the middle by [`middle::middle_pass`].
fn layered_within(
    problem: &LqProblem,
    pa_end: &DMatrix<f64>,
    pb_start: &DMatrix<f64>,
    layered: &middle::Layered,
    record_every: usize,
    memory_budget: usize,
) -> Result<ExactTrajectory> {
    let grid = &layered.grid;
    let recorded = prepare(problem, pa_end, pb_start, grid, record_every)?;
    let model = Model::new(problem)?;
    let (n, steps, lo, hi) = (problem.states(), grid.len() - 1, layered.lo, layered.hi);
    let (pa_lo, _) = layered.roots.at(grid[lo]);
    let (_, pb_hi) = layered.roots.at(grid[hi]);
    // The recorded indices in [from, to], shifted to the piece, and the slot of the first.
    let piece = |from: usize, to: usize| {
        let first = recorded.partition_point(|&k| k < from);
        let own: Vec<usize> = recorded[first..].iter().take_while(|&&k| k <= to).map(|&k| k - from).collect();
        (own, first)
    };
    let ((initial, at_0), (terminal, at_hi)) = (piece(0, lo), piece(hi, steps));

    // Φ(t, 0): the initial layer, the middle, then the terminal layer times Φ(t_hi, 0).
    let mut fwd = PassRecord::zeros(n, recorded.len());
    let (z, rec) = rk4_pass(&model, &grid[..=lo], &pa_lo, true, &initial, memory_budget)?;
    fwd.put(rec, at_0, None);
    let z = middle::middle_pass(&model, layered, true, z, &recorded, &mut fwd)?;
    let (z_end, rec) = rk4_pass(&model, &grid[hi..], pa_end, true, &terminal, memory_budget)?;
    fwd.put(rec, at_hi, Some(&z));
    let phi_t = z_end * z;

    // Ψ(t, T): the terminal layer, the middle, then the initial layer times Ψ(t_lo, T).
    let mut bwd = PassRecord::zeros(n, recorded.len());
    let (w, rec) = rk4_pass(&model, &grid[hi..], &pb_hi, false, &terminal, memory_budget)?;
    bwd.put(rec, at_hi, None);
    let w = middle::middle_pass(&model, layered, false, w, &recorded, &mut bwd)?;
    let (_, rec) = rk4_pass(&model, &grid[..=lo], pb_start, false, &initial, memory_budget)?;
    bwd.put(rec, at_0, Some(&w));

    let (a, b) = solve_split(&phi_t, &bwd.transition[0], &problem.x0, &problem.xt)?;
    assemble(&model, grid, &recorded, &fwd, &bwd, a, b, problem.inputs())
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

    /// A two-state plant whose A drifts in τ (so the middle's roots move), on horizon `t`.
    fn drifting(t: f64) -> LqProblem {
        let a = Coefficient::polynomial(vec![
            DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -1.0, -0.4]),
            DMatrix::from_row_slice(2, 2, &[0.0, 0.0, -0.5, 0.3]),
        ])
        .unwrap();
        let b = Coefficient::constant(DMatrix::from_row_slice(2, 1, &[0.0, 1.0])).unwrap();
        let (q, r) = (
            Coefficient::constant(DMatrix::identity(2, 2)).unwrap(),
            Coefficient::constant(DMatrix::identity(1, 1)).unwrap(),
        );
        LqProblem::new(Plant::new(a, b, t).unwrap(), q, r, vec![1.0, -0.5], vec![0.3, 0.2]).unwrap()
    }

    /// The scalar closed forms (a = -1, b = q = r = 1): `P_a = √2 − 1`; the
    /// reversed pair (1, −1) has the root `1 + √2`, so `P_b(0) = −(1 + √2)` and
    /// `K_b = −(1 + √2)`.
    #[test]
    fn endpoint_roots_are_the_scalar_closed_forms() {
        let one = |v: f64| Coefficient::constant(DMatrix::from_element(1, 1, v)).unwrap();
        let problem =
            LqProblem::new(Plant::new(one(-1.0), one(1.0), 10.0).unwrap(), one(1.0), one(1.0), vec![1.0], vec![0.0])
                .unwrap();
        let roots = endpoint_roots(&problem).unwrap();
        let s2 = 2f64.sqrt();
        for (got, want) in [(&roots.pa_end, s2 - 1.0), (&roots.ka, s2 - 1.0), (&roots.pb_start, -1.0 - s2)] {
            assert!((got[(0, 0)] - want).abs() <= 4.0 * f64::EPSILON * want.abs(), "{got} {want}");
        }
        assert!((roots.kb[(0, 0)] + 1.0 + s2).abs() <= 4.0 * f64::EPSILON * (1.0 + s2));
    }

    /// `solve_layered` against full RK4 of both Riccati equations on `grid`'s points each cut into four
    /// (256× less step error), to the default step's documented error (ρh)⁴/120 of the endpoints' unit
    /// scale, or of each signal's own scale when `per_signal`; the costs to 1e-10.
    fn assert_matches_refined_rk4(problem: &LqProblem, roots: &EndpointRoots, grid: &[f64], per_signal: bool) {
        let fine: Vec<f64> = grid
            .windows(2)
            .flat_map(|w| (0..4).map(move |j| w[0] + (w[1] - w[0]) * j as f64 / 4.0))
            .chain([problem.horizon()])
            .collect();
        let got = solve_layered(problem, roots, 1).unwrap();
        let full = dichotomy_within(problem, &roots.pa_end, &roots.pb_start, &fine, 4, MEMORY_BUDGET).unwrap();
        assert_eq!(got.t.len(), full.t.len());
        for (what, u, v) in [("x", &got.x, &full.x), ("u", &got.u, &full.u)] {
            let diff = u.iter().zip(v).fold(0.0f64, |s, (a, b)| s.max((a - b).abs()));
            let scale = if per_signal { v.iter().fold(1.0f64, |s, a| s.max(a.abs())) } else { 1.0 };
            assert!(diff <= grid::FINE_STEP.powi(4) / 120.0 * scale, "{what}: {diff:e} of {scale:e}");
        }
        assert!((got.cost - full.cost).abs() <= 1e-10 * full.cost, "{} {}", got.cost, full.cost);
    }

    /// The layered solve (graded layers, the middle on the frozen roots) against
    /// full RK4 of both Riccati equations on the same points each cut into four:
    /// 256× less step error in the layers, and the middle integrated, not frozen.
    /// Agreement to the default step's documented error (ρh)⁴/120 = 1.3e-9 of
    /// the endpoints' unit scale (`FINE_STEP = ρh`; measured 1.03e-9, of
    /// which uniform layers leave 5.1e-10); the middle itself contributes below
    /// e^-36 against the endpoints.
    #[test]
    fn the_layered_solve_matches_full_rk4_on_a_refined_grid() {
        let problem = drifting(400.0);
        let roots = endpoint_roots(&problem).unwrap();
        let (mu, steps) = grid::end_steps(&problem, &roots.ka, &roots.kb).unwrap();
        let layered = middle::layered(&problem, mu, &steps).expect("T = 400 has a middle");
        assert_matches_refined_rk4(&problem, &roots, &layered.grid, false);
    }

    /// A horizon too short for a middle: the two graded layers meet at T/2. Against full RK4 on the same
    /// points each cut into four (256× less step error), to the default step's documented error
    /// (ρh)⁴/120 = 1.3e-9 of the endpoints' unit scale (measured: x 1.05e-9, u 9.6e-10). The grading
    /// saves steps: 1 044 here, where a uniform grid of the finest step has 4 029.
    #[test]
    fn a_short_horizon_grades_both_layers_to_the_middle() {
        let problem = drifting(60.0);
        let roots = endpoint_roots(&problem).unwrap();
        let (mu, steps) = grid::end_steps(&problem, &roots.ka, &roots.kb).unwrap();
        let (h, coarse) = (steps.h, steps.coarse);
        assert!(middle::layered(&problem, mu, &steps).is_none(), "T = 60 is too short for a middle");
        let grid = exact_grid(&problem, mu, None).unwrap();
        let steps: Vec<f64> = grid.windows(2).map(|w| w[1] - w[0]).collect();
        assert!(steps.iter().all(|&s| s > 0.0 && s <= coarse * (1.0 + 1e-12)));
        assert!((steps[0] - h).abs() <= 1e-12 * h && (steps[steps.len() - 1] - h).abs() <= 1e-9 * h);
        let uniform = (problem.horizon() / h).ceil();
        assert!((steps.len() as f64) < uniform / 2.0, "{} of {uniform}", steps.len());
        assert_matches_refined_rk4(&problem, &roots, &grid, false);
    }

    /// A stiff time-varying plant (a -60 s⁻¹ mode beside slow ones, no middle at T = 40): once the stiff
    /// mode has decayed it no longer holds the steps down (`Steps::at`). Against full RK4 on the same
    /// points each cut into four, to the documented (ρh)⁴/120 of each signal's scale (measured: x 3.2e-10,
    /// u 2.3e-8 of its 45, as grading by the slowest loop alone leaves), in 6 459 steps where that grading
    /// takes 47 222 (the floor, T/coarse, is 5 760).
    #[test]
    fn a_decayed_stiff_mode_no_longer_holds_the_steps_down() {
        let a = Coefficient::polynomial(vec![
            DMatrix::from_row_slice(3, 3, &[-60.0, 1.0, 0.0, 0.0, -0.2, 1.0, 0.0, -1.0, -0.3]),
            DMatrix::from_row_slice(3, 3, &[-12.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.3, 0.0]),
        ])
        .unwrap();
        let b = Coefficient::constant(DMatrix::from_row_slice(3, 1, &[1.0, 0.0, 1.0])).unwrap();
        let (q, r) = (
            Coefficient::constant(DMatrix::identity(3, 3)).unwrap(),
            Coefficient::constant(DMatrix::identity(1, 1)).unwrap(),
        );
        let problem =
            LqProblem::new(Plant::new(a, b, 40.0).unwrap(), q, r, vec![1.0, -0.5, 0.8], vec![0.3, 0.2, -0.4]).unwrap();
        let roots = endpoint_roots(&problem).unwrap();
        let (mu, steps) = grid::end_steps(&problem, &roots.ka, &roots.kb).unwrap();
        assert!(middle::layered(&problem, mu, &steps).is_none(), "T = 40 is too short for a middle");
        let grid = exact_grid(&problem, mu, None).unwrap();
        let (_, slowest_only) = steps.count_bounds(20.0);
        let count = (grid.len() - 1) as f64;
        assert!(count < 0.2 * 2.0 * slowest_only, "{count} of {}", 2.0 * slowest_only);
        assert_matches_refined_rk4(&problem, &roots, &grid, true);
    }

    /// The layered grid's size grows like log T: from T = 1e3 to 1e5 by a few
    /// dozen of the middle's growing steps, where RK4's own grid grows 100×.
    #[test]
    fn the_layered_grid_barely_grows_with_the_horizon() {
        let size = |t: f64| {
            let problem = drifting(t);
            let roots = endpoint_roots(&problem).unwrap();
            let (mu, steps) = grid::end_steps(&problem, &roots.ka, &roots.kb).unwrap();
            let layered = middle::layered(&problem, mu, &steps).expect("a middle");
            (layered.grid.len(), exact_grid(&problem, mu, None).unwrap().len())
        };
        let ((short, rk4_short), (long, rk4_long)) = (size(1e3), size(1e5));
        assert!(long < short + 60, "{short} -> {long}");
        assert!(rk4_long > 20 * rk4_short, "{rk4_short} -> {rk4_long}");
        let solved = solve_layered(&drifting(1e5), &endpoint_roots(&drifting(1e5)).unwrap(), 1).unwrap();
        let last = solved.x.len() - 2;
        assert!((solved.x[last] - 0.3).abs() < 1e-10 && (solved.x[last + 1] - 0.2).abs() < 1e-10);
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
