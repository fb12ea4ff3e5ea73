//! The recorded data of an episode, its time reversal, and the borrowed
//! view of the regressors that learning reads.
use crate::error::{check_finite, check_len, invalid, Result, SprlError};
use crate::linalg::vech_len;

/// The recorded data of one episode. Row k covers `[t[k], t[k+1]]`.
/// All arrays are row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Rows {
    pub n: usize,
    pub m: usize,
    /// Interval boundary times, length N + 1.
    pub t: Vec<f64>,
    /// The regulator's endpoint in the rows' clock, where the drift model's
    /// frozen pair is placed (`t[0]` of an episode or record; 0 once reversed,
    /// β = T − t, even when the last row ends short of T).
    pub origin: f64,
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
    /// The same four integrals weighted by the time since the row's start,
    /// `∫ (t - t_k) (·) dt`: what a linear drift of A and B across a window
    /// contributes to each row (see [`Regressors::drift`]).
    pub jxx: Vec<f64>,
    pub jxu: Vec<f64>,
    pub jx: Vec<f64>,
    pub ju: Vec<f64>,
    /// Weighted by its square, `∫ (t - t_k)² (·) dt`: a quadratic drift.
    pub j2xx: Vec<f64>,
    pub j2xu: Vec<f64>,
    pub j2x: Vec<f64>,
    pub j2u: Vec<f64>,
    /// Instruments of the noise-robust fit (rows from noisy samples, see
    /// `explore::samples`): the row's `∫ x x'` and `∫ x ⊗ u` and their
    /// moments over samples that the row's δxx does not use.
    pub instruments: Option<Box<Instruments>>,
    /// How rows from samples were made: `None` for simulated rows.
    pub sampled: Option<SampledBy>,
    /// How simulated rows were integrated: `None` for recorded rows.
    pub simulated: Option<Simulated>,
    /// Simulated rows: the same episode at twice the substeps, or at half them (twice the step) where RK4's
    /// fourth order is sure ([`super::twin_sampling`]). The learned
    /// gain's change from these rows is the step-doubling estimate of what
    /// the simulator's discretization contributes to its error. Rows from
    /// clean samples: the same rows from every other sample (Simpson's rule
    /// at twice the step), or, where the rows cannot be thinned (an odd number
    /// of Simpson panels per row; the noise-robust rows), the same rows with
    /// each panel's error estimate removed.
    pub refined: Option<Box<Rows>>,
    /// `|K(refined) − K|` times this estimates the discretization error:
    /// 16/15 for a twin at half the step, 1/15 for one at twice the step
    /// (fourth-order integration and quadrature, Richardson).
    pub refined_factor: f64,
}

/// [`Rows::refined_factor`] of a twin at half the step.
pub const HALF_STEP_TWIN: f64 = 16.0 / 15.0;

/// [`Rows::refined_factor`] of a twin at twice the step.
pub const DOUBLE_STEP_TWIN: f64 = 1.0 / 15.0;

/// [`Rows::refined_factor`] of a corrected twin (the same rows with each
/// quadrature panel's leading error removed): its difference is the estimate.
pub const CORRECTED_TWIN: f64 = 1.0;

/// The simulator's step for an episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulated {
    /// "rk4", or "exponential" (constant coefficients too fast for RK4).
    pub integrator: &'static str,
    /// Steps per data interval (raised from the option for a fast loop).
    pub substeps: usize,
    /// The behaviour loop's largest spectral radius over the episode.
    pub spectral_radius: f64,
    /// The fine stepping of a stiff initial transient.
    pub transient: Transient,
}

/// The first `duration` of an episode runs on steps `fine` times shorter
/// (the initial transient of modes too fast for the step, exact step only).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transient {
    pub duration: f64,
    pub fine: usize,
}

impl Transient {
    pub const NONE: Transient = Transient { duration: 0.0, fine: 1 };
}

