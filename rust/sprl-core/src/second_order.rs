//! The second-order composite (issue 22): each boundary layer's first
//! correction, from the coefficients and their rates at its own end alone.
//!
//! Any two solutions `P_a`, `P_b` of the Riccati equation
//! `−Ṗ = A'P + PA − PSP + Q` (`S = BR⁻¹B'`) decouple the Hamiltonian system
//! exactly: `x = x_a + x_b`, `p = P_a x_a + P_b x_b`, `ẋ_a = (A − SP_a) x_a`,
//! `ẋ_b = (A − SP_b) x_b`, `u = −K_a(t) x_a − K_b(t) x_b` with `K = R⁻¹B'P`.
//! On the slow manifolds `P = P₀(τ) + εP₁(τ) + O(ε²)`, with `P₀` the frozen
//! stabilizing (initial layer) or anti-stabilizing (terminal layer) root and
//!
//! * `F₀'Ṗ₀ + Ṗ₀F₀ = −(Ȧ'P₀ + P₀Ȧ − P₀ṠP₀ + Q̇)` (the ARE differentiated),
//! * `F₀'P̄₁ + P̄₁F₀ = −Ṗ₀` (the Riccati equation at order ε),
//!
//! where dots are rates in physical time (`ε d/dτ`), `P̄₁ = εP₁` and
//! `F₀ = A − SP₀`. Inside a layer, `s` time units from its end (s = t for the
//! initial layer, T − t for the terminal one), `P ≈ P₀ + P̄₁ + σ s Ṗ₀` with
//! σ = +1 initial, −1 terminal, uniformly to `O(ε²(1 + s²))`; the layer
//! decays like `e^{−μs}`, so the composite built from it is `O(ε²)`.
//!
//! The layer matrix is then `F ≈ F₁ + σ s Ḟ₀` with the corrected frozen loop
//! `F₁ = F₀ + D₀`, `D₀ = −SP̄₁`, and `Ḟ₀ = Ȧ − ṠP₀ − SṖ₀`. The corrected layer
//! is an exact LTI system in its decaying direction: with `z = [δ; v; x⁰]`,
//! `x⁰' = σF₁x⁰`, `v = s x⁰` and `δ` the ramp's first correction,
//! `z' = G z`, `G = [[σF₁, Ḟ₀, 0], [0, σF₁, I], [0, 0, σF₁]]`; the layer
//! state is `x = δ + x⁰` and its control `u = −(K₀ + K̄₁)(δ + x⁰) − σK̇₀ v`,
//! with `K̇₀ = R⁻¹(Ḃ'P₀ + B'Ṗ₀ − ṘK₀)`, `K̄₁ = R⁻¹B'P̄₁`. A layer with zero
//! rates is the first-order layer exactly. (Linearizing in `D₀` as well,
//! `x⁰' = σF₀x⁰` and `D₀` in δ, is as consistent; on the paper example at
//! T = 10 it is 2.4e-5 off the optimum against 1.9e-5 for this form.)
use crate::error::{check_matrix, invalid, Result, SprlError};
use crate::riccati::lyapunov;
use nalgebra::DMatrix;

/// The frozen coefficients at one end and their rates `d/dt = ε d/dτ` in
/// forward physical time.
#[derive(Debug, Clone)]
pub struct EndCoefficients {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub q: DMatrix<f64>,
    pub r: DMatrix<f64>,
    pub a_rate: DMatrix<f64>,
    pub b_rate: DMatrix<f64>,
    pub q_rate: DMatrix<f64>,
    pub r_rate: DMatrix<f64>,
}

