//! The plant `dx/dt = A(τ) x + B(τ) u`, τ = t/T, and the allocation-free RK4
//! step shared by data collection and closed-loop simulation.
//!
//! * [`Plant`]: the coefficients and the horizon;
//! * `dims`: problem sizes fixed at compile time for small systems;
//! * `rk4`: one RK4 step of the behaviour loop `u = -K x + v(t)`;
//! * `affine`: the same step as an affine map when A and B are constant;
//! * `exponential`: the exact step (matrix exponential) for constant
//!   coefficients whose closed loop is too fast for RK4 at the step.
mod affine;
pub(crate) mod dims;
mod exponential;
pub(crate) mod rk4;

use crate::coeff::Coefficient;
use crate::error::{check_positive, Result, SprlError};
use nalgebra::DMatrix;

pub(crate) use dims::{with_dims, Dims, Dynamic};
pub(crate) use rk4::{Rk4, RK4_WEIGHTS, STAGE_TIME};

// The simulator's step bound, shared by its step control and its integrator choice.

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
        check_positive("horizon", horizon)?;
        Ok(Plant { a, b, horizon })
    }

    pub fn states(&self) -> usize {
        self.a.shape().0
    }

    pub fn inputs(&self) -> usize {
        self.b.shape().1
    }

    /// Whether A and B are both constant (an LTI plant).
    pub fn is_time_invariant(&self) -> bool {
        self.a.is_constant() && self.b.is_constant()
    }

    /// Whether A(τ) and B(τ) are twice continuously differentiable ([`Coefficient::is_twice_differentiable`]).
    pub fn is_twice_differentiable(&self) -> bool {
        self.a.is_twice_differentiable() && self.b.is_twice_differentiable()
    }

    /// The largest spectral radius of the behaviour loop `A(τ) − B(τ) K`
    /// over `t ∈ [t0, t1]` (K m × n), sampled at 65 points and the ends.
    pub fn loop_spectral_radius(&self, k: &DMatrix<f64>, t0: f64, t1: f64) -> f64 {
        let points = if self.is_time_invariant() { 1 } else { 65 };
        (0..points)
            .map(|i| {
                let t = if points == 1 { t0 } else { t0 + (t1 - t0) * i as f64 / (points - 1) as f64 };
                let tau = (t / self.horizon).clamp(0.0, 1.0);
                spectral_radius(&(self.a.eval(tau) - self.b.eval(tau) * k))
            })
            .fold(0.0, f64::max)
    }
}

/// Largest |λ| of a square matrix (∞ if its eigenvalues are not finite).
pub(crate) fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    if !m.iter().all(|v| v.is_finite()) {
        return f64::INFINITY;
    }
    crate::riccati::eigenvalues(m).map_or(f64::INFINITY, |eig| eig.iter().map(|z| z.norm()).fold(0.0, f64::max))
}

/// The accuracy bound of the simulator's step: `h ρ ≤ RHO_STEP`, ρ the
/// spectral radius of the behaviour loop. RK4's error per step is about
/// `(hρ)⁵/120` of the state; at 0.01 the learned gains carry about 1e-8
/// from it (a 50 rad/s mode at h = 1 ms, hρ = 0.05, left 5e-5; at hρ =
/// 0.005, 4e-9). Constant coefficients beyond it are integrated exactly
/// (`exponential`); varying ones get more substeps.
pub const RHO_STEP: f64 = 0.01;

/// Whether a step `h` is beyond [`RHO_STEP`] for a loop of spectral radius `rho`.
pub(crate) fn too_fast_for_rk4(h: f64, rho: f64) -> bool {
    h * rho > RHO_STEP
}

/// Largest number of simulator steps of one episode.
pub const MAX_STEPS: f64 = 1e8;
