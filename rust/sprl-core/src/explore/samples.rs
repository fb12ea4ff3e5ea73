//! Data rows from uniformly sampled measurements, with the measurement
//! noise they carry estimated and, when it matters, designed around.
//!
//! A row's equation `∫ φ d(x'Px)/dt = ∫ φ (x'Nx + 2(u + Kx)'RK⁺x)` holds for
//! any weight φ. With the indicator of `[t_k, t_{k+1}]` the left side is the
//! difference of two single samples of `x x'`, whose noise does not average
//! out: it is an errors-in-variables regressor, and least squares on it is
//! biased by about `Var(noise of δxx)/Var(δxx)` (≈ 10³ σ² for σ relative to
//! the state's RMS at a 20-sample row). The noise-robust rows
//! ([`Estimator::InstrumentalVariables`]) instead
//!
//! * weigh each row by a trapezoid φ that ramps over `ramp` samples around
//!   each boundary, so `δxx = −∫φ' x x'` is the difference of two ramp
//!   averages (noise variance down by about the ramp length, and the σ² of
//!   each average cancels), and the other integrals are φ-weighted;
//! * subtract the noise's mean `σ_i² ∫φ` from the diagonal of `∫φ x x'`;
//! * carry instruments: the same integrals over the row's flat top without
//!   the ramps' samples, which share no sample with the row's `δxx` yet
//!   span its predictable part (`δxx` is linear in the row's own `∫ x x'`
//!   and `∫ x ⊗ u`), so the exactly identified IV fit is free of the
//!   errors-in-variables bias.
//!
//! The noise level is estimated from the samples themselves: for white
//! noise the sixth difference has variance 924 σ², while a signal sampled
//! well above its bandwidth contributes `(ωh)⁶` of its amplitude.
use super::rows::{fill_dxx, Instruments, Rows};
use crate::error::{check_finite, check_len, check_positive, invalid, try_zeros, Result};
use crate::linalg::vech_len;

/// How rows are computed from noisy samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Estimator {
    /// Plain least squares on indicator-weighted rows (exact for clean data).
    LeastSquares,
    /// Ramp-weighted, noise-bias-corrected rows with instruments.
    InstrumentalVariables,
    /// Instrumental variables when the predicted least-squares bias
    /// exceeds [`AUTO_BIAS`], else least squares.
    Auto,
}

impl Estimator {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "ls" => Ok(Estimator::LeastSquares),
            "iv" => Ok(Estimator::InstrumentalVariables),
            "auto" => Ok(Estimator::Auto),
            _ => Err(invalid("estimator", format!("must be 'auto', 'ls' or 'iv', got {name:?}"))),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Estimator::LeastSquares => "ls",
            Estimator::InstrumentalVariables => "iv",
            Estimator::Auto => "auto",
        }
    }
}

/// `estimator = "auto"` switches to instrumental variables when the
/// predicted relative errors-in-variables bias of least squares exceeds
/// this: about the accuracy clean sampled data reach.
pub const AUTO_BIAS: f64 = 1e-9;

/// Median of χ²₁: the median of squared N(0, 1) draws.
const CHI2_1_MEDIAN: f64 = 0.454_936_423_119_572_8;

/// The sixth-difference stencil and its `Σ c_j² = 924`: white noise's
/// variance gain, while a signal sampled at ωh contributes `(ωh)⁶` of its
/// amplitude. (The fourth difference, `(ωh)⁴` against a gain of 70, read a clean
/// record's signal at ωh = 0.2 as noise of 5e-6 of its RMS, so `estimator =
/// "auto"` chose instrumental variables for clean data.)
const SIXTH_DIFFERENCE: [f64; 7] = [1.0, -6.0, 15.0, -20.0, 15.0, -6.0, 1.0];
const SIXTH_DIFFERENCE_GAIN: f64 = 924.0;

/// The standard deviation of white measurement noise on each of the `n`
/// channels of `x` (k × n, row-major), from the median of the squared sixth
/// differences (robust to the few large differences a signal's fast
/// transients make). Zero for fewer than 7 samples.
pub fn noise_level(n: usize, x: &[f64]) -> Vec<f64> {
    let k = x.len().checked_div(n).unwrap_or(0);
    let width = SIXTH_DIFFERENCE.len();
    if k < width {
        return vec![0.0; n];
    }
    (0..n)
        .map(|i| {
            let mut d: Vec<f64> = (0..=k - width)
                .map(|s| {
                    let v: f64 = SIXTH_DIFFERENCE.iter().enumerate().map(|(j, c)| c * x[(s + j) * n + i]).sum();
                    v * v
                })
                .collect();
            let mid = d.len() / 2;
            let (_, median, _) = d.select_nth_unstable_by(mid, f64::total_cmp);
            (*median / CHI2_1_MEDIAN / SIXTH_DIFFERENCE_GAIN).sqrt()
        })
        .collect()
}

