//! The fixed-endpoint LQ problem: plant, weights and endpoints, validated
//! once. Every core computation that needs the model takes an
//! [`LqProblem`], so no caller re-checks what it holds.
use crate::coeff::Coefficient;
use crate::error::{check_vector, invalid, Result, SprlError};
use crate::plant::Plant;
use nalgebra::DMatrix;

/// Points of the uniform τ grid on which time-varying weights are checked
/// (plus every breakpoint and piece midpoint of a spline).
pub const WEIGHT_CHECK_POINTS: usize = 257;

/// Relative tolerance of the symmetry and semidefiniteness checks of the
/// weights: `|W - W'| <= tol·max|W|` and `λ_min(Q) >= -tol·max|Q|`.
pub const WEIGHT_RTOL: f64 = 1e-10;

/// `dx/dt = A(τ)x + B(τ)u` on `[0, T]`, cost `½∫ x'Qx + u'Ru dt`,
/// `x(0) = x0`, `x(T) = xT`. The weights are stored as their symmetric
/// parts, so every consumer sees exactly symmetric matrices.
#[derive(Debug, Clone)]
pub struct LqProblem {
    pub plant: Plant,
    pub q: Coefficient,
    pub r: Coefficient,
    pub x0: Vec<f64>,
    pub xt: Vec<f64>,
}

impl LqProblem {
    /// Validates shapes, finite endpoints, `Q(τ) = Q(τ)' ⪰ 0` and
    /// `R(τ) = R(τ)' ≻ 0` on [`Coefficient::sample_taus`].
    pub fn new(plant: Plant, q: Coefficient, r: Coefficient, x0: Vec<f64>, xt: Vec<f64>) -> Result<Self> {
        let (n, m) = (plant.states(), plant.inputs());
        for (what, c, shape) in [("Q", &q, (n, n)), ("R", &r, (m, m))] {
            if c.shape() != shape {
                return Err(SprlError::DimensionMismatch {
                    what: what.into(),
                    expected: format!("{shape:?} for n = {n} states and m = {m} inputs"),
                    found: format!("{:?}", c.shape()),
                });
            }
        }
        check_vector("x0", &x0, n)?;
        check_vector("xT", &xt, n)?;
        for tau in q.sample_taus(WEIGHT_CHECK_POINTS) {
            check_weight_psd(&format!("Q(tau) at tau = {tau:.6}"), &q.eval(tau))?;
        }
        for tau in r.sample_taus(WEIGHT_CHECK_POINTS) {
            check_weight_pd(&format!("R(tau) at tau = {tau:.6}"), &r.eval(tau))?;
        }
        Ok(LqProblem { plant, q: q.symmetric_part(), r: r.symmetric_part(), x0, xt })
    }

    pub fn states(&self) -> usize {
        self.plant.states()
    }

    pub fn inputs(&self) -> usize {
        self.plant.inputs()
    }

    pub fn horizon(&self) -> f64 {
        self.plant.horizon
    }

    /// Every coefficient (A, B, Q, R) constant in τ.
    pub fn is_constant(&self) -> bool {
        self.plant.is_time_invariant() && self.q.is_constant() && self.r.is_constant()
    }

    /// The coefficients at `tau` and their rates in physical time,
    /// `d/dt = (1/T) d/dτ`: what the second-order composite needs of an end.
    pub fn end_coefficients(&self, tau: f64) -> crate::second_order::EndCoefficients {
        let rate = 1.0 / self.horizon();
        let (a, b) = (&self.plant.a, &self.plant.b);
        crate::second_order::EndCoefficients {
            a: a.eval(tau),
            b: b.eval(tau),
            q: self.q.eval(tau),
            r: self.r.eval(tau),
            a_rate: a.derivative(tau) * rate,
            b_rate: b.derivative(tau) * rate,
            q_rate: self.q.derivative(tau) * rate,
            r_rate: self.r.derivative(tau) * rate,
        }
    }
}

fn asymmetry(w: &DMatrix<f64>) -> (f64, f64) {
    let scale = w.abs().max().max(f64::MIN_POSITIVE);
    ((w - w.transpose()).abs().max(), scale)
}

/// `R = R' ≻ 0`: symmetric to [`WEIGHT_RTOL`], Cholesky succeeds and the
/// smallest eigenvalue is above `1e-12·max|R|` (a numerically singular R
/// would make `B R⁻¹ B'` meaningless).
pub fn check_weight_pd(what: &str, r: &DMatrix<f64>) -> Result<()> {
    crate::error::check_finite(what, r.as_slice())?;
    let (asym, scale) = asymmetry(r);
    if asym > WEIGHT_RTOL * scale {
        return Err(SprlError::NotPositiveDefinite {
            what: what.into(),
            detail: format!("it is not symmetric: max|R - R'| = {asym:.3e}"),
        });
    }
    let sym = (r + r.transpose()) * 0.5;
    let smallest = sym.clone().symmetric_eigenvalues().min();
    if sym.cholesky().is_none() || smallest <= 1e-12 * scale {
        return Err(SprlError::NotPositiveDefinite {
            what: what.into(),
            detail: format!("its smallest eigenvalue is {smallest:.3e}"),
        });
    }
    Ok(())
}

/// `Q = Q' ⪰ 0` up to [`WEIGHT_RTOL`].
pub fn check_weight_psd(what: &str, q: &DMatrix<f64>) -> Result<()> {
    crate::error::check_finite(what, q.as_slice())?;
    let (asym, scale) = asymmetry(q);
    if asym > WEIGHT_RTOL * scale {
        return Err(invalid(what, format!("must be symmetric; max|Q - Q'| = {asym:.3e}")));
    }
    let smallest = ((q + q.transpose()) * 0.5).symmetric_eigenvalues().min();
    if smallest < -WEIGHT_RTOL * scale {
        return Err(invalid(what, format!("must be positive semidefinite; its smallest eigenvalue is {smallest:.3e}")));
    }
    Ok(())
}
