//! The plant `dx/dt = A(τ) x + B(τ) u`, τ = t/T, and the allocation-free RK4
//! step shared by data collection and closed-loop simulation.
use crate::coeff::Coefficient;
use crate::error::{Result, SprlError};
use nalgebra::DMatrix;

/// A linear time-varying plant on physical time `t ∈ [0, T]`.
#[derive(Debug, Clone)]
pub struct Plant {
    pub a: Coefficient,
    pub b: Coefficient,
    pub horizon: f64,
}

impl Plant {
    pub fn new(a: Coefficient, b: Coefficient, horizon: f64) -> Result<Self> {
        let (n, n2) = a.shape();
        if n == 0 || n != n2 {
            return Err(SprlError::DimensionMismatch {
                what: "A".into(),
                expected: "(n, n) with n >= 1".into(),
                found: format!("({n}, {n2})"),
            });
        }
        let (bn, m) = b.shape();
        if bn != n || m == 0 {
            return Err(SprlError::DimensionMismatch {
                what: "B".into(),
                expected: format!("({n}, m) with m >= 1"),
                found: format!("({bn}, {m})"),
            });
        }
        if !(horizon.is_finite() && horizon > 0.0) {
            return Err(SprlError::InvalidArgument {
                what: "horizon".into(),
                reason: format!("must be finite and > 0, got {horizon}"),
            });
        }
        Ok(Plant { a, b, horizon })
    }

    pub fn states(&self) -> usize {
        self.a.shape().0
    }

    pub fn inputs(&self) -> usize {
        self.b.shape().1
    }

    /// Checks that cost weights Q (n × n) and R (m × m) fit this plant.
    pub fn check_weights(&self, q: &Coefficient, r: &Coefficient) -> Result<()> {
        let (n, m) = (self.states(), self.inputs());
        if q.shape() != (n, n) || r.shape() != (m, m) {
            return Err(SprlError::DimensionMismatch {
                what: "Q, R".into(),
                expected: format!("({n}, {n}) and ({m}, {m})"),
                found: format!("{:?} and {:?}", q.shape(), r.shape()),
            });
        }
        Ok(())
    }
}

/// `y = M x` for a column-major `rows × x.len()` matrix; inlined so the
/// loops unroll for compile-time sizes.
#[inline(always)]
pub(crate) fn matvec(mat: &[f64], rows: usize, x: &[f64], y: &mut [f64]) {
    let (mat, y) = (&mat[..rows * x.len()], &mut y[..rows]);
    let Some((&x0, rest)) = x.split_first() else {
        y.iter_mut().for_each(|v| *v = 0.0);
        return;
    };
    // Start from the first column rather than from zero: `0.0 + a` cannot be
    // folded (signed zeros), and the extra add would sit on the RK4 chain.
    for i in 0..rows {
        y[i] = mat[i] * x0;
    }
    for (c, &xc) in rest.iter().enumerate() {
        let col = &mat[(c + 1) * rows..(c + 2) * rows];
        for i in 0..rows {
            y[i] += col[i] * xc;
        }
    }
}

pub(crate) fn dmatrix_check(what: &str, m: &DMatrix<f64>, rows: usize, cols: usize) -> Result<()> {
    if m.shape() != (rows, cols) {
        return Err(SprlError::DimensionMismatch {
            what: what.into(),
            expected: format!("({rows}, {cols})"),
            found: format!("{:?}", m.shape()),
        });
    }
    crate::error::check_finite(what, m.as_slice())
}

/// `out = x + alpha * k` over the first `out.len()` entries.
#[inline(always)]
fn axpy(out: &mut [f64], x: &[f64], alpha: f64, k: &[f64]) {
    let n = out.len();
    let (x, k) = (&x[..n], &k[..n]);
    for i in 0..n {
        out[i] = x[i] + alpha * k[i];
    }
}

/// `u = v - K x` with K column-major m × n.
#[inline(always)]
pub(crate) fn control_into(k_gain: &[f64], m: usize, n: usize, x: &[f64], v: &[f64], u: &mut [f64]) {
    let (k_gain, x, v) = (&k_gain[..m * n], &x[..n], &v[..m]);
    for j in 0..m {
        let mut acc = v[j];
        for c in 0..n {
            acc -= k_gain[c * m + j] * x[c];
        }
        u[j] = acc;
    }
}

/// `out = a b` for column-major n × n matrices.
fn matmul_small(a: &[f64], b: &[f64], n: usize, out: &mut [f64]) {
    for j in 0..n {
        matvec(a, n, &b[j * n..(j + 1) * n], &mut out[j * n..(j + 1) * n]);
    }
}

/// A scratch vector or matrix of one of the problem's sizes.
pub(crate) trait Buf: AsRef<[f64]> + AsMut<[f64]> + Clone {}
impl<T: AsRef<[f64]> + AsMut<[f64]> + Clone> Buf for T {}