/// Quadrature weights over `len + 1` samples `h` apart: composite Simpson
/// for an even `len >= 2`, the single sample's `h` for `len = 0`.
fn simpson(len: usize, h: f64) -> Vec<f64> {
    if len == 0 {
        return vec![h];
    }
    (0..=len)
        .map(|s| {
            let c = if s == 0 || s == len {
                1.0
            } else if s % 2 == 1 {
                4.0
            } else {
                2.0
            };
            c * h / 3.0
        })
        .collect()
}

/// One quadrature rule: weights on sample offsets `first..first + w.len()`
/// from a row's boundary sample, and the offsets' times from the boundary.
struct Rule {
    first: isize,
    w: Vec<f64>,
    tau: Vec<f64>,
}

impl Rule {
    fn new(first: isize, w: Vec<f64>, h: f64) -> Self {
        let tau = (0..w.len()).map(|s| (first + s as isize) as f64 * h).collect();
        Rule { first, w, tau }
    }

    /// `Σ_s w_s τ_s^p`: the rule applied to the constant 1 (`p` = 0, 1, 2).
    fn moment(&self, p: i32) -> f64 {
        self.w.iter().zip(&self.tau).map(|(w, t)| w * t.powi(p)).sum()
    }
}

/// The products a row integrates at one sample: vech(x x'), x ⊗ u, x, u.
struct Products {
    n: usize,
    m: usize,
    nv: usize,
    buf: Vec<f64>,
    zero: Vec<f64>,
}

impl Products {
    fn new(n: usize, m: usize) -> Self {
        let nv = vech_len(n);
        Products { n, m, nv, buf: vec![0.0; nv + n * m + n + m], zero: vec![0.0; n] }
    }

    fn fill(&mut self, x: &[f64], u: &[f64]) {
        let (n, m, nv) = (self.n, self.m, self.nv);
        fill_dxx(n, &self.zero, x, &mut self.buf[..nv]);
        for (i, xi) in x.iter().enumerate() {
            for (j, uj) in u.iter().enumerate() {
                self.buf[nv + i * m + j] = xi * uj;
            }
        }
        self.buf[nv + n * m..nv + n * m + n].copy_from_slice(x);
        self.buf[nv + n * m + n..].copy_from_slice(u);
    }
}

/// One rule's integrals of the products over each row, a block per product
/// (N × its width, row-major): what [`Rows`] keeps, so the rows are written
/// once, never assembled from a wider block and copied.
struct Fields {
    xx: Vec<f64>,
    xu: Vec<f64>,
    x: Vec<f64>,
    u: Vec<f64>,
}

impl Fields {
    /// Zeroed blocks for `rows` rows; `x` and `u` left empty unless `all`.
    fn zeros((n, m): (usize, usize), rows: usize, all: bool) -> Result<Self> {
        let z = |w: usize| try_zeros("the rows of these samples", rows.saturating_mul(w));
        let (x, u) = if all { (z(n)?, z(m)?) } else { (Vec::new(), Vec::new()) };
        Ok(Fields { xx: z(vech_len(n))?, xu: z(n * m)?, x, u })
    }

    /// Adds `wt` times the products `p` to row `k`.
    fn add(&mut self, k: usize, wt: f64, p: &Products) {
        let (n, m, nv) = (p.n, p.m, p.nv);
        let parts = [
            (&mut self.xx, 0, nv),
            (&mut self.xu, nv, n * m),
            (&mut self.x, nv + n * m, n),
            (&mut self.u, nv + n * m + n, m),
        ];
        for (block, from, w) in parts {
            if block.is_empty() {
                continue;
            }
            for (acc, v) in block[k * w..(k + 1) * w].iter_mut().zip(&p.buf[from..from + w]) {
                *acc += wt * v;
            }
        }
    }

    fn scale(&mut self, c: f64) {
        for v in self.xx.iter_mut().chain(&mut self.xu).chain(&mut self.x).chain(&mut self.u) {
            *v /= c;
        }
    }
}

