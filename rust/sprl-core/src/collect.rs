//! Exploration episodes: RK4 simulation under `u = -K0 x + e(t)` that records,
//! for each data interval, the products Jiang & Jiang's off-policy iteration
//! needs. The integrals are augmented RK4 states, not after-the-fact quadrature.
use crate::error::{check_finite, Result, SprlError};
use crate::plant::{control_into, dmatrix_check, Plant, Rk4};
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

/// Returns Σ sn and, if `rotate`, advances every (sn, cs) pair by its angle,
/// in one pass over the terms with four independent partial sums so the
/// loop vectorizes.
#[inline]
fn sum_and_rotate(sn: &mut [f64], cs: &mut [f64], rs: &[f64], rc: &[f64], rotate: bool) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports the features the clone is compiled for.
            return unsafe { sum_and_rotate_avx2(sn, cs, rs, rc, rotate) };
        }
    }
    sum_and_rotate_portable(sn, cs, rs, rc, rotate)
}

/// The same loop compiled for AVX2 + FMA (4-wide), chosen at run time.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn sum_and_rotate_avx2(sn: &mut [f64], cs: &mut [f64], rs: &[f64], rc: &[f64], rotate: bool) -> f64 {
    sum_and_rotate_portable(sn, cs, rs, rc, rotate)
}

#[inline(always)]
fn sum_and_rotate_portable(sn: &mut [f64], cs: &mut [f64], rs: &[f64], rc: &[f64], rotate: bool) -> f64 {
    let mut acc = [0.0f64; 4];
    let mut a4 = sn.chunks_exact_mut(4);
    let mut b4 = cs.chunks_exact_mut(4);
    let mut s4 = rs.chunks_exact(4);
    let mut c4 = rc.chunks_exact(4);
    for (((a, b), sd), cd) in (&mut a4).zip(&mut b4).zip(&mut s4).zip(&mut c4) {
        for l in 0..4 {
            let (sa, cb) = (a[l], b[l]);
            acc[l] += sa;
            if rotate {
                a[l] = sa * cd[l] + cb * sd[l];
                b[l] = cb * cd[l] - sa * sd[l];
            }
        }
    }
    let mut total = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (((a, b), sd), cd) in a4.into_remainder().iter_mut().zip(b4.into_remainder()).zip(s4.remainder()).zip(c4.remainder()) {
        let (sa, cb) = (*a, *b);
        total += sa;
        if rotate {
            *a = sa * cd + cb * sd;
            *b = cb * cd - sa * sd;
        }
    }
    total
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
    let nv = vech_len(n);
    let rows = sampling.intervals;
    let s = sampling.substeps;
    let h = sampling.interval / s as f64;
    let sines = exploration.sines();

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

    // Sinusoids by rotation recurrences over the half-step grid (two
    // multiply-adds per term and step instead of a `sin`), re-seeded exactly
    // every RESEED half-steps so rounding drift stays below ~1e-13.
    const RESEED: usize = 1024;
    let half = 0.5 * h;
    // Row-major (channel, term) copies so each channel's terms are contiguous.
    let freq: Vec<f64> = (0..m).flat_map(|j| (0..sines).map(move |l| (j, l))).map(|(j, l)| exploration.frequencies[(j, l)]).collect();
    let phase: Vec<f64> = (0..m).flat_map(|j| (0..sines).map(move |l| (j, l))).map(|(j, l)| exploration.phases[(j, l)]).collect();
    let rot_sin: Vec<f64> = freq.iter().map(|w| (w * half).sin()).collect();
    let rot_cos: Vec<f64> = freq.iter().map(|w| (w * half).cos()).collect();
    let mut sn = vec![0.0; m * sines];
    let mut cs = vec![0.0; m * sines];
    let mut e = vec![0.0; (2 * s + 1) * m];
    let k0 = exploration.k0.as_slice();
    let mut rk = Rk4::new(n, m);
    let mut x = x0.to_vec();
    let mut u_now = vec![0.0; m];
    let mut since_seed = usize::MAX;

    for k in 0..=rows {
        let tk = sampling.t0 + k as f64 * sampling.interval;
        if since_seed >= RESEED {
            for idx in 0..m * sines {
                let (a, b) = (freq[idx] * tk + phase[idx]).sin_cos();
                sn[idx] = a;
                cs[idx] = b;
            }
            since_seed = 0;
        }
        let steps = if k == rows { 0 } else { 2 * s };
        for j in 0..=steps {
            for ch in 0..m {
                let range = ch * sines..(ch + 1) * sines;
                let total = sum_and_rotate(
                    &mut sn[range.clone()],
                    &mut cs[range.clone()],
                    &rot_sin[range.clone()],
                    &rot_cos[range],
                    j < steps,
                );
                e[j * m + ch] = exploration.amplitude[ch] * total;
            }
        }
        since_seed += steps;
        out.t.push(tk);
        out.x.extend_from_slice(&x);
        control_into(k0, m, n, &x, &e[0..m], &mut u_now);
        out.u.extend_from_slice(&u_now);
        if k == rows {
            break;
        }
        let ixx = &mut out.ixx[k * nv..(k + 1) * nv];
        let ixu = &mut out.ixu[k * n * m..(k + 1) * n * m];
        let ix = &mut out.ix[k * n..(k + 1) * n];
        let iu = &mut out.iu[k * m..(k + 1) * m];
        for i in 0..s {
            let t = tk + i as f64 * h;
            let v = [
                &e[2 * i * m..(2 * i + 1) * m],
                &e[(2 * i + 1) * m..(2 * i + 2) * m],
                &e[(2 * i + 2) * m..(2 * i + 3) * m],
            ];
            rk.step(plant, t, h, &mut x, k0, v, |w, xs, us, _| {
                let mut idx = 0;
                for a in 0..n {
                    let wa = w * xs[a];
                    for b in a..n {
                        ixx[idx] += wa * xs[b];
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
            });
        }
        if !x.iter().all(|v| v.is_finite()) {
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
