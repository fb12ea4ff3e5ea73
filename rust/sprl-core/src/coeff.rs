//! Matrix coefficients of normalized time τ ∈ [0, 1], evaluated in Rust so the
//! integrator never calls back into Python.
use crate::error::{check_finite, Result, SprlError};
use nalgebra::DMatrix;

/// A matrix-valued function of τ.
#[derive(Debug, Clone)]
pub enum Coefficient {
    /// The same matrix at every τ.
    Constant(DMatrix<f64>),
    /// `Σ_k C_k τ^k`, coefficients in increasing degree.
    Polynomial(Vec<DMatrix<f64>>),
    /// A piecewise cubic in the local variable `s = τ - breaks[i]`:
    /// `Σ_{d=0..3} c[i][d] s^(3-d)` (scipy's `PPoly` layout), one entry of the
    /// matrix per column of `c`. Outside the breaks the end pieces extrapolate.
    PiecewiseCubic {
        breaks: Vec<f64>,
        /// `coeffs[(i * 4 + d) * rows * cols + col_major_index]`
        coeffs: Vec<f64>,
        rows: usize,
        cols: usize,
    },
}

/// Largest jump of a piecewise cubic's value or first two derivatives at a break, relative to that
/// derivative's largest size at the pieces' starts (at least the values'), for
/// [`Coefficient::is_twice_differentiable`]: a cubic spline meets to rounding, a linear table's kink by its
/// change of slope.
pub const SMOOTH_RTOL: f64 = 1e-8;

/// Highest degree of a polynomial coefficient: every evaluation (each RK4 stage) costs a term per degree,
/// and in monomials on [0, 1] digits are lost to rounding long before (a 1e5-term polynomial made an exact
/// solve take 5.7 s, a closed loop 27 s at 1e6 terms).
pub const MAX_POLYNOMIAL_DEGREE: usize = 1000;

impl Coefficient {
    /// A validated polynomial coefficient.
    pub fn polynomial(terms: Vec<DMatrix<f64>>) -> Result<Self> {
        let first = terms.first().ok_or_else(|| SprlError::InvalidArgument {
            what: "polynomial coefficient".into(),
            reason: "needs at least one term".into(),
        })?;
        if terms.len() > MAX_POLYNOMIAL_DEGREE + 1 {
            return Err(SprlError::InvalidArgument {
                what: "polynomial coefficient".into(),
                reason: format!(
                    "has {} terms (degree {}), beyond the highest degree {MAX_POLYNOMIAL_DEGREE}; use a lower \
                     degree, or a table {{'tau', 'values'}} of the same function",
                    terms.len(),
                    terms.len() - 1
                ),
            });
        }
        let shape = first.shape();
        for (k, t) in terms.iter().enumerate() {
            if t.shape() != shape {
                return Err(SprlError::DimensionMismatch {
                    what: format!("polynomial term {k}"),
                    expected: format!("{shape:?}"),
                    found: format!("{:?}", t.shape()),
                });
            }
            check_finite(&format!("polynomial term {k}"), t.as_slice())?;
        }
        Ok(Coefficient::Polynomial(terms))
    }

    /// A validated constant coefficient.
    pub fn constant(m: DMatrix<f64>) -> Result<Self> {
        check_finite("constant coefficient", m.as_slice())?;
        Ok(Coefficient::Constant(m))
    }

    /// A validated piecewise cubic; `coeffs` as documented on the variant.
    pub fn piecewise_cubic(breaks: Vec<f64>, coeffs: Vec<f64>, rows: usize, cols: usize) -> Result<Self> {
        if breaks.len() < 2 {
            return Err(SprlError::InvalidArgument {
                what: "piecewise cubic".into(),
                reason: "needs at least two breakpoints".into(),
            });
        }
        check_finite("piecewise cubic breakpoints", &breaks)?;
        if breaks.windows(2).any(|w| w[1] <= w[0]) {
            return Err(SprlError::InvalidArgument {
                what: "piecewise cubic".into(),
                reason: "breakpoints must be strictly increasing".into(),
            });
        }
        let pieces = breaks.len() - 1;
        let expected = pieces * 4 * rows * cols;
        if coeffs.len() != expected || rows == 0 || cols == 0 {
            return Err(SprlError::DimensionMismatch {
                what: "piecewise cubic coefficients".into(),
                expected: format!("({pieces} pieces x 4 x {rows} x {cols}) = {expected} values"),
                found: format!("{} values", coeffs.len()),
            });
        }
        check_finite("piecewise cubic coefficients", &coeffs)?;
        Ok(Coefficient::PiecewiseCubic { breaks, coeffs, rows, cols })
    }

