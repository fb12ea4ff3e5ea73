//! The exact solver's step control: RK4 steps that resolve the Hamiltonian
//! at the two ends and grow into the boundary layers as they decay.
//!
//! With ρ the largest `|eig(M_H)|` over the horizon (once for constant
//! coefficients, at [`RHO_TAUS`] points of τ otherwise, so that a
//! mid-horizon spike sets the step too), the step at each end is
//! `h = min(FINE_STEP/ρ, T/1000)` (global error ≈ (ρh)⁴/120 ≈ 1e-9) and
//! grows with the distance d from the nearer end as each frozen loop mode
//! decays ([`Steps::at`]), up to `COARSE_STEP/ρ`: a mode's part of the state
//! is below `e^{-|Re λ| d}` of the endpoints there, so each step leaves at
//! most the absolute error of one at the end. On long horizons the middle is
//! carried by the frozen roots instead (`middle`).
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

/// The layers' steps grow as `e^{|Re λ| d GRADING}` with the distance d from their
/// end, λ a frozen loop mode: an RK4 step's error is `(h|λ|)⁵` relative to the
/// mode's part of the state, which decays as `e^{-|Re λ| d}`, so the absolute error
/// each step leaves stays at its size at the end (`GRADING` = 1/5; 1/4 would hold
/// the error per unit time instead, with no margin for the modes' sums).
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

/// `(ρ/|λ|, |Re λ|)` of frozen loop modes ([`Steps`]).
type Modes = Vec<(f64, f64)>;

/// The default step control: `h = min(FINE_STEP/ρ, T/1000)` at the ends, at
/// most `coarse = COARSE_STEP/ρ`, and the frozen loops' modes that grade the
/// steps between.
pub(super) struct Steps {
    pub h: f64,
    pub coarse: f64,
    pub rho: f64,
    /// The slowest frozen loop's decay rate over τ, `min |Re eig(M_H)|`.
    pub slowest: f64,
    /// `(ρ/|λ|, |Re λ|)` of the Hamiltonian's eigenvalues over τ, those not
    /// dominated (another is at most as large in both).
    modes: Modes,
    /// Each mode's share of the step ([`Steps::at`]): `(4n)^{-1/5}`.
    share: f64,
}

impl Steps {
    /// These steps with the ends' layer decay `mu` ([`layer_decay`], from the gains that size the
    /// layers) as one more mode, at the fastest mode's scale, where it is slower than the frozen loops'
    /// (beyond rounding: the ARE gains' loops have the Hamiltonian's rates to ~1e-12).
    pub(super) fn with_ends(mut self, mu: f64) -> Self {
        if mu < self.slowest * (1.0 - 1e-6) {
            self.slowest = mu;
            self.modes.insert(0, (1.0, mu));
        }
        self
    }

    /// The step at distance `d` from a layer's end, up to `coarse`: the larger of `h e^{GRADING μ d}`
    /// (μ = `slowest`) and `h s min_i (ρ/|λ_i|) e^{GRADING |Re λ_i| d}` over the frozen loop modes
    /// λ_i. A mode's RK4 error per step is `(h|λ_i|)⁵/120` of its part of the state, which decays as
    /// `e^{-|Re λ_i| d}`: the first keeps every mode's error per step at most the fastest's at the end,
    /// the second each mode's at `s⁵ = 1/(4n)` of it (a quarter of it for all n modes together), so
    /// that a stiff mode that has decayed no longer holds the step down (a lightly damped fast one does).
    fn at(&self, d: f64) -> f64 {
        let by_mode = self.modes.iter().fold(f64::INFINITY, |s, &(a, b)| s.min(a * (GRADING * b * d).exp()));
        (self.h * (GRADING * self.slowest * d).exp().max(self.share * by_mode)).min(self.coarse)
    }

    /// Distances `0 ..= edge` into a layer, steps [`Steps::at`], the last one shortened to end
    /// at `edge`; `None` beyond `max_steps`.
    pub(super) fn layer(&self, edge: f64, max_steps: f64) -> Option<Vec<f64>> {
        let mut d = vec![0.0];
        while d[d.len() - 1] < edge {
            if d.len() as f64 > max_steps {
                return None;
            }
            let last = d[d.len() - 1];
            d.push((last + self.at(last)).min(edge));
        }
        Some(d)
    }