impl EndCoefficients {
    /// Checks shapes, finiteness, the weights (`Q = Q' ⪰ 0`, `R = R' ≻ 0`, as a
    /// problem's) and that the weights' rates are symmetric (a symmetric
    /// weight's rate is).
    pub fn check(&self) -> Result<()> {
        let n = self.a.nrows();
        let m = self.b.ncols();
        for (what, mat, rows, cols) in [
            ("A", &self.a, n, n),
            ("B", &self.b, n, m),
            ("Q", &self.q, n, n),
            ("R", &self.r, m, m),
            ("A rate", &self.a_rate, n, n),
            ("B rate", &self.b_rate, n, m),
            ("Q rate", &self.q_rate, n, n),
            ("R rate", &self.r_rate, m, m),
        ] {
            check_matrix(&format!("the end's {what}"), mat, rows, cols)?;
        }
        crate::problem::check_weight_psd("the end's Q", &self.q)?;
        crate::problem::check_weight_pd("the end's R", &self.r)?;
        for (what, rate, weight) in [("Q rate", &self.q_rate, &self.q), ("R rate", &self.r_rate, &self.r)] {
            let scale = rate.abs().max().max(weight.abs().max()).max(f64::MIN_POSITIVE);
            if (rate - rate.transpose()).abs().max() > crate::problem::WEIGHT_RTOL * scale {
                return Err(invalid(
                    &format!("the end's {what}"),
                    "must be symmetric: the rate of a symmetric weight is symmetric (pass dW/dt of W(t))",
                ));
            }
        }
        Ok(())
    }
}

/// The largest first-order correction, relative to the frozen gain, at which
/// the second-order composite is built: `max(max|K̄₁|, max|K̇₀|/μ) / max|K₀|`,
/// with μ the layer's slowest decay rate (so `K̇₀/μ` is the gain's change
/// across the layer). Above it the O(ε) terms are not small and the O(ε²)
/// expansion does not hold: measured on a plant with `a = −(1 + 5τ)`,
/// `b = 1 + 3τ`, order 2 was worse than order 1 from a ratio of 0.31 (T = 5)
/// up, and better below 0.16 (T = 10); on the paper example, the spring and
/// `a = −(1 + 0.5 sin 3τ)` it was better at every ratio up to 0.25.
pub const MAX_CORRECTION: f64 = 0.25;

/// The correction's size (see [`MAX_CORRECTION`]) for the layer matrix `m`
/// (forward time) of gain `k`.
pub fn correction_size(k: &DMatrix<f64>, m: &DMatrix<f64>, correction: &Correction) -> f64 {
    let mu = crate::riccati::eigenvalues(m)
        .map(|ev| ev.iter().map(|z| z.re.abs()).fold(f64::INFINITY, f64::min))
        .unwrap_or(f64::NAN);
    let k0 = k.abs().max().max(f64::MIN_POSITIVE);
    correction.k1.abs().max().max(correction.k_rate.abs().max() / mu) / k0
}

/// One layer's first-order correction terms (see the module docs).
#[derive(Debug, Clone)]
pub struct Correction {
    /// `P₀`, `Ṗ₀` and `P̄₁ = εP₁`, n × n.
    pub p0: DMatrix<f64>,
    pub p_rate: DMatrix<f64>,
    pub p1: DMatrix<f64>,
    /// `K̇₀` and `K̄₁`, m × n.
    pub k_rate: DMatrix<f64>,
    pub k1: DMatrix<f64>,
    /// `Ḟ₀` and `D₀ = −SP̄₁`, n × n.
    pub f_rate: DMatrix<f64>,
    pub d0: DMatrix<f64>,
}