/// The instrument blocks of each row (same layouts as the regressors).
#[derive(Debug, Clone, PartialEq)]
pub struct Instruments {
    pub ixx: Vec<f64>,
    pub ixu: Vec<f64>,
    pub jxx: Vec<f64>,
    pub jxu: Vec<f64>,
    pub j2xx: Vec<f64>,
    pub j2xu: Vec<f64>,
}

/// What rows from samples record about their making.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledBy {
    /// Estimated standard deviation of the measurement noise per state.
    pub noise: Vec<f64>,
    /// Predicted relative bias of plain least squares on these samples.
    pub ls_bias: f64,
    /// Samples over which each row's weight ramps at a boundary (0: none).
    pub ramp: usize,
    /// The sample step h.
    pub sample_step: f64,
}

/// The integrals of each row handed to [`Rows::from_parts`]: `∫ f dt`,
/// `∫ (t - t_k) f dt` and `∫ (t - t_k)² f dt` over row k for f = x x'
/// (vech), x ⊗ u, x and u.
#[derive(Debug, Clone, Default)]
pub struct RowIntegrals {
    pub ixx: Vec<f64>,
    pub ixu: Vec<f64>,
    pub ix: Vec<f64>,
    pub iu: Vec<f64>,
    pub jxx: Vec<f64>,
    pub jxu: Vec<f64>,
    pub jx: Vec<f64>,
    pub ju: Vec<f64>,
    pub j2xx: Vec<f64>,
    pub j2xu: Vec<f64>,
    pub j2x: Vec<f64>,
    pub j2u: Vec<f64>,
}

impl Rows {
    /// The twelve integral blocks, per power j of the time since the row's start (∫, ∫s, ∫s²): vech xx',
    /// x⊗u, x, u.
    pub(crate) fn integral_blocks_mut(&mut self) -> [[&mut Vec<f64>; 4]; 3] {
        [
            [&mut self.ixx, &mut self.ixu, &mut self.ix, &mut self.iu],
            [&mut self.jxx, &mut self.jxu, &mut self.jx, &mut self.ju],
            [&mut self.j2xx, &mut self.j2xu, &mut self.j2x, &mut self.j2u],
        ]
    }

    pub fn len(&self) -> usize {
        self.t.len().saturating_sub(1)
    }

    /// Bytes of the rows' data: every block, the instruments and the refined twin.
    pub fn bytes(&self) -> f64 {
        let blocks = [
            &self.t, &self.x, &self.u, &self.dxx, &self.ixx, &self.ixu, &self.ix, &self.iu, &self.jxx, &self.jxu,
            &self.jx, &self.ju, &self.j2xx, &self.j2xu, &self.j2x, &self.j2u,
        ];
        let mut values: usize = blocks.iter().map(|b| b.len()).sum();
        if let Some(z) = &self.instruments {
            values += [&z.ixx, &z.ixu, &z.jxx, &z.jxu, &z.j2xx, &z.j2xu].iter().map(|b| b.len()).sum::<usize>();
        }
        values as f64 * 8.0 + self.refined.as_ref().map_or(0.0, |r| r.bytes())
    }

    /// [`Rows::bytes`] of the first `rows` rows (each row's share of the whole).
    pub fn bytes_of(&self, rows: usize) -> f64 {
        self.bytes() * rows.min(self.len()) as f64 / self.len().max(1) as f64
    }

    /// The bytes of the first `rows` rows' pair part ([`Rows::pair_prefix`]'s), the twin's included.
    pub fn pair_bytes_of(&self, rows: usize) -> f64 {
        let rows = rows.min(self.len());
        let own = super::rows_bytes_of(self.n, self.m, rows, super::Moments::Pair);
        own + self.refined.as_ref().map_or(0.0, |r| r.pair_bytes_of(rows))
    }

    /// Whether the rows carry policy iteration's quadratic moments (not only the pair's: a
    /// [`Rows::pair_prefix`], or an episode of [`crate::explore::Moments::Pair`]).
    pub fn has_quadratic(&self) -> bool {
        self.dxx.len() == self.len() * vech_len(self.n) && self.ixu.len() == self.len() * self.n * self.m
    }