    /// At least and at most how many steps [`Steps::layer`] takes to `edge`, before any is made:
    /// every step is at most `coarse` and at least `h e^{GRADING μ d}` (μ = `slowest`: each
    /// mode's `ρ/|λ_i| ≥ 1` and `|Re λ_i| ≥ μ`), `∫ dd / step(d)` in closed form.
    pub(super) fn count_bounds(&self, edge: f64) -> (f64, f64) {
        let g = GRADING * self.slowest;
        let reach = (self.coarse / self.h).ln() / g;
        let most = if edge <= reach {
            -(-g * edge).exp_m1() / (g * self.h)
        } else {
            (1.0 - self.h / self.coarse) / (g * self.h) + (edge - reach) / self.coarse
        };
        (edge / self.coarse, most)
    }
}

/// `(ρ, min |Re λ|, modes)` of the Hamiltonian `M_H = [[A, −S], [−Q, −A']]` over the horizon: ρ the
/// largest `|eig(M_H)|`, and its stable eigenvalues' modes `(ρ/|λ|, |Re λ|)` not dominated by another
/// (M_H's stable eigenvalues are the frozen LQR loop's, and by its symmetry the reversed pair's loop
/// has the same rates, wherever the frozen pairs are stabilizable and detectable, as the ends are
/// checked to be).
fn hamiltonian_spectrum(model: &Model<'_>, horizon: f64) -> Result<(f64, f64, Modes)> {
    let (mut rho, mut stable) = (0.0f64, Vec::new());
    for tau in rho_taus(model.is_constant()) {
        let f = model.at(tau * horizon)?;
        match eigenvalues(&hamiltonian(&f.a, &f.s, &f.q)) {
            Some(eig) => {
                for z in eig {
                    rho = rho.max(z.norm());
                    if z.re <= 0.0 {
                        stable.push((z.norm(), -z.re));
                    }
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
    let rho = rho.max(1e-12);
    let slowest = stable.iter().map(|&(_, re)| re).fold(f64::INFINITY, f64::min);
    // The lower envelope of h a e^{g b d}: by a = ρ/|λ| rising, each kept mode decays slower than all before.
    let mut modes: Vec<(f64, f64)> = stable.iter().map(|&(norm, re)| (rho / norm.max(1e-300), re)).collect();
    modes.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
    let mut kept: Vec<(f64, f64)> = Vec::new();
    for mode in modes {
        if kept.last().is_none_or(|&(_, b)| mode.1 < b) {
            kept.push(mode);
        }
    }
    Ok((rho, slowest, kept))
}

/// The default step control ([`Steps`]).
pub(super) fn default_steps(problem: &LqProblem) -> Result<Steps> {
    let horizon = problem.horizon();
    let (rho, slowest, modes) = hamiltonian_spectrum(&Model::new(problem)?, horizon)?;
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
    let share = (4.0 * problem.states() as f64).powf(-1.0 / 5.0);
    Ok(Steps { h, coarse: COARSE_STEP / rho, rho, slowest, modes, share })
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

/// The ends' layer decay ([`layer_decay`], from the gains `ka`, `kb` that size the layers) and the
/// default step control graded by it.
pub(super) fn end_steps(problem: &LqProblem, ka: &DMatrix<f64>, kb: &DMatrix<f64>) -> Result<(f64, Steps)> {
    let mu = layer_decay(problem, ka, kb)?;
    Ok((mu, default_steps(problem)?.with_ends(mu)))
}

/// The exact solver's RK4 grid on `[0, T]` (module docs): graded from both ends to T/2, or `step`'s
/// uniform grid. `mu` is the slower layer's decay rate at the ends ([`layer_decay`]).
pub fn exact_grid(problem: &LqProblem, mu: f64, step: Option<f64>) -> Result<Vec<f64>> {
    graded_grid(problem, mu, &default_steps(problem)?.with_ends(mu), step)
}

/// [`exact_grid`] on step control already made for the ends' `mu` (the Hamiltonian's spectrum over τ is
/// its cost: one eigensolve at each of [`RHO_TAUS`] points).
pub(super) fn graded_grid(problem: &LqProblem, mu: f64, steps: &Steps, step: Option<f64>) -> Result<Vec<f64>> {
    let horizon = problem.horizon();
    let (coarse, rho) = (steps.coarse, steps.rho);
    let h = step.unwrap_or(steps.h);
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
    // Graded from both ends to T/2 where the loops decay.
    if step.is_none() && steps.slowest > 0.0 && steps.slowest.is_finite() {
        let half = 0.5 * horizon;
        // Refused before any step is made where even `coarse` steps would not fit.
        let (least, _) = steps.count_bounds(half);
        let budget = 0.5 * MAX_EXACT_STEPS;
        let layer = if least > budget { None } else { steps.layer(half, budget) };
        let Some(d) = layer else { return Err(over_budget(2.0 * least.max(budget), h, rho, horizon)) };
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
