//! Exploration episodes: RK4 simulation under `u = -K0 x + e(t)` that records,
//! for each data interval, the products Jiang & Jiang's off-policy iteration
//! needs. The integrals are augmented RK4 states, not after-the-fact quadrature.
use crate::error::{check_finite, Result, SprlError};
use crate::plant::{control_into, dmatrix_check, with_dims, Dims, Plant, Rk4, RK4_WEIGHTS};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use nalgebra::DMatrix;

/// Number of distinct entries of a symmetric n × n matrix.
pub fn vech_len(n: usize) -> usize {
    n * (n + 1) / 2
}

/// Index of entry (i, j), i <= j, in the row-major upper-triangle vech order
/// (0,0), (0,1), ..., (0,n-1), (1,1), ...
#[inline]
pub fn vech_index(n: usize, i: usize, j: usize) -> usize {
    let (i, j) = if i <= j { (i, j) } else { (j, i) };
    i * n - i * (i + 1) / 2 + j
}

/// The exploration input `e_j(t) = amplitude_j Σ_l sin(ω_jl t + φ_jl)` plus an
/// optional linear feedback, so the behaviour input is `u = -K0 x + e(t)`.
#[derive(Debug, Clone)]
pub struct Exploration {
    /// m × n feedback gain K0.
    pub k0: DMatrix<f64>,
    /// m × s frequencies ω in rad/s (one row per input channel).
    pub frequencies: DMatrix<f64>,
    /// m × s phases φ in rad.
    pub phases: DMatrix<f64>,
    /// Per-channel amplitude, length m.
    pub amplitude: Vec<f64>,
}

impl Exploration {
    pub fn new(
        k0: DMatrix<f64>,
        frequencies: DMatrix<f64>,
        phases: DMatrix<f64>,
        amplitude: Vec<f64>,
    ) -> Result<Self> {
        let (m, n) = k0.shape();
        dmatrix_check("K0", &k0, m, n)?;
        let s = frequencies.ncols();
        dmatrix_check("frequencies", &frequencies, m, s)?;
        dmatrix_check("phases", &phases, m, s)?;
        crate::error::check_len("amplitude", &amplitude, m)?;
        check_finite("amplitude", &amplitude)?;
        Ok(Exploration {
            k0,
            frequencies,
            phases,
            amplitude,
        })
    }

    pub fn sines(&self) -> usize {
        self.frequencies.ncols()
    }

    /// e(t) evaluated directly (reference for the recurrences).
    pub fn signal(&self, t: f64) -> Vec<f64> {
        (0..self.k0.nrows())
            .map(|j| {
                self.amplitude[j]
                    * (0..self.sines())
                        .map(|l| (self.frequencies[(j, l)] * t + self.phases[(j, l)]).sin())
                        .sum::<f64>()
            })
            .collect()
    }
}

/// How an episode is cut into data rows.
#[derive(Debug, Clone, Copy)]
pub struct Sampling {
    /// Physical start time.
    pub t0: f64,
    /// Number of data intervals (rows).
    pub intervals: usize,
    /// Interval length δt.
    pub interval: f64,
    /// RK4 substeps per interval.
    pub substeps: usize,
}

