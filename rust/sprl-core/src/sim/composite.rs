//! The four composite forms of the paper's Theorem 2.1, each one closed-loop
//! run of the [`ControlLaw`] on the true plant.
use super::grid::SimGrid;
use super::law::{check_replanned, default_stop, ControlLaw};
use super::tables::{HalfSteps, InitialWalker, ReplanTables, TerminalTable};
use super::{run_closed_loop, Feedforward, Trajectory, Zero};
use crate::error::{check_matrix, Result};
use crate::layers::CompositeGains;
use crate::linalg::matvec;
use crate::problem::LqProblem;
use nalgebra::DMatrix;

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
    /// layers for the remaining horizon at every `every`-th sample wherever
    /// the terminal layer is above rounding. Near T the split becomes singular
    /// (x_a and x_b become indistinguishable): no re-split within
    /// `stop_before` of T, or, when it is `None`, in the last
    /// [`DEFAULT_STOP_STEPS`] samples and wherever the split would amplify
    /// state errors by more than [`MAX_SPLIT_GAIN`].
    Replanned { every: usize, stop_before: Option<f64> },
}

impl Form {
    /// The names of the forms, in the order the documentation lists them.
    pub const NAMES: [&'static str; 4] = ["additive", "feedback", "switching", "replanned"];

    /// The forms the second-order composite supports (`crate::second_order`):
    /// the switching time and the re-planned split are first-order constructions.
    pub const SECOND_ORDER: [&'static str; 2] = ["additive", "feedback"];

    /// An `InvalidArgument` error unless this form runs composites of `order`.
    pub fn check_order(self, order: usize) -> Result<()> {
        if order == 1 || Self::SECOND_ORDER.contains(&self.name()) {
            return Ok(());
        }
        Err(crate::error::invalid(
            "order 2",
            format!(
                "the {} form is defined for the first-order composite only; use one of {:?} with order 2",
                self.name(),
                Self::SECOND_ORDER
            ),
        ))
    }

    pub fn name(self) -> &'static str {
        match self {
            Form::Additive => "additive",
            Form::Feedback => "feedback",
            Form::Switching => "switching",
            Form::Replanned { .. } => "replanned",
        }
    }
}

/// The largest `‖H_r‖₁ = ‖W_r⁻¹ Φ_r‖₁` (how much the split amplifies an error
/// in the measured state) at which the re-planned form still re-splits by
/// default. The split's condition grows like s^-(n-1) as the remaining time
/// s → 0 (W_r ≈ B(K_a - K_b) s has rank m to first order), so with RK4 state
/// errors of ~1e-10 this keeps the re-split's own error near 1e-8.
pub const MAX_SPLIT_GAIN: f64 = 1e2;

/// Samples before T without a re-split by default, whatever the split's gain.
pub const DEFAULT_STOP_STEPS: usize = 5;

/// The closed loop's grid for `form` (see [`super::closed_loop_grid`]): the
/// switching form's `t_c` is a step boundary.
pub fn composite_grid(
    problem: &LqProblem,
    gains: &CompositeGains,
    form: Form,
    step: Option<f64>,
    points: usize,
) -> Result<SimGrid> {
    let breaks = match form {
        Form::Switching => vec![crate::layers::switching_time(gains, problem.horizon(), &problem.x0, &problem.xt)?],
        _ => Vec::new(),
    };
    let grid = super::closed_loop_grid(problem, gains, step, points, &breaks)?;
    if matches!(form, Form::Replanned { .. }) {
        // The tables' budget with the grid, so a study is refused before its other work.
        ReplanTables::first(gains, &HalfSteps::new(&grid), replan_reach(gains))?;
    }
    Ok(grid)
}

/// How long before T the re-planned form's tables reach: until the terminal layer decays to rounding.
fn replan_reach(gains: &CompositeGains) -> f64 {
    crate::layers::decay_time(&(-&gains.mb), f64::INFINITY)
}

/// Runs the composite controller `gains` in `form` on the plant of `problem`
/// over `grid` (see [`composite_grid`]).
pub fn simulate_composite(
    problem: &LqProblem,
    gains: &CompositeGains,
    form: Form,
    grid: &SimGrid,
) -> Result<Trajectory> {
    let (n, m) = (problem.states(), problem.inputs());
    check_matrix("Ka", &gains.ka, m, n)?;
    let horizon = problem.horizon();
    grid.check(horizon)?;
    form.check_order(gains.order())?;
    let half = HalfSteps::new(grid);
    let (x0, xt) = (&problem.x0, &problem.xt);
    match form {
        Form::Additive | Form::Feedback => {
            let law = ControlLaw::with_stop(gains, form, horizon, x0, xt, 0.0)?;
            let mut ff = Layers::new(&law, &half);
            let zero = DMatrix::<f64>::zeros(m, n);
            let gain = if form == Form::Additive { &zero } else { &gains.ka };
            run_closed_loop(problem, &[(0, gain)], &mut ff, grid)
        }
        Form::Switching => {
            let law = ControlLaw::with_stop(gains, form, horizon, x0, xt, 0.0)?;
            let tc = law.switching_time.expect("the switching form has t_c");
            // The step boundary at t_c (closed_loop_grid puts one there), or the nearest one.
            let k = grid
                .step_times()
                .position(|(t, h)| t >= tc - 0.5 * h)
                .unwrap_or(grid.steps())
                .clamp(1, grid.steps().saturating_sub(1).max(1));
            run_closed_loop(problem, &[(0, &gains.ka), (k, &gains.kb)], &mut Zero, grid)
        }
        Form::Replanned { every, stop_before } => {
            check_replanned(every, stop_before)?;
            let tables = ReplanTables::new(gains, &half, xt, replan_reach(gains))?;
            let last_h = grid.segments.last().map_or(0.0, |s| s.h);
            let stop = stop_before.unwrap_or_else(|| default_stop(tables.gains.clone(), last_h));
            let law = ControlLaw::with_stop(gains, form, horizon, x0, xt, stop)?;
            let mut ff = Replanned { law, tables, b: vec![0.0; n] };
            run_closed_loop(problem, &[(0, &gains.ka)], &mut ff, grid)
        }
    }
}

/// The additive and feedback forms' feedforward from the tabulated layer
/// states: the law's maps, `F_b z_b(t)` plus `F_a z_a(t)` where it is not
/// zero (first order: `(K_a − K_b) x_b` feedback, `−K_a x_a − K_b x_b` additive).
struct Layers<'a> {
    half: &'a HalfSteps,
    initial: Option<(DMatrix<f64>, InitialWalker)>,
    terminal: TerminalTable,
    f_b: DMatrix<f64>,
    buf: Vec<f64>,
}