/// Problem dimensions, fixed at compile time for the small systems where the
/// per-step loop overhead would dominate (the loops unroll and the RK4 stage
/// buffers live in registers), or read at run time (heap buffers). See
/// [`with_dims!`].
pub(crate) trait Dims: Copy {
    /// Whether n and m are compile-time constants.
    const FIXED: bool;
    /// Length n, length m, n × n and n × m buffers.
    type N: Buf;
    type M: Buf;
    type NN: Buf;
    type NM: Buf;
    fn n(self) -> usize;
    fn m(self) -> usize;
    fn zeros_n(self) -> Self::N;
    fn zeros_m(self) -> Self::M;
    fn zeros_nn(self) -> Self::NN;
    fn zeros_nm(self) -> Self::NM;
}

/// A column-major R × C matrix on the stack.
#[derive(Clone, Copy)]
pub(crate) struct Grid<const R: usize, const C: usize>([[f64; R]; C]);

impl<const R: usize, const C: usize> AsRef<[f64]> for Grid<R, C> {
    #[inline(always)]
    fn as_ref(&self) -> &[f64] {
        self.0.as_flattened()
    }
}

impl<const R: usize, const C: usize> AsMut<[f64]> for Grid<R, C> {
    #[inline(always)]
    fn as_mut(&mut self) -> &mut [f64] {
        self.0.as_flattened_mut()
    }
}

#[derive(Clone, Copy)]
pub(crate) struct Fixed<const N: usize, const M: usize>;

impl<const N: usize, const M: usize> Dims for Fixed<N, M> {
    const FIXED: bool = true;
    type N = [f64; N];
    type M = [f64; M];
    type NN = Grid<N, N>;
    type NM = Grid<N, M>;
    #[inline(always)]
    fn n(self) -> usize {
        N
    }
    #[inline(always)]
    fn m(self) -> usize {
        M
    }
    #[inline(always)]
    fn zeros_n(self) -> [f64; N] {
        [0.0; N]
    }
    #[inline(always)]
    fn zeros_m(self) -> [f64; M] {
        [0.0; M]
    }
    #[inline(always)]
    fn zeros_nn(self) -> Grid<N, N> {
        Grid([[0.0; N]; N])
    }
    #[inline(always)]
    fn zeros_nm(self) -> Grid<N, M> {
        Grid([[0.0; N]; M])
    }
}

#[derive(Clone, Copy)]
pub(crate) struct Dynamic {
    pub n: usize,
    pub m: usize,
}

impl Dims for Dynamic {
    const FIXED: bool = false;
    type N = Vec<f64>;
    type M = Vec<f64>;
    type NN = Vec<f64>;
    type NM = Vec<f64>;
    #[inline(always)]
    fn n(self) -> usize {
        self.n
    }
    #[inline(always)]
    fn m(self) -> usize {
        self.m
    }
    fn zeros_n(self) -> Vec<f64> {
        vec![0.0; self.n]
    }
    fn zeros_m(self) -> Vec<f64> {
        vec![0.0; self.m]
    }
    fn zeros_nn(self) -> Vec<f64> {
        vec![0.0; self.n * self.n]
    }
    fn zeros_nm(self) -> Vec<f64> {
        vec![0.0; self.n * self.m]
    }
}

/// Runs `$body` with `$d` bound to a [`Dims`] value for `($n, $m)`: a
/// compile-time one for n <= 6 and m <= min(n, 3) (measured: 4x faster RK4
/// collection at n = 6, m = 2 than the run-time loops), a run-time one
/// otherwise. The body is monomorphized once per arm.
macro_rules! with_dims {
    ($n:expr, $m:expr, |$d:ident| $body:expr) => {{
        use $crate::plant::{Dynamic, Fixed};
        match ($n, $m) {
            (1, 1) => { let $d = Fixed::<1, 1>; $body }
            (2, 1) => { let $d = Fixed::<2, 1>; $body }
            (2, 2) => { let $d = Fixed::<2, 2>; $body }
            (3, 1) => { let $d = Fixed::<3, 1>; $body }
            (3, 2) => { let $d = Fixed::<3, 2>; $body }
            (3, 3) => { let $d = Fixed::<3, 3>; $body }
            (4, 1) => { let $d = Fixed::<4, 1>; $body }
            (4, 2) => { let $d = Fixed::<4, 2>; $body }
            (4, 3) => { let $d = Fixed::<4, 3>; $body }
            (5, 1) => { let $d = Fixed::<5, 1>; $body }
            (5, 2) => { let $d = Fixed::<5, 2>; $body }
            (5, 3) => { let $d = Fixed::<5, 3>; $body }
            (6, 1) => { let $d = Fixed::<6, 1>; $body }
            (6, 2) => { let $d = Fixed::<6, 2>; $body }
            (6, 3) => { let $d = Fixed::<6, 3>; $body }
            (n, m) => { let $d = Dynamic { n, m }; $body }
        }
    }};
}
pub(crate) use with_dims;

/// RK4 quadrature weights of the four stages (times h).
pub(crate) const RK4_WEIGHTS: [f64; 4] = [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0];

/// Which of the three coefficient times (t, t + h/2, t + h) each stage uses.
const STAGE_TIME: [usize; 4] = [0, 1, 1, 2];