impl Sampling {
    /// Rows covering `[t0, t1]`; `(t1 - t0)/interval` is rounded down.
    pub fn over(t0: f64, t1: f64, interval: f64, substeps: usize) -> Result<Self> {
        if !(interval.is_finite() && interval > 0.0) {
            return Err(SprlError::InvalidArgument {
                what: "interval".into(),
                reason: format!("must be finite and > 0, got {interval}"),
            });
        }
        if substeps == 0 {
            return Err(SprlError::InvalidArgument {
                what: "substeps".into(),
                reason: "must be >= 1 (RK4 steps per data interval)".into(),
            });
        }
        if !(t0.is_finite() && t1.is_finite()) || t1 <= t0 {
            return Err(SprlError::InvalidArgument {
                what: "time span".into(),
                reason: format!("needs finite t0 < t1, got [{t0}, {t1}]"),
            });
        }
        let intervals = ((t1 - t0) / interval + 1e-9).floor();
        if intervals < 1.0 {
            return Err(SprlError::InvalidArgument {
                what: "time span".into(),
                reason: format!(
                    "[{t0}, {t1}] is shorter than one interval of {interval}; lengthen the window"
                ),
            });
        }
        if intervals > 1e9 {
            return Err(SprlError::InvalidArgument {
                what: "time span".into(),
                reason: format!("{intervals} intervals is too many; use a larger interval"),
            });
        }
        Ok(Sampling {
            t0,
            intervals: intervals as usize,
            interval,
            substeps,
        })
    }
}

/// The recorded data of one episode. Row k covers `[t[k], t[k+1]]`.
/// All arrays are row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Rows {
    pub n: usize,
    pub m: usize,
    /// Interval boundary times, length N + 1.
    pub t: Vec<f64>,
    /// States at the boundaries, (N + 1) × n.
    pub x: Vec<f64>,
    /// Behaviour input at the boundaries, (N + 1) × m.
    pub u: Vec<f64>,
    /// vech(x x')|_{t_k}^{t_{k+1}}, N × n(n+1)/2.
    pub dxx: Vec<f64>,
    /// vech(∫ x x' dt), N × n(n+1)/2.
    pub ixx: Vec<f64>,
    /// ∫ x ⊗ u dt, entry (i, j) at i*m + j, N × nm.
    pub ixu: Vec<f64>,
    /// ∫ x dt, N × n.
    pub ix: Vec<f64>,
    /// ∫ u dt, N × m.
    pub iu: Vec<f64>,
}