    /// The widths of the rows' vech(x x') and x⊗u blocks (zero when they carry the pair's moments alone).
    pub(crate) fn quadratic_widths(&self) -> (usize, usize) {
        if self.has_quadratic() {
            (vech_len(self.n), self.n * self.m)
        } else {
            (0, 0)
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The regressor blocks, borrowed.
    pub fn regressors(&self) -> Regressors<'_> {
        assert!(self.has_quadratic(), "policy iteration's regressors asked of rows without them (the pair's alone)");
        let integrals = Integrals { n: self.n, m: self.m, ixx: &self.ixx, ixu: &self.ixu };
        let instruments = self.instruments.as_ref().map(|z| InstrumentBlocks {
            ixx: &z.ixx,
            ixu: &z.ixu,
            drift: [None; MAX_DRIFT_ORDER],
        });
        Regressors {
            integrals,
            dxx: &self.dxx,
            drift: [None; MAX_DRIFT_ORDER],
            instruments,
            noise_free: self.noise_free(),
        }
    }

    /// The estimator the rows are made for: "iv" with instruments, else "ls".
    pub fn estimator(&self) -> &'static str {
        if self.instruments.is_some() {
            "iv"
        } else {
            "ls"
        }
    }

    /// Builds rows from externally computed data (for example recorded on a
    /// real plant), checking every shape and value; δxx is computed here.
    pub fn from_parts(
        n: usize,
        m: usize,
        t: Vec<f64>,
        x: Vec<f64>,
        u: Vec<f64>,
        integrals: RowIntegrals,
    ) -> Result<Self> {
        if n == 0 || m == 0 || t.len() < 2 {
            return Err(invalid("rows", "need n >= 1, m >= 1 and at least two boundary times"));
        }
        let rows = t.len() - 1;
        let nv = vech_len(n);
        let RowIntegrals { ixx, ixu, ix, iu, jxx, jxu, jx, ju, j2xx, j2xu, j2x, j2u } = integrals;
        for (what, v, len) in [
            ("x", &x, (rows + 1) * n),
            ("u", &u, (rows + 1) * m),
            ("ixx", &ixx, rows * nv),
            ("ixu", &ixu, rows * n * m),
            ("ix", &ix, rows * n),
            ("iu", &iu, rows * m),
            ("jxx", &jxx, rows * nv),
            ("jxu", &jxu, rows * n * m),
            ("jx", &jx, rows * n),
            ("ju", &ju, rows * m),
            ("j2xx", &j2xx, rows * nv),
            ("j2xu", &j2xu, rows * n * m),
            ("j2x", &j2x, rows * n),
            ("j2u", &j2u, rows * m),
        ] {
            check_len(what, v, len)?;
            check_finite(what, v)?;
        }
        check_finite("t", &t)?;
        if t.windows(2).any(|w| w[1] <= w[0]) {
            return Err(invalid("t", "row boundary times must be strictly increasing"));
        }
        let mut dxx = vec![0.0; rows * nv];
        for k in 0..rows {
            let (x0, x1) = (&x[k * n..(k + 1) * n], &x[(k + 1) * n..(k + 2) * n]);
            fill_dxx(n, x0, x1, &mut dxx[k * nv..(k + 1) * nv]);
        }
        Ok(Rows {
            n,
            m,
            origin: t[0],
            t,
            x,
            u,
            dxx,
            ixx,
            ixu,
            ix,
            iu,
            jxx,
            jxu,
            jx,
            ju,
            j2xx,
            j2xu,
            j2x,
            j2u,
            instruments: None,
            sampled: None,
            simulated: None,
            refined: None,
            refined_factor: HALF_STEP_TWIN,
        })
    }

