//! Learning a regulator with an a-posteriori estimate of its gain's error,
//! and acceptance by that estimate.
//!
//! The estimate is of `max|K̂ − K|/max|K|` against the gain that exact data of
//! the frozen pair at the window's start would give, built from the data
//! alone:
//!
//! * **statistical**: [`STATISTICAL_FACTOR`] times the largest standard error
//!   of K at the last policy-iteration solve, the larger of the i.i.d. one
//!   (the residual's variance through `(Θ'Θ)⁻¹`) and the batch-means sandwich
//!   (which keeps errors correlated over up to N/16 rows). It covers errors
//!   that vary along the window: integration error, measurement noise,
//!   excitation too weak in some direction.
//! * **drift**: the bias left by the drift across the window, two ways. The
//!   gain of the next higher drift order on the same window (an embedded
//!   pair: with a drift model of order d the bias is O(w^(d+1)), and the
//!   order d+1 fit removes that term), `|K − K_(d+1)|`; and the change of the
//!   gain when the window is halved, `K(w) − K(w/2) ≈ (1 − 2^−q) bias(w)`
//!   with q = d + 1, which also exposes what the regressor absorbs and the
//!   residual misses. The embedded pair sees a bias that the halving cannot,
//!   when the data are weighted toward the window's start (an initial
//!   transient); it needs rows for (d + 2)(n(n+1)/2 + mn) unknowns, and is
//!   left out when the window cannot resolve them (the halving is then
//!   extrapolated with the order q = max(d, 1), one lower).
//!
//! * **discretization** (simulated data): the gain's first-order change
//!   when the same episode is simulated at half the step, times 16/15
//!   (step doubling for fourth-order integration): the simulator's
//!   integration and quadrature errors are smooth and shared by neighbouring
//!   rows, so neither the standard errors nor the halving see them.
//!
//! `total = SAFETY · (statistical + drift + discretization)`, and at least the first-order
//! bound `‖r‖κ/‖Γ‖` of the whole solution capped at [`FLOOR_CAP`] (it covers
//! the smooth integration errors of clean data, at the 1e-10 level, that
//! the other parts see only partly). Calibrated on the project's test plants
//! (`tests/test_accuracy.py`). It does not include errors common to every
//! row (a biased sensor) nor the bias of noisy regressors
//! (errors-in-variables), which the noise-robust estimators address.
use super::policy_iteration::{policy_iteration_refined, PiOptions, PiResult};
use super::window::Window;
use crate::error::{invalid, Result, SprlError};
use crate::explore::Rows;
use nalgebra::DMatrix;

/// Multiplies the largest standard error: about 3σ for one entry, plus the
/// growth of the maximum over several entries.
pub const STATISTICAL_FACTOR: f64 = 3.0;

/// Multiplies the sum of the parts: the estimate's own uncertainty (batch
/// means from 16 batches, the halving's assumed order). With it no test
/// plant's true error exceeds the estimate; without it 0.4 % of the cases
/// did, by up to 1.35×.
pub const SAFETY: f64 = 2.0;

/// The first-order bound serves as a floor up to this value.
pub const FLOOR_CAP: f64 = 1e-8;

/// Options of [`learn_window`] and [`learn_auto`].
#[derive(Debug, Clone, Copy)]
pub struct LearnOptions {
    pub pi: PiOptions,
    /// Model a linear drift of A and B across the window (see `regressor.rs`).
    pub drift: bool,
    /// The largest acceptable estimated relative gain error.
    pub max_error: f64,
}

/// What limited the accuracy of a learned gain.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Limit {
    /// Row-to-row errors through a well-conditioned regressor: measurement
    /// noise or integration error.
    Noise,
    /// Row-to-row errors amplified by weakly excited directions.
    Excitation,
    /// The plant drifting across the window.
    Drift,
    /// The simulator's step (simulated data only).
    Step,
}

