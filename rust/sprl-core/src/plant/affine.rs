//! For constant coefficients the RK4 step is the affine map
//! `x+ = Φ x + γ(v)` with stage states `X_s = P_s x + X_s(v)`, where
//! M = A - B K, P_2 = I + h/2 M, P_3 = I + h/2 M P_2, P_4 = I + h M P_3 and
//! Φ = I + h/6 M (I + 2 P_2 + 2 P_3 + P_4). The step-to-step dependency
//! chain shrinks from four stage evaluations to one product with Φ; the
//! forcing part runs off that chain. Used for compile-time dims only (for
//! large n the stage recursion costs fewer flops).
use super::dims::Dims;
use super::rk4::STAGE_TIME;
use crate::linalg::{control_into, matmul, matvec};

pub(super) struct AffineStep<D: Dims> {
    d: D,
    /// The step the matrices were built for.
    h: Option<f64>,
    /// P_2, P_3, P_4, Φ.
    p: [D::NN; 4],
}

impl<D: Dims> AffineStep<D> {
    pub(super) fn new(d: D) -> Self {
        AffineStep { d, h: None, p: [d.zeros_nn(), d.zeros_nn(), d.zeros_nn(), d.zeros_nn()] }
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
        let identity_plus = |scale: f64, prod: &[f64], out: &mut [f64]| {
            for j in 0..n {
                for i in 0..n {
                    out[j * n + i] = scale * prod[j * n + i] + if i == j { 1.0 } else { 0.0 };
                }
            }
        };
        let mut prod = self.d.zeros_nn();
        let [p2, p3, p4, phi] = &mut self.p;
        identity_plus(0.5 * h, mm, p2.as_mut());
        matmul(mm, n, p2.as_ref(), n, prod.as_mut());
        identity_plus(0.5 * h, prod.as_ref(), p3.as_mut());
        matmul(mm, n, p3.as_ref(), n, prod.as_mut());
        identity_plus(h, prod.as_ref(), p4.as_mut());
        // sum = I + (2 P_2 + 2 P_3 + P_4), then Φ = I + h/6 M sum.
        let (mut weighted, mut sum) = (self.d.zeros_nn(), self.d.zeros_nn());
        for (idx, v) in weighted.as_mut().iter_mut().enumerate() {
            *v = 2.0 * p2.as_ref()[idx] + 2.0 * p3.as_ref()[idx] + p4.as_ref()[idx];
        }
        identity_plus(1.0, weighted.as_ref(), sum.as_mut());
        matmul(mm, n, sum.as_ref(), n, prod.as_mut());
        identity_plus(h / 6.0, prod.as_ref(), phi.as_mut());
        self.h = Some(h);
    }

    /// The step; `k` is scratch, `stage_x`/`stage_u` receive the stages.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn step(
        &self,
        mm: &[f64],
        k_gain: &[f64],
        forcing: [&[f64]; 3],
        x: &mut [f64],
        v: [&[f64]; 3],
        k: &mut [D::N; 4],
        stage_x: &mut [D::N; 4],
        stage_u: &mut [D::M; 4],
    ) {
        let (n, m) = (self.d.n(), self.d.m());
        let h = self.h.expect("prepare() before step()");
        let [f0, f1, f2] = forcing;
        let [p2, p3, p4, phi] = &self.p;
        // Forcing-only stage recursion (x = 0): X_s(v) and γ(v).
        let [kf, xf2, xf3, xf4] = k;
        let (kf, xf2, xf3, xf4) = (kf.as_mut(), xf2.as_mut(), xf3.as_mut(), xf4.as_mut());
        let mut gamma = self.d.zeros_n();
        let gamma = gamma.as_mut();
        for i in 0..n {
            xf2[i] = 0.5 * h * f0[i];
        }
        matvec(mm, n, xf2, kf);
        for i in 0..n {
            kf[i] += f1[i];
            gamma[i] = f0[i] + 2.0 * kf[i];
            xf3[i] = 0.5 * h * kf[i];
        }
        matvec(mm, n, xf3, kf);
        for i in 0..n {
            kf[i] += f1[i];
            gamma[i] += 2.0 * kf[i];
            xf4[i] = h * kf[i];
        }
        matvec(mm, n, xf4, kf);
        for i in 0..n {
            kf[i] += f2[i];
            gamma[i] = h / 6.0 * (gamma[i] + kf[i]);
        }
        // Stages from the current state, then the state update.
        for s in 0..4 {
            let stage = &mut stage_x[s].as_mut()[..n];
            if s == 0 {
                stage.copy_from_slice(&x[..n]);
            } else {
                let (p, xf) = match s {
                    1 => (p2.as_ref(), &*xf2),
                    2 => (p3.as_ref(), &*xf3),
                    _ => (p4.as_ref(), &*xf4),
                };
                matvec(p, n, &x[..n], stage);
                for i in 0..n {
                    stage[i] += xf[i];
                }
            }
            control_into(k_gain, m, n, stage, v[STAGE_TIME[s]], stage_u[s].as_mut());
        }
        let mut next = self.d.zeros_n();
        let next = next.as_mut();
        matvec(phi.as_ref(), n, &x[..n], next);
        for i in 0..n {
            x[i] = next[i] + gamma[i];
        }
    }
}