/// Buffers for one RK4 step of `x' = A x + B u`, `u = -K x + v(t)`.
/// Created once per run; `step` never allocates. After a step, `stage(s)`
/// gives the stage state and input, so any running integral of (x, u)
/// weighted by `RK4_WEIGHTS[s] * h` is carried exactly as an augmented RK4
/// state.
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
    linear: Linear<D>,
}

/// For constant coefficients, the RK4 step is the affine map
/// `x+ = Φ x + γ(v)` with stage states `X_s = P_s x + X_s(v)`, where
/// M = A - B K, P_2 = I + h/2 M, P_3 = I + h/2 M P_2, P_4 = I + h M P_3 and
/// Φ = I + h/6 M (I + 2 P_2 + 2 P_3 + P_4). The step-to-step dependency
/// chain shrinks from four stage evaluations to one product with Φ; the
/// forcing part runs off that chain. Used for compile-time dims only
/// (for large n the stage recursion costs fewer flops).
struct Linear<D: Dims> {
    /// The step the matrices were built for.
    h: Option<f64>,
    /// P_2, P_3, P_4, Φ.
    p: [D::NN; 4],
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
        assert_eq!(k_gain.len(), m * n);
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
            coef.close(c, k_gain);
        }
        let mut gain = d.zeros_nm();
        gain.as_mut().copy_from_slice(k_gain);
        let vn = || [d.zeros_n(), d.zeros_n(), d.zeros_n(), d.zeros_n()];
        Rk4 {
            d,
            coef,
            gain,
            forcing: [d.zeros_n(), d.zeros_n(), d.zeros_n()],
            k: vn(),
            stage_x: vn(),
            stage_u: [d.zeros_m(), d.zeros_m(), d.zeros_m(), d.zeros_m()],
            linear: Linear { h: None, p: [d.zeros_nn(), d.zeros_nn(), d.zeros_nn(), d.zeros_nn()] },
        }
    }

    /// State and input of stage `s` (0..4) of the last step.
    #[inline(always)]
    pub(crate) fn stage(&self, s: usize) -> (&[f64], &[f64]) {
        (self.stage_x[s].as_ref(), self.stage_u[s].as_ref())
    }

    /// Builds the affine-map matrices of [`Linear`] for step `h`.
    #[inline(never)]
    fn build_linear(&mut self, h: f64) {
        let n = self.d.n();
        let mm = self.coef.closed[0].as_ref();
        let identity_plus = |scale: f64, prod: &[f64], out: &mut [f64]| {
            for j in 0..n {
                for i in 0..n {
                    out[j * n + i] = scale * prod[j * n + i] + if i == j { 1.0 } else { 0.0 };
                }
            }
        };
        let mut prod = self.d.zeros_nn();
        let [p2, p3, p4, phi] = &mut self.linear.p;
        identity_plus(0.5 * h, mm, p2.as_mut());
        matmul_small(mm, p2.as_ref(), n, prod.as_mut());
        identity_plus(0.5 * h, prod.as_ref(), p3.as_mut());
        matmul_small(mm, p3.as_ref(), n, prod.as_mut());
        identity_plus(h, prod.as_ref(), p4.as_mut());
        // sum = I + (2 P_2 + 2 P_3 + P_4), then Φ = I + h/6 M sum.
        let (mut weighted, mut sum) = (self.d.zeros_nn(), self.d.zeros_nn());
        for (idx, v) in weighted.as_mut().iter_mut().enumerate() {
            *v = 2.0 * p2.as_ref()[idx] + 2.0 * p3.as_ref()[idx] + p4.as_ref()[idx];
        }
        identity_plus(1.0, weighted.as_ref(), sum.as_mut());
        matmul_small(mm, sum.as_ref(), n, prod.as_mut());
        identity_plus(h / 6.0, prod.as_ref(), phi.as_mut());
        self.linear.h = Some(h);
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
        if D::FIXED && !varies {
            if self.linear.h != Some(h) {
                self.build_linear(h);
            }
            self.step_affine(h, x, v);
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

    /// The constant-coefficient step as the affine map of [`Linear`].
    #[inline(always)]
    fn step_affine(&mut self, h: f64, x: &mut [f64], v: [&[f64]; 3]) {
        let (n, m) = (self.d.n(), self.d.m());
        let mm = self.coef.closed[0].as_ref();
        let [f0, f1, f2] = &self.forcing;
        let (f0, f1, f2) = (f0.as_ref(), f1.as_ref(), f2.as_ref());
        let [p2, p3, p4, phi] = &self.linear.p;
        // Forcing-only stage recursion (x = 0): X_s(v) and γ(v).
        let [kf, xf2, xf3, xf4] = &mut self.k;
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
        let k_gain = self.gain.as_ref();
        for s in 0..4 {
            let stage = &mut self.stage_x[s].as_mut()[..n];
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
            control_into(k_gain, m, n, stage, v[STAGE_TIME[s]], self.stage_u[s].as_mut());
        }
        let mut next = self.d.zeros_n();
        let next = next.as_mut();
        matvec(phi.as_ref(), n, &x[..n], next);
        for i in 0..n {
            x[i] = next[i] + gamma[i];
        }
    }
}
