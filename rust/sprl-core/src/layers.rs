//! The two boundary layers of a composite controller: the split of the
//! endpoint conditions between them, and how far each one reaches.
//!
//! With `M_a = A(0) - B(0) K_a` (Hurwitz) and `M_b = A(1) - B(1) K_b`
//! (anti-Hurwitz), the layers are `x_a(t) = e^{M_a t} a`, decaying forward,
//! and `x_b(t) = e^{M_b (t - T)} b`, decaying backward from T.
use crate::error::{check_matrix, check_vector, Result, SprlError};
use crate::second_order::{
    corrected_loop, correction, correction_size, frozen_root, EndCoefficients, LayerSystem, MAX_CORRECTION,
};
use nalgebra::DMatrix;

/// A layer counts as decayed once it is below `e^{-LAYER_CUTOFF}` ≈ 2.3e-16
/// of its end value: under double-precision rounding.
pub const LAYER_CUTOFF: f64 = 36.0;

/// `e^{-LAYER_CUTOFF}`.
pub fn layer_tolerance() -> f64 {
    (-LAYER_CUTOFF).exp()
}

/// Gains and layer matrices of a composite controller.
#[derive(Debug, Clone)]
pub struct CompositeGains {
    /// K_a and K_b, m × n.
    pub ka: DMatrix<f64>,
    pub kb: DMatrix<f64>,
    /// M_a = A(0) - B(0) K_a and M_b = A(1) - B(1) K_b, n × n.
    pub ma: DMatrix<f64>,
    pub mb: DMatrix<f64>,
    /// Each layer as a system in its decaying direction: first order from
    /// the gains and layer matrices, or corrected to second order
    /// ([`CompositeGains::second_order`]).
    pub initial: LayerSystem,
    pub terminal: LayerSystem,
    /// The ends a second-order composite was corrected from (None: first order).
    pub ends: Option<Box<(EndCoefficients, EndCoefficients)>>,
}

impl CompositeGains {
    /// Checks shapes and finiteness (a learned pair the data could not
    /// identify is NaN, and so is its layer matrix), and that the layers
    /// decay: `M_a` Hurwitz forward, `M_b` anti-Hurwitz (Hurwitz in reversed
    /// time). A layer that does not decay has no split and no composite.
    pub fn new(ka: DMatrix<f64>, kb: DMatrix<f64>, ma: DMatrix<f64>, mb: DMatrix<f64>) -> Result<Self> {
        let (m, n) = ka.shape();
        for (what, mat, rows, cols) in [("Kb", &kb, m, n), ("Ma", &ma, n, n), ("Mb", &mb, n, n), ("Ka", &ka, m, n)] {
            check_matrix(what, mat, rows, cols).map_err(|e| match e {
                SprlError::NonFinite { what } => SprlError::NonFinite {
                    what: format!(
                        "composite {what} (for learned gains, an estimated frozen pair is NaN when the window's \
                         [∫x, ∫u] does not identify it: use a longer window or a larger exploration amplitude)"
                    ),
                },
                other => other,
            })?;
        }
        require_decay("Ma = A(0) - B(0) K_a", &ma, 1.0)?;
        require_decay("Mb = A(1) - B(1) K_b", &mb, -1.0)?;
        let initial = LayerSystem::first_order(&ka, &ma, 1.0);
        let terminal = LayerSystem::first_order(&kb, &mb, -1.0);
        Ok(CompositeGains { ka, kb, ma, mb, initial, terminal, ends: None })
    }

