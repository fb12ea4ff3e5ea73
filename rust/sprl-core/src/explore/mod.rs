//! Exploration episodes: RK4 simulation under `u = -K0 x + e(t)` that records,
//! for each data interval, the products Jiang & Jiang's off-policy iteration
//! needs. The integrals are augmented RK4 states, not after-the-fact quadrature.
mod bytes;
mod callback;
mod moments;
mod multisine;
mod rows;
mod samples;

use crate::error::{check_matrix, check_vector, invalid, try_with_capacity, try_zeros, Result, SprlError};
use crate::linalg::{control_into, vech_len};
use crate::plant::{with_dims, Dims, Plant, Rk4, MAX_STEPS, RHO_STEP, RK4_WEIGHTS};

/// Rows between polls for an interrupt (see [`crate::interrupt`]).
const POLL_ROWS: usize = 256;

/// Largest memory one episode's data may take, in bytes.
pub const MAX_MEMORY: f64 = 4.0 * 1024.0 * 1024.0 * 1024.0;

/// Bytes of `rows` data rows of n states and m inputs.
pub(crate) fn rows_bytes(n: usize, m: usize, rows: usize) -> f64 {
    rows_bytes_of(n, m, rows, Moments::All)
}

/// [`rows_bytes`] of rows that carry `moments`.
pub(crate) fn rows_bytes_of(n: usize, m: usize, rows: usize, moments: Moments) -> f64 {
    let (nv, nm) = moments.quadratic_widths(n, m);
    (rows as f64) * (4 * nv + 3 * nm + 4 * n + 4 * m + 1) as f64 * 8.0
}

/// Which moments an episode's rows carry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Moments {
    /// Every product policy iteration needs (x⊗x, δ(x⊗x), x⊗u) and the pair's (x, u).
    All,
    /// The pair regression's alone (∫x, ∫u and their drift moments): rows certainty equivalence learns
    /// from when policy iteration cannot be fitted ([`crate::learn::fits_policy_iteration`]). At n = 50
    /// a row's quadratic products are 97 % of it: 2.3 GB of an episode and its twin.
    Pair,
}

impl Moments {
    /// The widths of a row's vech(x x') and x⊗u blocks: zero when the rows carry the pair's alone.
    pub fn quadratic_widths(self, n: usize, m: usize) -> (usize, usize) {
        match self {
            Moments::All => (vech_len(n), n * m),
            Moments::Pair => (0, 0),
        }
    }
}

/// Refuses `bytes` beyond [`MAX_MEMORY`] before allocating them.
pub(crate) fn check_memory(bytes: f64, what: &str) -> Result<()> {
    check_memory_of(bytes, what, "window", "use a shorter window or a longer interval")
}

/// [`check_memory`] naming the `argument` to change and how (`advice`); within the budget, the bytes must
/// also fit in what the machine has left ([`crate::memory::check_headroom`]).
pub(crate) fn check_memory_of(bytes: f64, what: &str, argument: &str, advice: &str) -> Result<()> {
    check_budget_of(bytes, what, argument, advice)?;
    check_machine(bytes, what, advice)
}

/// The machine's headroom for a budgeted buffer, with the budget's advice.
fn check_machine(bytes: f64, what: &str, advice: &str) -> Result<()> {
    crate::memory::check_headroom(bytes, what, &format!("{advice}, or free memory"))
}

/// [`check_memory_of`]'s budget alone, before the machine's headroom.
fn check_budget_of(bytes: f64, what: &str, argument: &str, advice: &str) -> Result<()> {
    if bytes > MAX_MEMORY {
        return Err(invalid(
            argument,
            format!(
                "{what} would take {:.1} GiB, beyond the budget of {:.0} GiB; {advice}",
                bytes / 1024f64.powi(3),
                MAX_MEMORY / 1024f64.powi(3)
            ),
        ));
    }
    Ok(())
}

/// An episode's checks before it is simulated, in the order that names the cause a user can change:
/// the data budget, the simulation's cost, then what the machine has left for `bytes`.
fn check_episode(n: usize, m: usize, sampling: &Sampling, bytes: f64, what: &str) -> Result<()> {
    let (argument, advice) = ("window", "use a shorter window or a longer interval");
    check_budget_of(bytes, what, argument, advice)?;
    check_work(n, m, sampling)?;
    check_machine(bytes, what, advice)
}

