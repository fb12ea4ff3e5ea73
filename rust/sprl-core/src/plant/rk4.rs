//! One classical RK4 step of the behaviour loop `x' = A x + B u`,
//! `u = -K x + v(t)`, without allocation.
use super::affine::AffineStep;
use super::dims::Dims;
use super::exponential::ExponentialStep;
use super::Plant;
use crate::coeff::Coefficient;
use crate::linalg::{axpy, control_into, matvec};

/// RK4 quadrature weights of the four stages (times h).
pub(crate) const RK4_WEIGHTS: [f64; 4] = [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0];

/// Which of the three coefficient times (t, t + h/2, t + h) each stage uses.
pub(crate) const STAGE_TIME: [usize; 4] = [0, 1, 1, 2];

/// Buffers for one RK4 step. Created once per run; `step` never allocates.
/// After a step, `stage(s)` gives the stage state and input, so any running
/// integral of (x, u) weighted by `RK4_WEIGHTS[s] * h` is carried exactly as
/// an augmented RK4 state.
pub(crate) struct Rk4<D: Dims> {
    d: D,
    coef: CoefCache<D>,
    /// K, column-major m × n.
    gain: D::NM,
    /// B v at t, t + h/2, t + h.
    forcing: [D::N; 3],
    /// Stage slopes (stage recursion) or forcing-only stage states (affine map).
    k: [D::N; 4],
    stage_x: [D::N; 4],
    stage_u: [D::M; 4],
    affine: AffineStep<D>,
    exponential: ExponentialStep<D>,
    /// For constant coefficients: the step `h` last checked and whether
    /// `h ρ(A − BK)` exceeds [`super::RHO_STEP`] there (the exact step then).
    stiff_at: Option<(f64, bool)>,
    /// The integrator fixed for every step whatever its h ([`Rk4::fix_integrator`]): `Some(true)` the exact
    /// step.
    fixed_exact: Option<bool>,
}

/// A, B and the closed-loop matrix A - B K at t, t + h/2, t + h.
/// Constant coefficients are evaluated once.
struct CoefCache<D: Dims> {
    d: D,
    a: [D::NN; 3],
    b: [D::NM; 3],
    closed: [D::NN; 3],
    a_varies: bool,
    b_varies: bool,
    cached_end: Option<f64>,
}

impl<D: Dims> CoefCache<D> {
    /// `closed[c] = a[c] - b[c] K`, K column-major m × n.
    fn close(&mut self, c: usize, k_gain: &[f64]) {
        let (n, m) = (self.d.n(), self.d.m());
        let (a, b, out) = (self.a[c].as_ref(), self.b[c].as_ref(), self.closed[c].as_mut());
        for j in 0..n {
            for i in 0..n {
                let mut v = a[j * n + i];
                for l in 0..m {
                    v -= b[l * n + i] * k_gain[j * m + l];
                }
                out[j * n + i] = v;
            }
        }
    }

    /// Time-varying coefficients at t, t + h/2, t + h; the end value is
    /// reused as the next step's start.
    #[inline(never)]
    fn update(&mut self, plant: &Plant, t: f64, h: f64, k_gain: &[f64]) {
        let inv_t = 1.0 / plant.horizon;
        let ends_here = self.cached_end == Some(t);
        if ends_here {
            self.a.swap(0, 2);
            self.b.swap(0, 2);
            self.closed.swap(0, 2);
        }
        for (c, off) in [(0, 0.0), (1, 0.5), (2, 1.0)] {
            if c == 0 && ends_here {
                continue;
            }
            let tau = (t + off * h) * inv_t;
            if self.a_varies {
                plant.a.eval_into(tau, self.a[c].as_mut());
            }
            if self.b_varies {
                plant.b.eval_into(tau, self.b[c].as_mut());
            }
            self.close(c, k_gain);
        }
        self.cached_end = Some(t + h);
    }
}

impl<D: Dims> Rk4<D> {
    /// An RK4 stepper for `plant` under `u = -K x + v(t)`, K column-major
    /// m × n. `d` must match the plant's dimensions.
    pub(crate) fn new(d: D, plant: &Plant, k_gain: &[f64]) -> Self {
        let (n, m) = (d.n(), d.m());
        assert_eq!((n, m), (plant.states(), plant.inputs()));
        let mut coef: CoefCache<D> = CoefCache {
            d,
            a: [d.zeros_nn(), d.zeros_nn(), d.zeros_nn()],
            b: [d.zeros_nm(), d.zeros_nm(), d.zeros_nm()],
            closed: [d.zeros_nn(), d.zeros_nn(), d.zeros_nn()],
            a_varies: !matches!(plant.a, Coefficient::Constant(_)),
            b_varies: !matches!(plant.b, Coefficient::Constant(_)),
            cached_end: None,
        };
        for c in 0..3 {
            plant.a.eval_into(0.0, coef.a[c].as_mut());
            plant.b.eval_into(0.0, coef.b[c].as_mut());
        }
        let vn = || [d.zeros_n(), d.zeros_n(), d.zeros_n(), d.zeros_n()];
        let mut rk = Rk4 {
            d,
            coef,
            gain: d.zeros_nm(),
            forcing: [d.zeros_n(), d.zeros_n(), d.zeros_n()],
            k: vn(),
            stage_x: vn(),
            stage_u: [d.zeros_m(), d.zeros_m(), d.zeros_m(), d.zeros_m()],
            affine: AffineStep::new(d),
            exponential: ExponentialStep::new(d),
            stiff_at: None,
            fixed_exact: None,
        };
        rk.set_gain(k_gain);
        rk
    }