impl Limit {
    pub fn name(self) -> &'static str {
        match self {
            Limit::Noise => "noise",
            Limit::Excitation => "excitation",
            Limit::Drift => "drift",
            Limit::Step => "step",
        }
    }

    /// What to change.
    pub fn advice(self) -> &'static str {
        match self {
            Limit::Noise => {
                "use a longer window (more rows average the noise out), cleaner measurements, or a \
                             noise-robust estimator"
            }
            Limit::Excitation => {
                "excite the plant better: more sinusoids, a larger amplitude, probe frequencies within \
                                  the plant's bandwidth (max_frequency), or a longer window"
            }
            Limit::Drift => {
                "use a shorter window, a longer horizon, or the drift model (drift = true): the plant drifts \
                             across the window"
            }
            Limit::Step => "raise substeps: the simulator's step limits the accuracy of the data",
        }
    }
}

/// The estimate of a learned gain's relative error `max|K̂ − K|/max|K|`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorEstimate {
    /// `SAFETY · (statistical + drift + discretization)` before scaling, i.e. the sum of the three
    /// reported (scaled) parts, and at least the fit's first-order bound capped at [`FLOOR_CAP`].
    pub total: f64,
    pub statistical: f64,
    pub drift: f64,
    /// `max|K(w) − K(fw)|/max|K(w)|` for the shorter window `fw` (f = 1/2,
    /// or 2/3 or 3/4 when the half cannot be learned), and the part of it
    /// that noise alone would give, `√(se_fw² − se²)`.
    pub halving: f64,
    pub halving_noise: f64,
    pub halving_fraction: f64,
    /// `max|K − K_(d+1)|/max|K|` (NaN when the next order could not be
    /// learned), and its noise part `√(se_(d+1)² − se²)`.
    pub embedded: f64,
    pub embedded_noise: f64,
    /// Simulated data: the step-doubling estimate of the simulator's
    /// discretization error, `16/15 max|K(h/2) − K(h)|/max|K|` (RK4 and the
    /// exact step's forcing interpolation are fourth order); 0 otherwise.
    pub discretization: f64,
    pub limited_by: Limit,
}

/// A gain learned from one window, with its estimate.
#[derive(Debug, Clone)]
pub struct Learned {
    pub pi: PiResult,
    pub estimate: ErrorEstimate,
    /// Rows and physical length of the window.
    pub rows: usize,
    pub window: f64,
    pub drift: bool,
    /// The frozen pair at the window's start, `None` if unidentifiable.
    pub pair: Option<(DMatrix<f64>, DMatrix<f64>)>,
}

/// One window tried by [`learn_auto`]: its rows and length, and its
/// estimate or why it failed.
#[derive(Debug, Clone)]
pub struct Trial {
    pub rows: usize,
    pub window: f64,
    pub outcome: std::result::Result<ErrorEstimate, SprlError>,
}

fn relative(k: &DMatrix<f64>) -> f64 {
    k.abs().max().max(f64::MIN_POSITIVE)
}

/// Condition number above which row-to-row errors count as an excitation
/// problem (weakly excited directions) rather than plain noise.
const EXCITATION_CONDITION: f64 = 1e6;

/// The estimate of `full`'s error, given the gain learned from its first
/// half and, when it could be learned, from the same window with the next
/// drift order.
fn estimate(full: &PiResult, half: &Partner, higher: Option<&PiResult>, order: usize) -> ErrorEstimate {
    let (fraction, half) = (half.fraction, &half.pi);
    let scale = relative(&full.k);
    let std = |r: &PiResult| r.k_std_error.abs().max().max(r.k_std_error_batch.abs().max()) / scale;
    let se = std(full);
    let noise = |other: &PiResult| (std(other).powi(2) - se * se).max(0.0).sqrt();
    let statistical = STATISTICAL_FACTOR * se;
    let halving = (&full.k - &half.k).abs().max() / scale;
    let embedded = higher.map_or(f64::NAN, |d| (&full.k - &d.k).abs().max() / scale);
    let (halving_noise, embedded_noise) = (noise(half), higher.map_or(f64::NAN, noise));
    // The halving's bias order: d + 1 when the next order's fit confirms the
    // model's leading term is caught (embedded), else one lower (at least 1,
    // the frozen model's own), so the halving is extrapolated more cautiously.
    let q = if embedded.is_nan() { order.max(1) } else { order + 1 };
    let drift_part = halving / (1.0 - fraction.powi(q as i32)) + if embedded.is_nan() { 0.0 } else { embedded };
    let discretization = full.k_discretization.as_ref().map_or(0.0, |d| 16.0 / 15.0 * d.abs().max() / scale);
    let limited_by = if discretization > statistical.max(drift_part) {
        Limit::Step
    } else if drift_part > statistical {
        Limit::Drift
    } else if full.condition > EXCITATION_CONDITION {
        Limit::Excitation
    } else {
        Limit::Noise
    };
    let floor = (full.relative_residual * full.condition).min(FLOOR_CAP);
    let total = (SAFETY * (statistical + drift_part + discretization)).max(floor);
    ErrorEstimate {
        total,
        statistical: SAFETY * statistical,
        drift: SAFETY * drift_part,
        halving,
        halving_noise,
        halving_fraction: fraction,
        embedded,
        embedded_noise,
        discretization: SAFETY * discretization,
        limited_by,
    }
}

