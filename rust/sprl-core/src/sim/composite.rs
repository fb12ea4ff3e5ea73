//! The four composite forms of the paper's Theorem 2.1, each one closed-loop
//! run on the true plant.
use super::exosystem::{Exosystem, Exosystems};
use super::{check_grid, run_closed_loop, Feedforward, Trajectory, Zero};
use crate::error::{check_matrix, invalid, Result};
use crate::layers::{layer_split, layer_tolerance, switching_time, terminal_reach, CompositeGains};
use crate::linalg::{matmul, matvec, solve_in_place};
use crate::problem::LqProblem;
use nalgebra::DMatrix;

/// A uniform RK4 grid on `[0, T]`: `steps` steps of `h`, recording every
/// `record_every` steps (and the last).
#[derive(Debug, Clone, Copy)]
pub struct SimGrid {
    pub h: f64,
    pub steps: usize,
    pub record_every: usize,
}

/// How the two layers are combined into one control.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Form {
    /// Open loop `u = -K_a x_a(t) - K_b x_b(t)`.
    Additive,
    /// `u = -K_a x + (K_a - K_b) x_b(t)` on the measured state.
    Feedback,
    /// The paper's form (n = 1): `-K_a x` before `t_c`, `-K_b x` after, where `x_a(t_c) = x_b(t_c)`.
    Switching,
    /// The feedback form, re-splitting the measured `x(t)` into the two
    /// layers for the remaining horizon every `every` steps wherever the
    /// terminal layer is above rounding. Near T the split becomes singular
    /// (x_a and x_b become indistinguishable): no re-split within
    /// `stop_before` of T, or, when it is `None`, in the last
    /// [`DEFAULT_STOP_STEPS`] steps and wherever the split would amplify state
    /// errors by more than [`MAX_SPLIT_GAIN`].
    Replanned { every: usize, stop_before: Option<f64> },
}

/// Bytes the re-planned form's tables may take.
const REPLAN_BUDGET: usize = 256 << 20;

/// The largest `‖H_r‖₁ = ‖W_r⁻¹ Φ_r‖₁` (how much the split amplifies an error
/// in the measured state) at which the re-planned form still re-splits by
/// default. The split's condition grows like s^-(n-1) as the remaining time
/// s → 0 (W_r ≈ B(K_a - K_b) s has rank m to first order), so with RK4 state
/// errors of ~1e-10 this keeps the re-split's own error near 1e-8.
pub const MAX_SPLIT_GAIN: f64 = 1e2;

/// Steps before T without a re-split by default, whatever the split's gain.
pub const DEFAULT_STOP_STEPS: usize = 5;

/// Runs the composite controller `gains` in `form` on the plant of `problem`.
pub fn simulate_composite(
    problem: &LqProblem,
    gains: &CompositeGains,
    form: Form,
    grid: &SimGrid,
) -> Result<Trajectory> {
    let (n, m) = (problem.states(), problem.inputs());
    check_matrix("Ka", &gains.ka, m, n)?;
    check_grid(grid, problem.horizon())?;
    let (horizon, x0, xt) = (problem.horizon(), &problem.x0, &problem.xt);
    let (h, steps) = (grid.h, grid.steps);
    let zero = DMatrix::<f64>::zeros(m, n);
    match form {
        Form::Additive | Form::Feedback => {
            let (a, b) = layer_split(gains, horizon, x0, xt)?;
            let mut layers = vec![terminal_layer(gains, form, b, h, steps)];
            if form == Form::Additive {
                layers.push(Exosystem::new(-&gains.ka, (&gains.ma * (0.5 * h)).exp(), a, 0));
            }
            let gain = if form == Form::Additive { &zero } else { &gains.ka };
            run_closed_loop(problem, &[(0, gain)], &mut Exosystems(layers), grid)
        }
        Form::Switching => {
            let tc = switching_time(gains, horizon, x0, xt)?;
            let k = ((tc / h).round() as usize).clamp(1, steps.saturating_sub(1).max(1));
            run_closed_loop(problem, &[(0, &gains.ka), (k, &gains.kb)], &mut Zero, grid)
        }
        Form::Replanned { every, stop_before } => {
            if every == 0 || stop_before.is_some_and(|s| !(s.is_finite() && s >= 0.0)) {
                return Err(invalid("re-planned form", "needs replan_every >= 1 and a finite stop_before >= 0"));
            }
            let mut ff = Replanned::new(gains, problem, grid, every, stop_before)?;
            run_closed_loop(problem, &[(0, &gains.ka)], &mut ff, grid)
        }
    }
}

