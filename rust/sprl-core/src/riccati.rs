//! The algebraic Riccati and Lyapunov equations of a frozen pair, in the core
//! (learning derives K0 and the certainty-equivalent gain from an estimated
//! pair, and propagates the pair's errors to the gain, without Python).
//!
//! * [`lyapunov`]: `F'X + XF = −M` by Bartels–Stewart on the real Schur form;
//! * [`care`]: the stabilizing root of `A'P + PA − PBR⁻¹B'P + Q = 0` by the
//!   matrix sign function of the Hamiltonian, polished by Newton–Kleinman
//!   steps, and checked: `A − BK` Hurwitz and a residual at rounding level
//!   for the problem's conditioning;
//! * [`kleinman`]: Newton–Kleinman from a stabilizing gain.
use crate::error::{Result, SprlError};
use nalgebra::{DMatrix, DVector};

/// Iterations of the real Schur decomposition per dimension.
const SCHUR_ITERATIONS: usize = 200;

/// `F = U T U'` (T quasi upper triangular), or `None` when it does not converge.
fn real_schur(f: &DMatrix<f64>) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
    if !f.iter().all(|v| v.is_finite()) {
        return None;
    }
    let n = f.nrows();
    f.clone().try_schur(f64::EPSILON, SCHUR_ITERATIONS * n.max(1)).map(|s| s.unpack())
}

/// The diagonal blocks of a quasi-triangular T: `(start, size)`, size 1 or 2.
fn blocks(t: &DMatrix<f64>) -> Vec<(usize, usize)> {
    let n = t.nrows();
    let mut out = Vec::new();
    let mut i = 0;
    while i < n {
        let two = i + 1 < n && t[(i + 1, i)] != 0.0;
        out.push((i, if two { 2 } else { 1 }));
        i += if two { 2 } else { 1 };
    }
    out
}

/// A Lyapunov operator `X ↦ F'X + XF` with F's Schur form computed once:
/// each solve then costs O(n³).
pub struct Lyapunov {
    u: DMatrix<f64>,
    t: DMatrix<f64>,
    blocks: Vec<(usize, usize)>,
}

impl Lyapunov {
    /// `None` when F's Schur form does not converge (non-finite F).
    pub fn new(f: &DMatrix<f64>) -> Option<Self> {
        let (u, t) = real_schur(f)?;
        let blocks = blocks(&t);
        Some(Lyapunov { u, t, blocks })
    }

    /// X with `F'X + XF = C`; `None` when F has eigenvalues λ_i + λ_j = 0
    /// (the operator is singular).
    pub fn solve(&self, c: &DMatrix<f64>) -> Option<DMatrix<f64>> {
        let u = &self.u;
        let y = self.solve_schur(&(u.transpose() * c * u))?;
        let x = u * y * u.transpose();
        Some(if is_symmetric(c) { 0.5 * (&x + x.transpose()) } else { x })
    }

    /// The largest real part of F's eigenvalues, from its Schur form's diagonal blocks (a 2 × 2
    /// block's pair has half its trace as real part, when complex); NaN when T is not finite.
    pub fn max_real_part(&self) -> f64 {
        let t = &self.t;
        let mut re = f64::NEG_INFINITY;
        for &(i, size) in &self.blocks {
            let part = if size == 1 {
                t[(i, i)]
            } else {
                let (a, b, c, d) = (t[(i, i)], t[(i, i + 1)], t[(i + 1, i)], t[(i + 1, i + 1)]);
                let (half, det) = (0.5 * (a + d), a * d - b * c);
                let disc = half * half - det;
                // A 2 × 2 block with real eigenvalues (not standardized): the larger.
                if disc >= 0.0 {
                    half + disc.sqrt()
                } else {
                    half
                }
            };
            if part.is_nan() {
                return f64::NAN;
            }
            re = re.max(part);
        }
        re
    }

    /// The orthogonal factor U of `F = U T U'`: [`Lyapunov::solve_schur`] works in its basis.
    pub fn schur_basis(&self) -> &DMatrix<f64> {
        &self.u
    }