impl Rows {
    pub fn len(&self) -> usize {
        self.t.len().saturating_sub(1)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Builds rows from externally computed data (for example recorded on a
    /// real plant), checking every shape and value.
    #[allow(clippy::too_many_arguments)]
    pub fn from_parts(
        n: usize,
        m: usize,
        t: Vec<f64>,
        x: Vec<f64>,
        u: Vec<f64>,
        ixx: Vec<f64>,
        ixu: Vec<f64>,
        ix: Vec<f64>,
        iu: Vec<f64>,
    ) -> Result<Self> {
        if n == 0 || m == 0 || t.len() < 2 {
            return Err(SprlError::InvalidArgument {
                what: "rows".into(),
                reason: "need n >= 1, m >= 1 and at least two boundary times".into(),
            });
        }
        let rows = t.len() - 1;
        let nv = vech_len(n);
        for (what, v, len) in [
            ("x", &x, (rows + 1) * n),
            ("u", &u, (rows + 1) * m),
            ("ixx", &ixx, rows * nv),
            ("ixu", &ixu, rows * n * m),
            ("ix", &ix, rows * n),
            ("iu", &iu, rows * m),
        ] {
            crate::error::check_len(what, v, len)?;
            check_finite(what, v)?;
        }
        check_finite("t", &t)?;
        let mut dxx = vec![0.0; rows * nv];
        for k in 0..rows {
            let (x0, x1) = (&x[k * n..(k + 1) * n], &x[(k + 1) * n..(k + 2) * n]);
            fill_dxx(n, x0, x1, &mut dxx[k * nv..(k + 1) * nv]);
        }
        Ok(Rows {
            n,
            m,
            t,
            x,
            u,
            dxx,
            ixx,
            ixu,
            ix,
            iu,
        })
    }

    /// The same data read backwards in time, β = T - t. Rows run in reverse
    /// order, each interval's endpoints swap so δxx changes sign, and every
    /// integral keeps its value: exactly the data of the reversed pair (-A, -B).
    pub fn reversed(&self, horizon: f64) -> Rows {
        let (n, m) = (self.n, self.m);
        let nv = vech_len(n);
        let rev_blocks = |v: &[f64], w: usize| -> Vec<f64> {
            v.chunks_exact(w).rev().flatten().copied().collect()
        };
        Rows {
            n,
            m,
            t: self.t.iter().rev().map(|t| horizon - t).collect(),
            x: rev_blocks(&self.x, n),
            u: rev_blocks(&self.u, m),
            dxx: rev_blocks(&self.dxx, nv).into_iter().map(|v| -v).collect(),
            ixx: rev_blocks(&self.ixx, nv),
            ixu: rev_blocks(&self.ixu, n * m),
            ix: rev_blocks(&self.ix, n),
            iu: rev_blocks(&self.iu, m),
        }
    }
}

/// The exploration signal on the RK4 half-step grid, a chunk of rows at a
/// time. With θ_kl = ω_l (t_k + δt/2) + φ_l at the middle of row k, the
/// half-step δ = h/2 and d = -s..s,
///
///   e(t_k + δt/2 + d δ) = a Σ_l [sin θ_kl cos(d ω_l δ) + cos θ_kl sin(d ω_l δ)],
///
/// an even part plus an odd part in d. Each is a matrix product of the
/// CHUNK × L row seeds with a fixed L × (s+1) basis (d = 0..s), so a chunk of
/// rows costs two faer products (half the flops of the one-sided form)
/// instead of a rotation per term and half-step. The seeds advance by one
/// rotation per row and are recomputed exactly every `RESEED` rows, so
/// rounding drift stays below ~RESEED·ε.
struct SignalGrid {
    m: usize,
    sines: usize,
    substeps: usize,
    t_mid0: f64,
    interval: f64,
    /// (channel, term) row-major.
    freq: Vec<f64>,
    phase: Vec<f64>,
    amplitude: Vec<f64>,
    /// Per-row rotation by ω δt.
    rot_sin: Vec<f64>,
    rot_cos: Vec<f64>,
    /// sin θ, cos θ of the next row to seed.
    sn: Vec<f64>,
    cs: Vec<f64>,
    /// Per channel, column-major L × (s+1): cos(d ω δ) and sin(d ω δ).
    basis_even: Vec<Vec<f64>>,
    basis_odd: Vec<Vec<f64>>,
    /// Per channel, column-major 2L × CHUNK: column r = [sin θ; cos θ] of row r.
    seeds: Vec<Vec<f64>>,
    /// Per channel, column-major CHUNK × (s+1): even and odd parts.
    even: Vec<Vec<f64>>,
    odd: Vec<Vec<f64>>,
    chunk_start: usize,
    chunk_len: usize,
    /// Rows that will be asked for (intervals + 1: the last boundary too).
    total_rows: usize,
}

impl SignalGrid {
    const CHUNK: usize = 32;
    const RESEED: usize = 256;

    fn new(exploration: &Exploration, sampling: &Sampling) -> Self {
        let m = exploration.k0.nrows();
        let sines = exploration.sines();
        let s = sampling.substeps;
        let delta = 0.5 * sampling.interval / s as f64;
        let pick = |mat: &DMatrix<f64>| -> Vec<f64> {
            (0..m).flat_map(|j| (0..sines).map(move |l| (j, l))).map(|(j, l)| mat[(j, l)]).collect()
        };
        let (freq, phase) = (pick(&exploration.frequencies), pick(&exploration.phases));
        let mut basis_even = vec![vec![0.0; sines * (s + 1)]; m];
        let mut basis_odd = vec![vec![0.0; sines * (s + 1)]; m];
        for ch in 0..m {
            for l in 0..sines {
                // Rotation from d = 0; s steps keep the error at a few ε.
                let (rs, rc) = (freq[ch * sines + l] * delta).sin_cos();
                let (mut sd, mut cd) = (0.0f64, 1.0f64);
                for d in 0..=s {
                    basis_even[ch][d * sines + l] = cd;
                    basis_odd[ch][d * sines + l] = sd;
                    (sd, cd) = (sd * rc + cd * rs, cd * rc - sd * rs);
                }
            }
        }
        let (rot_sin, rot_cos) = freq.iter().map(|w| (w * sampling.interval).sin_cos()).unzip();
        SignalGrid {
            m,
            sines,
            substeps: s,
            t_mid0: sampling.t0 + 0.5 * sampling.interval,
            interval: sampling.interval,
            amplitude: exploration.amplitude.clone(),
            rot_sin,
            rot_cos,
            sn: vec![0.0; m * sines],
            cs: vec![0.0; m * sines],
            basis_even,
            basis_odd,
            seeds: vec![vec![0.0; 2 * sines * Self::CHUNK]; m],
            even: vec![vec![0.0; Self::CHUNK * (s + 1)]; m],
            odd: vec![vec![0.0; Self::CHUNK * (s + 1)]; m],
            freq,
            phase,
            chunk_start: 0,
            chunk_len: 0,
            total_rows: sampling.intervals + 1,
        }
    }

    /// Writes e at the 2s + 1 half-step points of row `k` into `e`
    /// (point-major: `e[j * m + channel]`). Rows must be asked for in order.
    fn row(&mut self, k: usize, e: &mut [f64]) {
        let (m, s) = (self.m, self.substeps);
        if self.sines == 0 {
            e.iter_mut().for_each(|v| *v = 0.0);
            return;
        }
        if k >= self.chunk_start + self.chunk_len {
            debug_assert_eq!(k, self.chunk_start + self.chunk_len);
            self.fill_chunk(k);
        }
        let r = k - self.chunk_start;
        for ch in 0..m {
            let a = self.amplitude[ch];
            let (even, odd) = (&self.even[ch], &self.odd[ch]);
            for d in 0..=s {
                let (ev, od) = (even[d * Self::CHUNK + r], odd[d * Self::CHUNK + r]);
                e[(s + d) * m + ch] = a * (ev + od);
                e[(s - d) * m + ch] = a * (ev - od);
            }
        }
    }

    #[inline(never)]
    fn fill_chunk(&mut self, k: usize) {
        let (m, l_count, s) = (self.m, self.sines, self.substeps);
        let len = Self::CHUNK.min(self.total_rows - k);
        for r in 0..len {
            let row = k + r;
            if row.is_multiple_of(Self::RESEED) {
                let t = self.t_mid0 + row as f64 * self.interval;
                for idx in 0..m * l_count {
                    (self.sn[idx], self.cs[idx]) = (self.freq[idx] * t + self.phase[idx]).sin_cos();
                }
            }
            for ch in 0..m {
                let terms = ch * l_count..(ch + 1) * l_count;
                let col = &mut self.seeds[ch][2 * l_count * r..2 * l_count * (r + 1)];
                let (col_s, col_c) = col.split_at_mut(l_count);
                let (sn, cs) = (&mut self.sn[terms.clone()], &mut self.cs[terms.clone()]);
                let (rs, rc) = (&self.rot_sin[terms.clone()], &self.rot_cos[terms]);
                seed_and_rotate(col_s, col_c, sn, cs, rs, rc);
            }
        }
        for ch in 0..m {
            let seeds = MatRef::from_column_major_slice(&self.seeds[ch][..2 * l_count * len], 2 * l_count, len);
            for (part, basis, out) in [
                (0, &self.basis_even[ch], &mut self.even[ch]),
                (l_count, &self.basis_odd[ch], &mut self.odd[ch]),
            ] {
                let lhs = seeds.subrows(part, l_count).transpose();
                let rhs = MatRef::from_column_major_slice(basis, l_count, s + 1);
                let dst = MatMut::from_column_major_slice_with_stride_mut(out, len, s + 1, Self::CHUNK);
                matmul(dst, Accum::Replace, lhs, rhs, 1.0, Par::Seq);
            }
        }
        // faer's AVX-512 kernels return with dirty upper register halves;
        // the SSE code after them would pay the transition penalty per
        // instruction (measured: the n = 1 RK4 loop ran 2-3x slower).
        crate::simd::clear_upper_state();
        self.chunk_start = k;
        self.chunk_len = len;
    }
}

/// Copies (sin θ, cos θ) out and advances each pair by its rotation.
#[inline]
fn seed_and_rotate(col_s: &mut [f64], col_c: &mut [f64], sn: &mut [f64], cs: &mut [f64], rs: &[f64], rc: &[f64]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports the feature the clone is compiled for.
            return unsafe { seed_and_rotate_avx2(col_s, col_c, sn, cs, rs, rc) };
        }
    }
    seed_and_rotate_portable(col_s, col_c, sn, cs, rs, rc)
}