/// `[∫, ∫τ, ∫τ²]` (the first `moments` of them) of each product over each row
/// by `rule`; the x and u blocks only when `all`.
fn integrate(
    (n, m): (usize, usize),
    x: &[f64],
    u: &[f64],
    boundaries: &[usize],
    rule: &Rule,
    moments: usize,
    all: bool,
) -> Result<Vec<Fields>> {
    let mut p = Products::new(n, m);
    let mut out = (0..moments).map(|_| Fields::zeros((n, m), boundaries.len(), all)).collect::<Result<Vec<_>>>()?;
    for (k, &b) in boundaries.iter().enumerate() {
        for (s, (&w, &tau)) in rule.w.iter().zip(&rule.tau).enumerate() {
            let at = (b as isize + rule.first + s as isize) as usize;
            p.fill(&x[at * n..(at + 1) * n], &u[at * m..(at + 1) * m]);
            let weights = [w, w * tau, w * tau * tau];
            for (o, wt) in out.iter_mut().zip(weights) {
                o.add(k, wt, &p);
            }
        }
    }
    Ok(out)
}

/// Refuses rows from samples beyond the memory budget before they are made.
fn check_memory(bytes: f64) -> Result<()> {
    super::check_memory_of(
        bytes,
        "the rows of these samples",
        "interval",
        "use a longer interval (more samples per row) or learn from a shorter part of the record",
    )
}

/// The predicted relative bias `max_e Var(noise of δxx_e)/Var(δxx_e)` of
/// least squares on single-sample rows at boundaries `b`, for noise of
/// standard deviation `sigma` per channel.
fn errors_in_variables_bias(n: usize, x: &[f64], boundaries: &[usize], sigma: &[f64]) -> f64 {
    let nv = vech_len(n);
    let (mut noise, mut power) = (vec![0.0; nv], vec![0.0; nv]);
    let mut dxx = vec![0.0; nv];
    // Var(x_i n_j + x_j n_i) at one sample; twice that per row (two ends).
    let end_var = |s: usize, out: &mut [f64]| {
        let xs = &x[s * n..(s + 1) * n];
        let mut idx = 0;
        for i in 0..n {
            for j in i..n {
                out[idx] += if i == j {
                    4.0 * xs[i] * xs[i] * sigma[i] * sigma[i]
                } else {
                    xs[i] * xs[i] * sigma[j] * sigma[j] + xs[j] * xs[j] * sigma[i] * sigma[i]
                };
                idx += 1;
            }
        }
    };
    for pair in boundaries.windows(2) {
        end_var(pair[0], &mut noise);
        end_var(pair[1], &mut noise);
        fill_dxx(n, &x[pair[0] * n..(pair[0] + 1) * n], &x[pair[1] * n..(pair[1] + 1) * n], &mut dxx);
        for (p, d) in power.iter_mut().zip(&dxx) {
            *p += d * d;
        }
    }
    // A product without noise has no bias, whatever its power (a state that never moves is the rank
    // tests' to name, not the noise's).
    let bias = |(&v, &p): (&f64, &f64)| {
        if v == 0.0 {
            0.0
        } else if p > v {
            v / (p - v)
        } else {
            f64::INFINITY
        }
    };
    noise.iter().zip(&power).map(bias).fold(0.0, f64::max)
}

/// Rows of `per` sample steps each from `k` uniform samples `x` (k × n) and
/// `u` (k × m), row-major, the first at time `t0`, `h` apart.
///
/// Least-squares rows integrate by composite Simpson's rule over
/// `[t_k, t_k + per·h]` and difference single samples. Instrumental-variable
/// rows (see the module's notes) use the ramp `per − 4` (no ramp for
/// `per < 6`), start at the sample `ramp/2` (the first ramp needs samples
/// before the first boundary) and carry instruments over the three samples
/// between the ramps (one for `per = 2`). `per` must be even.
#[allow(clippy::too_many_arguments)]
pub fn rows_from_samples(
    t0: f64,
    h: f64,
    (n, m): (usize, usize),
    x: &[f64],
    u: &[f64],
    per: usize,
    estimator: Estimator,
) -> Result<Rows> {
    let mut rows = rows_at(t0, h, (n, m), x, u, per, estimator)?;
    // Least-squares rows integrate by Simpson's rule: the same rows from every
    // other sample (twice the step) give the quadrature's Richardson estimate.
    if rows.instruments.is_none() && per.is_multiple_of(4) {
        let (xs, us): (Vec<f64>, Vec<f64>) = (
            x.chunks_exact(n).step_by(2).flatten().copied().collect(),
            u.chunks_exact(m).step_by(2).flatten().copied().collect(),
        );
        if let Ok(coarse) = rows_at(t0, 2.0 * h, (n, m), &xs, &us, per / 2, Estimator::LeastSquares) {
            if coarse.len() == rows.len() {
                rows.refined = Some(Box::new(coarse));
                rows.refined_factor = super::rows::DOUBLE_STEP_TWIN;
            }
        }
    } else if let Some(ramp) = rows.sampled.as_ref().map(|s| s.ramp).filter(|_| x.len() / n >= TWIN_SAMPLES) {
        // No twin at twice the step (an odd number of panels per row, as the default two samples; the
        // noise-robust rows): the quadrature error is estimated panel by panel instead. Clean records
        // sampled at ωh = 0.2 learned K 7e-6 off with an estimate of 4e-6, and 1.9e-3 off with 2.1e-4
        // on ramped rows, when none was.
        rows.refined = Some(Box::new(corrected_twin(&rows, x, u, h, per, ramp)?));
        rows.refined_factor = super::rows::CORRECTED_TWIN;
    }
    Ok(rows)
}