/// The correction of the layer whose frozen root is `p0` (the stabilizing
/// root for the initial layer, the anti-stabilizing one for the terminal).
/// `F₀ = A − SP₀` must have no two eigenvalues summing to zero (true for a
/// Hurwitz or anti-Hurwitz F₀: the layer decays).
pub fn correction(end: &EndCoefficients, p0: &DMatrix<f64>) -> Result<Correction> {
    end.check()?;
    let n = end.a.nrows();
    check_matrix("the end's Riccati root", p0, n, n)?;
    let rinv = end
        .r
        .clone()
        .try_inverse()
        .filter(|m| m.iter().all(|v| v.is_finite()))
        .ok_or_else(|| SprlError::NotPositiveDefinite { what: "R at the end".into(), detail: "singular".into() })?;
    let (b, bt) = (&end.b, end.b.transpose());
    let s = b * &rinv * &bt;
    let r_rate_inv = -&rinv * &end.r_rate * &rinv;
    let s_rate = &end.b_rate * &rinv * &bt + b * &rinv * end.b_rate.transpose() + b * &r_rate_inv * &bt;
    let f0 = &end.a - &s * p0;
    let forcing = end.a_rate.transpose() * p0 + p0 * &end.a_rate - p0 * &s_rate * p0 + &end.q_rate;
    let unsolvable = || invalid("second-order composite", "the layer's Lyapunov equation F₀'X + XF₀ = C is singular");
    let sym = |x: DMatrix<f64>| 0.5 * (&x + x.transpose());
    let p_rate = sym(lyapunov(&f0, &forcing).ok_or_else(unsolvable)?);
    let p1 = sym(lyapunov(&f0, &p_rate).ok_or_else(unsolvable)?);
    let k0 = &rinv * &bt * p0;
    let k_rate = &rinv * (end.b_rate.transpose() * p0 + &bt * &p_rate - &end.r_rate * &k0);
    let k1 = &rinv * &bt * &p1;
    let f_rate = &end.a_rate - &s_rate * p0 - &s * &p_rate;
    let d0 = -(&s * &p1);
    let c = Correction { p0: p0.clone(), p_rate, p1, k_rate, k1, f_rate, d0 };
    for (what, m) in [("P rate", &c.p_rate), ("P1", &c.p1), ("K rate", &c.k_rate)] {
        crate::error::check_finite(&format!("the second-order correction's {what}"), m.as_slice())?;
    }
    Ok(c)
}

/// A boundary layer as an LTI system in its decaying direction (s from the
/// layer's end): `z' = G z` from `z(0) = L x_end`, layer state `x = E z` and
/// control `u = −C z`. First order: `z = x`, `G = σM`, `E = L = I`, `C = K`.
/// Second order: `z = [δ; v; x⁰]` (see the module docs), `E = [I, 0, I]`,
/// `L = [0; 0; I]`.
#[derive(Debug, Clone)]
pub struct LayerSystem {
    pub g: DMatrix<f64>,
    pub c: DMatrix<f64>,
    /// 1 or 2.
    pub order: usize,
    n: usize,
}

impl LayerSystem {
    /// The first-order layer of gain `k` and layer matrix `m` (forward time), σ = ±1.
    pub fn first_order(k: &DMatrix<f64>, m: &DMatrix<f64>, sign: f64) -> Self {
        LayerSystem { g: m * sign, c: k.clone(), order: 1, n: m.nrows() }
    }

    /// The second-order layer: the first-order layer of `k` and `m` with
    /// `correction` (whose `F₀` it replaces by `m`, so zero rates give the
    /// first-order layer).
    pub fn second_order(k: &DMatrix<f64>, m: &DMatrix<f64>, correction: &Correction, sign: f64) -> Self {
        let n = m.nrows();
        let mut g = DMatrix::<f64>::zeros(3 * n, 3 * n);
        let f1 = corrected_loop(m, correction) * sign;
        for i in 0..3 {
            g.view_mut((i * n, i * n), (n, n)).copy_from(&f1);
        }
        g.view_mut((0, n), (n, n)).copy_from(&correction.f_rate);
        g.view_mut((n, 2 * n), (n, n)).fill_with_identity();
        let mut c = DMatrix::<f64>::zeros(k.nrows(), 3 * n);
        let k_total = k + &correction.k1;
        c.view_mut((0, 0), k.shape()).copy_from(&k_total);
        c.view_mut((0, n), k.shape()).copy_from(&(&correction.k_rate * sign));
        c.view_mut((0, 2 * n), k.shape()).copy_from(&k_total);
        LayerSystem { g, c, order: 2, n }
    }

    /// Its augmented dimension (n or 3n).
    pub fn dim(&self) -> usize {
        self.g.nrows()
    }

    /// `E` (n × dim): the layer state from `z`.
    pub fn output_map(&self) -> DMatrix<f64> {
        let n = self.n;
        let mut e = DMatrix::<f64>::zeros(n, self.dim());
        e.view_mut((0, 0), (n, n)).fill_with_identity();
        if self.order == 2 {
            e.view_mut((0, 2 * n), (n, n)).fill_with_identity();
        }
        e
    }