/// An episode's simulation cost per step and integral, with its twin: about 55 ns as measured with a
/// half-step twin (a twin at twice the step, [`twin_sampling`], costs a quarter of that one), and a step
/// costs about [`STEP_OVERHEAD`] integrals more (measured for n = 1 to 60 at one substep per row: 0.72 µs
/// per step at n = 1, 157 µs at n = 60). An upper estimate at the default ten substeps, where beyond the
/// compile-time sizes a row's moments are matrix products ([`moments`]): 15–26 ns at n = 5 to 60.
const WORK_SECONDS: f64 = 55e-9;

/// A step's cost beyond its integrals, in integrals (the RK4 stages, the probe, the feedback).
const STEP_OVERHEAD: f64 = 10.0;

/// Most seconds of simulation (`WORK_SECONDS`) one episode may take, estimated before it runs: an
/// n = 60, m = 16 plant explored over T = 200 at the defaults is estimated at 32 s (measured 31 s, and
/// 11 s since its rows' moments are matrix products).
pub const MAX_EXPLORATION_SECONDS: f64 = 60.0;

/// Refuses an episode whose simulation, counted in steps times the integrals each carries (with its
/// twin), would take beyond [`MAX_EXPLORATION_SECONDS`]: a 1 µs interval over a 5 s window is 1e8 steps
/// and took 45 s, then the learning on its 1e7 rows another 110 s.
fn check_work(n: usize, m: usize, sampling: &Sampling) -> Result<()> {
    let integrals = (vech_len(n) + n * m + n + m) as f64;
    let steps = sampling.intervals as f64 * sampling.substeps as f64;
    let seconds = steps * (integrals + STEP_OVERHEAD) * WORK_SECONDS;
    if seconds > MAX_EXPLORATION_SECONDS {
        return Err(invalid(
            "interval",
            format!(
                "{} intervals of {} steps, each step carrying {integrals} integrals (and the episode's step-doubling \
                 twin), is about {seconds:.0} s of simulation, beyond the budget of {MAX_EXPLORATION_SECONDS:.0} s; \
                 use a longer interval, fewer substeps or a shorter window",
                sampling.intervals, sampling.substeps
            ),
        ));
    }
    Ok(())
}

/// Most sinusoids per input channel.
pub const MAX_SINES: usize = 100_000;

/// Most simulator steps per data interval.
pub const MAX_SUBSTEPS: usize = 1_000_000;

/// `h ω` at which the probe's fastest sinusoid is integrated to about the
/// accuracy of the default (1 ms at 50 rad/s is 0.05).
pub const PROBE_STEP: f64 = 0.1;