    /// Y with `T'Y + YT = C̃` in the Schur basis (`X = U Y U'` for `C = U C̃ U'`), for callers that
    /// transform cheaper than by two products (a low-rank C).
    pub fn solve_schur(&self, ct: &DMatrix<f64>) -> Option<DMatrix<f64>> {
        let t = &self.t;
        let n = t.nrows();
        let mut y = DMatrix::<f64>::zeros(n, n);
        // Y's rows as its transpose's columns: both sums below then run over contiguous memory.
        let mut yt = DMatrix::<f64>::zeros(n, n);
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        // T'Y + YT = C̃, block (i, j): T_ii' Y_ij + Y_ij T_jj = C̃_ij − Σ_{k<i} T_ki' Y_kj − Σ_{l<j} Y_il T_lj.
        for &(i0, pi) in &self.blocks {
            for &(j0, pj) in &self.blocks {
                let mut rhs = DMatrix::<f64>::zeros(pi, pj);
                for r in 0..pi {
                    for s in 0..pj {
                        let (i, j) = (i0 + r, j0 + s);
                        let down = dot(&t.as_slice()[i * n..i * n + i0], &y.as_slice()[j * n..j * n + i0]);
                        let across = dot(&yt.as_slice()[i * n..i * n + j0], &t.as_slice()[j * n..j * n + j0]);
                        rhs[(r, s)] = ct[(i, j)] - down - across;
                    }
                }
                let sol = if pi == 1 && pj == 1 {
                    DVector::from_element(1, rhs[(0, 0)] / (t[(i0, i0)] + t[(j0, j0)]))
                } else {
                    let tii = t.view((i0, i0), (pi, pi));
                    let tjj = t.view((j0, j0), (pj, pj));
                    // vec(T_ii' Y + Y T_jj) = (I ⊗ T_ii' + T_jj' ⊗ I) vec(Y), column-major.
                    let size = pi * pj;
                    let mut big = DMatrix::<f64>::zeros(size, size);
                    for s in 0..pj {
                        for r in 0..pi {
                            let row = s * pi + r;
                            for r2 in 0..pi {
                                big[(row, s * pi + r2)] += tii[(r2, r)];
                            }
                            for s2 in 0..pj {
                                big[(row, s2 * pi + r)] += tjj[(s2, s)];
                            }
                        }
                    }
                    big.lu().solve(&DVector::from_column_slice(rhs.as_slice()))?
                };
                if !sol.iter().all(|x| x.is_finite()) {
                    return None;
                }
                for s in 0..pj {
                    for r in 0..pi {
                        y[(i0 + r, j0 + s)] = sol[s * pi + r];
                        yt[(j0 + s, i0 + r)] = sol[s * pi + r];
                    }
                }
            }
        }
        Some(y)
    }
}

fn is_symmetric(c: &DMatrix<f64>) -> bool {
    c.is_square() && (0..c.nrows()).all(|i| (0..i).all(|j| c[(i, j)] == c[(j, i)]))
}

/// X with `F'X + XF = −M` (F Hurwitz for a unique, definite solution).
pub fn lyapunov(f: &DMatrix<f64>, m: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    Lyapunov::new(f)?.solve(&(-m))
}

/// The eigenvalues of `m` by faer's eigensolver (LAPACK's algorithm, with exceptional shifts), `None` for a
/// non-finite `m` or when it fails: nalgebra's `complex_eigenvalues` iterates without bound and did not
/// return in 300 s on CAREX 6 (n = 30).
pub fn eigenvalues(m: &DMatrix<f64>) -> Option<Vec<nalgebra::Complex<f64>>> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let f = faer::Mat::<f64>::from_fn(m.nrows(), m.ncols(), |i, j| m[(i, j)]);
    let ev = f.eigenvalues();
    crate::simd::clear_upper_state();
    let ev = ev.ok()?;
    Some(ev.iter().map(|z| nalgebra::Complex::new(z.re, z.im)).collect())
}

/// The largest real part of the eigenvalues of `m` ([`eigenvalues`]); NaN when they cannot be computed.
pub fn max_real_part(m: &DMatrix<f64>) -> f64 {
    eigenvalues(m).map_or(f64::NAN, |eig| eig.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max))
}

/// The stabilizing root of a frozen pair's ARE and its gain.
#[derive(Debug, Clone)]
pub struct Care {
    /// `K = R⁻¹B'P`, m × n.
    pub k: DMatrix<f64>,
    /// P ⪰ 0, n × n.
    pub p: DMatrix<f64>,
    /// The largest real part of the eigenvalues of `A − BK`.
    pub closed_loop_re: f64,
    /// `‖A'P + PA − PSP + Q‖₁ / (‖A'P‖₁ + ‖PSP‖₁ + ‖Q‖₁)`.
    pub residual: f64,
}