impl<'a> Layers<'a> {
    fn new(law: &ControlLaw, half: &'a HalfSteps) -> Self {
        let g = &law.gains;
        let initial = law.feed_a.clone().map(|f_a| (f_a, InitialWalker::new(g, half, &law.a, law.reach_a)));
        let f_b = law.feed_b.clone();
        let terminal = TerminalTable::new(g, half, law.b(), law.reach_b);
        Layers { half, initial, terminal, f_b, buf: vec![0.0; g.ka.nrows()] }
    }
}

impl Feedforward for Layers<'_> {
    fn step(&mut self, k: usize, _t: f64, _x: &[f64], v: &mut [f64]) -> Result<()> {
        let m = self.buf.len();
        v.iter_mut().for_each(|e| *e = 0.0);
        for d in 0..3 {
            let j = 2 * k + d;
            let out = &mut v[d * m..(d + 1) * m];
            if let Some(w) = self.terminal.at(self.half, j) {
                matvec(self.f_b.as_slice(), m, w, out);
            }
            if let Some((f_a, walker)) = self.initial.as_mut() {
                if let Some(w) = walker.at(self.half, j) {
                    matvec(f_a.as_slice(), m, w, &mut self.buf);
                    out.iter_mut().zip(&self.buf).for_each(|(o, b)| *o += b);
                }
            }
        }
        Ok(())
    }
}

/// The re-planned feedforward: the law decides when to re-split, the tables
/// give the split and `(K_a − K_b) Ψ_j b`.
struct Replanned {
    law: ControlLaw,
    tables: ReplanTables,
    b: Vec<f64>,
}

impl Feedforward for Replanned {
    fn step(&mut self, k: usize, t: f64, x: &[f64], v: &mut [f64]) -> Result<()> {
        if self.law.take_sample(t) && self.tables.split(k, x, &mut self.b) {
            self.law.set_b(&self.b);
        }
        let m = v.len() / 3;
        for d in 0..3 {
            self.tables.feedforward(2 * k + d, self.law.b(), &mut v[d * m..(d + 1) * m]);
        }
        Ok(())
    }
}