    /// `z(0) = L x` for the layer state `x` at its end.
    pub fn inject(&self, x: &[f64]) -> Vec<f64> {
        let mut z = vec![0.0; self.dim()];
        let at = if self.order == 2 { 2 * self.n } else { 0 };
        z[at..at + self.n].copy_from_slice(x);
        z
    }

    /// `E e^{G s} L` (n × n): the layer's transition over s from its end.
    pub fn transition(&self, s: f64) -> DMatrix<f64> {
        let e = (&self.g * s).exp();
        let n = self.n;
        if self.order == 1 {
            return e;
        }
        e.view((0, 2 * n), (n, n)) + e.view((2 * n, 2 * n), (n, n))
    }
}

/// The corrected frozen loop `F₁ = M + D₀` of the layer matrix `m`
/// (`M − BK̄₁` for the model's M).
pub fn corrected_loop(m: &DMatrix<f64>, correction: &Correction) -> DMatrix<f64> {
    m + &correction.d0
}

/// The endpoint's frozen root: the stabilizing one (σ = 1, initial layer) or
/// the anti-stabilizing one `−P⁺(−A, −B)` (σ = −1, terminal layer).
pub fn frozen_root(end: &EndCoefficients, sign: f64) -> Result<DMatrix<f64>> {
    end.check()?;
    let care = crate::riccati::care(&(&end.a * sign), &(&end.b * sign), &end.q, &end.r)?;
    Ok(care.p * sign)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scalar(v: f64) -> DMatrix<f64> {
        DMatrix::from_element(1, 1, v)
    }

    /// The paper example a = −(1 + 0.2τ), b = q = r = 1 at τ = 0: P₀ = √2 − 1
    /// and the derivative of the scalar ARE `2aP − P² + 1 = 0` in closed form.
    #[test]
    fn scalar_rates_match_the_closed_form() {
        let eps = 0.1;
        let end = EndCoefficients {
            a: scalar(-1.0),
            b: scalar(1.0),
            q: scalar(1.0),
            r: scalar(1.0),
            a_rate: scalar(-0.2 * eps),
            b_rate: scalar(0.0),
            q_rate: scalar(0.0),
            r_rate: scalar(0.0),
        };
        let p0 = frozen_root(&end, 1.0).unwrap();
        assert!((p0[(0, 0)] - (2f64.sqrt() - 1.0)).abs() < 1e-14);
        let c = correction(&end, &p0).unwrap();
        // P(a) = a + sqrt(a² + 1): dP/da = 1 + a/sqrt(a² + 1); F₀ = −√2.
        let p_rate = (1.0 - 1.0 / 2f64.sqrt()) * (-0.2 * eps);
        assert!((c.p_rate[(0, 0)] - p_rate).abs() < 1e-15);
        assert!((c.p1[(0, 0)] - p_rate / (2.0 * 2f64.sqrt())).abs() < 1e-15);
        let sys = LayerSystem::second_order(&scalar(p0[(0, 0)]), &scalar(-2f64.sqrt()), &c, 1.0);
        assert_eq!(sys.dim(), 3);
    }

    #[test]
    fn zero_rates_give_the_first_order_layer() {
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -2.0, -0.5]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let end = EndCoefficients {
            a: a.clone(),
            b: b.clone(),
            q: DMatrix::identity(2, 2),
            r: scalar(1.0),
            a_rate: DMatrix::zeros(2, 2),
            b_rate: DMatrix::zeros(2, 1),
            q_rate: DMatrix::zeros(2, 2),
            r_rate: scalar(0.0),
        };
        for sign in [1.0, -1.0] {
            let p0 = frozen_root(&end, sign).unwrap();
            let c = correction(&end, &p0).unwrap();
            let k = b.transpose() * &p0;
            let m = &a - &b * &k;
            let two = LayerSystem::second_order(&k, &m, &c, sign);
            let one = LayerSystem::first_order(&k, &m, sign);
            assert!((two.transition(1.3) - one.transition(1.3)).abs().max() < 1e-13);
        }
    }
}