    /// Whether the coefficient is the same matrix at every τ.
    pub fn is_constant(&self) -> bool {
        matches!(self, Coefficient::Constant(_))
    }

    /// Whether the coefficient and its first two τ-derivatives are continuous: polynomials, and piecewise
    /// cubics whose pieces meet to [`SMOOTH_RTOL`] of each derivative's scale at every break (the cubic
    /// splines of expressions, callables and cubic tables; not a linear table's kinks or a step table's
    /// jumps). RK4 keeps its fourth order on such a plant (a jump in the third derivative at each of a fixed
    /// number of breaks adds O(h⁴)); at a kink it is second order.
    pub fn is_twice_differentiable(&self) -> bool {
        let Coefficient::PiecewiseCubic { breaks, coeffs, rows, cols } = self else {
            return true;
        };
        let len = rows * cols;
        let pieces = breaks.len().saturating_sub(1);
        let c = |i: usize, d: usize, e: usize| coeffs[(i * 4 + d) * len + e];
        // Each derivative at each piece's start, and at the end of the piece before it.
        let (mut scale, mut jump) = ([0.0f64; 3], [0.0f64; 3]);
        for i in 0..pieces {
            for e in 0..len {
                let start = [c(i, 3, e), c(i, 2, e), 2.0 * c(i, 1, e)];
                for k in 0..3 {
                    scale[k] = scale[k].max(start[k].abs());
                }
                if i > 0 {
                    let h = breaks[i] - breaks[i - 1];
                    let (c0, c1, c2, c3) = (c(i - 1, 0, e), c(i - 1, 1, e), c(i - 1, 2, e), c(i - 1, 3, e));
                    let end = [
                        ((c0 * h + c1) * h + c2) * h + c3,
                        (3.0 * c0 * h + 2.0 * c1) * h + c2,
                        6.0 * c0 * h + 2.0 * c1,
                    ];
                    for k in 0..3 {
                        jump[k] = jump[k].max((end[k] - start[k]).abs());
                    }
                }
            }
        }
        // τ is normalized to [0, 1], so a derivative's scale is at least the values' (a linear spline's
        // second derivative is rounding about zero).
        (0..3).all(|k| jump[k] <= SMOOTH_RTOL * scale[k].max(scale[0]))
    }

    /// The symmetric part `(C + C')/2` (square coefficients only). Linear in
    /// the representation, so every form keeps its kind.
    pub fn symmetric_part(&self) -> Coefficient {
        let sym = |m: &DMatrix<f64>| (m + m.transpose()) * 0.5;
        match self {
            Coefficient::Constant(m) => Coefficient::Constant(sym(m)),
            Coefficient::Polynomial(terms) => Coefficient::Polynomial(terms.iter().map(sym).collect()),
            Coefficient::PiecewiseCubic { breaks, coeffs, rows, cols } => {
                let (r, len) = (*rows, rows * cols);
                let mut out = coeffs.clone();
                for block in out.chunks_exact_mut(len) {
                    let copy = block.to_vec();
                    for j in 0..*cols {
                        for i in 0..r {
                            block[j * r + i] = 0.5 * (copy[j * r + i] + copy[i * r + j]);
                        }
                    }
                }
                Coefficient::PiecewiseCubic { breaks: breaks.clone(), coeffs: out, rows: *rows, cols: *cols }
            }
        }
    }

    /// τ points that exercise the coefficient on [0, 1]: τ = 0 for a
    /// constant; otherwise a uniform grid of `points`, plus, for a piecewise
    /// cubic, every breakpoint and piece midpoint inside [0, 1] (where a
    /// spline's features live).
    pub fn sample_taus(&self, points: usize) -> Vec<f64> {
        if self.is_constant() {
            return vec![0.0];
        }
        let points = points.max(2);
        let mut taus: Vec<f64> = (0..points).map(|k| k as f64 / (points - 1) as f64).collect();
        if let Coefficient::PiecewiseCubic { breaks, .. } = self {
            for w in breaks.windows(2) {
                taus.extend([w[0], 0.5 * (w[0] + w[1]), w[1]].into_iter().filter(|t| (0.0..=1.0).contains(t)));
            }
            taus.sort_by(f64::total_cmp);
            taus.dedup();
        }
        taus
    }

