//! The exact solver's step control: RK4 steps that resolve the Hamiltonian
//! at the two ends and grow into the boundary layers as they decay.
//!
//! With ρ the largest `|eig(M_H)|` over the horizon (once for constant
//! coefficients, at [`RHO_TAUS`] points of τ otherwise, so that a
//! mid-horizon spike sets the step too), the step at each end is
//! `h = min(FINE_STEP/ρ, T/1000)` (global error ≈ (ρh)⁴/120 ≈ 1e-9) and
//! grows as `h e^{μ d GRADING}` with the distance d from the nearer end, up
//! to `COARSE_STEP/ρ`, μ the slowest frozen loop's decay rate over τ: the
//! state there is below `e^{-μ d}` of the endpoints, so each step leaves the
//! absolute error of one at the end. On long horizons the middle is carried
//! by the frozen roots instead (`middle`).
use super::model::Model;
use crate::error::{invalid, Result, SprlError};
use crate::layers::LAYER_CUTOFF;
use crate::problem::LqProblem;
use crate::riccati::{eigenvalues, hamiltonian};
use nalgebra::DMatrix;

/// The exact solver's step budget (about 7 µs per step for n = 1: 30 s).
pub const MAX_EXACT_STEPS: f64 = 4e6;

/// Points of τ ∈ [0, 1] at which a time-varying problem's spectral radius is taken.
pub const RHO_TAUS: usize = 65;

/// `h ρ` inside the boundary layers.
pub(super) const FINE_STEP: f64 = 0.02;

/// `h ρ` between the layers (RK4 is stable to 2.78).
const COARSE_STEP: f64 = 0.5;

/// The layers' steps grow as `e^{μ d GRADING}` with the distance d from their
/// end: an RK4 step's error is `(hρ)⁴` relative to the state, which decays as
/// `e^{-μ d}`, so the absolute error each step leaves stays at its size at the
/// end (read from `GRADING` = 1/4, with a margin for the slower modes' sums).
pub(super) const GRADING: f64 = 0.2;

/// The slower layer's decay rate `μ = min(−max Re eig(A(0) − B(0)K_a), min Re eig(A(1) − B(1)K_b))`.
pub fn layer_decay(problem: &LqProblem, ka: &DMatrix<f64>, kb: &DMatrix<f64>) -> Result<f64> {
    let (n, m) = (problem.states(), problem.inputs());
    crate::error::check_matrix("K_a", ka, m, n)?;
    crate::error::check_matrix("K_b", kb, m, n)?;
    let plant = &problem.plant;
    let (a0, b0, a1, b1) = (plant.a.eval(0.0), plant.b.eval(0.0), plant.a.eval(1.0), plant.b.eval(1.0));
    let fast_a = crate::riccati::max_real_part(&(&a0 - &b0 * ka));
    let fast_b = crate::riccati::max_real_part(&(-(&a1 - &b1 * kb)));
    Ok((-fast_a).min(-fast_b))
}

/// The points of τ at which the step control (and the long-horizon middle's
/// roots) look at a problem: one when it is constant, [`RHO_TAUS`] otherwise.
pub(super) fn rho_taus(constant: bool) -> Vec<f64> {
    if constant {
        vec![0.0]
    } else {
        (0..RHO_TAUS).map(|k| k as f64 / (RHO_TAUS - 1) as f64).collect()
    }
}

/// Distances `0 ..= edge` into a layer decaying at `mu`: steps `h e^{μ d GRADING}`
/// up to `coarse`, the last one shortened to end at `edge`.
pub(super) fn layer_steps(edge: f64, h: f64, coarse: f64, mu: f64) -> Vec<f64> {
    let mut d = vec![0.0];
    while d[d.len() - 1] < edge {
        let last = d[d.len() - 1];
        d.push((last + (h * (mu * last * GRADING).exp()).min(coarse)).min(edge));
    }
    d
}

/// How many steps [`layer_steps`] takes to `edge`, before any is made: `∫ dd / step(d)`.
fn layer_step_count(edge: f64, h: f64, coarse: f64, mu: f64) -> f64 {
    let g = GRADING * mu;
    let reach = (coarse / h).ln() / g;
    if edge <= reach {
        -(-g * edge).exp_m1() / (g * h)
    } else {
        (1.0 - h / coarse) / (g * h) + (edge - reach) / coarse
    }
}

/// The largest `|eig(M_H)|` over the horizon, `M_H = [[A, −S], [−Q, −A']]`, and the smallest
/// `|Re eig(M_H)|`: the slowest frozen loop's decay rate (M_H's stable eigenvalues are the frozen
/// LQR loop's, and by its symmetry the reversed pair's loop has the same rates, wherever the frozen
/// pairs are stabilizable and detectable, as the ends are checked to be).
fn hamiltonian_spectrum(model: &Model<'_>, horizon: f64) -> Result<(f64, f64)> {
    let (mut rho, mut slowest) = (0.0f64, f64::INFINITY);
    for tau in rho_taus(model.is_constant()) {
        let f = model.at(tau * horizon)?;
        match eigenvalues(&hamiltonian(&f.a, &f.s, &f.q)) {
            Some(eig) => {
                for z in eig {
                    rho = rho.max(z.norm());
                    slowest = slowest.min(z.re.abs());
                }
            }
            None => rho = f64::INFINITY,
        }
    }
    if !rho.is_finite() {
        return Err(SprlError::NonFinite {
            what: "the Hamiltonian M_H's eigenvalues (check the coefficients' magnitudes)".into(),
        });
    }
    Ok((rho.max(1e-12), slowest))
}