/// x_b as an exosystem walked forward from where it rises above rounding:
/// `w = e^{-M_b J h/2} b` at half-step `2N - J`, then `E = e^{M_b h/2}`.
fn terminal_layer(gains: &CompositeGains, form: Form, b: Vec<f64>, h: f64, steps: usize) -> Exosystem {
    let reach = terminal_reach(&gains.mb, h, 2 * steps);
    let start = (&gains.mb * (-0.5 * h * reach as f64)).exp() * DMatrix::from_column_slice(b.len(), 1, &b);
    let f = if form == Form::Additive { -&gains.kb } else { &gains.ka - &gains.kb };
    Exosystem::new(f, (&gains.mb * (0.5 * h)).exp(), start.as_slice().to_vec(), 2 * steps - reach)
}

/// The re-planned feedforward. With r steps left (remaining time s = r h),
/// the split of the measured x is `b = c_r - H_r x` where
/// `W_r = I - Φ_r Ψ_{2r}`, `H_r = W_r⁻¹ Φ_r`, `c_r = W_r⁻¹ xT`,
/// `Φ_r = e^{M_a r h}` and `Ψ_j = e^{-M_b j h/2}`; then
/// `v(t) = (K_a - K_b) Ψ_{2(T - t)/h} b`. All of it is tabulated once
/// (products of the decaying one-step matrices, so the tables are stable),
/// and each step costs two small products.
struct Replanned {
    n: usize,
    m: usize,
    steps: usize,
    /// Steps with the terminal layer above rounding, counted back from T.
    reach: usize,
    every: usize,
    /// Smallest r at which a re-split is allowed.
    first_r: usize,
    /// `F_j = (K_a - K_b) Ψ_j`, j = 0..=2 reach, each m × n column-major.
    f: Vec<f64>,
    /// `H_r`, `c_r` for r = first_r..=reach.
    h_tab: Vec<f64>,
    c_tab: Vec<f64>,
    /// The current split's b = x_b(T).
    b: Vec<f64>,
    /// Steps since the last re-split.
    since: usize,
}

