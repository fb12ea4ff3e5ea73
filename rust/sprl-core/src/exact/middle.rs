//! Long horizons: the middle between the boundary layers at a cost that does
//! not grow with T.
//!
//! Once both layers have decayed below `e^-LAYER_CUTOFF`, the state, costate
//! and input there are below rounding against the endpoints, and the Riccati
//! solutions only follow the frozen ARE roots `P̄_a(τ)`, `P̄_b(τ)` (to O(ε)).
//! So the middle is carried by the quasi-static roots, interpolated between
//! [`RHO_TAUS`] points of τ, and one matrix exponential per step of the
//! transitions (`e^{h (A − S P̄)}` at the step's midpoint), on steps that grow
//! geometrically away from the layers: O(log T) steps, not the O(T ρ) that
//! RK4's stability would ask for. In each layer, P_a (P_b) is integrated
//! from the quasi-static root at the layer's inner edge toward t = 0 (T):
//! that start is O(ε) off, and the Riccati equation contracts the error at
//! twice the layer's own decay, by `e^{-2 LAYER_CUTOFF}` where the layer is
//! alive.
use super::grid::Steps;
use super::model::Model;
use super::PassRecord;
use crate::error::Result;
use crate::layers::LAYER_CUTOFF;
use crate::problem::LqProblem;
use crate::riccati::care;
use nalgebra::DMatrix;

/// The growth of the middle's steps away from each layer.
const GROWTH: f64 = 1.25;

/// The middle's longest step, as a share of the horizon.
const LONGEST_STEP: f64 = 1.0 / 128.0;

/// The frozen ARE roots at increasing times: `P̄_a` stabilizing, `P̄_b` anti-stabilizing.
pub(super) struct QuasiStatic {
    t: Vec<f64>,
    pa: Vec<DMatrix<f64>>,
    pb: Vec<DMatrix<f64>>,
}

impl QuasiStatic {
    /// `(P̄_a, P̄_b)` at `t`, linear between the roots (constant beyond them).
    pub fn at(&self, t: f64) -> (DMatrix<f64>, DMatrix<f64>) {
        let k = self.t.partition_point(|&s| s <= t);
        if k == 0 {
            return (self.pa[0].clone(), self.pb[0].clone());
        }
        if k == self.t.len() {
            return (self.pa[k - 1].clone(), self.pb[k - 1].clone());
        }
        let w = (t - self.t[k - 1]) / (self.t[k] - self.t[k - 1]);
        (&self.pa[k - 1] * (1.0 - w) + &self.pa[k] * w, &self.pb[k - 1] * (1.0 - w) + &self.pb[k] * w)
    }
}

/// Both frozen roots at τ and the slower of their loops' decay rates, `None` where either has no root.
fn roots_at(problem: &LqProblem, tau: f64) -> Option<(DMatrix<f64>, DMatrix<f64>, f64)> {
    let (a, b) = (problem.plant.a.eval(tau), problem.plant.b.eval(tau));
    let (q, r) = (problem.q.eval(tau), problem.r.eval(tau));
    let initial = care(&a, &b, &q, &r).ok()?;
    // The terminal layer's root is the reversed pair's, negated.
    let terminal = care(&(-&a), &(-&b), &q, &r).ok()?;
    let decay = (-initial.closed_loop_re).min(-terminal.closed_loop_re);
    Some((initial.p, -terminal.p, decay))
}

/// The layered grid: RK4 steps `h` on `[0, t_lo]` and `[t_hi, T]`, the
/// middle's growing steps between; `lo` and `hi` index `t_lo` and `t_hi`.
pub(super) struct Layered {
    pub grid: Vec<f64>,
    pub lo: usize,
    pub hi: usize,
    pub roots: QuasiStatic,
}

