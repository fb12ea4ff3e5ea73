//! The exploration signal `e_j(t) = a_j Σ_l sin(ω_jl t + φ_jl)` on the RK4
//! half-step grid, computed a chunk of rows at a time.
use super::{Exploration, Sampling};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use nalgebra::DMatrix;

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
pub(super) struct ProbeGrid {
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

impl ProbeGrid {
    const CHUNK: usize = 32;
    const RESEED: usize = 256;

    pub(super) fn new(exploration: &Exploration, sampling: &Sampling) -> Self {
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
        ProbeGrid {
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
    pub(super) fn row(&mut self, k: usize, e: &mut [f64]) {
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
            for (part, basis, out) in
                [(0, &self.basis_even[ch], &mut self.even[ch]), (l_count, &self.basis_odd[ch], &mut self.odd[ch])]
            {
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
unsafe fn seed_and_rotate_avx2(
    col_s: &mut [f64],
    col_c: &mut [f64],
    sn: &mut [f64],
    cs: &mut [f64],
    rs: &[f64],
    rc: &[f64],
) {
    seed_and_rotate_portable(col_s, col_c, sn, cs, rs, rc)
}

#[inline(always)]
fn seed_and_rotate_portable(
    col_s: &mut [f64],
    col_c: &mut [f64],
    sn: &mut [f64],
    cs: &mut [f64],
    rs: &[f64],
    rc: &[f64],
) {
    let l_count = sn.len();
    let (col_s, col_c, cs, rs, rc) =
        (&mut col_s[..l_count], &mut col_c[..l_count], &mut cs[..l_count], &rs[..l_count], &rc[..l_count]);
    for l in 0..l_count {
        let (sa, cb) = (sn[l], cs[l]);
        col_s[l] = sa;
        col_c[l] = cb;
        sn[l] = sa * rc[l] + cb * rs[l];
        cs[l] = cb * rc[l] - sa * rs[l];
    }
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
        let mut grid = ProbeGrid::new(&exp, &sampling);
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
        assert!(sampling.intervals > 2 * ProbeGrid::RESEED);
        // |e| <= 1.3 * 7; products of ~14 terms and <= RESEED rotations: ~1e-13.
        assert!(worst < 1e-12, "max |e - direct| = {worst:e}");
    }

    #[test]
    fn no_sines_give_zero_signal() {
        let exp =
            Exploration::new(DMatrix::zeros(1, 1), DMatrix::zeros(1, 0), DMatrix::zeros(1, 0), vec![1.0]).unwrap();
        let sampling = Sampling::over(0.0, 1.0, 0.01, 2).unwrap();
        let mut grid = ProbeGrid::new(&exp, &sampling);
        let mut e = vec![1.0; 5];
        grid.row(0, &mut e);
        assert!(e.iter().all(|v| *v == 0.0));
    }
}