impl Replanned {
    fn new(
        gains: &CompositeGains,
        problem: &LqProblem,
        grid: &SimGrid,
        every: usize,
        stop_before: Option<f64>,
    ) -> Result<Self> {
        let (horizon, x0, xt) = (problem.horizon(), &problem.x0, &problem.xt);
        let (m, n) = gains.ka.shape();
        let (h, steps) = (grid.h, grid.steps);
        let per_step = 8 * (2 * m * n + n * n + n);
        let max_reach = (REPLAN_BUDGET / per_step).max(1);
        let diff = &gains.ka - &gains.kb;
        let e_a = (&gains.ma * h).exp();
        let e_b = (&gains.mb * (-0.5 * h)).exp();
        let tol = layer_tolerance();
        let (mut f, mut h_tab, mut c_tab, mut split_gain) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut psi = DMatrix::<f64>::identity(n, n);
        let mut phi = DMatrix::<f64>::identity(n, n);
        let (mut work, mut rhs) = (vec![0.0; n * n], vec![0.0; n * (n + 1)]);
        let mut reach = 0;
        for j in 0..=2 * steps {
            f.extend((&diff * &psi).iter());
            if j % 2 == 0 {
                let r = j / 2;
                if r >= 1 {
                    // W_r = I - Φ_r Ψ_{2r}; solve W_r [H_r, c_r] = [Φ_r, xT].
                    matmul(phi.as_slice(), n, psi.as_slice(), n, &mut work);
                    for (idx, w) in work.iter_mut().enumerate() {
                        *w = if idx % (n + 1) == 0 { 1.0 } else { 0.0 } - *w;
                    }
                    rhs[..n * n].copy_from_slice(phi.as_slice());
                    rhs[n * n..].copy_from_slice(xt);
                    let gain =
                        if solve_in_place(&mut work, n, &mut rhs) { one_norm(&rhs[..n * n], n) } else { f64::INFINITY };
                    split_gain.push(gain);
                    h_tab.extend_from_slice(&rhs[..n * n]);
                    c_tab.extend_from_slice(&rhs[n * n..]);
                }
                reach = r;
                if r == steps || (r > 1 && psi.norm() <= tol) {
                    break;
                }
                if r >= max_reach {
                    return Err(invalid(
                        "re-planned form",
                        format!(
                            "the terminal layer is still above rounding {:.3e} before T, and its tables would exceed \
                             {} MiB; use form='feedback' or a larger step",
                            r as f64 * h,
                            REPLAN_BUDGET >> 20
                        ),
                    ));
                }
                phi = &phi * &e_a;
            }
            psi = &psi * &e_b;
        }
        // The first r (steps before T) at which a re-split is allowed.
        let first_r = match stop_before {
            Some(s) => (s / h).floor() as usize + 1,
            None => split_gain
                .iter()
                .rposition(|&g| g.is_nan() || g > MAX_SPLIT_GAIN)
                .map_or(1, |i| i + 2)
                .max(DEFAULT_STOP_STEPS + 1),
        };
        if let Some(r) = (first_r..=reach).find(|&r| !split_gain[r - 1].is_finite()) {
            return Err(invalid(
                "re-planned form",
                format!("the layer split is singular with {:.3e} left; raise stop_before", r as f64 * h),
            ));
        }
        let keep = first_r.saturating_sub(1).min(split_gain.len());
        h_tab.drain(..keep * n * n);
        c_tab.drain(..keep * n);
        // Until the first re-split (and throughout, if the horizon is too short
        // to allow one), the split of x0 over the whole horizon serves.
        let (_, b) = layer_split(gains, horizon, x0, xt)?;
        Ok(Replanned { n, m, steps, reach, every, first_r, f, h_tab, c_tab, b, since: usize::MAX })
    }
}

/// `‖M‖₁`, the largest column sum of |M| (column-major n × n).
fn one_norm(mat: &[f64], n: usize) -> f64 {
    mat.chunks_exact(n).map(|col| col.iter().map(|v| v.abs()).sum::<f64>()).fold(0.0, f64::max)
}

impl Feedforward for Replanned {
    fn step(&mut self, k: usize, x: &[f64], v: &mut [f64]) -> Result<()> {
        let (n, m) = (self.n, self.m);
        let r = self.steps - k;
        if r > self.reach {
            // The terminal layer is below rounding here: u = -K_a x.
            v.iter_mut().for_each(|e| *e = 0.0);
            return Ok(());
        }
        let due = self.since == usize::MAX || self.since + 1 >= self.every;
        if due && r >= self.first_r && r <= self.reach {
            let idx = r - self.first_r;
            let (hr, cr) = (&self.h_tab[idx * n * n..(idx + 1) * n * n], &self.c_tab[idx * n..(idx + 1) * n]);
            matvec(hr, n, x, &mut self.b);
            for (bi, c) in self.b.iter_mut().zip(cr) {
                *bi = c - *bi;
            }
            self.since = 0;
        } else {
            self.since = self.since.saturating_add(1);
        }
        for d in 0..3 {
            let j = 2 * r - d;
            matvec(&self.f[j * m * n..(j + 1) * m * n], m, &self.b, &mut v[d * m..(d + 1) * m]);
        }
        Ok(())
    }
}