/// The layered grid for RK4 step `h` in the layers and `coarse` at the
/// middle's edges, or `None` when the horizon is too short for a middle or
/// a frozen pair on the way has no root (the caller then integrates the
/// whole horizon). `mu` is the ends' layer decay; the slowest over τ is used.
pub(super) fn layered(problem: &LqProblem, mu: f64, steps: &Steps) -> Option<Layered> {
    let (horizon, h, coarse) = (problem.horizon(), steps.h, steps.coarse);
    let long_enough = |mu: f64| mu > 0.0 && horizon > 2.0 * (LAYER_CUTOFF / mu + coarse) && coarse > 2.0 * h;
    if !long_enough(mu) {
        return None;
    }
    let taus = super::grid::rho_taus(false);
    let mut nodes = Vec::with_capacity(taus.len());
    for &tau in &taus {
        nodes.push(roots_at(problem, tau)?);
    }
    let slowest = nodes.iter().fold(mu, |s, r| s.min(r.2));
    if !long_enough(slowest) {
        return None;
    }
    let edge = LAYER_CUTOFF / slowest;
    let (t_lo, t_hi) = (edge, horizon - edge);
    let (first, last) = (roots_at(problem, t_lo / horizon)?, roots_at(problem, t_hi / horizon)?);
    let mut roots = QuasiStatic { t: vec![t_lo], pa: vec![first.0], pb: vec![first.1] };
    for (&tau, node) in taus.iter().zip(nodes) {
        if tau * horizon > t_lo && tau * horizon < t_hi {
            roots.t.push(tau * horizon);
            roots.pa.push(node.0);
            roots.pb.push(node.1);
        }
    }
    roots.t.push(t_hi);
    roots.pa.push(last.0);
    roots.pb.push(last.1);

    let middle = graded(t_lo, t_hi, coarse, LONGEST_STEP * horizon);
    let layer = steps.layer(edge, f64::INFINITY)?;
    let mut grid = layer.clone();
    let lo = grid.len() - 1;
    grid.extend(&middle[1..]);
    let hi = grid.len() - 1;
    grid.extend(layer.iter().rev().skip(1).map(|d| horizon - d));
    Some(Layered { grid, lo, hi, roots })
}

/// Points from `a` to `b` (both exact) whose steps grow by [`GROWTH`] from
/// `first` at each end, up to `longest`, meeting in the middle.
fn graded(a: f64, b: f64, first: f64, longest: f64) -> Vec<f64> {
    let half = 0.5 * (b - a);
    let mut d = vec![0.0];
    let mut step = first;
    while d[d.len() - 1] < half {
        d.push(d[d.len() - 1] + step.min(longest));
        step *= GROWTH;
    }
    let scale = half / d[d.len() - 1];
    let mut out: Vec<f64> = d.iter().map(|v| a + v * scale).collect();
    out.extend(d.iter().rev().skip(1).map(|v| b - v * scale));
    out[0] = a;
    let last = out.len() - 1;
    out[last] = b;
    out
}

/// The transition across the middle `(lo, hi)` of the layered grid from `z`
/// at its start (`forward`: Φ under P̄_a from t_lo to t_hi; otherwise Ψ under
/// P̄_b from t_hi back to t_lo), recording at the `recorded` grid indices
/// strictly inside it.
pub(super) fn middle_pass(
    model: &Model<'_>,
    layered: &Layered,
    forward: bool,
    mut z: DMatrix<f64>,
    recorded: &[usize],
    rec: &mut PassRecord,
) -> Result<DMatrix<f64>> {
    let Layered { grid: ts, lo, hi, roots } = layered;
    let (lo, hi) = (*lo, *hi);
    let moves: Vec<(usize, usize)> = if forward {
        (lo..hi).map(|k| (k, k + 1)).collect()
    } else {
        (lo + 1..=hi).rev().map(|k| (k, k - 1)).collect()
    };
    for (from, to) in moves {
        crate::interrupt::poll()?;
        let mid = 0.5 * (ts[from] + ts[to]);
        let f = model.at(mid)?;
        let (pa, pb) = roots.at(mid);
        let loop_matrix = &f.a - &f.s * if forward { pa } else { pb };
        z = (loop_matrix * (ts[to] - ts[from])).exp() * z;
        if to != lo && to != hi {
            if let Ok(s) = recorded.binary_search(&to) {
                let (pa, pb) = roots.at(ts[to]);
                rec.transition[s] = z.clone();
                rec.value[s] = if forward { pa } else { pb };
            }
        }
    }
    Ok(z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn graded_points_grow_then_meet_at_both_ends() {
        let g = graded(2.0, 1002.0, 0.1, 10.0);
        assert_eq!((g[0], g[g.len() - 1]), (2.0, 1002.0));
        let steps: Vec<f64> = g.windows(2).map(|w| w[1] - w[0]).collect();
        assert!(steps.iter().all(|&s| s > 0.0 && s <= 10.0 + 1e-12));
        // Symmetric about the centre, and the first step is the given one (scaled by at most 2).
        for (a, b) in steps.iter().zip(steps.iter().rev()) {
            assert!((a - b).abs() <= 1e-9 * a, "{a} {b}");
        }
        assert!(steps[0] <= 0.1 && steps[0] >= 0.05);
        assert!(steps.len() < 200, "{}", steps.len());
    }
}