    /// The first `stop` rows: borrowed when that is all of them (no copy of a whole window), else
    /// [`Rows::select`]'s copy.
    pub fn prefix(&self, stop: usize) -> std::borrow::Cow<'_, Rows> {
        if stop >= self.len() {
            std::borrow::Cow::Borrowed(self)
        } else {
            std::borrow::Cow::Owned(self.select(0, stop))
        }
    }

    /// The first `stop` rows with only what the pair regression reads (the times, states and inputs, the
    /// ∫x and ∫u moments, the sampling, and the refined twin's same): the quadratic integrals and the
    /// instruments are left empty, so policy iteration cannot be fitted on them ([`Rows::regressors`]
    /// checks). At n = 20 a row's pair part is 4 % of it, and certainty equivalence's window search made
    /// a copy per window, its half and its doubled window.
    pub fn pair_prefix(&self, stop: usize) -> std::borrow::Cow<'_, Rows> {
        if stop >= self.len() {
            return std::borrow::Cow::Borrowed(self);
        }
        let (n, m, stop) = (self.n, self.m, stop);
        let cut = |v: &[f64], w: usize| v[..stop * w].to_vec();
        let cut1 = |v: &[f64], w: usize| v[..(stop + 1) * w].to_vec();
        std::borrow::Cow::Owned(Rows {
            n,
            m,
            t: cut1(&self.t, 1),
            origin: self.origin,
            x: cut1(&self.x, n),
            u: cut1(&self.u, m),
            dxx: Vec::new(),
            ixx: Vec::new(),
            ixu: Vec::new(),
            ix: cut(&self.ix, n),
            iu: cut(&self.iu, m),
            jxx: Vec::new(),
            jxu: Vec::new(),
            jx: cut(&self.jx, n),
            ju: cut(&self.ju, m),
            j2xx: Vec::new(),
            j2xu: Vec::new(),
            j2x: cut(&self.j2x, n),
            j2u: cut(&self.j2u, m),
            instruments: None,
            sampled: self.sampled.clone(),
            simulated: self.simulated.clone(),
            refined: self.refined.as_ref().map(|r| Box::new(r.pair_prefix(stop).into_owned())),
            refined_factor: self.refined_factor,
        })
    }

    /// Rows `start..stop` (their boundary times and states `start..=stop`).
    pub fn select(&self, start: usize, stop: usize) -> Rows {
        let (n, m) = (self.n, self.m);
        let (nv, nm) = self.quadratic_widths();
        let (start, stop) = (start.min(self.len()), stop.min(self.len()).max(start.min(self.len())));
        let cut = |v: &[f64], w: usize| v[start * w..stop * w].to_vec();
        let cut1 = |v: &[f64], w: usize| v[start * w..(stop + 1) * w].to_vec();
        Rows {
            n,
            m,
            t: cut1(&self.t, 1),
            origin: self.origin,
            x: cut1(&self.x, n),
            u: cut1(&self.u, m),
            dxx: cut(&self.dxx, nv),
            ixx: cut(&self.ixx, nv),
            ixu: cut(&self.ixu, nm),
            ix: cut(&self.ix, n),
            iu: cut(&self.iu, m),
            jxx: cut(&self.jxx, nv),
            jxu: cut(&self.jxu, nm),
            jx: cut(&self.jx, n),
            ju: cut(&self.ju, m),
            j2xx: cut(&self.j2xx, nv),
            j2xu: cut(&self.j2xu, nm),
            j2x: cut(&self.j2x, n),
            j2u: cut(&self.j2u, m),
            instruments: self.instruments.as_ref().map(|z| {
                Box::new(Instruments {
                    ixx: cut(&z.ixx, nv),
                    ixu: cut(&z.ixu, n * m),
                    jxx: cut(&z.jxx, nv),
                    jxu: cut(&z.jxu, n * m),
                    j2xx: cut(&z.j2xx, nv),
                    j2xu: cut(&z.j2xu, n * m),
                })
            }),
            sampled: self.sampled.clone(),
            simulated: self.simulated.clone(),
            refined: self.refined.as_ref().map(|r| Box::new(r.select(start, stop))),
            refined_factor: self.refined_factor,
        }
    }

    /// Whether the rows carry no measurement noise: simulated without it, or
    /// sampled where the noise estimate predicts a least-squares bias below
    /// what clean data reach ([`crate::explore::AUTO_BIAS`]).
    pub fn noise_free(&self) -> bool {
        self.sampled.as_ref().is_none_or(|s| s.ls_bias <= crate::explore::AUTO_BIAS)
    }

    /// [`Rows::reversed`] for a horizon that ends at or after the last row: finite, and
    /// `T ≥ t_N` (to rounding), else β would be negative or NaN and the window search
    /// would measure lengths from the wrong end.
    /// With `within`, only the rows that start within it of T (`Rows::within_start`).
    pub fn reversed_checked(&self, horizon: f64, within: Option<f64>) -> Result<Rows> {
        if let Some(w) = within.filter(|w| w.is_nan() || *w < 0.0) {
            return Err(invalid("within", format!("must be a length >= 0 (or None for all the rows), got {w}")));
        }
        let last = self.t.last().copied().unwrap_or(0.0);
        if !horizon.is_finite() || horizon < last - 1e-9 * last.abs().max(1.0) {
            return Err(invalid(
                "horizon",
                format!(
                    "reading the rows backwards needs a finite T at or after their last time {last}, got {horizon} \
                     (T is the end of the horizon, β = T − t)"
                ),
            ));
        }
        let start = within.map_or(0, |w| self.within_start(horizon, w));
        crate::memory::check_headroom(
            self.bytes_of(self.len() - start),
            "the rows read backwards",
            "use a shorter max_window or a longer interval, or free memory",
        )?;
        Ok(self.reversed_from(horizon, start))
    }

    /// The first row that starts within `within` of T, `T − t_k ≤ within` (the tolerance of
    /// [`crate::learn::rows_within`]): all a learner limited to windows of `within` reads, so the rest is
    /// not copied (a record's terminal regulator needs its last half at most).
    fn within_start(&self, horizon: f64, within: f64) -> usize {
        let tol = 1e-9 * within.abs().max(f64::MIN_POSITIVE);
        self.t[..self.len()].partition_point(|&t| horizon - t > within + tol)
    }

    /// The same data read backwards in time, β = T - t. Rows run in reverse
    /// order, each interval's endpoints swap so δxx changes sign, and every
    /// integral keeps its value: exactly the data of the reversed pair (-A, -B).
    /// A time-weighted integral is measured from the row's other end:
    /// `∫ (β - β_k) f = δt_k ∫ f - ∫ (t - t_k) f`, and
    /// `∫ (β - β_k)² f = δt_k² ∫ f - 2 δt_k ∫ (t - t_k) f + ∫ (t - t_k)² f`.
    pub fn reversed(&self, horizon: f64) -> Rows {
        self.reversed_from(horizon, 0)
    }

    /// [`Rows::reversed`] of rows `start..` only.
    fn reversed_from(&self, horizon: f64, start: usize) -> Rows {
        let (n, m) = (self.n, self.m);
        let (nv, nm) = self.quadratic_widths();
        let start = start.min(self.len());
        // Row by row with a sized buffer (a flattened iterator grew its vector element by element).
        let rev_blocks = |v: &[f64], w: usize| -> Vec<f64> {
            let mut out = Vec::with_capacity(v.len() - start * w);
            for row in v[start * w..].chunks_exact(w.max(1)).rev() {
                out.extend_from_slice(row);
            }
            out
        };
        Rows {
            n,
            m,
            t: self.t[start..].iter().rev().map(|t| horizon - t).collect(),
            origin: 0.0,
            x: rev_blocks(&self.x, n),
            u: rev_blocks(&self.u, m),
            dxx: self.reversed_weighted(start, &[&self.dxx], nv, |_, [d]| -d),
            ixx: rev_blocks(&self.ixx, nv),
            ixu: rev_blocks(&self.ixu, nm),
            ix: rev_blocks(&self.ix, n),
            iu: rev_blocks(&self.iu, m),
            jxx: self.reversed_weighted(start, &[&self.ixx, &self.jxx], nv, |dt, [i, j]| dt * i - j),
            jxu: self.reversed_weighted(start, &[&self.ixu, &self.jxu], nm, |dt, [i, j]| dt * i - j),
            jx: self.reversed_weighted(start, &[&self.ix, &self.jx], n, |dt, [i, j]| dt * i - j),
            ju: self.reversed_weighted(start, &[&self.iu, &self.ju], m, |dt, [i, j]| dt * i - j),
            j2xx: self.reversed_weighted(start, &[&self.ixx, &self.jxx, &self.j2xx], nv, second_moment),
            j2xu: self.reversed_weighted(start, &[&self.ixu, &self.jxu, &self.j2xu], nm, second_moment),
            j2x: self.reversed_weighted(start, &[&self.ix, &self.jx, &self.j2x], n, second_moment),
            j2u: self.reversed_weighted(start, &[&self.iu, &self.ju, &self.j2u], m, second_moment),
            instruments: self.instruments.as_ref().map(|z| {
                Box::new(Instruments {
                    ixx: rev_blocks(&z.ixx, nv),
                    ixu: rev_blocks(&z.ixu, n * m),
                    jxx: self.reversed_weighted(start, &[&z.ixx, &z.jxx], nv, |dt, [i, j]| dt * i - j),
                    jxu: self.reversed_weighted(start, &[&z.ixu, &z.jxu], n * m, |dt, [i, j]| dt * i - j),
                    j2xx: self.reversed_weighted(start, &[&z.ixx, &z.jxx, &z.j2xx], nv, second_moment),
                    j2xu: self.reversed_weighted(start, &[&z.ixu, &z.jxu, &z.j2xu], n * m, second_moment),
                })
            }),
            sampled: self.sampled.clone(),
            simulated: self.simulated.clone(),
            refined: self.refined.as_ref().map(|r| Box::new(r.reversed_from(horizon, start))),
            refined_factor: self.refined_factor,
        }
    }

    /// `f(δt_k, [block values of row k])` for each row from `start`, in reversed row order.
    fn reversed_weighted<const B: usize>(
        &self,
        start: usize,
        blocks: &[&Vec<f64>; B],
        w: usize,
        f: impl Fn(f64, [f64; B]) -> f64,
    ) -> Vec<f64> {
        let mut out = Vec::with_capacity(blocks[0].len() - start * w);
        for k in (start..self.len()).rev() {
            let dt = self.t[k + 1] - self.t[k];
            let rows: [&[f64]; B] = std::array::from_fn(|b| &blocks[b][k * w..(k + 1) * w]);
            out.extend((0..w).map(|e| f(dt, std::array::from_fn(|b| rows[b][e]))));
        }
        out
    }
}