/// The default steps `(h, coarse, ρ)` ([`default_steps`]) and the slowest
/// frozen loop's decay rate over τ ([`hamiltonian_spectrum`]).
fn steps_and_decay(problem: &LqProblem) -> Result<(f64, f64, f64, f64)> {
    let horizon = problem.horizon();
    let (rho, slowest) = hamiltonian_spectrum(&Model::new(problem)?, horizon)?;
    let h = (FINE_STEP / rho).min(horizon / 1000.0);
    if h <= 0.0 {
        return Err(invalid(
            "horizon",
            format!(
                "T = {horizon:e} is too short for the exact solver: its step T/1000 underflows to 0; use a \
                 horizon above 1e-300, or rescale time"
            ),
        ));
    }
    Ok((h, COARSE_STEP / rho, rho, slowest))
}

/// The default steps `(h, coarse, ρ)`: `h = min(FINE_STEP/ρ, T/1000)` at the
/// ends and `coarse = COARSE_STEP/ρ` at most.
pub(super) fn default_steps(problem: &LqProblem) -> Result<(f64, f64, f64)> {
    steps_and_decay(problem).map(|(h, coarse, rho, _)| (h, coarse, rho))
}

/// The refusal of a grid of `steps` beyond [`MAX_EXACT_STEPS`].
pub(super) fn over_budget(steps: f64, h: f64, rho: f64, horizon: f64) -> SprlError {
    invalid(
        "exact solver",
        format!(
            "needs about {steps:.2e} RK4 steps (step {h:.2e} for the Hamiltonian's spectral radius {rho:.3e} \
             over T = {horizon}), beyond its budget of {MAX_EXACT_STEPS:.0e} (about 30 s): the horizon is too \
             long or the problem too stiff for it; shorten the horizon or rescale the problem"
        ),
    )
}

/// The exact solver's RK4 grid on `[0, T]` (module docs): graded from both ends to T/2, or `step`'s
/// uniform grid. `mu` is the slower layer's decay rate at the ends ([`layer_decay`]).
pub fn exact_grid(problem: &LqProblem, mu: f64, step: Option<f64>) -> Result<Vec<f64>> {
    let horizon = problem.horizon();
    let (fine_h, coarse, rho, slowest) = steps_and_decay(problem)?;
    let h = step.unwrap_or(fine_h);
    if !(h.is_finite() && h > 0.0) {
        return Err(invalid("step", format!("must be finite and > 0, got {h}")));
    }
    if step.is_some() && (h > horizon || h * rho > 2.0) {
        return Err(invalid(
            "step",
            format!(
                "{h} is too large: it must be below T = {horizon} and 2/ρ = {:.3e} (RK4's stability on the \
                 Hamiltonian's spectral radius ρ)",
                2.0 / rho
            ),
        ));
    }
    // Graded from both ends to T/2 by the slower of the ends' loops and the frozen ones on the way.
    let slowest = slowest.min(mu);
    if step.is_none() && slowest > 0.0 && slowest.is_finite() {
        let half = 0.5 * horizon;
        let steps = 2.0 * layer_step_count(half, h, coarse, slowest);
        if steps > MAX_EXACT_STEPS {
            return Err(over_budget(steps, h, rho, horizon));
        }
        let d = layer_steps(half, h, coarse, slowest);
        let mut grid = d.clone();
        grid.extend(d.iter().rev().skip(1).map(|x| horizon - x));
        let last = grid.len() - 1;
        grid[last] = horizon;
        return Ok(grid);
    }
    // No decay rate to grade by: `h` throughout, or `coarse` between layers of `LAYER_CUTOFF/μ`.
    let layer = if mu > 0.0 { LAYER_CUTOFF / mu } else { f64::INFINITY };
    let inner = horizon.min(2.0 * layer);
    let fine = inner / h
        + match step {
            None => (horizon - 2.0 * layer).max(0.0) * rho / COARSE_STEP,
            Some(_) => (horizon - inner) / h,
        };
    if fine > MAX_EXACT_STEPS {
        return Err(over_budget(fine, h, rho, horizon));
    }
    if step.is_none() && horizon > 2.0 * layer + 100.0 * coarse && coarse > 2.0 * h {
        let n_f = (layer / h).ceil() as usize;
        let edge = n_f as f64 * h;
        let n_c = ((horizon - 2.0 * edge) / coarse).ceil() as usize;
        let mut grid = linspace(0.0, edge, n_f);
        grid.extend(&linspace(edge, horizon - edge, n_c)[1..]);
        grid.extend(&linspace(horizon - edge, horizon, n_f)[1..]);
        return Ok(grid);
    }
    let steps = ((horizon / h - 1e-9).ceil() as usize).max(2);
    let mut grid = linspace(0.0, horizon, steps);
    grid[steps] = horizon;
    Ok(grid)
}

/// `steps + 1` equally spaced points from `a` to `b`, both ends exact.
pub(super) fn linspace(a: f64, b: f64, steps: usize) -> Vec<f64> {
    let mut v: Vec<f64> = (0..=steps).map(|k| a + (b - a) * (k as f64 / steps as f64)).collect();
    v[steps] = b;
    v
}