    /// The same gains with each layer corrected to second order from its
    /// end's coefficients and their rates (`crate::second_order`): the
    /// frozen roots are solved from the ends' (A, B, Q, R), so for learned
    /// gains from the estimated pairs.
    pub fn second_order(&self, initial: &EndCoefficients, terminal: &EndCoefficients) -> Result<Self> {
        let (m, n) = self.ka.shape();
        for (what, end) in [("the initial end", initial), ("the terminal end", terminal)] {
            end.check()?;
            if end.b.shape() != (n, m) {
                return Err(SprlError::DimensionMismatch {
                    what: format!("{what}'s B"),
                    expected: format!("({n}, {m}), the gains' shape transposed"),
                    found: format!("{:?}", end.b.shape()),
                });
            }
        }
        for (what, end, k, mm) in [("initial", initial, &self.ka, &self.ma), ("terminal", terminal, &self.kb, &self.mb)]
        {
            // The ends must be this composite's: A − B K is its layer matrix (to rounding; learned
            // composites build both from the same pair).
            let gap = (&end.a - &end.b * k - mm).abs().max();
            let scale = end.a.abs().max() + end.b.abs().max() * k.abs().max() * n as f64;
            if gap.is_nan() || gap > 1e-8 * scale.max(f64::MIN_POSITIVE) {
                return Err(crate::error::invalid(
                    &format!("the {what} end"),
                    format!(
                        "its A − B K differs from the composite's layer matrix by {gap:.3e}: the end coefficients \
                         are not this composite's (another problem's, or the ends swapped); pass the ends of the \
                         pairs the gains' layers were built from"
                    ),
                ));
            }
        }
        let ca = correction(initial, &frozen_root(initial, 1.0)?)?;
        let cb = correction(terminal, &frozen_root(terminal, -1.0)?)?;
        // The corrected loops must still decay, and the correction be small: at a short horizon the O(ε)
        // terms are O(1) and the expansion does not hold.
        let short = "(the O(ε) correction is not small at this horizon: use a longer horizon or order 1)";
        require_decay(&format!("the corrected Ma + D0 {short}"), &corrected_loop(&self.ma, &ca), 1.0)?;
        require_decay(&format!("the corrected Mb + D0 {short}"), &corrected_loop(&self.mb, &cb), -1.0)?;
        for (what, k, mm, c) in [("initial", &self.ka, &self.ma, &ca), ("terminal", &self.kb, &self.mb, &cb)] {
            let size = correction_size(k, mm, c);
            if size.is_nan() || size > MAX_CORRECTION {
                return Err(SprlError::Assumption {
                    what: format!("the {what} layer's second-order correction"),
                    detail: format!(
                        "its first-order terms are {size:.2} of the frozen gain (above {MAX_CORRECTION}): the \
                         horizon is too short for the O(ε²) expansion, which would be less accurate than order 1 \
                         here; use order 1 or a longer horizon"
                    ),
                });
            }
        }
        Ok(CompositeGains {
            initial: LayerSystem::second_order(&self.ka, &self.ma, &ca, 1.0),
            terminal: LayerSystem::second_order(&self.kb, &self.mb, &cb, -1.0),
            ends: Some(Box::new((initial.clone(), terminal.clone()))),
            ..self.clone()
        })
    }

    pub fn states(&self) -> usize {
        self.ma.nrows()
    }

    /// 1, or 2 for a second-order composite.
    pub fn order(&self) -> usize {
        self.initial.order
    }
}

/// `sign · Re λ < 0` for every eigenvalue λ of `m` (sign 1: Hurwitz, -1:
/// anti-Hurwitz), else an `Assumption` error naming the mode.
pub fn require_decay(what: &str, m: &DMatrix<f64>, sign: f64) -> Result<()> {
    let eig = crate::riccati::eigenvalues(m).unwrap_or_else(|| vec![nalgebra::Complex::new(f64::NAN, f64::NAN)]);
    let worst = eig.iter().copied().max_by(|a, b| (sign * a.re).total_cmp(&(sign * b.re)));
    match worst {
        Some(z) if (sign * z.re).is_nan() || sign * z.re >= 0.0 => Err(SprlError::Assumption {
            what: what.into(),
            detail: format!(
                "its eigenvalue {:.4e}{:+.4e}i is not in the open {} half-plane, so the boundary layer does not \
                 decay {}; the gain does not stabilize its frozen pair (for learned gains: the data were not \
                 good enough, see the regulator's error estimate)",
                z.re,
                z.im,
                if sign > 0.0 { "left" } else { "right" },
                if sign > 0.0 { "forward in time" } else { "backward from T" }
            ),
        }),
        _ => Ok(()),
    }
}