/// `∫ (δt - τ)² f = δt² I - 2 δt J + J2` with τ the time since the row's start.
fn second_moment(dt: f64, [i, j, j2]: [f64; 3]) -> f64 {
    dt * dt * i - 2.0 * dt * j + j2
}

pub(super) fn fill_dxx(n: usize, x0: &[f64], x1: &[f64], out: &mut [f64]) {
    let mut idx = 0;
    for i in 0..n {
        for j in i..n {
            out[idx] = x1[i] * x1[j] - x0[i] * x0[j];
            idx += 1;
        }
    }
}

/// The integral blocks that the rank test (Assumption 3) reads, borrowed:
/// `Ixx` (N × n(n+1)/2, vech order of [`crate::linalg::vech_index`]) and
/// `Ixu` (N × nm, entry (i, j) at i*m + j), row-major.
#[derive(Debug, Clone, Copy)]
pub struct Integrals<'a> {
    pub n: usize,
    pub m: usize,
    pub ixx: &'a [f64],
    pub ixu: &'a [f64],
}

impl<'a> Integrals<'a> {
    /// Checks the widths, that both blocks have the same rows, and finiteness.
    pub fn new(n: usize, m: usize, ixx: &'a [f64], ixu: &'a [f64]) -> Result<Self> {
        if n == 0 || m == 0 {
            return Err(invalid("regressors", "need n >= 1 states and m >= 1 inputs"));
        }
        let nv = vech_len(n);
        let rows = ixx.len() / nv;
        if ixx.len() != rows * nv || ixu.len() != rows * n * m {
            return Err(SprlError::DimensionMismatch {
                what: "ixx, ixu".into(),
                expected: format!("(N, {nv}) and (N, {}) with the same N for n = {n}, m = {m}", n * m),
                found: format!("{} and {} values", ixx.len(), ixu.len()),
            });
        }
        check_finite("ixx", ixx)?;
        check_finite("ixu", ixu)?;
        Ok(Integrals { n, m, ixx, ixu })
    }