    pub fn shape(&self) -> (usize, usize) {
        match self {
            Coefficient::Constant(m) => m.shape(),
            Coefficient::Polynomial(t) => t[0].shape(),
            Coefficient::PiecewiseCubic { rows, cols, .. } => (*rows, *cols),
        }
    }

    /// Writes the coefficient at `tau` into `out` (column-major, rows × cols).
    /// Allocation-free; `out.len()` must equal rows × cols.
    pub fn eval_into(&self, tau: f64, out: &mut [f64]) {
        match self {
            Coefficient::Constant(m) => out.copy_from_slice(m.as_slice()),
            Coefficient::Polynomial(terms) => {
                // Horner in τ.
                out.copy_from_slice(terms[terms.len() - 1].as_slice());
                for t in terms.iter().rev().skip(1) {
                    for (o, c) in out.iter_mut().zip(t.as_slice()) {
                        *o = *o * tau + c;
                    }
                }
            }
            Coefficient::PiecewiseCubic { breaks, coeffs, rows, cols } => {
                let len = rows * cols;
                let (i, s) = piece(breaks, tau);
                let base = i * 4 * len;
                for (e, o) in out.iter_mut().enumerate() {
                    let c0 = coeffs[base + e];
                    let c1 = coeffs[base + len + e];
                    let c2 = coeffs[base + 2 * len + e];
                    let c3 = coeffs[base + 3 * len + e];
                    *o = ((c0 * s + c1) * s + c2) * s + c3;
                }
            }
        }
    }

    /// `dC/dτ` at `tau` (a matrix; allocates). Exact for each representation; a
    /// piecewise cubic gives its piece's derivative (one-sided at a break: the
    /// piece on the right, and at τ = 1 the last piece), so a table's kink
    /// inside an end's boundary layer is not seen by its end's derivative.
    pub fn derivative(&self, tau: f64) -> DMatrix<f64> {
        let (r, c) = self.shape();
        let mut out = DMatrix::zeros(r, c);
        match self {
            Coefficient::Constant(_) => {}
            Coefficient::Polynomial(terms) => {
                // Horner on Σ k C_k τ^(k-1).
                for (k, t) in terms.iter().enumerate().skip(1).rev() {
                    for (o, v) in out.as_mut_slice().iter_mut().zip(t.as_slice()) {
                        *o = *o * tau + k as f64 * v;
                    }
                }
            }
            Coefficient::PiecewiseCubic { breaks, coeffs, rows, cols } => {
                let len = rows * cols;
                let (i, s) = piece(breaks, tau);
                let base = i * 4 * len;
                for (e, o) in out.as_mut_slice().iter_mut().enumerate() {
                    let (c0, c1, c2) = (coeffs[base + e], coeffs[base + len + e], coeffs[base + 2 * len + e]);
                    *o = (3.0 * c0 * s + 2.0 * c1) * s + c2;
                }
            }
        }
        out
    }

    /// The coefficient at `tau` as a matrix (allocates; not for inner loops).
    pub fn eval(&self, tau: f64) -> DMatrix<f64> {
        let (r, c) = self.shape();
        let mut m = DMatrix::zeros(r, c);
        self.eval_into(tau, m.as_mut_slice());
        m
    }
}

