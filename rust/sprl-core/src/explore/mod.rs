//! Exploration episodes: RK4 simulation under `u = -K0 x + e(t)` that records,
//! for each data interval, the products Jiang & Jiang's off-policy iteration
//! needs. The integrals are augmented RK4 states, not after-the-fact quadrature.
mod multisine;
mod rows;
mod samples;

use crate::error::{check_matrix, check_vector, invalid, Result, SprlError};
use crate::linalg::{control_into, vech_len};
use crate::plant::{with_dims, Dims, Plant, Rk4, RK4_WEIGHTS};

/// Each RK4 stage's time within its step, as a fraction of h.
const STAGE_OFFSET: [f64; 4] = [0.0, 0.5, 0.5, 1.0];
use multisine::ProbeGrid;
use nalgebra::DMatrix;
use rows::fill_dxx;
pub use rows::{
    DriftBlocks, InstrumentBlocks, Instruments, Integrals, Regressors, RowIntegrals, Rows, SampledBy, MAX_DRIFT_ORDER,
};
pub use samples::{noise_level, rows_from_samples, Estimator, AUTO_BIAS};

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
    pub fn new(k0: DMatrix<f64>, frequencies: DMatrix<f64>, phases: DMatrix<f64>, amplitude: Vec<f64>) -> Result<Self> {
        let (m, n) = k0.shape();
        check_matrix("K0", &k0, m, n)?;
        let s = frequencies.ncols();
        check_matrix("frequencies", &frequencies, m, s)?;
        check_matrix("phases", &phases, m, s)?;
        check_vector("amplitude", &amplitude, m)?;
        Ok(Exploration { k0, frequencies, phases, amplitude })
    }

    pub fn sines(&self) -> usize {
        self.frequencies.ncols()
    }

    /// e(t) evaluated directly (reference for the recurrences).
    pub fn signal(&self, t: f64) -> Vec<f64> {
        (0..self.k0.nrows())
            .map(|j| {
                self.amplitude[j]
                    * (0..self.sines()).map(|l| (self.frequencies[(j, l)] * t + self.phases[(j, l)]).sin()).sum::<f64>()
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
    /// `interval` finite and > 0, `substeps >= 1`.
    pub fn check(interval: f64, substeps: usize) -> Result<()> {
        crate::error::check_positive("interval", interval)?;
        if substeps == 0 {
            return Err(invalid("substeps", "must be >= 1 (RK4 steps per data interval)"));
        }
        Ok(())
    }

    /// Rows covering `[t0, t1]`; `(t1 - t0)/interval` is rounded down.
    pub fn over(t0: f64, t1: f64, interval: f64, substeps: usize) -> Result<Self> {
        Self::check(interval, substeps)?;
        if !(t0.is_finite() && t1.is_finite()) || t1 <= t0 {
            return Err(invalid("time span", format!("needs finite t0 < t1, got [{t0}, {t1}]")));
        }
        let intervals = ((t1 - t0) / interval + 1e-9).floor();
        if intervals < 1.0 {
            return Err(invalid(
                "time span",
                format!("[{t0}, {t1}] is shorter than one interval of {interval}; lengthen the window"),
            ));
        }
        if intervals > 1e9 {
            return Err(invalid("time span", format!("{intervals} intervals is too many; use a larger interval")));
        }
        Ok(Sampling { t0, intervals: intervals as usize, interval, substeps })
    }
}

/// Simulates one exploration episode from `x0` at `sampling.t0` and records
/// `sampling.intervals` rows.
pub fn collect(plant: &Plant, exploration: &Exploration, x0: &[f64], sampling: &Sampling) -> Result<Rows> {
    let (n, m) = (plant.states(), plant.inputs());
    check_vector("x0", x0, n)?;
    check_matrix("K0", &exploration.k0, m, n)?;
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
        jxx: vec![0.0; rows * nv],
        jxu: vec![0.0; rows * n * m],
        jx: vec![0.0; rows * n],
        ju: vec![0.0; rows * m],
        j2xx: vec![0.0; rows * nv],
        j2xu: vec![0.0; rows * n * m],
        j2x: vec![0.0; rows * n],
        j2u: vec![0.0; rows * m],
        instruments: None,
        sampled: None,
    };

    let mut signal = ProbeGrid::new(exploration, sampling);
    let mut e = vec![0.0; (2 * s + 1) * m];
    let k0 = exploration.k0.as_slice();
    let mut rk = Rk4::new(d, plant, k0);
    let mut x = d.zeros_n();
    x.as_mut().copy_from_slice(x0);
    let mut u_now = d.zeros_m();
    // Row accumulators (vech ∫xx' in the first nv entries of the n × n buffer),
    // plain and weighted by the time since the row's start.
    let (mut ixx, mut ixu, mut ix, mut iu) = (d.zeros_nn(), d.zeros_nm(), d.zeros_n(), d.zeros_m());
    let (mut jxx, mut jxu, mut jx, mut ju) = (d.zeros_nn(), d.zeros_nm(), d.zeros_n(), d.zeros_m());
    let (mut kxx, mut kxu, mut kx, mut ku) = (d.zeros_nn(), d.zeros_nm(), d.zeros_n(), d.zeros_m());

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
        let (jxx, jxu, jx, ju) = (&mut jxx.as_mut()[..nv], jxu.as_mut(), jx.as_mut(), ju.as_mut());
        let (kxx, kxu, kx, ku) = (&mut kxx.as_mut()[..nv], kxu.as_mut(), kx.as_mut(), ku.as_mut());
        for buf in [
            &mut *ixx, &mut *ixu, &mut *ix, &mut *iu, &mut *jxx, &mut *jxu, &mut *jx, &mut *ju, &mut *kxx, &mut *kxu,
            &mut *kx, &mut *ku,
        ] {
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
                // The stage's time since the row's start, and its square.
                let local = (i as f64 + STAGE_OFFSET[stage]) * h;
                let local2 = local * local;
                let mut idx = 0;
                for a in 0..n {
                    let wa = w * xs[a];
                    for &xb in &xs[a..n] {
                        let v = wa * xb;
                        ixx[idx] += v;
                        jxx[idx] += local * v;
                        kxx[idx] += local2 * v;
                        idx += 1;
                    }
                    for c in 0..m {
                        let v = wa * us[c];
                        ixu[a * m + c] += v;
                        jxu[a * m + c] += local * v;
                        kxu[a * m + c] += local2 * v;
                    }
                    ix[a] += wa;
                    jx[a] += local * wa;
                    kx[a] += local2 * wa;
                }
                for c in 0..m {
                    let v = w * us[c];
                    iu[c] += v;
                    ju[c] += local * v;
                    ku[c] += local2 * v;
                }
            }
        }
        out.ixx[k * nv..(k + 1) * nv].copy_from_slice(ixx);
        out.ixu[k * n * m..(k + 1) * n * m].copy_from_slice(ixu);
        out.ix[k * n..(k + 1) * n].copy_from_slice(ix);
        out.iu[k * m..(k + 1) * m].copy_from_slice(iu);
        out.jxx[k * nv..(k + 1) * nv].copy_from_slice(jxx);
        out.jxu[k * n * m..(k + 1) * n * m].copy_from_slice(jxu);
        out.jx[k * n..(k + 1) * n].copy_from_slice(jx);
        out.ju[k * m..(k + 1) * m].copy_from_slice(ju);
        out.j2xx[k * nv..(k + 1) * nv].copy_from_slice(kxx);
        out.j2xu[k * n * m..(k + 1) * n * m].copy_from_slice(kxu);
        out.j2x[k * n..(k + 1) * n].copy_from_slice(kx);
        out.j2u[k * m..(k + 1) * m].copy_from_slice(ku);
        if !x.as_ref().iter().all(|v| v.is_finite()) {
            return Err(blow_up(plant, exploration, tk + sampling.interval, h));
        }
    }
    for k in 0..rows {
        let (x0k, x1k) = (&out.x[k * n..(k + 1) * n], &out.x[(k + 1) * n..(k + 2) * n]);
        fill_dxx(n, x0k, x1k, &mut out.dxx[k * nv..(k + 1) * nv]);
    }
    Ok(out)
}