/// The row weight φ at sample `s` of a row's span (`per + ramp` steps from
/// the start of its first ramp): 1 on the flat top, ramping linearly over
/// `ramp` samples at each end (1 throughout without ramps).
fn row_weight(s: usize, per: usize, ramp: usize) -> f64 {
    if ramp == 0 {
        return 1.0;
    }
    let (s, span) = (s as f64, (per + ramp) as f64);
    (s / ramp as f64).min((span - s) / ramp as f64).min(1.0)
}

/// Simpson's error on a panel of two steps from its nearest samples, in units of `h/90`:
/// `∫f − S(f) ≈ (h/90) Σ c_j f(s_j)`. Centred, on the panel's five samples around it, it is
/// `−Δ⁴f` (the rule then exact for quintics, by symmetry); at the record's ends, six samples on
/// one side, exact for quintics too (a one-sided Δ⁴ halved the error of a transient's first row,
/// these remove five sixths of it).
const CENTRED: (isize, [f64; 6]) = (-1, [-1.0, 4.0, -6.0, 4.0, -1.0, 0.0]);
const FORWARD: (isize, [f64; 6]) = (0, [-2.0, 9.0, -16.0, 14.0, -6.0, 1.0]);
const BACKWARD: (isize, [f64; 6]) = (-3, [1.0, -6.0, 14.0, -16.0, 9.0, -2.0]);

/// The fewest samples a corrected twin needs (one-sided stencils of six).
const TWIN_SAMPLES: usize = 6;