/// The relative ARE residual below which a root is accepted, as a multiple of
/// the rounding `ε` times the Lyapunov operator's condition (`‖P‖/sep`).
const RESIDUAL_ROUNDING: f64 = 1e3;

/// The relative ARE residual accepted whatever the conditioning.
pub const ARE_RESIDUAL: f64 = 1e-8;

fn one_norm(m: &DMatrix<f64>) -> f64 {
    m.column_iter().map(|c| c.iter().map(|v| v.abs()).sum::<f64>()).fold(0.0, f64::max)
}

/// The ARE residual of `p` relative to the size of its terms.
pub fn are_residual(a: &DMatrix<f64>, s: &DMatrix<f64>, q: &DMatrix<f64>, p: &DMatrix<f64>) -> f64 {
    let ap = a.transpose() * p;
    let psp = p * s * p;
    let res = &ap + ap.transpose() - &psp + q;
    one_norm(&res) / (2.0 * one_norm(&ap) + one_norm(&psp) + one_norm(q)).max(f64::MIN_POSITIVE)
}

/// `R⁻¹`, or an error naming R when it is singular.
fn inverse(r: &DMatrix<f64>, what: &str) -> Result<DMatrix<f64>> {
    r.clone()
        .try_inverse()
        .filter(|m| m.iter().all(|v| v.is_finite()))
        .ok_or_else(|| SprlError::NotPositiveDefinite { what: what.into(), detail: "it is singular".into() })
}

/// Newton–Kleinman from the stabilizing gain `k`: `P_j` solves
/// `(A − BK_j)'P + P(A − BK_j) = −(Q + K_j'RK_j)`, `K_{j+1} = R⁻¹B'P_j`, until
/// `‖P_j − P_{j−1}‖ ≤ 1e-14 ‖P_j‖` or `iterations`. `None` when a step's loop
/// is not Hurwitz (the iteration needs a stabilizing start).
pub fn kleinman(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k: &DMatrix<f64>,
    iterations: usize,
) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
    let rinv = r.clone().try_inverse()?;
    let rinv_bt = &rinv * b.transpose();
    let mut k = k.clone();
    let mut p_prev: Option<DMatrix<f64>> = None;
    for _ in 0..iterations.max(1) {
        let f = a - b * &k;
        // The Lyapunov operator's Schur form has F's eigenvalues: one decomposition per step, not two.
        let operator = Lyapunov::new(&f)?;
        let re = operator.max_real_part();
        if re.is_nan() || re >= 0.0 {
            return None;
        }
        let m = q + k.transpose() * r * &k;
        let p = operator.solve(&(-m))?;
        k = &rinv_bt * &p;
        let done = p_prev.as_ref().is_some_and(|prev| (&p - prev).norm() <= 1e-14 * p.norm());
        p_prev = Some(p);
        if done {
            break;
        }
    }
    Some((k, p_prev?))
}

/// The matrix sign function of `h` by Newton's iteration with determinant
/// scaling, `None` when it does not converge (eigenvalues on or near the
/// imaginary axis).
fn sign_function(h: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let size = h.nrows();
    let mut z = h.clone();
    for _ in 0..100 {
        let lu = z.clone().lu();
        let log_det: f64 = lu.u().diagonal().iter().map(|d| d.abs().ln()).sum();
        let inv = lu.try_inverse()?;
        let c = (-log_det / size as f64).exp();
        let c = if c.is_finite() && c > 0.0 { c } else { 1.0 };
        let next = 0.5 * (c * &z + inv / c);
        if !next.iter().all(|v| v.is_finite()) {
            return None;
        }
        let change = (&next - &z).norm() / next.norm();
        z = next;
        if change < 1e-13 {
            return Some(z);
        }
    }
    None
}

/// The Hamiltonian `M_H = [[A, −S], [−Q, −A']]`.
pub fn hamiltonian(a: &DMatrix<f64>, s: &DMatrix<f64>, q: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    let mut h = DMatrix::<f64>::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(a);
    h.view_mut((0, n), (n, n)).copy_from(&(-s));
    h.view_mut((n, 0), (n, n)).copy_from(&(-q));
    h.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    h
}

