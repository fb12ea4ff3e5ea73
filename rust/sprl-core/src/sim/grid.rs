//! The closed loop's step control: RK4 steps that resolve the behaviour loop
//! and each boundary layer while it is alive, coarse where neither is.
//!
//! A layer mode λ of `M_a` is alive on `[0, LAYER_CUTOFF/μ]` (μ = −Re λ, its
//! decay rate) and needs `h|λ| ≤ RHO_STEP` there; a mode of `M_b` likewise on
//! the last `LAYER_CUTOFF/μ` before T. Between the breakpoints where modes die
//! the step is constant, so the grid is a few segments of equal steps: a 1e-4 s
//! layer is resolved in its 3.6 ms without a 1e-6 s step over the whole horizon.
use crate::error::{invalid, Result};
use crate::layers::{CompositeGains, LAYER_CUTOFF};
use crate::plant::{MAX_STEPS, RHO_STEP};
use crate::problem::LqProblem;
use nalgebra::DMatrix;

/// A run of `steps` equal RK4 steps of `h` from `t0`, recorded every
/// `record_every` steps (and at its end).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub t0: f64,
    pub h: f64,
    pub steps: usize,
    pub record_every: usize,
}

/// The closed loop's grid on `[0, T]`: consecutive segments.
#[derive(Debug, Clone, PartialEq)]
pub struct SimGrid {
    pub segments: Vec<Segment>,
}

/// The default coarse step: `min(0.01, T/200)`.
pub fn default_step(horizon: f64) -> f64 {
    (0.01f64).min(horizon / 200.0)
}

impl SimGrid {
    /// `steps` steps of `h` from 0 with `steps h = T` (to 1e-9 relative).
    pub fn uniform(horizon: f64, h: f64, steps: usize, record_every: usize) -> Result<Self> {
        let grid = SimGrid { segments: vec![Segment { t0: 0.0, h, steps, record_every }] };
        grid.check(horizon)?;
        Ok(grid)
    }

    /// The number of steps.
    pub fn steps(&self) -> usize {
        self.segments.iter().map(|s| s.steps).sum()
    }

    /// The end of the last step.
    pub fn end(&self) -> f64 {
        self.segments.last().map_or(0.0, |s| s.t0 + s.steps as f64 * s.h)
    }

    /// Each step's start time and length, in order.
    pub fn step_times(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.segments.iter().flat_map(|s| (0..s.steps).map(move |i| (s.t0 + i as f64 * s.h, s.h)))
    }

    /// Segments that tile `[0, T]` with steps `h > 0`, 1 to [`MAX_STEPS`] steps in all.
    pub(crate) fn check(&self, horizon: f64) -> Result<()> {
        let mut t = 0.0;
        for s in &self.segments {
            let ok = s.h.is_finite() && s.h > 0.0 && s.steps >= 1 && s.record_every >= 1;
            if !ok || (s.t0 - t).abs() > 1e-9 * horizon {
                return Err(invalid(
                    "simulation grid",
                    format!(
                        "needs steps h > 0 that tile [0, T = {horizon}], at least one step per segment and \
                         record_every >= 1 (got h = {}, steps = {}, record_every = {} from t = {})",
                        s.h, s.steps, s.record_every, s.t0
                    ),
                ));
            }
            t = s.t0 + s.steps as f64 * s.h;
        }
        let steps = self.steps();
        if self.segments.is_empty() || (t - horizon).abs() > 1e-9 * horizon || steps as f64 > MAX_STEPS {
            return Err(invalid(
                "simulation grid",
                format!(
                    "needs steps that end at T = {horizon} (ends at {t}) and 1 to {MAX_STEPS:.0e} steps (got {steps})"
                ),
            ));
        }
        Ok(())
    }
}

/// The layers' modes as `(rate |λ|, life LAYER_CUTOFF/μ)`.
fn modes(m: &DMatrix<f64>, sign: f64) -> Vec<(f64, f64)> {
    let Some(eig) = crate::riccati::eigenvalues(m) else {
        // Eigenvalues that cannot be computed: one mode as fast as m's norm that never dies (refine everywhere).
        return vec![(m.norm(), f64::MAX)];
    };
    eig.iter().map(|z| (z.norm(), LAYER_CUTOFF / (-sign * z.re).max(f64::MIN_POSITIVE))).collect()
}

/// The closed loop's grid for `gains` on `problem`, about `points` recorded
/// samples per segment, with a step boundary at each of `breaks` (the
/// switching form's `t_c`). With `step`, segments of about that step (T a
/// whole number of steps). Otherwise the coarse step is `min(0.01, T/200)`,
/// at most `RHO_STEP/ρ` for a time-varying plant whose loop `A(τ) − B(τ)K`
/// (K ∈ {0, K_a, K_b}) has spectral radius ρ, and each layer's modes refine it
/// while they are alive. Constant plants whose loop is too fast for RK4 at a
/// step are integrated exactly there.
pub fn closed_loop_grid(
    problem: &LqProblem,
    gains: &CompositeGains,
    step: Option<f64>,
    points: usize,
    breaks_at: &[f64],
) -> Result<SimGrid> {
    let horizon = problem.horizon();
    let mut coarse = step.unwrap_or_else(|| default_step(horizon));
    if !(coarse.is_finite() && coarse > 0.0) {
        return Err(invalid("step", format!("must be finite and > 0, got {coarse}")));
    }
    let points = points.max(2);
    let plant = &problem.plant;
    let mut breaks = vec![0.0, horizon];
    breaks.extend(breaks_at.iter().copied().filter(|&t| t > 0.0 && t < horizon));
    let (mut initial, mut terminal) = (Vec::new(), Vec::new());
    if step.is_none() {
        if !plant.is_time_invariant() {
            let zero = DMatrix::zeros(gains.ka.nrows(), gains.ka.ncols());
            let rho = [&zero, &gains.ka, &gains.kb]
                .iter()
                .map(|k| plant.loop_spectral_radius(k, 0.0, horizon))
                .fold(0.0, f64::max);
            if rho > 0.0 {
                coarse = coarse.min(RHO_STEP / rho);
            }
        }
        initial = modes(&gains.ma, 1.0);
        terminal = modes(&gains.mb, -1.0);
        breaks.extend(initial.iter().map(|&(_, life)| life.min(horizon)));
        breaks.extend(terminal.iter().map(|&(_, life)| (horizon - life).max(0.0)));
    }
    breaks.sort_by(f64::total_cmp);
    breaks.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * horizon);
    let mut segments = Vec::with_capacity(breaks.len());
    let mut total = 0.0;
    for w in breaks.windows(2) {
        let (t0, t1) = (w[0], w[1]);
        let mut h = coarse;
        for &(rate, life) in &initial {
            if t0 < life {
                h = h.min(RHO_STEP / rate);
            }
        }
        for &(rate, life) in &terminal {
            if t1 > horizon - life {
                h = h.min(RHO_STEP / rate);
            }
        }
        let steps = ((t1 - t0) / h - 1e-9).ceil().max(1.0);
        total += steps;
        if total > MAX_STEPS {
            return Err(invalid(
                "closed loop",
                format!(
                    "it needs more than {MAX_STEPS:.0e} RK4 steps (down to {h:.2e} where a layer or the loop is \
                     fast, over T = {horizon}): shorten the horizon, or pass a larger step if the plant allows it"
                ),
            ));
        }
        let steps = steps as usize;
        let record_every = steps.div_ceil(points).max(1);
        segments.push(Segment { t0, h: (t1 - t0) / steps as f64, steps, record_every });
    }
    let grid = SimGrid { segments };
    grid.check(horizon)?;
    Ok(grid)
}