    /// Replaces the feedback gain K (column-major m × n).
    pub(crate) fn set_gain(&mut self, k_gain: &[f64]) {
        assert_eq!(k_gain.len(), self.d.m() * self.d.n());
        self.gain.as_mut().copy_from_slice(k_gain);
        for c in 0..3 {
            self.coef.close(c, k_gain);
        }
        self.affine.invalidate();
        self.exponential.invalidate();
        self.stiff_at = None;
    }

    /// Integrates every later step of a constant plant exactly (`exact`) or by RK4, whatever its h: an
    /// episode and its step-doubling twin then differ by one method's step error, not by the switch between
    /// two methods at `h ρ =` [`super::RHO_STEP`] (a twin across it under-estimated the step error 2.4×).
    pub(crate) fn fix_integrator(&mut self, exact: bool) {
        self.fixed_exact = Some(exact);
    }

    /// Whether the constant closed loop is too fast for RK4 at step `h` (or the integrator fixed for all).
    fn is_stiff(&mut self, h: f64) -> bool {
        if let Some(exact) = self.fixed_exact {
            return exact;
        }
        match self.stiff_at {
            Some((at, stiff)) if at == h => stiff,
            _ => {
                let n = self.d.n();
                let m = nalgebra::DMatrix::from_column_slice(n, n, &self.coef.closed[0].as_ref()[..n * n]);
                let stiff = super::too_fast_for_rk4(h, super::spectral_radius(&m));
                self.stiff_at = Some((h, stiff));
                stiff
            }
        }
    }

    /// State and input of stage `s` (0..4) of the last step.
    #[inline(always)]
    pub(crate) fn stage(&self, s: usize) -> (&[f64], &[f64]) {
        (self.stage_x[s].as_ref(), self.stage_u[s].as_ref())
    }

    /// One RK4 step from `t` to `t + h`; `v` holds the feedforward at
    /// `t, t + h/2, t + h`. The stages use `k = (A - B K) X + B v`, so the
    /// forcing `B v` is off the step-to-step dependency chain, which for
    /// small n is the whole cost.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)]
    pub(crate) fn step(&mut self, plant: &Plant, t: f64, h: f64, x: &mut [f64], v: [&[f64]; 3]) {
        let (n, m) = (self.d.n(), self.d.m());
        let varies = self.coef.a_varies || self.coef.b_varies;
        if varies {
            self.coef.update(plant, t, h, self.gain.as_ref());
        }
        for ((b, f), vc) in self.coef.b.iter().zip(&mut self.forcing).zip(v) {
            matvec(b.as_ref(), n, &vc[..m], f.as_mut());
        }
        if !varies && self.is_stiff(h) {
            self.exponential.prepare(self.coef.closed[0].as_ref(), h);
            let forcing = [self.forcing[0].as_ref(), self.forcing[1].as_ref(), self.forcing[2].as_ref()];
            self.exponential.step(
                self.coef.closed[0].as_ref(),
                self.gain.as_ref(),
                forcing,
                x,
                v,
                &mut self.k,
                &mut self.stage_x,
                &mut self.stage_u,
            );
            return;
        }
        if D::FIXED && !varies {
            self.affine.prepare(self.coef.closed[0].as_ref(), h);
            let forcing = [self.forcing[0].as_ref(), self.forcing[1].as_ref(), self.forcing[2].as_ref()];
            self.affine.step(
                self.coef.closed[0].as_ref(),
                self.gain.as_ref(),
                forcing,
                x,
                v,
                &mut self.k,
                &mut self.stage_x,
                &mut self.stage_u,
            );
            return;
        }
        let [k1, k2, k3, k4] = &mut self.k;
        let (k1, k2, k3, k4) = (k1.as_mut(), k2.as_mut(), k3.as_mut(), k4.as_mut());
        let k_gain = self.gain.as_ref();
        for s in 0..4 {
            let stage_x = &mut self.stage_x[s].as_mut()[..n];
            match s {
                0 => stage_x.copy_from_slice(&x[..n]),
                1 => axpy(stage_x, x, 0.5 * h, k1),
                2 => axpy(stage_x, x, 0.5 * h, k2),
                _ => axpy(stage_x, x, h, k3),
            }
            let c = STAGE_TIME[s];
            let out = match s {
                0 => &mut *k1,
                1 => &mut *k2,
                2 => &mut *k3,
                _ => &mut *k4,
            };
            matvec(self.coef.closed[c].as_ref(), n, stage_x, out);
            let f = self.forcing[c].as_ref();
            for i in 0..n {
                out[i] += f[i];
            }
            control_into(k_gain, m, n, stage_x, v[c], self.stage_u[s].as_mut());
        }
        let h6 = h / 6.0;
        for i in 0..n {
            x[i] += h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
    }
}