/// The stabilizing root of `A'P + PA − PSP + Q = 0` (S = BR⁻¹B') and its gain.
///
/// Errors with `Assumption` when the pair has no stabilizing root to rounding
/// (a mode on the imaginary axis that Q does not see, an unstabilizable
/// mode): naming the closed loop's largest real part and the residual.
pub fn care(a: &DMatrix<f64>, b: &DMatrix<f64>, q: &DMatrix<f64>, r: &DMatrix<f64>) -> Result<Care> {
    let n = a.nrows();
    let rinv = inverse(r, "R")?;
    let s = b * &rinv * b.transpose();
    let h = hamiltonian(a, &s, q);
    let no_root = |detail: String| SprlError::Assumption { what: "the frozen pair's Riccati equation".into(), detail };
    let w = sign_function(&h).ok_or_else(|| {
        no_root(
            "the Hamiltonian has eigenvalues on (or too near) the imaginary axis, so there is no stabilizing \
             root: the pair is not stabilizable, or A has a mode on the imaginary axis that Q does not see"
                .into(),
        )
    })?;
    // The stable invariant subspace [I; P] lies in the null space of W + I:
    // [W12; W22 + I] P = −[W11 + I; W21].
    let mut lhs = DMatrix::<f64>::zeros(2 * n, n);
    let mut rhs = DMatrix::<f64>::zeros(2 * n, n);
    lhs.view_mut((0, 0), (n, n)).copy_from(&w.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n)).copy_from(&(w.view((n, n), (n, n)) + DMatrix::<f64>::identity(n, n)));
    rhs.view_mut((0, 0), (n, n)).copy_from(&(-(w.view((0, 0), (n, n)) + DMatrix::<f64>::identity(n, n))));
    rhs.view_mut((n, 0), (n, n)).copy_from(&(-w.view((n, 0), (n, n))));
    let p0 =
        lhs.svd(true, true).solve(&rhs, 1e-14).map_err(|e| no_root(format!("the sign function's subspace: {e}")))?;
    let p0 = 0.5 * (&p0 + p0.transpose());
    let k0 = &rinv * b.transpose() * &p0;
    polish(a, b, q, r, &s, &k0, &p0)
}

/// [`polish`] of a root `p0` from elsewhere (scipy's): its gain `R⁻¹B'P0` is the
/// first Newton–Kleinman step's.
pub fn polish_root(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p0: &DMatrix<f64>,
) -> Result<Care> {
    let rinv = inverse(r, "R")?;
    let s = b * &rinv * b.transpose();
    let p0 = 0.5 * (p0 + p0.transpose());
    let k0 = &rinv * b.transpose() * &p0;
    polish(a, b, q, r, &s, &k0, &p0)
}

/// A root's relative ARE residual and whether it is small enough: at rounding level for its loop
/// `f`'s conditioning, or below [`ARE_RESIDUAL`]. One rule for every root, stabilizing or not.
pub fn root_residual(
    a: &DMatrix<f64>,
    s: &DMatrix<f64>,
    q: &DMatrix<f64>,
    p: &DMatrix<f64>,
    f: &DMatrix<f64>,
) -> (f64, bool) {
    let residual = are_residual(a, s, q, p);
    // The Lyapunov operator's condition ‖F‖/sep(F) bounds how far rounding can move P.
    let sep = eigenvalues(f).map_or(0.0, |eig| eig.iter().map(|z| z.re.abs()).fold(f64::INFINITY, f64::min));
    let rounding = RESIDUAL_ROUNDING * f64::EPSILON * (one_norm(f) / sep.max(f64::MIN_POSITIVE)).max(1.0);
    (residual, residual <= ARE_RESIDUAL.max(rounding))
}