    /// Number of data rows N.
    pub fn rows(&self) -> usize {
        self.ixx.len() / vech_len(self.n)
    }
}

/// Highest order of the drift model: A(s) and B(s) polynomials of degree 2.
pub const MAX_DRIFT_ORDER: usize = 2;

/// The three regressor blocks of policy iteration, borrowed: the integrals
/// and `δxx` (N × n(n+1)/2, row-major), and the drift blocks of orders
/// 1..=`order` (the first `order` entries of `drift`).
#[derive(Debug, Clone, Copy)]
pub struct Regressors<'a> {
    pub integrals: Integrals<'a>,
    pub dxx: &'a [f64],
    pub drift: [Option<DriftBlocks<'a>>; MAX_DRIFT_ORDER],
    /// The instruments of the noise-robust fit, with their drift blocks to
    /// the same order; `None` for least squares.
    pub instruments: Option<InstrumentBlocks<'a>>,
    /// The rows carry no measurement noise ([`Rows::noise_free`]; false when not known): their scatter
    /// about a fit is the model's misfit, which is what a failure then names.
    pub noise_free: bool,
}

/// Instrument blocks, borrowed: one per regressor block but δxx.
#[derive(Debug, Clone, Copy)]
pub struct InstrumentBlocks<'a> {
    pub ixx: &'a [f64],
    pub ixu: &'a [f64],
    pub drift: [Option<DriftBlocks<'a>>; MAX_DRIFT_ORDER],
}