/// The rows with each Simpson panel's leading error removed: on a panel of
/// two steps `∫f − S(f) = −(h⁵/90) f⁗ + O(h⁷)`, estimated from the samples
/// nearest the panel ([`CENTRED`], or [`FORWARD`] and [`BACKWARD`] at the
/// record's ends), so the twin's integrals are exact for quintics and its
/// gain's difference from the rows' estimates their quadrature error. Every
/// quadrature of the rows is corrected: the row integrals and their time
/// moments (`τ^p f` taken at the same samples), with the row weight φ on a
/// ramped row (linear on each panel, since the ramps' kinks fall on panel
/// boundaries: the panel's line is extended to the stencil's samples), and
/// the ramp averages that make the boundary values and δxx. The stencils
/// annihilate cubics, so the noise's mean removed from `∫φ x x'` is
/// untouched. Instruments are kept as they are (any function of the samples
/// is a valid instrument). At least [`TWIN_SAMPLES`] samples.
fn corrected_twin(rows: &Rows, x: &[f64], u: &[f64], h: f64, per: usize, ramp: usize) -> Result<Rows> {
    let (n, m) = (rows.n, rows.m);
    let k = x.len() / n;
    let half = ramp / 2;
    let mut twin = rows.clone();
    let take = std::mem::take;
    let mut moments = [
        Fields { xx: take(&mut twin.ixx), xu: take(&mut twin.ixu), x: take(&mut twin.ix), u: take(&mut twin.iu) },
        Fields { xx: take(&mut twin.jxx), xu: take(&mut twin.jxu), x: take(&mut twin.jx), u: take(&mut twin.ju) },
        Fields { xx: take(&mut twin.j2xx), xu: take(&mut twin.j2xu), x: take(&mut twin.j2x), u: take(&mut twin.j2u) },
    ];
    let mut p = Products::new(n, m);
    // Adds the correction of the panel starting at sample `start`, on which the weight is the line
    // through `(start, w0)` and `(start + 2, w2)`, to row `r` of `out` (τ from sample `origin`).
    let mut correct = |out: &mut [Fields], r: usize, start: usize, (w0, w2): (f64, f64), origin: usize| {
        let (offset, coefficients) = if start >= 1 && start + 3 < k {
            CENTRED
        } else if start + 5 < k {
            FORWARD
        } else {
            BACKWARD
        };
        for (j, c) in coefficients.iter().enumerate().filter(|(_, c)| **c != 0.0) {
            let rel = offset + j as isize;
            let at = (start as isize + rel) as usize;
            p.fill(&x[at * n..(at + 1) * n], &u[at * m..(at + 1) * m]);
            let weight = w0 + (w2 - w0) * rel as f64 / 2.0;
            let (w, tau) = (h / 90.0 * c * weight, (at as f64 - origin as f64) * h);
            for (o, wt) in out.iter_mut().zip([w, w * tau, w * tau * tau]) {
                o.add(r, wt, &p);
            }
        }
    };
    for r in 0..twin.len() {
        // The row's span starts at sample r·per (its boundary r·per + half less the ramp's half).
        let (first, boundary) = (r * per, r * per + half);
        for a in (0..per + ramp).step_by(2) {
            let weights = (row_weight(a, per, ramp), row_weight(a + 2, per, ramp));
            correct(&mut moments, r, first + a, weights, boundary);
        }
    }
    let [i0, i1, i2] = moments;
    (twin.ixx, twin.ixu, twin.ix, twin.iu) = (i0.xx, i0.xu, i0.x, i0.u);
    (twin.jxx, twin.jxu, twin.jx, twin.ju) = (i1.xx, i1.xu, i1.x, i1.u);
    (twin.j2xx, twin.j2xu, twin.j2x, twin.j2u) = (i2.xx, i2.xu, i2.x, i2.u);
    if ramp > 0 {
        // The boundary values are ramp averages `∫_ramp f / (ramp h)`: their panels' corrections, added to
        // them and (differenced) to δxx.
        let (nv, ends) = (vech_len(n), twin.len() + 1);
        let mut delta = Fields::zeros((n, m), ends, true)?;
        for b in 0..ends {
            let boundary = half + b * per;
            for a in (0..ramp).step_by(2) {
                correct(std::slice::from_mut(&mut delta), b, boundary - half + a, (1.0, 1.0), boundary);
            }
        }
        delta.scale(ramp as f64 * h);
        for r in 0..twin.len() {
            for e in 0..nv {
                twin.dxx[r * nv + e] += delta.xx[(r + 1) * nv + e] - delta.xx[r * nv + e];
            }
        }
        twin.x.iter_mut().zip(&delta.x).for_each(|(v, d)| *v += d);
        twin.u.iter_mut().zip(&delta.u).for_each(|(v, d)| *v += d);
    }
    twin.refined = None;
    Ok(twin)
}