/// Each RK4 stage's time within its step, as a fraction of h.
const STAGE_OFFSET: [f64; 4] = [0.0, 0.5, 0.5, 1.0];
pub use callback::{collect_function, collect_function_refined, Dynamics};
use multisine::ProbeGrid;
use nalgebra::DMatrix;
use rows::fill_dxx;
pub use rows::{
    DriftBlocks, InstrumentBlocks, Instruments, Integrals, Regressors, RowIntegrals, Rows, SampledBy, Simulated,
    Transient, CORRECTED_TWIN, DOUBLE_STEP_TWIN, HALF_STEP_TWIN, MAX_DRIFT_ORDER,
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
        if s > MAX_SINES {
            return Err(invalid("sines", format!("{s} sinusoids per input is more than {MAX_SINES}; use fewer")));
        }
        Ok(Exploration { k0, frequencies, phases, amplitude })
    }

    /// The fastest probe frequency, max |ω| (0 without sines).
    pub fn max_frequency(&self) -> f64 {
        self.frequencies.iter().fold(0.0, |a, w| a.max(w.abs()))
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
        if substeps == 0 || substeps > MAX_SUBSTEPS {
            return Err(invalid(
                "substeps",
                format!("must be between 1 and {MAX_SUBSTEPS} (RK4 steps per data interval), got {substeps}"),
            ));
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
///
/// The step is controlled (see [`step_control`]): `sampling.substeps` is a
/// minimum.
pub fn collect(plant: &Plant, exploration: &Exploration, x0: &[f64], sampling: &Sampling) -> Result<Rows> {
    collect_moments(plant, exploration, x0, sampling, Moments::All)
}

/// [`collect`] with rows that carry `moments` (the pair's alone: rows for certainty equivalence).
pub fn collect_moments(
    plant: &Plant,
    exploration: &Exploration,
    x0: &[f64],
    sampling: &Sampling,
    moments: Moments,
) -> Result<Rows> {
    let (n, m) = (plant.states(), plant.inputs());
    check_vector("x0", x0, n)?;
    check_matrix("K0", &exploration.k0, m, n)?;
    // No window can help when even as many rows as policy iteration has unknowns do not fit; known from
    // n and m alone, so before the step control's eigenvalues (O(n³): 50 s at n = 5000). Rows of the
    // pair's moments need as many as the pair's unknowns (n + m) and its next order's comparison.
    let (nv, nm) = moments.quadratic_widths(n, m);
    let (unknowns, whose) = if moments == Moments::All {
        (nv + nm, "policy iteration's")
    } else {
        ((MAX_DRIFT_ORDER + 1) * (n + m), "certainty equivalence's")
    };
    check_memory_of(
        rows_bytes_of(n, m, unknowns, moments) * 2.0,
        &format!(
            "n = {n} states: {whose} {unknowns} unknowns need at least as many rows, which (with their step-doubling twin)"
        ),
        "plant",
        "no window fits; reduce the plant's order",
    )?;
    let (sampling, simulated) = step_control(plant, exploration, sampling)?;
    check_episode(
        n,
        m,
        &sampling,
        rows_bytes_of(n, m, sampling.intervals, moments) * 2.0,
        "the episode's rows and their step-doubling twin",
    )?;
    let integration = Integration { transient: simulated.transient, exact: simulated.integrator == "exponential" };
    let mut rows = with_dims!(n, m, |d| collect_with(d, plant, exploration, x0, &sampling, integration, moments))?;
    let (twin, factor) = twin_sampling(&sampling, !integration.exact && plant.is_twice_differentiable());
    // The same integrator, and the same transient subdivision: the twin's step ratio holds everywhere.
    let refined = with_dims!(n, m, |d| collect_with(d, plant, exploration, x0, &twin, integration, moments))?;
    rows.simulated = Some(simulated);
    rows.refined = Some(Box::new(refined));
    rows.refined_factor = factor;
    Ok(rows)
}

/// The sampling of an episode's step-doubling twin and its [`Rows::refined_factor`]. At half the step the
/// estimate `16/15 |K(h/2) − K(h)|` is at least `(16/15)(1 − 2^-p)` of the error for any order p ≥ 1, so
/// with its safety factor 2 it covers wherever the step error converges. At twice the step,
/// `|K(2h) − K(h)|/15` is the error only at the fourth order, and `(2^p − 1)/15` of it below (0.2 at
/// p = 2): so only where the order is sure (`fourth_order`: RK4 on twice differentiable coefficients, a
/// smooth probe), and with even substeps, does the twin take twice the step, at a quarter of the half-step
/// twin's cost. CAREX 13 (a 1e6 rad/s loop on the exact step) converges at p ≈ 1.2: its coarse twin read 0.17
/// of the error, the half-step one 0.6.
pub(crate) fn twin_sampling(sampling: &Sampling, fourth_order: bool) -> (Sampling, f64) {
    if fourth_order && sampling.substeps.is_multiple_of(2) {
        (Sampling { substeps: sampling.substeps / 2, ..*sampling }, DOUBLE_STEP_TWIN)
    } else {
        (Sampling { substeps: 2 * sampling.substeps, ..*sampling }, HALF_STEP_TWIN)
    }
}

/// The sampling an episode runs at, and how it is integrated, from the
/// behaviour loop `M = A − B K0` over the episode (ρ its largest spectral
/// radius):
///
/// * varying coefficients: RK4 with `⌈δt ρ / RHO_STEP⌉` substeps at least
///   (rounded up to even, so rows can be made from the samples), up to
///   [`MAX_STEPS`] per episode;
/// * constant coefficients with `h ρ ≤ RHO_STEP`: RK4 as requested;
/// * constant coefficients beyond it: the exact step (stable at any h).
///   Its quadrature of the row products is Simpson's rule on the step's
///   states, so modes that persist over a row (`|Re λ| < DECAY/δt`) are
///   resolved with `h |λ| ≤ RESOLVE_STEP`; faster, decaying modes only
///   matter in their initial transient, which runs on fine steps (of
///   `RESOLVE_STEP/ρ`) for its first `DECAY/|Re λ|`.
pub fn step_control(plant: &Plant, exploration: &Exploration, sampling: &Sampling) -> Result<(Sampling, Simulated)> {
    let t1 = sampling.t0 + sampling.intervals as f64 * sampling.interval;
    let rho = plant.loop_spectral_radius(&exploration.k0, sampling.t0, t1);
    if !rho.is_finite() {
        return Err(SprlError::NonFinite { what: "the behaviour loop A - B K0 (its eigenvalues)".into() });
    }
    let mut out = *sampling;
    let omega = exploration.max_frequency();
    let raise = |needed: f64, out: &mut Sampling| -> Result<()> {
        if needed <= out.substeps as f64 {
            return Ok(());
        }
        let steps = needed * sampling.intervals as f64;
        if steps > MAX_STEPS || needed > MAX_SUBSTEPS as f64 {
            return Err(invalid(
                "substeps",
                format!(
                    "the behaviour loop's fastest mode (spectral radius {rho:.3e} rad/s) and the fastest probe \
                     ({omega:.3e} rad/s) need {needed:.0} steps per interval for accuracy: {steps:.2e} steps for this \
                     episode, beyond the budget of {MAX_STEPS:.0e}. Lower max_frequency, explore over a shorter \
                     window, or (for a stiff plant) use an exploration gain that does not speed the loop up"
                ),
            ));
        }
        out.substeps = (needed as usize).next_multiple_of(2);
        Ok(())
    };
    let steps = sampling.substeps as f64 * sampling.intervals as f64;
    if steps > MAX_STEPS {
        return Err(invalid(
            "substeps",
            format!(
                "{} intervals of {} steps is {steps:.2e} simulator steps, beyond the budget of {MAX_STEPS:.0e}; use \
                 fewer substeps, a longer interval or a shorter window",
                sampling.intervals, sampling.substeps
            ),
        ));
    }
    // The fastest probe needs h ω <= PROBE_STEP whatever integrates it.
    raise((sampling.interval * exploration.max_frequency() / PROBE_STEP).ceil(), &mut out)?;
    let h = out.interval / out.substeps as f64;
    let mut transient = Transient::NONE;
    let integrator = if !plant.is_time_invariant() {
        raise((sampling.interval * rho / RHO_STEP).ceil(), &mut out)?;
        "rk4"
    } else if !crate::plant::too_fast_for_rk4(h, rho) {
        "rk4"
    } else {
        let m = plant.a.eval(0.0) - plant.b.eval(0.0) * &exploration.k0;
        let ev = crate::riccati::eigenvalues(&m).unwrap_or_default();
        let persists = |z: &nalgebra::Complex<f64>| -z.re < DECAY / sampling.interval;
        let resolved = ev.iter().filter(|z| persists(z)).map(|z| z.norm()).fold(0.0, f64::max);
        raise((sampling.interval * resolved / RESOLVE_STEP).ceil(), &mut out)?;
        let slowest_fast = ev.iter().filter(|z| !persists(z)).map(|z| -z.re).fold(f64::INFINITY, f64::min);
        if slowest_fast.is_finite() {
            let h = out.interval / out.substeps as f64;
            transient = Transient {
                duration: DECAY / slowest_fast,
                fine: ((h * rho / RESOLVE_STEP).ceil() as usize).clamp(1, MAX_FINE),
            };
        }
        "exponential"
    };
    Ok((out, Simulated { integrator, substeps: out.substeps, spectral_radius: rho, transient }))
}

/// How an episode (and its twin, at another step) is integrated: its initial transient, and whether a
/// constant plant takes the exact step (as [`step_control`] chose for the episode's own step).
#[derive(Clone, Copy)]
struct Integration {
    transient: Transient,
    exact: bool,
}

impl Integration {
    #[cfg(test)]
    const RK4: Integration = Integration { transient: Transient::NONE, exact: false };
}

/// `e^{-DECAY}` ≈ 4e-18: a mode has decayed after `DECAY/|Re λ|`.
const DECAY: f64 = 40.0;

/// `h |λ|` at which Simpson's rule on the exact step's states resolves a
/// mode to about `(h|λ|)⁴/2880` ≈ 3e-8 of its contribution.
pub const RESOLVE_STEP: f64 = 0.1;

/// Largest subdivision of a step in an initial transient.
const MAX_FINE: usize = 100_000;

fn collect_with<D: Dims>(
    d: D,
    plant: &Plant,
    exploration: &Exploration,
    x0: &[f64],
    sampling: &Sampling,
    integration: Integration,
    moments: Moments,
) -> Result<Rows> {
    #[cfg(target_arch = "x86_64")]
    {
        if !D::FIXED && std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports the feature the clone is compiled for.
            return unsafe { collect_with_avx2(d, plant, exploration, x0, sampling, integration, moments) };
        }
    }
    collect_rows(d, plant, exploration, x0, sampling, integration, moments)
}

/// [`collect_rows`] compiled 4-wide, for the run-time sizes (the RK4 stages' products over n² and n·m
/// entries). Without FMA contraction (Rust never contracts) it rounds exactly like the portable build.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn collect_with_avx2<D: Dims>(
    d: D,
    plant: &Plant,
    exploration: &Exploration,
    x0: &[f64],
    sampling: &Sampling,
    integration: Integration,
    moments: Moments,
) -> Result<Rows> {
    collect_rows(d, plant, exploration, x0, sampling, integration, moments)
}