/// Newton–Kleinman steps from a root and gain, and the checks of the result:
/// `A − BK` Hurwitz, P ⪰ 0 and the residual at rounding level for the
/// problem's conditioning (or below [`ARE_RESIDUAL`]).
pub fn polish(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    s: &DMatrix<f64>,
    k0: &DMatrix<f64>,
    p0: &DMatrix<f64>,
) -> Result<Care> {
    let no_root = |detail: String| SprlError::Assumption { what: "the frozen pair's Riccati equation".into(), detail };
    // Newton steps can lose digits on stiff pairs (a Lyapunov solve at ‖F‖/sep = 1e6
    // moved a 6e-12 root to 2e-10): the start is kept when it is the better root.
    let start = (k0.clone(), p0.clone());
    let (k, p) = match kleinman(a, b, q, r, k0, 8) {
        Some(polished) => {
            let start_ok = max_real_part(&(a - b * k0)) < 0.0;
            if start_ok && are_residual(a, s, q, p0) <= are_residual(a, s, q, &polished.1) {
                start
            } else {
                polished
            }
        }
        None => start,
    };
    let f = a - b * &k;
    let closed_loop_re = max_real_part(&f);
    let (residual, small) = root_residual(a, s, q, &p, &f);
    let scale = p.norm().max(f64::MIN_POSITIVE);
    let eig = p.clone().symmetric_eigenvalues();
    let psd = eig.min() >= -1e-8 * scale;
    let stable = closed_loop_re < 0.0;
    if !stable || !psd || !small {
        return Err(no_root(format!(
            "no stabilizing root to rounding (closed loop's largest Re λ = {closed_loop_re:.3e}, relative residual \
             {residual:.1e}, smallest eigenvalue of P {:.3e}): the pair is not stabilizable, or A has a mode on the \
             imaginary axis that Q does not see, or the weights are too badly scaled",
            eig.min()
        )));
    }
    Ok(Care { k, p, closed_loop_re, residual })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random(n: usize, seed: u64) -> DMatrix<f64> {
        // A small deterministic generator (no rand dependency).
        let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        DMatrix::from_fn(n, n, |_, _| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        })
    }

    #[test]
    fn lyapunov_matches_the_kronecker_solve() {
        for (n, seed) in [(1, 1), (2, 2), (3, 3), (5, 4), (8, 5)] {
            let f = random(n, seed) - 2.0 * DMatrix::identity(n, n);
            let c = random(n, seed + 100);
            let m = &c + c.transpose();
            let x = lyapunov(&f, &m).unwrap();
            let res = f.transpose() * &x + &x * &f + &m;
            assert!(res.norm() < 1e-12 * (1.0 + m.norm()), "n = {n}: residual {}", res.norm());
        }
    }

    /// The Schur form's largest real part is the eigensolver's, with complex pairs and real spectra.
    #[test]
    fn schur_max_real_part_is_the_eigensolvers() {
        for (n, seed) in [(1, 1), (2, 7), (3, 3), (6, 4), (9, 5), (12, 6)] {
            for shift in [-2.0, 0.0, 0.3] {
                let f = random(n, seed) + shift * DMatrix::identity(n, n);
                let schur = Lyapunov::new(&f).unwrap().max_real_part();
                let eig = max_real_part(&f);
                assert!((schur - eig).abs() <= 1e-12 * (1.0 + eig.abs()), "n = {n}: {schur} vs {eig}");
            }
        }
    }

    #[test]
    fn care_solves_the_scalar_are_in_closed_form() {
        // a = -1, b = q = r = 1: P = -1 + √2.
        let one = |v: f64| DMatrix::from_element(1, 1, v);
        let root = care(&one(-1.0), &one(1.0), &one(1.0), &one(1.0)).unwrap();
        assert!((root.p[(0, 0)] - (2f64.sqrt() - 1.0)).abs() < 1e-14);
        // The reversed pair of the paper's terminal regulator: a = 1.2, b = -1: P = 1.2 + √2.44.
        let root = care(&one(1.2), &one(-1.0), &one(1.0), &one(1.0)).unwrap();
        assert!((root.p[(0, 0)] - (1.2 + 2.44f64.sqrt())).abs() < 1e-13);
        // No stabilizing root: an unstabilizable mode.
        assert!(care(&one(1.0), &one(0.0), &one(1.0), &one(1.0)).is_err());
    }

    #[test]
    fn care_finds_the_root_with_an_unweighted_unstable_mode() {
        // Issue 25: A = diag(-1, 0.1), B = [1; 1], Q = diag(1, 0), R = 1 is well posed; the +0.1 mode
        // that Q does not weight must still be stabilized (scipy and the closed form agree: K = [0.339, 0.275]).
        let a = DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, 0.1]);
        let b = DMatrix::from_row_slice(2, 1, &[1.0, 1.0]);
        let q = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]);
        let root = care(&a, &b, &q, &DMatrix::identity(1, 1)).unwrap();
        assert!(root.closed_loop_re < 0.0 && root.residual < 1e-12);
        assert!((root.k[(0, 0)] - 0.338_902_01).abs() < 1e-7 && (root.k[(0, 1)] - 0.275_311_56).abs() < 1e-7);
    }
}
