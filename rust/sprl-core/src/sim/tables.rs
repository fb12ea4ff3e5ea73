//! The control law's layers tabulated on the simulator's RK4 half-step
//! points (`τ_{2k} = t_k`, `τ_{2k+1} = t_k + h_k/2`, `τ_{2N} = T`), each in its
//! decaying direction: `x_a` walked forward from 0, `x_b` and the re-planned
//! split's matrices built backward from T. Walking `x_b` forward instead
//! amplifies the rounding of its fast modes by `e^{(λ_fast − λ_slow) s}`
//! (issue 25: e^94 on a 3-state plant, a terminal miss of 7e21).
use super::grid::SimGrid;
use crate::error::{invalid, Result};
use crate::layers::CompositeGains;
use crate::linalg::{matmul, matvec, solve_in_place};
use nalgebra::DMatrix;

/// Half-steps per stored checkpoint of a backward table.
const CHUNK: usize = 4096;

/// Bytes the re-planned form's tables may take.
pub(crate) const REPLAN_BUDGET: usize = 256 << 20;

/// The half-step points of a grid.
pub(crate) struct HalfSteps {
    /// First half index of each segment (2 × its first step) and its step.
    starts: Vec<usize>,
    h: Vec<f64>,
    t0: Vec<f64>,
    /// 2N: the index of T.
    pub last: usize,
}

impl HalfSteps {
    pub(crate) fn new(grid: &SimGrid) -> Self {
        let (mut starts, mut acc) = (Vec::new(), 0);
        for s in &grid.segments {
            starts.push(2 * acc);
            acc += s.steps;
        }
        HalfSteps {
            starts,
            h: grid.segments.iter().map(|s| s.h).collect(),
            t0: grid.segments.iter().map(|s| s.t0).collect(),
            last: 2 * acc,
        }
    }

    /// The segment of half-step `j → j + 1` (j < last).
    pub(crate) fn segment(&self, j: usize) -> usize {
        self.starts.partition_point(|&s| s <= j).saturating_sub(1)
    }

    /// The time of half point `j`.
    pub(crate) fn time(&self, j: usize) -> f64 {
        let s = self.segment(j.min(self.last.saturating_sub(1)));
        self.t0[s] + (j - self.starts[s]) as f64 * 0.5 * self.h[s]
    }

    /// `e^{M h_s/2}` for every segment s.
    pub(crate) fn transitions(&self, m: &DMatrix<f64>) -> Vec<DMatrix<f64>> {
        self.h.iter().map(|&h| (m * (0.5 * h)).exp()).collect()
    }

    /// The first half point with `T − τ_j ≤ reach` (the times increase: bisection).
    pub(crate) fn first_within(&self, reach: f64) -> usize {
        let horizon = self.time(self.last);
        let (mut lo, mut hi) = (0, self.last);
        while lo < hi {
            let mid = lo + (hi - lo) / 2;
            if horizon - self.time(mid) <= reach {
                hi = mid;
            } else {
                lo = mid + 1;
            }
        }
        lo
    }
}

/// The initial layer's state `z_a` at increasing half points: `e^{G_a h/2}`
/// steps from `L a` (first order: `x_a`, steps `e^{M_a h/2}`), none once past
/// its decay time.
pub(crate) struct InitialWalker {
    forward: Vec<DMatrix<f64>>,
    at: usize,
    w: Vec<f64>,
    next: Vec<f64>,
    reach: f64,
}

impl InitialWalker {
    pub(crate) fn new(gains: &CompositeGains, half: &HalfSteps, a: &[f64], reach: f64) -> Self {
        let w = gains.initial.inject(a);
        InitialWalker { forward: half.transitions(&gains.initial.g), at: 0, next: vec![0.0; w.len()], w, reach }
    }

    /// `x_a(τ_j)` for `j` not below the last one asked for; None once below rounding.
    pub(crate) fn at(&mut self, half: &HalfSteps, j: usize) -> Option<&[f64]> {
        if half.time(j) > self.reach {
            return None;
        }
        let n = self.w.len();
        while self.at < j {
            matvec(self.forward[half.segment(self.at)].as_slice(), n, &self.w, &mut self.next);
            std::mem::swap(&mut self.w, &mut self.next);
            self.at += 1;
        }
        Some(&self.w)
    }
}

