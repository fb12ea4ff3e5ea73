//! For constant coefficients the step is integrated exactly: with the
//! closed loop M = A − B K and the forcing `f = B v` interpolated by the
//! quadratic through its values at t, t + h/2 and t + h (the three values
//! RK4 uses), `x(t + τ) = e^{Mτ} x + Σ_j G_j(τ) f_j` for τ = h and h/2.
//! `G_j(τ)` combine `F_k(τ) = ∫_0^τ e^{M(τ−s)} s^k/k! ds` (k = 0, 1, 2), read
//! off one matrix exponential of the 4n × 4n block matrix
//! `[[M, I, 0, 0], [0, 0, I, 0], [0, 0, 0, I], 0]·τ` (Van Loan 1978). The
//! stages are `x`, `x(t + h/2)` twice and `x(t + h)`, so the RK4 weights
//! integrate running products by Simpson's rule.
//!
//! Unlike RK4 this is stable for any step: a stiff plant (a mode at 1e5 or
//! 1e6 rad/s) runs at the step its data need, not the step its fastest
//! mode needs. Its error is that of the forcing's interpolation, O(h⁴)
//! globally like RK4's, and it costs about as much per step (eight n × n
//! products on the dependency-free forcing side, two on the chain). It is
//! used when `h ρ(A − BK)` exceeds [`super::RHO_STEP`]; below that RK4 is as
//! accurate and its results stay what they were.
use super::dims::Dims;
use super::rk4::STAGE_TIME;
use crate::linalg::{control_into, matvec};
use nalgebra::DMatrix;

pub(super) struct ExponentialStep<D: Dims> {
    d: D,
    /// The step the matrices were built for.
    h: Option<f64>,
    /// e^{Mh}, e^{Mh/2}.
    phi: [D::NN; 2],
    /// G_j(h) and G_j(h/2) for f at t, t + h/2, t + h.
    g: [[D::NN; 3]; 2],
}

impl<D: Dims> ExponentialStep<D> {
    pub(super) fn new(d: D) -> Self {
        let z = || [d.zeros_nn(), d.zeros_nn(), d.zeros_nn()];
        ExponentialStep { d, h: None, phi: [d.zeros_nn(), d.zeros_nn()], g: [z(), z()] }
    }

    /// Forgets the matrices (the closed loop changed).
    pub(super) fn invalidate(&mut self) {
        self.h = None;
    }

    /// Builds the matrices for the closed-loop matrix `mm` and step `h`
    /// unless they are already built for this `h`.
    #[inline(always)]
    pub(super) fn prepare(&mut self, mm: &[f64], h: f64) {
        if self.h != Some(h) {
            self.build(mm, h);
        }
    }

    #[inline(never)]
    fn build(&mut self, mm: &[f64], h: f64) {
        let n = self.d.n();
        let m = DMatrix::from_column_slice(n, n, &mm[..n * n]);
        for (which, tau) in [(0, h), (1, 0.5 * h)] {
            let mut c = DMatrix::<f64>::zeros(4 * n, 4 * n);
            c.view_mut((0, 0), (n, n)).copy_from(&(&m * tau));
            for k in 0..3 {
                for i in 0..n {
                    c[(k * n + i, (k + 1) * n + i)] = tau;
                }
            }
            let e = c.exp();
            let block = |k: usize| e.view((0, k * n), (n, n)).into_owned();
            let (f0, f1, f2) = (block(1), block(2), block(3));
            // p(s) = f0 + a1 s + a2 s² through (0, f_0), (h/2, f_1), (h, f_2), and
            // ∫ e^{M(τ−s)} p(s) ds = F0 a0 + F1 a1 + 2 F2 a2.
            let (f1h, f2h) = (&f1 / h, &f2 / (h * h));
            let gs = [&f0 - &f1h * 3.0 + &f2h * 4.0, &f1h * 4.0 - &f2h * 8.0, &f2h * 4.0 - &f1h];
            self.phi[which].as_mut().copy_from_slice(block(0).as_slice());
            for (dst, g) in self.g[which].iter_mut().zip(&gs) {
                dst.as_mut().copy_from_slice(g.as_slice());
            }
        }
        self.h = Some(h);
    }

    /// The step; `k` is scratch, `stage_x`/`stage_u` receive the stages.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn step(
        &self,
        _mm: &[f64],
        k_gain: &[f64],
        forcing: [&[f64]; 3],
        x: &mut [f64],
        v: [&[f64]; 3],
        k: &mut [D::N; 4],
        stage_x: &mut [D::N; 4],
        stage_u: &mut [D::M; 4],
    ) {
        let (n, m) = (self.d.n(), self.d.m());
        debug_assert!(self.h.is_some(), "prepare() before step()");
        let [scratch, ..] = k;
        let scratch = scratch.as_mut();
        stage_x[0].as_mut()[..n].copy_from_slice(&x[..n]);
        for (which, stage) in [(1, 1), (0, 3)] {
            let out = &mut stage_x[stage].as_mut()[..n];
            matvec(self.phi[which].as_ref(), n, &x[..n], out);
            for (g, f) in self.g[which].iter().zip(forcing) {
                matvec(g.as_ref(), n, &f[..n], scratch);
                for i in 0..n {
                    out[i] += scratch[i];
                }
            }
        }
        let (first, rest) = stage_x.split_at_mut(2);
        rest[0].as_mut()[..n].copy_from_slice(&first[1].as_ref()[..n]);
        for s in 0..4 {
            control_into(k_gain, m, n, stage_x[s].as_ref(), v[STAGE_TIME[s]], stage_u[s].as_mut());
        }
        x[..n].copy_from_slice(&stage_x[3].as_ref()[..n]);
    }
}