#[allow(clippy::too_many_arguments)]
fn rows_at(
    t0: f64,
    h: f64,
    (n, m): (usize, usize),
    x: &[f64],
    u: &[f64],
    per: usize,
    estimator: Estimator,
) -> Result<Rows> {
    check_positive("sample step h", h)?;
    if !t0.is_finite() {
        return Err(invalid("t0", "must be finite"));
    }
    if n == 0 || m == 0 {
        return Err(invalid("samples", "need n >= 1 states and m >= 1 inputs"));
    }
    if per < 2 || per % 2 == 1 {
        return Err(invalid("interval", format!("must be an even whole number of sample steps, got {per} steps")));
    }
    let k = x.len() / n;
    check_len("x", x, k * n)?;
    check_len("u", u, k * m)?;
    check_finite("x", x)?;
    check_finite("u", u)?;
    // The least-squares rows are the least any estimator keeps: refused before the noise is analysed.
    check_memory(super::rows_bytes(n, m, k.saturating_sub(1) / per))?;
    let sigma = noise_level(n, x);
    let point: Vec<usize> = (0..k.saturating_sub(1) / per + 1).map(|r| r * per).collect();
    let bias = errors_in_variables_bias(n, x, &point, &sigma);
    let iv = match estimator {
        Estimator::LeastSquares => false,
        Estimator::InstrumentalVariables => true,
        Estimator::Auto => bias > AUTO_BIAS,
    };
    let ramp = if iv && per >= 6 { per - 4 } else { 0 };
    let half = ramp / 2;
    let rows = k.saturating_sub(1 + ramp) / per;
    if rows < 1 {
        return Err(invalid(
            "samples",
            format!("{k} samples are fewer than one row of {per} steps (plus a ramp of {ramp}); record longer"),
        ));
    }
    let boundaries: Vec<usize> = (0..=rows).map(|r| half + r * per).collect();
    let nv = vech_len(n);
    let width = nv + n * m + n + m;

    // The row weight: Simpson over the row and its ramps, times φ.
    let span = per + ramp;
    let row_w: Vec<f64> = simpson(span, h).iter().enumerate().map(|(s, w)| w * row_weight(s, per, ramp)).collect();
    let row_rule = Rule::new(-(half as isize), row_w, h);
    // Checked before any block is allocated: the rows' own size, their
    // instruments, and the boundary values while the rows are made.
    // With the twin (at twice the step, or corrected), as large again.
    let per_row = 2.0 * (super::rows_bytes(n, m, 1) + if iv { 3 * (nv + n * m) * 8 } else { 0 } as f64);
    check_memory(per_row * rows as f64 + ((rows + 1) * width * 8) as f64)?;
    let mut blocks = integrate((n, m), x, u, &boundaries[..rows], &row_rule, 3, true)?;

    // Boundary values: single samples, or ramp averages `∫_ramp f / (ramp h)`.
    let ramp_rule = Rule::new(-(half as isize), simpson(ramp, h), h);
    let mut ends = integrate((n, m), x, u, &boundaries, &ramp_rule, 1, true)?.swap_remove(0);
    // The single-sample rule has weight h: undo it.
    ends.scale(if ramp == 0 { h } else { ramp as f64 * h });
    let mut dxx = try_zeros("the rows of these samples", rows * nv)?;
    for r in 0..rows {
        for e in 0..nv {
            dxx[r * nv + e] = ends.xx[(r + 1) * nv + e] - ends.xx[r * nv + e];
        }
    }

    let instruments = if iv {
        let inner = per - ramp - 2;
        let rule = Rule::new(half as isize + 1, simpson(inner, h), h);
        let mut z = integrate((n, m), x, u, &boundaries[..rows], &rule, 3, false)?;
        for (p, block) in z.iter_mut().enumerate() {
            subtract_noise_mean(n, &sigma, rule.moment(p as i32), &mut block.xx);
        }
        for (p, block) in blocks.iter_mut().enumerate() {
            subtract_noise_mean(n, &sigma, row_rule.moment(p as i32), &mut block.xx);
        }
        let [z0, z1, z2]: [Fields; 3] = z.try_into().ok().expect("three moments");
        Some(Box::new(Instruments { ixx: z0.xx, ixu: z0.xu, jxx: z1.xx, jxu: z1.xu, j2xx: z2.xx, j2xu: z2.xu }))
    } else {
        None
    };
    let [i0, i1, i2]: [Fields; 3] = blocks.try_into().ok().expect("three moments");
    Ok(Rows {
        n,
        m,
        t: boundaries.iter().map(|&b| t0 + b as f64 * h).collect(),
        origin: t0,
        x: ends.x,
        u: ends.u,
        dxx,
        ixx: i0.xx,
        ixu: i0.xu,
        ix: i0.x,
        iu: i0.u,
        jxx: i1.xx,
        jxu: i1.xu,
        jx: i1.x,
        ju: i1.u,
        j2xx: i2.xx,
        j2xu: i2.xu,
        j2x: i2.x,
        j2u: i2.u,
        instruments,
        sampled: Some(super::rows::SampledBy { noise: sigma, ls_bias: bias, ramp, sample_step: h }),
        simulated: None,
        refined: None,
        refined_factor: super::rows::HALF_STEP_TWIN,
    })
}