/// The terminal layer's state `z_b(τ_j) = e^{G_b (T − τ_j)} L b` (first
/// order: `x_b = e^{−M_b (T − τ_j)} b`) for `j ≥ first`, computed backward from
/// T and stored as a checkpoint every [`CHUNK`] half-steps; the forward run
/// reads it a chunk at a time, each regenerated backward from the checkpoint
/// at its end (memory O(reach/CHUNK + CHUNK), every product decaying).
pub(crate) struct TerminalTable {
    n: usize,
    pub first: usize,
    last: usize,
    back: Vec<DMatrix<f64>>,
    checkpoints: Vec<Vec<f64>>,
    /// Values at `hi, hi − 1, ..., hi − chunk.len()/n + 1` of the current chunk.
    chunk: Vec<f64>,
    hi: Option<usize>,
}

impl TerminalTable {
    pub(crate) fn new(gains: &CompositeGains, half: &HalfSteps, b: &[f64], reach: f64) -> Self {
        let z = gains.terminal.inject(b);
        let n = z.len();
        let back = half.transitions(&gains.terminal.g);
        let (first, last) = (half.first_within(reach), half.last);
        let mut checkpoints = vec![z.clone()];
        let (mut v, mut next) = (z, vec![0.0; n]);
        for j in (first..last).rev() {
            matvec(back[half.segment(j)].as_slice(), n, &v, &mut next);
            std::mem::swap(&mut v, &mut next);
            if (last - j).is_multiple_of(CHUNK) {
                checkpoints.push(v.clone());
            }
        }
        TerminalTable { n, first, last, back, checkpoints, chunk: Vec::new(), hi: None }
    }

    /// `z_b(τ_j)`; None before `first` (below rounding).
    pub(crate) fn at(&mut self, half: &HalfSteps, j: usize) -> Option<&[f64]> {
        if j < self.first || j > self.last {
            return None;
        }
        let c = (self.last - j) / CHUNK;
        let hi = self.last - c * CHUNK;
        if self.hi != Some(hi) {
            self.fill(half, c, hi);
        }
        let idx = hi - j;
        Some(&self.chunk[idx * self.n..(idx + 1) * self.n])
    }

    fn fill(&mut self, half: &HalfSteps, c: usize, hi: usize) {
        let n = self.n;
        let lo = hi.saturating_sub(CHUNK - 1).max(self.first);
        self.chunk.clear();
        self.chunk.extend_from_slice(&self.checkpoints[c]);
        let mut next = vec![0.0; n];
        for j in (lo..hi).rev() {
            let prev = &self.chunk[self.chunk.len() - n..];
            matvec(self.back[half.segment(j)].as_slice(), n, prev, &mut next);
            self.chunk.extend_from_slice(&next);
        }
        self.hi = Some(hi);
    }
}

/// The re-planned form's tables: `F_j = (K_a − K_b) Ψ_j` at every half point
/// `j ≥ first`, and at each step start `j = 2k ≥ first` the split
/// `b = c_k − H_k x` (`H = W⁻¹Φ`, `c = W⁻¹xT`, `W = I − ΦΨ`) with its gain
/// `‖H‖₁`; `Φ_j = e^{M_a (T − τ_j)}`, `Ψ_j = e^{−M_b (T − τ_j)}`, all as
/// products of the decaying one-step matrices from T backward.
pub(crate) struct ReplanTables {
    n: usize,
    m: usize,
    pub first: usize,
    /// F_j for j = first..=last, each m × n column-major.
    f: Vec<f64>,
    /// H_k and c_k for step starts j = 2k ≥ first, in increasing k.
    h: Vec<f64>,
    c: Vec<f64>,
    /// `(T − t_k, ‖H_k‖₁)` in increasing T − t_k.
    pub gains: Vec<(f64, f64)>,
    first_step: usize,
}