/// `∫ s^j x x' dt` (vech) and `∫ s^j x ⊗ u dt` per row, with `s` the time
/// since the window's start: the regressors of the order-j term of a
/// polynomial drift of A and B across the window (see `learn::regressor`).
#[derive(Debug, Clone, Copy)]
pub struct DriftBlocks<'a> {
    pub sxx: &'a [f64],
    pub sxu: &'a [f64],
}

impl<'a> Regressors<'a> {
    /// Checks the blocks (see [`Integrals::new`]) and that δxx matches Ixx.
    pub fn new(n: usize, m: usize, dxx: &'a [f64], ixx: &'a [f64], ixu: &'a [f64]) -> Result<Self> {
        let integrals = Integrals::new(n, m, ixx, ixu)?;
        if dxx.len() != ixx.len() {
            return Err(SprlError::DimensionMismatch {
                what: "dxx".into(),
                expected: format!("(N, {}) like ixx", vech_len(n)),
                found: format!("{} values against ixx's {}", dxx.len(), ixx.len()),
            });
        }
        check_finite("dxx", dxx)?;
        Ok(Regressors { integrals, dxx, drift: [None; MAX_DRIFT_ORDER], instruments: None, noise_free: false })
    }

    pub fn n(&self) -> usize {
        self.integrals.n
    }

    pub fn m(&self) -> usize {
        self.integrals.m
    }

    /// Number of data rows N.
    pub fn rows(&self) -> usize {
        self.integrals.rows()
    }

    /// The order of the drift model: how many drift blocks there are.
    pub fn drift_order(&self) -> usize {
        self.drift.iter().take_while(|d| d.is_some()).count()
    }

    /// The number of unknowns of one solve: `n(n+1)/2 + mn` per drift order and one more.
    pub fn unknowns(&self) -> usize {
        crate::linalg::unknowns(self.n(), self.m()) * (1 + self.drift_order())
    }
}
