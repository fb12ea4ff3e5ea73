//! The plant `dx/dt = A(τ) x + B(τ) u`, τ = t/T, and the allocation-free RK4
//! step shared by data collection and closed-loop simulation.
//!
//! * [`Plant`]: the coefficients and the horizon;
//! * `dims`: problem sizes fixed at compile time for small systems;
//! * `rk4`: one RK4 step of the behaviour loop `u = -K x + v(t)`;
//! * `affine`: the same step as an affine map when A and B are constant.
mod affine;
pub(crate) mod dims;
pub(crate) mod rk4;

use crate::coeff::Coefficient;
use crate::error::{check_positive, Result, SprlError};

pub(crate) use dims::{with_dims, Dims, Dynamic};
pub(crate) use rk4::{Rk4, RK4_WEIGHTS, STAGE_TIME};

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
}