/// The drift order of the fits: 1 with the drift model, 0 without.
fn order(opts: &LearnOptions) -> usize {
    usize::from(opts.drift)
}

fn solve(rows: &Rows, q: &DMatrix<f64>, r: &DMatrix<f64>, k0: &DMatrix<f64>, opts: &LearnOptions) -> Result<PiResult> {
    solve_order(rows, order(opts), q, r, k0, opts)
}

/// Policy iteration on `rows` with a drift model of `order`, and the
/// step-doubling response when the rows carry refined ones.
fn solve_order(
    rows: &Rows,
    order: usize,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k0: &DMatrix<f64>,
    opts: &LearnOptions,
) -> Result<PiResult> {
    let window = Window::new(rows);
    let refined_window = rows.refined.as_deref().map(Window::new);
    let refined = refined_window.as_ref().map(|w| w.regressors(order));
    policy_iteration_refined(&window.regressors(order), refined.as_ref(), q, r, k0, &opts.pi)
}

/// The shorter window the estimate compares with: its fraction of the
/// window and its gain.
struct Partner {
    fraction: f64,
    pi: PiResult,
}

/// Fractions of the window tried, in order, for the comparison window.
const PARTNER_FRACTIONS: [(usize, usize); 3] = [(1, 2), (2, 3), (3, 4)];

/// The first of [`PARTNER_FRACTIONS`] of `rows` that can be learned, or the
/// error of the last one tried. `known` is the half's result when it is at hand.
fn partner(
    rows: &Rows,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k0: &DMatrix<f64>,
    opts: &LearnOptions,
    known: Option<Result<PiResult>>,
) -> Result<Partner> {
    let mut last = None;
    for (i, (num, den)) in PARTNER_FRACTIONS.into_iter().enumerate() {
        let size = rows.len() * num / den;
        let res = match (i, &known) {
            (0, Some(k)) => k.clone(),
            _ => solve(&rows.select(0, size), q, r, k0, opts),
        };
        match res {
            Ok(pi) => return Ok(Partner { fraction: size as f64 / rows.len() as f64, pi }),
            Err(e) => last = Some((size, e)),
        }
    }
    let (size, e) = last.expect("fractions are tried");
    if matches!(e, SprlError::RankDeficient { .. }) {
        // Too little excitation for any shorter part: say so in Assumption 3's terms.
        return Err(e);
    }
    Err(invalid(
        "window",
        format!(
            "no shorter part of it can be learned (the last tried, {size} of its {} rows: {e}), and the error \
             estimate needs one; lengthen the window",
            rows.len()
        ),
    ))
}

/// Learns the regulator from all of `rows` (a window in the regulator's
/// own time, starting at its endpoint) and estimates the gain's error. The
/// estimate needs a shorter part of the window (its first 1/2, 2/3 or 3/4)
/// to be learnable too.
pub fn learn_window(
    rows: &Rows,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k0: &DMatrix<f64>,
    opts: &LearnOptions,
) -> Result<Learned> {
    let full = solve(rows, q, r, k0, opts)?;
    let shorter = partner(rows, q, r, k0, opts, None)?;
    Ok(finish(rows, full, &shorter, q, r, opts))
}

fn finish(
    rows: &Rows,
    full: PiResult,
    half: &Partner,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    opts: &LearnOptions,
) -> Learned {
    let window = Window::new(rows);
    // The next drift order on the same window shows a bias the halving may miss.
    let higher = solve_order(rows, order(opts) + 1, q, r, &full.k, opts).ok();
    Learned {
        estimate: estimate(&full, half, higher.as_ref(), order(opts)),
        rows: rows.len(),
        window: window.length(),
        drift: opts.drift,
        pair: window.frozen_pair(order(opts)),
        pi: full,
    }
}