#[inline(always)]
fn collect_rows<D: Dims>(
    d: D,
    plant: &Plant,
    exploration: &Exploration,
    x0: &[f64],
    sampling: &Sampling,
    integration: Integration,
    moments_kept: Moments,
) -> Result<Rows> {
    let transient = integration.transient;
    let (n, m) = (d.n(), d.m());
    let nv = vech_len(n);
    // The widths of the quadratic blocks kept (none for the pair's moments alone).
    let (qv, qm) = moments_kept.quadratic_widths(n, m);
    let quadratic = moments_kept == Moments::All;
    let rows = sampling.intervals;
    let s = sampling.substeps;
    let h = sampling.interval / s as f64;

    // Allocated up front, and checked: a failed allocation would abort Python.
    let block = |width: usize| try_zeros("the episode's rows", rows * width);
    let mut out = Rows {
        n,
        m,
        t: try_with_capacity("the episode's rows", rows + 1)?,
        origin: sampling.t0,
        x: try_with_capacity("the episode's rows", (rows + 1) * n)?,
        u: try_with_capacity("the episode's rows", (rows + 1) * m)?,
        dxx: block(qv)?,
        ixx: block(qv)?,
        ixu: block(qm)?,
        ix: block(n)?,
        iu: block(m)?,
        jxx: block(qv)?,
        jxu: block(qm)?,
        jx: block(n)?,
        ju: block(m)?,
        j2xx: block(qv)?,
        j2xu: block(qm)?,
        j2x: block(n)?,
        j2u: block(m)?,
        instruments: None,
        sampled: None,
        simulated: None,
        refined: None,
        refined_factor: rows::HALF_STEP_TWIN,
    };

    let mut signal = ProbeGrid::new(exploration, sampling);
    let mut e = vec![0.0; (2 * s + 1) * m];
    let k0 = exploration.k0.as_slice();
    let mut rk = Rk4::new(d, plant, k0);
    if plant.is_time_invariant() {
        rk.fix_integrator(integration.exact);
    }
    let mut x = d.zeros_n();
    x.as_mut().copy_from_slice(x0);
    let mut u_now = d.zeros_m();
    // Row accumulators (vech ∫xx' in the first nv entries of the n × n buffer),
    // plain and weighted by the time since the row's start.
    let (mut ixx, mut ixu, mut ix, mut iu) = (d.zeros_nn(), d.zeros_nm(), d.zeros_n(), d.zeros_m());
    let (mut jxx, mut jxu, mut jx, mut ju) = (d.zeros_nn(), d.zeros_nm(), d.zeros_n(), d.zeros_m());
    let (mut kxx, mut kxu, mut kx, mut ku) = (d.zeros_nn(), d.zeros_nm(), d.zeros_n(), d.zeros_m());
    // Beyond the compile-time sizes, a row's moments are matrix products over its points.
    let mut moments = (!D::FIXED).then(|| moments::RowMoments::new(n, m, 4 * s, quadratic));

    for k in 0..=rows {
        crate::interrupt::poll_every(k, POLL_ROWS)?;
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
        // The per-point sums (the row's moments are `moments`' when it is there).
        if moments.is_none() {
            for buf in [
                &mut *ixx, &mut *ixu, &mut *ix, &mut *iu, &mut *jxx, &mut *jxu, &mut *jx, &mut *ju, &mut *kxx,
                &mut *kxu, &mut *kx, &mut *ku,
            ] {
                buf.iter_mut().for_each(|v| *v = 0.0);
            }
        }
        // Adds one step's stages (RK4 weights: Simpson for the exact step) to the row.
        let mut add = |rk: &Rk4<D>, step_h: f64, since_row: f64| {
            for (stage, weight) in RK4_WEIGHTS.iter().enumerate() {
                let (xs, us) = rk.stage(stage);
                let w = weight * step_h;
                // The stage's time since the row's start, and its square.
                let local = since_row + STAGE_OFFSET[stage] * step_h;
                if let Some(moments) = moments.as_mut() {
                    moments.push(xs, us, w, local);
                    continue;
                }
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
        };
        for i in 0..s {
            let t = tk + i as f64 * h;
            if t - sampling.t0 < transient.duration {
                // The decaying fast transient: fine exact steps, the probe evaluated directly.
                let fine = h / transient.fine as f64;
                for j in 0..transient.fine {
                    let tj = t + j as f64 * fine;
                    let probe =
                        [exploration.signal(tj), exploration.signal(tj + 0.5 * fine), exploration.signal(tj + fine)];
                    rk.step(plant, tj, fine, x.as_mut(), [&probe[0], &probe[1], &probe[2]]);
                    add(&rk, fine, tj - tk);
                }
                continue;
            }
            let v = [
                &e[2 * i * m..(2 * i + 1) * m],
                &e[(2 * i + 1) * m..(2 * i + 2) * m],
                &e[(2 * i + 2) * m..(2 * i + 3) * m],
            ];
            rk.step(plant, t, h, x.as_mut(), v);
            add(&rk, h, i as f64 * h);
        }
        let sources: [[&[f64]; 4]; 3] = match moments.as_mut() {
            Some(moments) => {
                moments.finish();
                moments.parts()
            }
            None => [[&*ixx, &*ixu, &*ix, &*iu], [&*jxx, &*jxu, &*jx, &*ju], [&*kxx, &*kxu, &*kx, &*ku]],
        };
        for (source, blocks) in sources.into_iter().zip(out.integral_blocks_mut()) {
            for ((src, dst), width) in source.into_iter().zip(blocks).zip([qv, qm, n, m]) {
                dst[k * width..(k + 1) * width].copy_from_slice(&src[..width]);
            }
        }
        if !x.as_ref().iter().all(|v| v.is_finite()) {
            return Err(blow_up(plant, exploration, tk + sampling.interval, h));
        }
    }
    if quadratic {
        for k in 0..rows {
            let (x0k, x1k) = (&out.x[k * n..(k + 1) * n], &out.x[(k + 1) * n..(k + 2) * n]);
            fill_dxx(n, x0k, x1k, &mut out.dxx[k * nv..(k + 1) * nv]);
        }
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
    let (sampling, _) = step_control(plant, exploration, sampling)?;
    let samples = (sampling.intervals * sampling.substeps + 1) as f64;
    // The samples' steps, then their rows (the same integrals, by quadrature): about an episode's cost.
    check_episode(n, m, &sampling, samples * (1 + n + m) as f64 * 8.0, "the episode's samples")?;
    with_dims!(n, m, |d| samples_with(d, plant, exploration, x0, &sampling))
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
        crate::interrupt::poll_every(row, POLL_ROWS)?;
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

    /// RK4 on twice differentiable coefficients with even substeps takes a twin at twice the step; the exact
    /// step, odd substeps, a kinked coefficient and unknown smoothness one at half. (That the twin keeps the
    /// episode's integrator where its own step alone would switch, at `h ρ` = 0.01, shows in the gain's step
    /// error, which the states barely show: tests/test_accuracy.py,
    /// `test_the_step_part_is_the_simulators_step_error`.)
    #[test]
    fn the_twin_is_at_twice_the_step_only_where_rk4_is_fourth_order() {
        use crate::coeff::Coefficient;
        let at = |substeps| Sampling { t0: 0.0, intervals: 10, interval: 0.05, substeps };
        assert_eq!((twin_sampling(&at(10), true).0.substeps, twin_sampling(&at(10), true).1), (5, DOUBLE_STEP_TWIN));
        assert_eq!((twin_sampling(&at(10), false).0.substeps, twin_sampling(&at(10), false).1), (20, HALF_STEP_TWIN));
        assert_eq!((twin_sampling(&at(3), true).0.substeps, twin_sampling(&at(3), true).1), (6, HALF_STEP_TWIN));
        let a = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -1.0, -2.0, -2.0]);
        let b = DMatrix::from_column_slice(3, 1, &[0.0, 0.0, 1.0]);
        let plant = Plant::new(Coefficient::constant(a).unwrap(), Coefficient::constant(b).unwrap(), 20.0).unwrap();
        let exp = Exploration::new(
            DMatrix::zeros(1, 3),
            DMatrix::from_row_slice(1, 3, &[0.3, 0.7, 1.0]),
            DMatrix::from_element(1, 3, 0.4),
            vec![1.0],
        )
        .unwrap();
        // A scalar loop a(τ) = -1 - τ/2 for τ < 1/2, then a kink: slope -3/2 (RK4 at its default step).
        let start = Sampling::over(0.0, 5.0, 0.01, 10).unwrap();
        let scalar = Exploration::new(
            DMatrix::zeros(1, 1),
            DMatrix::from_element(1, 2, 3.0),
            DMatrix::from_element(1, 2, 0.1),
            vec![1.0],
        )
        .unwrap();
        let pieces = |slope: f64| vec![0.0, 0.0, -0.5, -1.0, 0.0, 0.0, slope, -1.25];
        for (slope, factor) in [(-0.5, DOUBLE_STEP_TWIN), (-1.5, HALF_STEP_TWIN)] {
            let a = Coefficient::piecewise_cubic(vec![0.0, 0.5, 1.0], pieces(slope), 1, 1).unwrap();
            let plant = Plant::new(a, Coefficient::constant(DMatrix::from_element(1, 1, 1.0)).unwrap(), 10.0).unwrap();
            let rows = collect(&plant, &scalar, &[1.0], &start).unwrap();
            assert_eq!((rows.simulated.unwrap().integrator, rows.refined_factor), ("rk4", factor), "slope {slope}");
        }
        for (substeps, integrator, factor) in [(4, "exponential", HALF_STEP_TWIN), (8, "rk4", DOUBLE_STEP_TWIN)] {
            let rows =
                collect(&plant, &exp, &[1.0, 0.0, 0.0], &Sampling::over(0.0, 5.0, 0.05, substeps).unwrap()).unwrap();
            let simulated = rows.simulated.expect("simulated rows");
            assert_eq!((simulated.integrator, rows.refined_factor), (integrator, factor));
            let twin = rows.refined.as_ref().expect("a twin");
            let diff = rows.x.iter().zip(&twin.x).fold(0.0f64, |s, (p, q)| s.max((p - q).abs()));
            // The step error of the states at h ρ = 0.0125 or 0.00625 and twice or half that (seen 5e-11, 5e-10).
            assert!(diff > 0.0 && diff < 2e-9, "{integrator}: the twin differs by {diff:e}");
        }
    }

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
            let fixed =
                collect_with(Fixed::<3, 2>, &plant, &exp, &x0, &sampling, Integration::RK4, Moments::All).unwrap();
            let dynamic =
                collect_with(Dynamic { n, m }, &plant, &exp, &x0, &sampling, Integration::RK4, Moments::All).unwrap();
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