/// The same loop compiled 4-wide. Without FMA contraction (Rust never
/// contracts) it rounds exactly like the portable loop.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn seed_and_rotate_avx2(col_s: &mut [f64], col_c: &mut [f64], sn: &mut [f64], cs: &mut [f64], rs: &[f64], rc: &[f64]) {
    seed_and_rotate_portable(col_s, col_c, sn, cs, rs, rc)
}

#[inline(always)]
fn seed_and_rotate_portable(col_s: &mut [f64], col_c: &mut [f64], sn: &mut [f64], cs: &mut [f64], rs: &[f64], rc: &[f64]) {
    let l_count = sn.len();
    let (col_s, col_c, cs, rs, rc) = (&mut col_s[..l_count], &mut col_c[..l_count], &mut cs[..l_count], &rs[..l_count], &rc[..l_count]);
    for l in 0..l_count {
        let (sa, cb) = (sn[l], cs[l]);
        col_s[l] = sa;
        col_c[l] = cb;
        sn[l] = sa * rc[l] + cb * rs[l];
        cs[l] = cb * rc[l] - sa * rs[l];
    }
}

fn fill_dxx(n: usize, x0: &[f64], x1: &[f64], out: &mut [f64]) {
    let mut idx = 0;
    for i in 0..n {
        for j in i..n {
            out[idx] = x1[i] * x1[j] - x0[i] * x0[j];
            idx += 1;
        }
    }
}

