//! Constant coefficients: the optimum in closed form, at a cost that does not
//! depend on the horizon.
//!
//! When A, B, Q and R do not vary, the Riccati solutions started at the ARE
//! roots stay there: `P_a ≡ P_a(T)` and `P_b ≡ P_b(0)`. The layers are then
//! `x_a(t) = e^{F_a t} a` and `x_b(t) = e^{F_b (t − T)} b` with
//! `F = A − S P`, and the optimum is `x = x_a + x_b`, `p = P_a x_a + P_b x_b`,
//! `u = −R⁻¹B'p` at any time, one matrix exponential per time.
use super::model::Model;
use super::ExactTrajectory;
use crate::error::{check_matrix, invalid, try_with_capacity, Result};
use crate::layers::{require_decay, solve_split};
use crate::problem::LqProblem;
use crate::riccati::root_residual;
use nalgebra::{DMatrix, DVector};

/// The optimum of a constant-coefficient problem at the times `ts` (each in
/// `[0, T]`, any order) from the stabilizing ARE root `pa` and the
/// anti-stabilizing root `pb`.
pub fn solve_constant(
    problem: &LqProblem,
    pa: &DMatrix<f64>,
    pb: &DMatrix<f64>,
    ts: &[f64],
) -> Result<ExactTrajectory> {
    let (n, m, horizon) = (problem.states(), problem.inputs(), problem.horizon());
    check_matrix("P_a(T)", pa, n, n)?;
    check_matrix("P_b(0)", pb, n, n)?;
    crate::error::check_finite("times", ts)?;
    if ts.is_empty() || ts.iter().any(|&t| !(0.0..=horizon).contains(&t)) {
        return Err(invalid("times", format!("need at least one time, each in [0, T = {horizon}]")));
    }
    let model = Model::new(problem)?;
    if !model.is_constant() {
        return Err(invalid("problem", "the closed form needs constant A, B, Q and R; use the RK4 dichotomy"));
    }
    let f = model.at(0.0)?;
    let (fa, fb) = (&f.a - &f.s * pa, &f.a - &f.s * pb);
    for (what, p, loop_matrix) in [("P_a(T)", pa, &fa), ("P_b(0)", pb, &fb)] {
        let (residual, small) = root_residual(&f.a, &f.s, &f.q, p, loop_matrix);
        if !small {
            return Err(invalid(what, format!("is not an ARE root (relative residual {residual:.2e})")));
        }
    }
    require_decay("the initial layer's loop A − S P_a", &fa, 1.0)?;
    require_decay("the terminal layer's loop A − S P_b", &fb, -1.0)?;
    let (a, b) = solve_split(&(&fa * horizon).exp(), &(&fb * -horizon).exp(), &problem.x0, &problem.xt)?;
    let (av, bv) = (DVector::from_column_slice(&a), DVector::from_column_slice(&b));
    let mut out = ExactTrajectory {
        t: ts.to_vec(),
        x: try_with_capacity("the exact solution's states", ts.len() * n)?,
        p: try_with_capacity("the exact solution's costates", ts.len() * n)?,
        u: try_with_capacity("the exact solution's inputs", ts.len() * m)?,
        a,
        b,
        cost: 0.0,
    };
    let at = |t: f64| {
        let xa = (&fa * t).exp() * &av;
        let xb = (&fb * (t - horizon)).exp() * &bv;
        (&xa + &xb, pa * xa + pb * xb)
    };
    for &t in ts {
        crate::interrupt::poll()?;
        let (x, p) = at(t);
        out.x.extend(x.iter());
        out.u.extend((-(&f.ribt * &p)).iter());
        out.p.extend(p.iter());
    }
    // J = ½(p(0)'x(0) − p(T)'x(T)).
    let ((x0, p0), (x1, p1)) = (at(0.0), at(horizon));
    out.cost = 0.5 * (p0.dot(&x0) - p1.dot(&x1));
    Ok(out)
}