/// The states and behaviour inputs of an exploration episode at every RK4
/// step, `(t, x, u)` with `x` (k × n) and `u` (k × m) row-major,
/// `k = intervals · substeps + 1`: the samples a sensor at the step rate
/// would record (for studies of measurement noise, see `samples`).
pub fn collect_samples(
    plant: &Plant,
    exploration: &Exploration,
    x0: &[f64],
    sampling: &Sampling,
) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let (n, m) = (plant.states(), plant.inputs());
    check_vector("x0", x0, n)?;
    check_matrix("K0", &exploration.k0, m, n)?;
    with_dims!(n, m, |d| samples_with(d, plant, exploration, x0, sampling))
}

fn samples_with<D: Dims>(
    d: D,
    plant: &Plant,
    exploration: &Exploration,
    x0: &[f64],
    sampling: &Sampling,
) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let (n, m, s) = (d.n(), d.m(), sampling.substeps);
    let h = sampling.interval / s as f64;
    let k = sampling.intervals * s + 1;
    let (mut t, mut xs, mut us) = (Vec::with_capacity(k), Vec::with_capacity(k * n), Vec::with_capacity(k * m));
    let mut signal = ProbeGrid::new(exploration, sampling);
    let mut e = vec![0.0; (2 * s + 1) * m];
    let k0 = exploration.k0.as_slice();
    let mut rk = Rk4::new(d, plant, k0);
    let mut x = d.zeros_n();
    x.as_mut().copy_from_slice(x0);
    let mut u_now = d.zeros_m();
    let mut record = |time: f64, x: &[f64], e: &[f64]| {
        t.push(time);
        xs.extend_from_slice(x);
        control_into(k0, m, n, x, e, u_now.as_mut());
        us.extend_from_slice(u_now.as_ref());
    };
    for row in 0..sampling.intervals {
        let tk = sampling.t0 + row as f64 * sampling.interval;
        signal.row(row, &mut e);
        for i in 0..s {
            record(tk + i as f64 * h, x.as_ref(), &e[2 * i * m..(2 * i + 1) * m]);
            let v = [
                &e[2 * i * m..(2 * i + 1) * m],
                &e[(2 * i + 1) * m..(2 * i + 2) * m],
                &e[(2 * i + 2) * m..(2 * i + 3) * m],
            ];
            rk.step(plant, tk + i as f64 * h, h, x.as_mut(), v);
        }
        if !x.as_ref().iter().all(|v| v.is_finite()) {
            return Err(blow_up(plant, exploration, tk + sampling.interval, h));
        }
    }
    signal.row(sampling.intervals, &mut e);
    record(sampling.t0 + sampling.intervals as f64 * sampling.interval, x.as_ref(), &e[0..m]);
    Ok((t, xs, us))
}