/// Learns from prefixes of `rows` of `min_rows · 2^j` rows (up to
/// `max_rows`, which is tried too) and keeps the one with the smallest
/// estimated error: longer
/// windows average out row-to-row errors, until the plant's drift across
/// them makes the estimate rise again (the paper's Algorithm 1 grows its
/// data window the same way, but stops at the rank condition). Each
/// window's halving partner is the previous one. When no window can be
/// learned, the error of the longest one is returned (it had the most data).
pub fn learn_auto(
    rows: &Rows,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k0: &DMatrix<f64>,
    opts: &LearnOptions,
    min_rows: usize,
    max_rows: usize,
) -> Result<(Learned, Vec<Trial>)> {
    let max_rows = max_rows.min(rows.len());
    if min_rows < 2 || min_rows > max_rows {
        return Err(invalid(
            "window",
            format!(
                "the automatic window needs 2 <= min_rows <= max_rows, got {min_rows} and {max_rows} (of {} rows)",
                rows.len()
            ),
        ));
    }
    let mut sizes = vec![min_rows];
    while sizes[sizes.len() - 1] * 2 <= max_rows {
        sizes.push(sizes[sizes.len() - 1] * 2);
    }
    if sizes[sizes.len() - 1] < max_rows {
        sizes.push(max_rows); // all the data, too
    }
    let mut previous: Option<(usize, Result<PiResult>)> = None;
    let (mut best, mut trials): (Option<Learned>, Vec<Trial>) = (None, Vec::new());
    let mut last_error = None;
    for size in sizes {
        let window = rows.select(0, size);
        let current = solve(&window, q, r, k0, opts);
        // The previous window is this one's half when the sizes double.
        let known = previous.take().filter(|(s, _)| *s == size / 2).map(|(_, res)| res);
        let outcome = match &current {
            Ok(full) => partner(&window, q, r, k0, opts, known).map(|half| {
                let learned = finish(&window, full.clone(), &half, q, r, opts);
                let est = learned.estimate;
                if best.as_ref().is_none_or(|b| est.total < b.estimate.total) {
                    best = Some(learned);
                }
                est
            }),
            Err(e) => Err(e.clone()),
        };
        if let Err(e) = &outcome {
            last_error = Some(e.clone());
        }
        trials.push(Trial { rows: size, window: Window::new(&window).length(), outcome });
        previous = Some((size, current));
    }
    match best {
        Some(b) => Ok((b, trials)),
        None => Err(last_error.expect("at least one window was tried")),
    }
}

/// Singular values of the excitation matrix below this many times the fit's
/// relative residual are indistinguishable from the data's own errors.
pub const RANK_NOISE_FACTOR: f64 = 10.0;

/// `learned` if its estimated error is within `opts.max_error`. Otherwise,
/// when weak excitation limited it and the excitation matrix is rank
/// deficient to the data's own accuracy (singular values below
/// [`RANK_NOISE_FACTOR`] times the fit's relative residual, or below
/// `rank_rtol`), the
/// `RankDeficient` error (Assumption 3 fails, to the data's accuracy); else
/// an `Accuracy` error naming what limited it and what to change.
pub fn accept(learned: Learned, opts: &LearnOptions) -> Result<Learned> {
    let (e, max_error) = (learned.estimate, opts.max_error);
    if e.total <= max_error {
        return Ok(learned);
    }
    if e.limited_by == Limit::Excitation {
        let sv = &learned.pi.excitation_sv;
        let tol = opts.pi.rank_rtol.max(RANK_NOISE_FACTOR * learned.pi.relative_residual);
        let top = sv.first().copied().unwrap_or(0.0);
        let rank = sv.iter().filter(|&&s| s > tol * top).count();
        if rank < sv.len() {
            return Err(SprlError::RankDeficient { rank, needed: sv.len(), rows: learned.rows, rtol: tol });
        }
    }
    Err(SprlError::Accuracy { estimate: e, max_error, window: learned.window })
}
