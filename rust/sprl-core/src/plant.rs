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

/// `y = M x` for a column-major `rows × cols` matrix stored in `m`.
#[inline]
pub(crate) fn matvec(m: &[f64], rows: usize, x: &[f64], y: &mut [f64]) {
    y.iter_mut().for_each(|v| *v = 0.0);
    for (c, &xc) in x.iter().enumerate() {
        let col = &m[c * rows..(c + 1) * rows];
        for (yr, &mrc) in y.iter_mut().zip(col) {
            *yr += mrc * xc;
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

/// `k = A x + B u` with A (n × n) and B (n × m) column-major.
#[inline(always)]
fn deriv(a: &[f64], b: &[f64], n: usize, m: usize, x: &[f64], u: &[f64], k: &mut [f64]) {
    let (a, b, x, u, k) = (&a[..n * n], &b[..n * m], &x[..n], &u[..m], &mut k[..n]);
    k.copy_from_slice(&a[..n]);
    for v in k.iter_mut() {
        *v *= x[0];
    }
    for c in 1..n {
        let col = &a[c * n..(c + 1) * n];
        let xc = x[c];
        for i in 0..n {
            k[i] += col[i] * xc;
        }
    }
    for c in 0..m {
        let col = &b[c * n..(c + 1) * n];
        let uc = u[c];
        for i in 0..n {
            k[i] += col[i] * uc;
        }
    }
}

/// Buffers for one RK4 step of `x' = A x + B u`, `u = -K x + v(t)`.
/// Created once per run; `step` never allocates.
pub(crate) struct Rk4 {
    n: usize,
    m: usize,
    a: [Vec<f64>; 3],
    b: [Vec<f64>; 3],
    stage_x: Vec<f64>,
    stage_u: Vec<f64>,
    k: [Vec<f64>; 4],
    cached_end: Option<f64>,
}

impl Rk4 {
    pub(crate) fn new(n: usize, m: usize) -> Self {
        Rk4 {
            n,
            m,
            a: [vec![0.0; n * n], vec![0.0; n * n], vec![0.0; n * n]],
            b: [vec![0.0; n * m], vec![0.0; n * m], vec![0.0; n * m]],
            stage_x: vec![0.0; n],
            stage_u: vec![0.0; m],
            k: [vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]],
            cached_end: None,
        }
    }

    /// One RK4 step from `t` to `t + h`. `v` holds the feedforward at
    /// `t, t + h/2, t + h`. `integrand(weight, x_stage, u_stage, stage)` is
    /// called once per stage with the RK4 quadrature weight, so any running
    /// integral of (x, u) is carried exactly as an augmented RK4 state.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn step<F: FnMut(f64, &[f64], &[f64], usize)>(
        &mut self,
        plant: &Plant,
        t: f64,
        h: f64,
        x: &mut [f64],
        k_gain: &[f64],
        v: [&[f64]; 3],
        mut integrand: F,
    ) {
        let (n, m) = (self.n, self.m);
        let inv_t = 1.0 / plant.horizon;
        // Coefficients at t, t + h/2, t + h; the end value is reused as the next start.
        if self.cached_end == Some(t) {
            self.a.swap(0, 2);
            self.b.swap(0, 2);
        } else {
            plant.a.eval_into(t * inv_t, &mut self.a[0]);
            plant.b.eval_into(t * inv_t, &mut self.b[0]);
        }
        plant.a.eval_into((t + 0.5 * h) * inv_t, &mut self.a[1]);
        plant.b.eval_into((t + 0.5 * h) * inv_t, &mut self.b[1]);
        plant.a.eval_into((t + h) * inv_t, &mut self.a[2]);
        plant.b.eval_into((t + h) * inv_t, &mut self.b[2]);
        self.cached_end = Some(t + h);

        const COEF: [usize; 4] = [0, 1, 1, 2];
        const WEIGHT: [f64; 4] = [1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0];
        let [k1, k2, k3, k4] = &mut self.k;
        let stage_x = &mut self.stage_x[..n];
        let stage_u = &mut self.stage_u[..m];
        for s in 0..4 {
            match s {
                0 => stage_x.copy_from_slice(&x[..n]),
                1 => axpy(stage_x, x, 0.5 * h, k1),
                2 => axpy(stage_x, x, 0.5 * h, k2),
                _ => axpy(stage_x, x, h, k3),
            }
            let c = COEF[s];
            control_into(k_gain, m, n, stage_x, v[c], stage_u);
            integrand(WEIGHT[s] * h, stage_x, stage_u, s);
            let out = match s {
                0 => &mut *k1,
                1 => &mut *k2,
                2 => &mut *k3,
                _ => &mut *k4,
            };
            deriv(&self.a[c], &self.b[c], n, m, stage_x, stage_u, out);
        }
        let h6 = h / 6.0;
        for i in 0..n {
            x[i] += h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
    }
}