/// Simulates one exploration episode from `x0` at `sampling.t0` and records
/// `sampling.intervals` rows.
pub fn collect(
    plant: &Plant,
    exploration: &Exploration,
    x0: &[f64],
    sampling: &Sampling,
) -> Result<Rows> {
    let (n, m) = (plant.states(), plant.inputs());
    crate::error::check_len("x0", x0, n)?;
    check_finite("x0", x0)?;
    dmatrix_check("K0", &exploration.k0, m, n)?;
    with_dims!(n, m, |d| collect_with(d, plant, exploration, x0, sampling))
}

fn collect_with<D: Dims>(
    d: D,
    plant: &Plant,
    exploration: &Exploration,
    x0: &[f64],
    sampling: &Sampling,
) -> Result<Rows> {
    let (n, m) = (d.n(), d.m());
    let nv = vech_len(n);
    let rows = sampling.intervals;
    let s = sampling.substeps;
    let h = sampling.interval / s as f64;

    let mut out = Rows {
        n,
        m,
        t: Vec::with_capacity(rows + 1),
        x: Vec::with_capacity((rows + 1) * n),
        u: Vec::with_capacity((rows + 1) * m),
        dxx: vec![0.0; rows * nv],
        ixx: vec![0.0; rows * nv],
        ixu: vec![0.0; rows * n * m],
        ix: vec![0.0; rows * n],
        iu: vec![0.0; rows * m],
    };

    let mut signal = SignalGrid::new(exploration, sampling);
    let mut e = vec![0.0; (2 * s + 1) * m];
    let k0 = exploration.k0.as_slice();
    let mut rk = Rk4::new(d, plant, k0);
    let mut x = d.zeros_n();
    x.as_mut().copy_from_slice(x0);
    let mut u_now = d.zeros_m();
    // Row accumulators (vech ∫xx' in the first nv entries of the n × n buffer).
    let (mut ixx, mut ixu, mut ix, mut iu) = (d.zeros_nn(), d.zeros_nm(), d.zeros_n(), d.zeros_m());

    for k in 0..=rows {
        let tk = sampling.t0 + k as f64 * sampling.interval;
        signal.row(k, &mut e);
        out.t.push(tk);
        out.x.extend_from_slice(x.as_ref());
        control_into(k0, m, n, x.as_ref(), &e[0..m], u_now.as_mut());
        out.u.extend_from_slice(u_now.as_ref());
        if k == rows {
            break;
        }
        let (ixx, ixu, ix, iu) = (&mut ixx.as_mut()[..nv], ixu.as_mut(), ix.as_mut(), iu.as_mut());
        for buf in [&mut *ixx, &mut *ixu, &mut *ix, &mut *iu] {
            buf.iter_mut().for_each(|v| *v = 0.0);
        }
        for i in 0..s {
            let t = tk + i as f64 * h;
            let v = [
                &e[2 * i * m..(2 * i + 1) * m],
                &e[(2 * i + 1) * m..(2 * i + 2) * m],
                &e[(2 * i + 2) * m..(2 * i + 3) * m],
            ];
            rk.step(plant, t, h, x.as_mut(), v);
            for (stage, weight) in RK4_WEIGHTS.iter().enumerate() {
                let (xs, us) = rk.stage(stage);
                let w = weight * h;
                let mut idx = 0;
                for a in 0..n {
                    let wa = w * xs[a];
                    for &xb in &xs[a..n] {
                        ixx[idx] += wa * xb;
                        idx += 1;
                    }
                    for c in 0..m {
                        ixu[a * m + c] += wa * us[c];
                    }
                    ix[a] += wa;
                }
                for c in 0..m {
                    iu[c] += w * us[c];
                }
            }
        }
        out.ixx[k * nv..(k + 1) * nv].copy_from_slice(ixx);
        out.ixu[k * n * m..(k + 1) * n * m].copy_from_slice(ixu);
        out.ix[k * n..(k + 1) * n].copy_from_slice(ix);
        out.iu[k * m..(k + 1) * m].copy_from_slice(iu);
        if !x.as_ref().iter().all(|v| v.is_finite()) {
            return Err(SprlError::NonFinite {
                what: format!(
                    "simulated state at t = {:.6} (the exploration episode blew up; \
                     use a stabilizing K0, a smaller amplitude or a shorter window)",
                    tk + sampling.interval
                ),
            });
        }
    }
    for k in 0..rows {
        let (x0k, x1k) = (&out.x[k * n..(k + 1) * n], &out.x[(k + 1) * n..(k + 2) * n]);
        fill_dxx(n, x0k, x1k, &mut out.dxx[k * nv..(k + 1) * nv]);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every half-step value of the chunked even/odd products against direct
    /// sines, across chunk and re-seed boundaries, with two channels, a term
    /// count that is not a multiple of the SIMD width and t0 != 0.
    #[test]
    fn signal_grid_matches_direct_sines_at_every_half_step() {
        let (m, sines, substeps) = (2, 7, 3);
        let freq = DMatrix::from_fn(m, sines, |j, l| 47.0 * ((j * sines + l) as f64 * 0.61).sin());
        let phase = DMatrix::from_fn(m, sines, |j, l| 6.0 * ((j + 2 * l) as f64 * 0.37).cos().abs());
        let exp = Exploration::new(DMatrix::zeros(m, 1), freq, phase, vec![0.7, 1.3]).unwrap();
        let sampling = Sampling::over(0.37, 0.37 + 7.0, 0.01, substeps).unwrap();
        let mut grid = SignalGrid::new(&exp, &sampling);
        let mut e = vec![0.0; (2 * substeps + 1) * m];
        let delta = 0.5 * sampling.interval / substeps as f64;
        let mut worst = 0.0f64;
        for k in 0..=sampling.intervals {
            grid.row(k, &mut e);
            for j in 0..=2 * substeps {
                let t = sampling.t0 + k as f64 * sampling.interval + j as f64 * delta;
                let direct = exp.signal(t);
                for ch in 0..m {
                    worst = worst.max((e[j * m + ch] - direct[ch]).abs());
                }
            }
        }
        assert!(sampling.intervals > 2 * SignalGrid::RESEED);
        // |e| <= 1.3 * 7; products of ~14 terms and <= RESEED rotations: ~1e-13.
        assert!(worst < 1e-12, "max |e - direct| = {worst:e}");
    }

    /// The compile-time path (the affine map for constant coefficients, the
    /// register-resident stage recursion for varying ones) and the run-time
    /// stage recursion are the same RK4 up to rounding.
    #[test]
    fn compile_time_and_run_time_dims_agree() {
        use crate::coeff::Coefficient;
        use crate::plant::{Dynamic, Fixed};
        let (n, m) = (3, 2);
        let a0 = DMatrix::from_fn(n, n, |i, j| if i == j { -1.2 } else { 0.3 * (i as f64 - j as f64) });
        let a1 = DMatrix::from_fn(n, n, |i, j| 0.2 * ((i + 2 * j) as f64).sin());
        let b = DMatrix::from_fn(n, m, |i, j| 1.0 + 0.5 * (i as f64) - 0.7 * (j as f64));
        let k0 = DMatrix::from_fn(m, n, |i, j| 0.1 * (i + j) as f64);
        let freq = DMatrix::from_fn(m, 9, |j, l| 40.0 * ((j * 9 + l) as f64 * 0.77).sin());
        let exp = Exploration::new(k0, freq, DMatrix::from_element(m, 9, 0.4), vec![0.5, 0.8]).unwrap();
        let sampling = Sampling::over(0.2, 1.7, 0.01, 4).unwrap();
        let x0 = [0.3, -0.2, 0.5];
        for a in [Coefficient::constant(a0.clone()).unwrap(), Coefficient::polynomial(vec![a0.clone(), a1.clone()]).unwrap()] {
            let plant = Plant::new(a, Coefficient::constant(b.clone()).unwrap(), 3.0).unwrap();
            let fixed = collect_with(Fixed::<3, 2>, &plant, &exp, &x0, &sampling).unwrap();
            let dynamic = collect_with(Dynamic { n, m }, &plant, &exp, &x0, &sampling).unwrap();
            for (what, f, d) in [("x", &fixed.x, &dynamic.x), ("ixx", &fixed.ixx, &dynamic.ixx), ("ixu", &fixed.ixu, &dynamic.ixu), ("iu", &fixed.iu, &dynamic.iu)] {
                let scale = d.iter().fold(0.0f64, |s, v| s.max(v.abs()));
                let diff = f.iter().zip(d).fold(0.0f64, |s, (p, q)| s.max((p - q).abs()));
                // 150 rows of 4 steps: rounding differences of the two factorings only.
                assert!(diff <= 1e-12 * scale, "{what}: max diff {diff:e} vs scale {scale:e}");
            }
        }
    }

    #[test]
    fn no_sines_give_zero_signal() {
        let exp = Exploration::new(DMatrix::zeros(1, 1), DMatrix::zeros(1, 0), DMatrix::zeros(1, 0), vec![1.0]).unwrap();
        let sampling = Sampling::over(0.0, 1.0, 0.01, 2).unwrap();
        let mut grid = SignalGrid::new(&exp, &sampling);
        let mut e = vec![1.0; 5];
        grid.row(0, &mut e);
        assert!(e.iter().all(|v| *v == 0.0));
    }
}

