//! The exact solver's step control: RK4 steps that resolve the Hamiltonian
//! inside the two boundary layers, coarse where only the slow drift of the
//! ARE root is left.
//!
//! With ρ the largest `|eig(M_H)|` over the horizon (once for constant
//! coefficients, at [`RHO_TAUS`] points of τ otherwise, so that a
//! mid-horizon spike sets the step too), the step is `min(FINE_STEP/ρ, T/1000)`
//! (global error ≈ (ρh)⁴/120 ≈ 1e-9) on the first and last
//! `LAYER_CUTOFF/μ`, μ the slower layer's decay rate, and `COARSE_STEP/ρ`
//! in between when the horizon is long, where the layers have decayed below
//! e^-36 and P only follows the drift.
use super::model::Model;
use crate::error::{invalid, Result, SprlError};
use crate::layers::LAYER_CUTOFF;
use crate::plant::spectral_radius;
use crate::problem::LqProblem;
use crate::riccati::hamiltonian;
use nalgebra::DMatrix;

/// The exact solver's step budget (about 7 µs per step for n = 1: 30 s).
pub const MAX_EXACT_STEPS: f64 = 4e6;

/// Points of τ ∈ [0, 1] at which a time-varying problem's spectral radius is taken.
pub const RHO_TAUS: usize = 65;

/// `h ρ` inside the boundary layers.
pub(super) const FINE_STEP: f64 = 0.02;

/// `h ρ` between the layers (RK4 is stable to 2.78).
const COARSE_STEP: f64 = 0.5;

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

/// The largest `|eig(M_H)|` over the horizon, `M_H = [[A, −S], [−Q, −A']]`.
fn hamiltonian_radius(model: &Model<'_>, horizon: f64) -> Result<f64> {
    let mut rho = 0.0f64;
    for tau in rho_taus(model.is_constant()) {
        let f = model.at(tau * horizon)?;
        rho = rho.max(spectral_radius(&hamiltonian(&f.a, &f.s, &f.q)));
    }
    if !rho.is_finite() {
        return Err(SprlError::NonFinite {
            what: "the Hamiltonian M_H's eigenvalues (check the coefficients' magnitudes)".into(),
        });
    }
    Ok(rho.max(1e-12))
}

/// The default steps `(h, coarse, ρ)`: `h = min(FINE_STEP/ρ, T/1000)` in the
/// layers and `coarse = COARSE_STEP/ρ` between them.
pub(super) fn default_steps(problem: &LqProblem) -> Result<(f64, f64, f64)> {
    let horizon = problem.horizon();
    let rho = hamiltonian_radius(&Model::new(problem)?, horizon)?;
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
    Ok((h, COARSE_STEP / rho, rho))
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

/// The exact solver's RK4 grid on `[0, T]` (module docs), or `step`'s uniform grid.
/// `mu` is the slower layer's decay rate ([`layer_decay`]).
pub fn exact_grid(problem: &LqProblem, mu: f64, step: Option<f64>) -> Result<Vec<f64>> {
    let horizon = problem.horizon();
    let (fine_h, coarse, rho) = default_steps(problem)?;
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