impl ReplanTables {
    /// The first half point the tables hold (a step start), refused when their bytes exceed
    /// [`REPLAN_BUDGET`]; also checked with the grid, before any closed loop runs.
    pub(crate) fn first(gains: &CompositeGains, half: &HalfSteps, reach: f64) -> Result<usize> {
        let (m, n) = gains.ka.shape();
        let mut first = half.first_within(reach);
        first += first % 2; // a step start
        let count = half.last - first + 1;
        let bytes = 8 * (count * m * n + (count / 2 + 1) * (n * n + n));
        if bytes > REPLAN_BUDGET {
            return Err(invalid(
                "re-planned form",
                format!(
                    "the terminal layer is above rounding for {:.3e} before T, and its tables would exceed {} MiB; \
                     use form='feedback' or a larger step",
                    half.time(half.last) - half.time(first),
                    REPLAN_BUDGET >> 20
                ),
            ));
        }
        Ok(first)
    }

    pub(crate) fn new(gains: &CompositeGains, half: &HalfSteps, xt: &[f64], reach: f64) -> Result<Self> {
        let (m, n) = gains.ka.shape();
        let first = Self::first(gains, half, reach)?;
        let count = half.last - first + 1;
        let back_b = half.transitions(&(-&gains.mb));
        let back_a = half.transitions(&gains.ma);
        let diff = &gains.ka - &gains.kb;
        let horizon = half.time(half.last);
        let mut psi = DMatrix::<f64>::identity(n, n);
        let mut phi = DMatrix::<f64>::identity(n, n);
        let (mut f, mut h, mut c, mut table_gains) = (vec![0.0; count * m * n], Vec::new(), Vec::new(), Vec::new());
        let mut work = vec![0.0; n * n];
        let mut rhs = vec![0.0; n * (n + 1)];
        for j in (first..=half.last).rev() {
            let slot = j - first;
            matmul(diff.as_slice(), m, psi.as_slice(), n, &mut f[slot * m * n..(slot + 1) * m * n]);
            if j % 2 == 0 && j < half.last {
                matmul(phi.as_slice(), n, psi.as_slice(), n, &mut work);
                for (idx, w) in work.iter_mut().enumerate() {
                    *w = if idx % (n + 1) == 0 { 1.0 } else { 0.0 } - *w;
                }
                rhs[..n * n].copy_from_slice(phi.as_slice());
                rhs[n * n..].copy_from_slice(xt);
                let gain = if solve_in_place(&mut work, n, &mut rhs) {
                    rhs[..n * n].chunks_exact(n).map(|col| col.iter().map(|v| v.abs()).sum::<f64>()).fold(0.0, f64::max)
                } else {
                    f64::INFINITY
                };
                h.push(rhs[..n * n].to_vec());
                c.push(rhs[n * n..].to_vec());
                table_gains.push((horizon - half.time(j), gain));
            }
            if j > first {
                let seg = half.segment(j - 1);
                psi = &psi * &back_b[seg];
                phi = &phi * &back_a[seg];
            }
        }
        // Built from T backward (ascending s); H and c are served in increasing k.
        h.reverse();
        c.reverse();
        Ok(ReplanTables { n, m, first, f, h: h.concat(), c: c.concat(), gains: table_gains, first_step: first / 2 })
    }

    /// `F_j b` into `v` (zero before `first`).
    pub(crate) fn feedforward(&self, j: usize, b: &[f64], v: &mut [f64]) {
        if j < self.first {
            v.iter_mut().for_each(|e| *e = 0.0);
            return;
        }
        let (m, n) = (self.m, self.n);
        let slot = j - self.first;
        matvec(&self.f[slot * m * n..(slot + 1) * m * n], m, b, v);
    }

    /// The split `b = c_k − H_k x` at step `k`, if tabulated and finite.
    pub(crate) fn split(&self, k: usize, x: &[f64], b: &mut [f64]) -> bool {
        let n = self.n;
        let Some(i) = k.checked_sub(self.first_step) else { return false };
        if i * n >= self.c.len() || !self.gains[self.gains.len() - 1 - i].1.is_finite() {
            return false;
        }
        matvec(&self.h[i * n * n..(i + 1) * n * n], n, x, b);
        for (bi, ci) in b.iter_mut().zip(&self.c[i * n..(i + 1) * n]) {
            *bi = ci - *bi;
        }
        true
    }
}