/// Subtracts the noise's mean `σ_i² c` from the vech (i, i) entries of each
/// row of an N × n(n+1)/2 block of vech ∫ x x'.
fn subtract_noise_mean(n: usize, sigma: &[f64], c: f64, xx: &mut [f64]) {
    for row in xx.chunks_exact_mut(vech_len(n)) {
        for (i, s) in sigma.iter().enumerate() {
            row[crate::linalg::vech_index(n, i, i)] -= s * s * c;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth two-state signal sampled at `h` and a smooth input.
    fn signal(k: usize, h: f64) -> (Vec<f64>, Vec<f64>) {
        let mut x = Vec::with_capacity(2 * k);
        let mut u = Vec::with_capacity(k);
        for s in 0..k {
            let t = s as f64 * h;
            x.extend([(1.3 * t).sin() + 0.2, (0.7 * t).cos() * 0.5]);
            u.push((2.1 * t).sin());
        }
        (x, u)
    }

    /// The noise-robust rows' weight φ at τ from a row's boundary: rows of `per` steps of `h`, ramps of
    /// `per − 4` samples centred on the boundaries.
    fn ramp_weight(tau: f64, h: f64, per: usize) -> f64 {
        let (r, len) = ((per - 4) as f64 * h / 2.0, per as f64 * h);
        ((tau + r) / (2.0 * r)).min((len + r - tau) / (2.0 * r)).clamp(0.0, 1.0)
    }

    /// `∫_a^b f` by the trapezoid rule on 200 000 steps (its error `(dt²/12) f''` is about 1e-12 here).
    fn fine_integral(a: f64, b: f64, f: impl Fn(f64) -> f64) -> f64 {
        let steps = 200_000;
        let dt = (b - a) / steps as f64;
        (0..=steps).map(|i| f(a + i as f64 * dt) * if i == 0 || i == steps { 0.5 } else { 1.0 }).sum::<f64>() * dt
    }

    #[test]
    fn noise_level_recovers_sigma_of_white_noise() {
        // Deterministic pseudo-noise: a scrambled sequence of N(0, 1) draws by Box–Muller.
        let (k, h) = (20_001, 1e-3);
        let (mut x, _) = signal(k, h);
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut uniform = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let sigma = [1e-3, 1e-2];
        for s in 0..k {
            for (i, sd) in sigma.iter().enumerate() {
                let (u1, u2) = (uniform().max(1e-300), uniform());
                x[s * 2 + i] += sd * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            }
        }
        let est = noise_level(2, &x);
        for (e, s) in est.iter().zip(sigma) {
            // The median of 20 000 χ² draws: about 1.5 % standard error on σ.
            assert!((e / s - 1.0).abs() < 0.05, "estimated {e:e} for {s:e}");
        }
        let (clean, _) = signal(k, h);
        assert!(noise_level(2, &clean).iter().all(|&v| v < 1e-10), "{:?}", noise_level(2, &clean));
    }

    #[test]
    fn least_squares_rows_are_composite_simpson() {
        let (k, h, per) = (41, 0.01, 4);
        let (x, u) = signal(k, h);
        let rows = rows_from_samples(0.5, h, (2, 1), &x, &u, per, Estimator::LeastSquares).unwrap();
        assert_eq!(rows.len(), 10);
        assert!(rows.instruments.is_none());
        // ∫ x_0 over row 3 against the exact integral of sin(1.3t) + 0.2.
        let (a, b) = (12.0 * h, 16.0 * h);
        let exact = -((1.3f64 * b).cos() - (1.3f64 * a).cos()) / 1.3 + 0.2 * (b - a);
        assert!((rows.ix[3 * 2] - exact).abs() < 1e-9, "{} vs {exact}", rows.ix[3 * 2]);
        assert!((rows.t[3] - (0.5 + 12.0 * h)).abs() < 1e-15);
        // δxx of the first entry is the difference of single samples.
        let x0 = |s: usize| x[s * 2];
        assert!((rows.dxx[3 * 3] - (x0(16) * x0(16) - x0(12) * x0(12))).abs() < 1e-15);
    }

    #[test]
    fn the_corrected_twin_removes_most_of_simpsons_error() {
        // ∫ x_0 = ∫ sin(1.3t) + 0.2 over each row of two steps of h = 0.1 (ωh = 0.13), and ∫ t x_0 for the
        // first moment (∫ (t − t_k) x_0 = ∫ t x_0 − t_k ∫ x_0), against their closed forms.
        let (k, h, per) = (41, 0.1, 2);
        let (x, u) = signal(k, h);
        let rows = rows_from_samples(0.0, h, (2, 1), &x, &u, per, Estimator::LeastSquares).unwrap();
        let twin = rows.refined.as_deref().expect("rows of two samples get a corrected twin");
        assert_eq!(rows.refined_factor, super::super::rows::CORRECTED_TWIN);
        let prim = |t: f64| -(1.3 * t).cos() / 1.3 + 0.2 * t;
        let prim_t = |t: f64| ((1.3 * t).sin() / 1.69 - t * (1.3 * t).cos() / 1.3) + 0.1 * t * t;
        for r in 0..rows.len() {
            let (a, b) = (r as f64 * 2.0 * h, (r + 1) as f64 * 2.0 * h);
            let exact = prim(b) - prim(a);
            let exact_moment = prim_t(b) - prim_t(a) - a * exact;
            let (simpson, corrected) = ((rows.ix[r * 2] - exact).abs(), (twin.ix[r * 2] - exact).abs());
            let (simpson_m, corrected_m) =
                ((rows.jx[r * 2] - exact_moment).abs(), (twin.jx[r * 2] - exact_moment).abs());
            // Centred panels: exact for quintics, so the h⁷ term is left (a hundredth of Simpson's h⁵ here);
            // the one-sided ends remove most of it too.
            let gain = if r == 0 || r == rows.len() - 1 { 4.0 } else { 20.0 };
            assert!(corrected * gain < simpson, "row {r}: Simpson {simpson:e}, corrected {corrected:e}");
            assert!(corrected_m * gain < simpson_m.max(1e-15), "row {r}: moment {simpson_m:e} -> {corrected_m:e}");
        }
        // The rows' other fields are the rows' own.
        assert_eq!(
            (twin.dxx.clone(), twin.x.clone(), twin.t.clone()),
            (rows.dxx.clone(), rows.x.clone(), rows.t.clone())
        );
    }

    #[test]
    fn the_corrected_twin_of_ramped_rows_removes_most_of_their_quadrature_error() {
        // Noise-robust rows (a ramp of 16 samples) at h = 0.02: δxx of entry (0, 0) is the difference of two
        // ramp averages of x_0² = ∫φ d(x_0²)/dt, and ∫φ x_0 is the row integral; both against fine quadrature.
        let (k, h, per) = (601, 0.02, 20);
        let (x, u) = signal(k, h);
        let rows = rows_from_samples(0.0, h, (2, 1), &x, &u, per, Estimator::InstrumentalVariables).unwrap();
        let twin = rows.refined.as_deref().expect("ramped rows get a corrected twin");
        let (r_half, len) = ((per - 4) as f64 * h / 2.0, per as f64 * h);
        let phi = |tau: f64| ramp_weight(tau, h, per);
        let fine = |f: &dyn Fn(f64) -> f64| fine_integral(-r_half, len + r_half, f);
        for r in [0, 7, rows.len() - 1] {
            let tk = rows.t[r];
            let x0 = |t: f64| (1.3 * t).sin() + 0.2;
            let exact_dxx = fine(&|tau| phi(tau) * 2.0 * x0(tk + tau) * 1.3 * (1.3 * (tk + tau)).cos());
            let exact_ix = fine(&|tau| phi(tau) * x0(tk + tau));
            let (e_rows, e_twin) = ((rows.dxx[r * 3] - exact_dxx).abs(), (twin.dxx[r * 3] - exact_dxx).abs());
            let (i_rows, i_twin) = ((rows.ix[r * 2] - exact_ix).abs(), (twin.ix[r * 2] - exact_ix).abs());
            assert!(e_twin * 4.0 < e_rows, "row {r}: δxx error {e_rows:e} -> {e_twin:e}");
            assert!(i_twin * 4.0 < i_rows, "row {r}: ∫φx error {i_rows:e} -> {i_twin:e}");
        }
    }

    #[test]
    fn ramp_rows_satisfy_the_weighted_identity() {
        // ∫φ d(x x')/dt = −∫φ' x x' for clean data: δxx of the ramp rows equals
        // ∫φ (ẋ x' + x ẋ'), here for x_0 = sin(1.3t) + 0.2 (entry (0, 0)).
        let (k, h, per) = (2001, 1e-3, 20);
        let (x, u) = signal(k, h);
        let rows = rows_from_samples(0.0, h, (2, 1), &x, &u, per, Estimator::InstrumentalVariables).unwrap();
        assert!(rows.instruments.is_some());
        let (r_half, len) = ((per - 4) as f64 * h / 2.0, per as f64 * h);
        for r in [0, 5, 40] {
            let tk = rows.t[r];
            // Fine trapezoid quadrature of φ · d(x_0²)/dt.
            let exact = fine_integral(-r_half, len + r_half, |tau| {
                let t = tk + tau;
                let x0 = (1.3 * t).sin() + 0.2;
                ramp_weight(tau, h, per) * 2.0 * x0 * 1.3 * (1.3 * t).cos()
            });
            // Simpson on the ramps at h = 1e-3: about h⁴ · f'''' ≈ 1e-12; the fine
            // trapezoid's own error is (dt²/12) f'' ≈ 1e-12.
            assert!((rows.dxx[r * 3] - exact).abs() < 1e-9, "row {r}: {} vs {exact}", rows.dxx[r * 3]);
        }
    }

    #[test]
    fn bad_sampling_is_refused() {
        let (x, u) = signal(11, 0.01);
        assert!(rows_from_samples(0.0, 0.01, (2, 1), &x, &u, 3, Estimator::Auto).is_err());
        assert!(rows_from_samples(0.0, -1.0, (2, 1), &x, &u, 2, Estimator::Auto).is_err());
        assert!(rows_from_samples(0.0, 0.01, (2, 1), &x, &u, 12, Estimator::Auto).is_err());
        let mut bad = x.clone();
        bad[3] = f64::NAN;
        assert!(rows_from_samples(0.0, 0.01, (2, 1), &bad, &u, 2, Estimator::Auto).is_err());
        assert!(Estimator::parse("tls").is_err());
    }
}