/// The error of an episode that blew up at `t`, naming the likely cause
/// from the behaviour loop `A(τ) − B(τ) K0` there: a step too large for its
/// fastest mode (h ρ beyond RK4's stability bound), or an unstable loop.
fn blow_up(plant: &Plant, exploration: &Exploration, t: f64, h: f64) -> SprlError {
    let tau = (t / plant.horizon).clamp(0.0, 1.0);
    let m = plant.a.eval(tau) - plant.b.eval(tau) * &exploration.k0;
    let ev = m.complex_eigenvalues();
    let rho = ev.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let growth = ev.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
    let cause = if h * rho > RK4_STABILITY {
        format!(
            "the step h = {h:.3e} is too large for the behaviour loop's fastest mode (spectral radius \
             {rho:.3e} rad/s, h·ρ = {:.2} beyond RK4's stability bound {RK4_STABILITY}); raise substeps",
            h * rho
        )
    } else if growth > 0.0 {
        format!(
            "the behaviour loop A - B K0 is unstable here (an eigenvalue with real part {growth:.3e}); use a \
             stabilizing exploration gain, a smaller amplitude or a shorter window"
        )
    } else {
        "use a stabilizing exploration gain, a smaller amplitude or a shorter window".to_string()
    };
    SprlError::NonFinite { what: format!("simulated state at t = {t:.6} (the exploration episode blew up: {cause})") }
}

/// `|h λ|` beyond which RK4 is unstable for every eigenvalue direction
/// (its stability region reaches 2.78 on the negative real axis and 2.83
/// on the imaginary one).
pub const RK4_STABILITY: f64 = 2.78;

#[cfg(test)]
mod tests {
    use super::*;

    /// The compile-time path (the affine map for constant coefficients, the
    /// register-resident stage recursion for varying ones) and the run-time
    /// stage recursion are the same RK4 up to rounding.
    #[test]
    fn compile_time_and_run_time_dims_agree() {
        use crate::coeff::Coefficient;
        use crate::plant::dims::{Dynamic, Fixed};
        let (n, m) = (3, 2);
        let a0 = DMatrix::from_fn(n, n, |i, j| if i == j { -1.2 } else { 0.3 * (i as f64 - j as f64) });
        let a1 = DMatrix::from_fn(n, n, |i, j| 0.2 * ((i + 2 * j) as f64).sin());
        let b = DMatrix::from_fn(n, m, |i, j| 1.0 + 0.5 * (i as f64) - 0.7 * (j as f64));
        let k0 = DMatrix::from_fn(m, n, |i, j| 0.1 * (i + j) as f64);
        let freq = DMatrix::from_fn(m, 9, |j, l| 40.0 * ((j * 9 + l) as f64 * 0.77).sin());
        let exp = Exploration::new(k0, freq, DMatrix::from_element(m, 9, 0.4), vec![0.5, 0.8]).unwrap();
        let sampling = Sampling::over(0.2, 1.7, 0.01, 4).unwrap();
        let x0 = [0.3, -0.2, 0.5];
        for a in
            [Coefficient::constant(a0.clone()).unwrap(), Coefficient::polynomial(vec![a0.clone(), a1.clone()]).unwrap()]
        {
            let plant = Plant::new(a, Coefficient::constant(b.clone()).unwrap(), 3.0).unwrap();
            let fixed = collect_with(Fixed::<3, 2>, &plant, &exp, &x0, &sampling).unwrap();
            let dynamic = collect_with(Dynamic { n, m }, &plant, &exp, &x0, &sampling).unwrap();
            for (what, f, d) in [
                ("x", &fixed.x, &dynamic.x),
                ("ixx", &fixed.ixx, &dynamic.ixx),
                ("ixu", &fixed.ixu, &dynamic.ixu),
                ("iu", &fixed.iu, &dynamic.iu),
            ] {
                let scale = d.iter().fold(0.0f64, |s, v| s.max(v.abs()));
                let diff = f.iter().zip(d).fold(0.0f64, |s, (p, q)| s.max((p - q).abs()));
                // 150 rows of 4 steps: rounding differences of the two factorings only.
                assert!(diff <= 1e-12 * scale, "{what}: max diff {diff:e} vs scale {scale:e}");
            }
        }
    }
}