/// The time s after which `e^{m s}` (m Hurwitz) has fallen below
/// [`layer_tolerance`] in norm: found by squaring from a step resolving m's
/// fastest mode, so transient growth of a non-normal m is counted; at most `cap`.
pub fn decay_time(m: &DMatrix<f64>, cap: f64) -> f64 {
    let Some(eig) = crate::riccati::eigenvalues(m) else { return cap };
    let rho = eig.iter().map(|z| z.norm()).fold(0.0, f64::max);
    if !(rho > 0.0 && rho.is_finite()) {
        return cap;
    }
    let mut s = 0.125 / rho;
    let mut e = (m * s).exp();
    let tol = layer_tolerance();
    while s < cap && e.norm() > tol {
        e = &e * &e;
        s *= 2.0;
    }
    s.min(cap)
}

/// Solves the layer split `[[I, Ψ], [Φ, I]] [a; b] = [x0; xT]` for
/// `a = x_a(0)` and `b = x_b(T)`, with `Φ = x_a`'s transition over the
/// horizon and `Ψ = x_b`'s transition back over it. Its off-diagonal
/// blocks are small for long horizons, so it is well conditioned.
pub fn solve_split(phi: &DMatrix<f64>, psi: &DMatrix<f64>, x0: &[f64], xt: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    let n = phi.nrows();
    check_matrix("layer transition Φ", phi, n, n)?;
    check_matrix("layer transition Ψ", psi, n, n)?;
    check_vector("x0", x0, n)?;
    check_vector("xT", xt, n)?;
    let mut big = DMatrix::<f64>::identity(2 * n, 2 * n);
    big.view_mut((0, n), (n, n)).copy_from(psi);
    big.view_mut((n, 0), (n, n)).copy_from(phi);
    let rhs = DMatrix::from_iterator(2 * n, 1, x0.iter().chain(xt).copied());
    let ab = big.lu().solve(&rhs).filter(|v| v.iter().all(|x| x.is_finite())).ok_or_else(|| {
        crate::error::invalid(
            "layer split",
            "singular: the layers do not separate over this horizon (check the Hamiltonian assumption or use a longer horizon)",
        )
    })?;
    Ok((ab.as_slice()[..n].to_vec(), ab.as_slice()[n..].to_vec()))
}

/// The split of the composite's layers over `horizon`: `Φ` and `Ψ` their
/// transitions over T (first order: `Φ = e^{M_a T}`, `Ψ = e^{-M_b T}`).
pub fn layer_split(gains: &CompositeGains, horizon: f64, x0: &[f64], xt: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    crate::error::check_positive("horizon", horizon)?;
    let phi = gains.initial.transition(horizon);
    let psi = gains.terminal.transition(horizon);
    solve_split(&phi, &psi, x0, xt)
}

/// `t_c` with `x_a(t_c) = x_b(t_c)`: the paper's switching time, which
/// exists for scalar plants only.
pub fn switching_time(gains: &CompositeGains, horizon: f64, x0: &[f64], xt: &[f64]) -> Result<f64> {
    crate::sim::Form::Switching.check_order(gains.order())?;
    if gains.states() != 1 {
        return Err(SprlError::DimensionMismatch {
            what: "the switching form".into(),
            expected: "a scalar system (n = 1): x_a(t_c) = x_b(t_c) has no solution otherwise; use form='feedback' or 'additive' for n > 1".into(),
            found: format!("n = {}", gains.states()),
        });
    }
    let (a, b) = layer_split(gains, horizon, x0, xt)?;
    let (ma, mb) = (gains.ma[(0, 0)], gains.mb[(0, 0)]);
    if a[0] * b[0] <= 0.0 {
        return Err(crate::error::invalid(
            "switching form",
            "x_a and x_b have opposite signs, so x_a(t_c) = x_b(t_c) has no solution; use form='feedback'",
        ));
    }
    let tc = ((b[0] / a[0]).ln() - mb * horizon) / (ma - mb);
    if !(tc > 0.0 && tc < horizon) {
        return Err(crate::error::invalid(
            "switching form",
            format!("the switching time t_c = {tc:.4} lies outside (0, T); use form='feedback'"),
        ));
    }
    Ok(tc)
}