/// The piece of a piecewise cubic holding `tau` (the end pieces extrapolate)
/// and the local variable `s = tau − breaks[i]`.
fn piece(breaks: &[f64], tau: f64) -> (usize, f64) {
    // partition_point gives the first break > tau; the piece is one before.
    let i = breaks.partition_point(|&b| b <= tau).saturating_sub(1).min(breaks.len() - 2);
    (i, tau - breaks[i])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// τ² in two pieces meets with all its derivatives; a kink (slope 1 then 2) and a step (0 then 1) do not.
    #[test]
    fn twice_differentiable_pieces_are_told_from_kinks_and_steps() {
        let two = |first: [f64; 4], second: [f64; 4]| {
            let coeffs = first.iter().chain(&second).copied().collect();
            Coefficient::piecewise_cubic(vec![0.0, 0.5, 1.0], coeffs, 1, 1).unwrap().is_twice_differentiable()
        };
        // c0 s³ + c1 s² + c2 s + c3 on each piece, s from its start.
        assert!(two([0.0, 1.0, 0.0, 0.0], [0.0, 1.0, 1.0, 0.25]));
        assert!(!two([0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 2.0, 0.5]));
        assert!(!two([0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]));
        assert!(Coefficient::polynomial(vec![DMatrix::from_element(1, 1, 1.0); 3]).unwrap().is_twice_differentiable());
    }

    #[test]
    fn a_polynomial_beyond_the_highest_degree_is_refused() {
        let term = || DMatrix::from_element(1, 1, 1e-3);
        assert!(Coefficient::polynomial(vec![term(); MAX_POLYNOMIAL_DEGREE + 1]).is_ok());
        match Coefficient::polynomial(vec![term(); MAX_POLYNOMIAL_DEGREE + 2]) {
            Err(SprlError::InvalidArgument { what, reason }) => {
                assert_eq!(what, "polynomial coefficient");
                assert!(reason.contains("degree 1001"), "{reason}");
            }
            other => panic!("expected InvalidArgument, got {other:?}"),
        }
    }

    #[test]
    fn polynomial_horner_matches_direct_sum() {
        let c0 = DMatrix::from_row_slice(1, 2, &[1.0, 2.0]);
        let c1 = DMatrix::from_row_slice(1, 2, &[0.5, -1.0]);
        let c2 = DMatrix::from_row_slice(1, 2, &[3.0, 0.25]);
        let p = Coefficient::polynomial(vec![c0, c1, c2]).unwrap();
        let tau = 0.37;
        let v = p.eval(tau);
        assert!((v[(0, 0)] - (1.0 + 0.5 * tau + 3.0 * tau * tau)).abs() < 1e-15);
        assert!((v[(0, 1)] - (2.0 - tau + 0.25 * tau * tau)).abs() < 1e-15);
    }

    #[test]
    fn piecewise_cubic_reproduces_a_cubic_exactly() {
        // f(τ) = τ^3 - 2τ + 1 on breaks [0, 0.5, 1], written in local form.
        let f = |t: f64| t * t * t - 2.0 * t + 1.0;
        let df = |t: f64| 3.0 * t * t - 2.0;
        let ddf = |t: f64| 6.0 * t;
        let breaks = vec![0.0, 0.5, 1.0];
        let mut coeffs = vec![];
        for &b in &breaks[..2] {
            coeffs.extend([1.0, ddf(b) / 2.0, df(b), f(b)]);
        }
        let p = Coefficient::piecewise_cubic(breaks, coeffs, 1, 1).unwrap();
        for &t in &[0.0, 0.1, 0.5, 0.77, 1.0, 1.2] {
            assert!((p.eval(t)[(0, 0)] - f(t)).abs() < 1e-14, "tau = {t}");
        }
    }

    #[test]
    fn derivatives_are_exact() {
        let c = |v: f64| DMatrix::from_element(1, 1, v);
        let p = Coefficient::polynomial(vec![c(1.0), c(0.5), c(3.0), c(-2.0)]).unwrap();
        for &t in &[0.0, 0.3, 1.0] {
            let d = 0.5 + 6.0 * t - 6.0 * t * t;
            assert!((p.derivative(t)[(0, 0)] - d).abs() < 1e-14, "tau = {t}");
        }
        assert_eq!(Coefficient::constant(c(2.0)).unwrap().derivative(0.5)[(0, 0)], 0.0);
        let f = |t: f64| t * t * t - 2.0 * t + 1.0;
        let (df, ddf) = (|t: f64| 3.0 * t * t - 2.0, |t: f64| 6.0 * t);
        let breaks = vec![0.0, 0.5, 1.0];
        let mut coeffs = vec![];
        for &b in &breaks[..2] {
            coeffs.extend([1.0, ddf(b) / 2.0, df(b), f(b)]);
        }
        let s = Coefficient::piecewise_cubic(breaks, coeffs, 1, 1).unwrap();
        for &t in &[0.0, 0.2, 0.5, 1.0] {
            assert!((s.derivative(t)[(0, 0)] - df(t)).abs() < 1e-14, "tau = {t}");
        }
    }

    #[test]
    fn bad_tables_are_typed_errors() {
        assert!(matches!(
            Coefficient::piecewise_cubic(vec![0.0, 0.0], vec![0.0; 4], 1, 1),
            Err(SprlError::InvalidArgument { .. })
        ));
        assert!(matches!(
            Coefficient::piecewise_cubic(vec![0.0, 1.0], vec![0.0; 3], 1, 1),
            Err(SprlError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            Coefficient::constant(DMatrix::from_element(1, 1, f64::NAN)),
            Err(SprlError::NonFinite { .. })
        ));
    }
}
