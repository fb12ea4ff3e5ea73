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
//!   extrapolated with the order q = max(d, 1), one lower). The drift part
//!   is the larger of the two: they estimate the same bias.
//!
//! * **discretization**: the gain's first-order change when the same episode
//!   is simulated at half the step, times 16/15 (step doubling; it covers any
//!   order ≥ 1 with the safety factor), or, where RK4's fourth order is
//!   sure (twice differentiable coefficients, even substeps), at twice the
//!   step, times 1/15 (`explore::twin_sampling`); for recorded rows, its change when the samples
//!   are thinned to every other one (times 1/15), or when each quadrature
//!   panel is corrected by its error estimate (times 1, where rows cannot be
//!   thinned): integration and quadrature errors are smooth and shared by
//!   neighbouring rows, so neither the standard errors nor the halving see them.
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

/// Multiplies the largest standard error; with [`SAFETY`], 4 standard errors.
/// Measured: over 420 clean and 192 noisy runs the true error reached 3.2
/// standard errors (a batch-means draw on the low side); 6, the wave-2
/// value, made noisy estimates 60x their truth (median) and refused every
/// 1 % noise record.
pub const STATISTICAL_FACTOR: f64 = 2.0;

/// Multiplies the sum of the parts: the estimate's own uncertainty (batch
/// means from 16 batches, the halving's assumed order). With it no test
/// plant's true error exceeds the estimate; without it 0.4 % of the cases
/// did, by up to 1.35×.
pub const SAFETY: f64 = 2.0;

/// The first-order bound serves as a floor up to this value.
pub const FLOOR_CAP: f64 = 1e-8;

/// No estimate is below this: double-precision rounding in the rows, in the
/// Riccati solves and in any reference gain a learned one is compared with
/// (seen: 4e-13 between two exact solves of one clean pair).
pub const ROUNDING_FLOOR: f64 = 1e-12;

/// The largest estimate a certainty-equivalent fit may carry on a window where
/// policy iteration could not be fitted. Its estimate propagates the pair's errors
/// through the Riccati equation's derivative, a first-order bound that holds for
/// small relative errors; with no sibling fit to contradict it, a larger one is
/// not evidence (in the clean calibration set one such fit at 0.86 was truly 0.98 off).
pub const ALONE_LIMIT: f64 = 0.1;

/// Options of one fit ([`learn_window`], [`fit_windows`]).
#[derive(Debug, Clone, Copy)]
pub struct FitOptions {
    pub pi: PiOptions,
    /// The drift order across the window: 0 the frozen model, 1 a linear
    /// drift of A and B (see `regressor.rs`).
    pub order: usize,
    /// In [`fit_windows`], policy iteration is no longer fitted once, on its second window or later, its
    /// estimate exceeds this many times the best certainty-equivalent one, or on its first
    /// [`PI_FIRST_GAIN`] times that (infinite: always fitted).
    pub pi_hopeless: f64,
    /// An estimate policy iteration must beat to be chosen besides these windows' CE fits (the frozen
    /// model's under `Drift::Auto`: [`super::FROZEN_PREFERENCE`] times the drift model's best); infinite
    /// when there is none.
    pub pi_bar: f64,
}

/// On the last window (no longer one to gain on), policy iteration whose own fit's part of its estimate
/// exceeds this many times the best CE estimate cannot be chosen: the margin is for the checks, which
/// may raise that CE estimate.
pub const PI_LAST_MARGIN: f64 = 10.0;

/// How much more policy iteration must trail on its first window (where it is barely identified) than on
/// later ones to be hopeless: there it gained up to 1 860× in one doubling (n = 3) and 2.5e4× over the
/// three left (n = 10), while trailing by 1e7–5e8 (n = 5–20).
pub const PI_FIRST_GAIN: f64 = 1e3;

/// [`FitOptions::pi_hopeless`] when certainty equivalence may stand in: policy iteration's regression is
/// quadratic in the state (n(n+1)/2 + nm unknowns per drift order, against n + m), so on a long window it is
/// most of the search (n = 20: 660 columns against 30), and once it trails by this factor the windows left
/// cannot close the gap. Measured on the windows after PI's second: it gained at most 35× in the three
/// doublings to 10 000 rows (n = 10), while trailing by 1e5–1e6 there.
pub const PI_HOPELESS: f64 = 1e4;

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
    /// Fits of the same data (the other drift model, other windows) that
    /// disagree beyond their estimates.
    Disagreement,
    /// Row-to-row errors of noise-free rows: the rows' misfit to the model
    /// (the plant's drift beyond the drift model across the window, its
    /// nonlinearity, or the simulator's step), not measurement noise.
    Misfit,
}

impl Limit {
    /// Every limit, in declaration order.
    pub const ALL: [Limit; 6] =
        [Limit::Noise, Limit::Excitation, Limit::Drift, Limit::Step, Limit::Disagreement, Limit::Misfit];

    /// The limit whose [`Limit::name`] is `name`.
    pub fn from_name(name: &str) -> Option<Limit> {
        Limit::ALL.into_iter().find(|l| l.name() == name)
    }

    pub fn name(self) -> &'static str {
        match self {
            Limit::Noise => "noise",
            Limit::Excitation => "excitation",
            Limit::Drift => "drift",
            Limit::Step => "step",
            Limit::Disagreement => "disagreement",
            Limit::Misfit => "misfit",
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
                 the plant's bandwidth (max_frequency), or a longer window; on a drifting plant a shorter \
                 window (its weakest directions must stand out of the drift's residual)"
            }
            Limit::Drift => {
                "use a shorter window, a longer horizon, or the drift model (drift = true): the plant drifts \
                             across the window"
            }
            Limit::Step => "raise substeps: the simulator's step limits the accuracy of the data",
            Limit::Disagreement => {
                "the fits of these data (frozen and drift models, shorter and longer windows) disagree beyond \
                 their own estimates, so the data do not pin the gain down: excite the plant better (more \
                 sinusoids, a larger amplitude), use a longer horizon (less drift per window) or pass a window"
            }
            Limit::Misfit => {
                "the rows carry no measurement noise, so their scatter about the fit is the model's misfit: use a \
                 shorter window or a longer horizon (the plant drifts across the window beyond the drift model), \
                 check that the plant is linear, or raise substeps (for a record, sample faster)"
            }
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
    /// The discretization error: for simulated data the step-doubling estimate
    /// `max|K(h') − K(h)|/max|K|` times 16/15 at `h' = h/2`, or 1/15 at `h' = 2h`
    /// where RK4's fourth order is sure (`explore::twin_sampling`), the twin on
    /// the episode's integrator; for recorded rows the quadrature's, from
    /// their twin (`Rows::refined_factor`); 0 without a twin.
    pub discretization: f64,
    /// The largest `|K − K_j| + e_j` over other fits j of the same data that
    /// contradict this one's estimate (`|K − K_j| > e + e_j`), else 0: when
    /// two fits disagree beyond their estimates, at least one is wrong, and the
    /// truth may be the other.
    pub disagreement: f64,
    pub limited_by: Limit,
}

/// How a gain was computed from the rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Off-policy policy iteration (the paper's).
    PolicyIteration,
    /// The stabilizing Riccati root of the pair fitted to the same rows.
    CertaintyEquivalence,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::PolicyIteration => "pi",
            Method::CertaintyEquivalence => "ce",
        }
    }
}

/// A gain learned from one window, with its estimate.
#[derive(Debug, Clone)]
pub struct Learned {
    /// The gain and its diagnostics. For certainty equivalence, `k`, `p`, the
    /// standard errors, `condition` and `relative_residual` are the pair
    /// regression's and its Riccati root's; the rest is policy iteration's on
    /// the same window.
    pub pi: PiResult,
    pub method: Method,
    pub estimate: ErrorEstimate,
    /// Rows and physical length of the window.
    pub rows: usize,
    pub window: f64,
    /// Whether the fit modelled a linear drift across the window.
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
    pub drift: bool,
    pub method: Method,
    pub outcome: std::result::Result<ErrorEstimate, SprlError>,
}

fn relative(k: &DMatrix<f64>) -> f64 {
    k.abs().max().max(f64::MIN_POSITIVE)
}

/// Condition number above which row-to-row errors count as an excitation
/// problem (weakly excited directions) rather than plain noise.
const EXCITATION_CONDITION: f64 = 1e6;

/// What an error estimate reads of one gain fit (policy iteration or
/// certainty equivalence).
#[derive(Clone)]
pub(crate) struct GainStats {
    pub k: DMatrix<f64>,
    /// The largest standard error of K's entries, i.i.d. or batch means.
    pub std: f64,
    /// With refined rows (the same episode at another step), `K(refined) − K`,
    /// and the factor that turns its size into the discretization error.
    pub discretization: Option<DMatrix<f64>>,
    pub discretization_factor: f64,
    pub condition: f64,
    pub relative_residual: f64,
}

impl From<&PiResult> for GainStats {
    fn from(r: &PiResult) -> Self {
        GainStats {
            k: r.k.clone(),
            std: r.k_std_error.abs().max().max(r.k_std_error_batch.abs().max()),
            discretization: r.k_discretization.clone(),
            discretization_factor: crate::explore::HALF_STEP_TWIN,
            condition: r.condition,
            relative_residual: r.relative_residual,
        }
    }
}

/// The estimate of `full`'s error, given the gain learned from its first
/// `fraction` and, when it could be learned, from the same window with the
/// next drift order.
pub(crate) fn estimate(
    full: &GainStats,
    half: &GainStats,
    fraction: f64,
    higher: Option<&GainStats>,
    order: usize,
    noise_free: bool,
) -> ErrorEstimate {
    let scale = relative(&full.k);
    let std = |r: &GainStats| r.std / scale;
    // The shorter window's standard error is a second estimate of this one's: row-to-row errors shrink as
    // the square root of the rows (se ≈ √f se_f). The larger of the two, so that one low draw of the batch
    // means does not make the estimate (seen: a true error of 4.5 se on the full window's, 0.6 of the half's).
    let se = std(full).max(fraction.sqrt() * std(half));
    let noise = |other: &GainStats| (std(other).powi(2) - se * se).max(0.0).sqrt();
    let statistical = STATISTICAL_FACTOR * se;
    let halving = (&full.k - &half.k).abs().max() / scale;
    let embedded = higher.map_or(f64::NAN, |d| (&full.k - &d.k).abs().max() / scale);
    let (halving_noise, embedded_noise) = (noise(half), higher.map_or(f64::NAN, noise));
    // The halving's bias order: d + 1 when the next order's fit confirms the
    // model's leading term is caught (embedded), else one lower (at least 1,
    // the frozen model's own), so the halving is extrapolated more cautiously.
    let q = if embedded.is_nan() { order.max(1) } else { order + 1 };
    // The comparisons' differences count in full: discounting them by their own noise (in quadrature) hid
    // a frozen model's O(w/T) bias of 3.9e-2 behind a noisy drift fit (10 % measurement noise, w/T = 1/2).
    // The larger of the two, not their sum: both estimate the same bias. (The sum made clean estimates 5.3×
    // their truth at the median; the one miss seen with the larger alone, a certainty-equivalent gain on a
    // window too short for policy iteration, is now caught by its doubled window, `certainty_alone`.)
    let embedded_part = if embedded.is_nan() { 0.0 } else { embedded };
    let drift_part = (halving / (1.0 - fraction.powi(q as i32))).max(embedded_part);
    let discretization = discretization_of(full);
    // The comparisons' differences are what noise alone would give (within twice their noise): then noise,
    // not drift, is what limits the gain (the advice for drift, a shorter window, would make it worse).
    // (A difference's noise is at least this fit's own standard error: the estimates of se are themselves noisy.)
    let within_noise = |d: f64, noise: f64| d.is_nan() || d <= 2.0 * noise.max(se);
    let noise_like = within_noise(halving, halving_noise) && within_noise(embedded, embedded_noise);
    let limited_by = if discretization > statistical.max(drift_part) {
        Limit::Step
    } else if drift_part > statistical && !noise_like {
        Limit::Drift
    } else if !se.is_finite() || full.condition > EXCITATION_CONDITION {
        // No rows beyond the unknowns leave no scatter to read: too few rows, as weak excitation gives.
        Limit::Excitation
    } else if noise_free {
        // Rows without measurement noise scatter about the fit only by what the model leaves out.
        Limit::Misfit
    } else {
        Limit::Noise
    };
    let total = (SAFETY * (statistical + drift_part + discretization)).max(floor_of(full));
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
        disagreement: 0.0,
        limited_by,
    }
}

/// The step-doubling part of `full`'s estimate, unscaled by [`SAFETY`].
fn discretization_of(full: &GainStats) -> f64 {
    full.discretization.as_ref().map_or(0.0, |d| full.discretization_factor * d.abs().max() / relative(&full.k))
}

/// The first-order bound `‖r‖κ/‖Γ‖` of `full` as its estimate's floor.
fn floor_of(full: &GainStats) -> f64 {
    let bound = full.relative_residual * full.condition;
    if bound.is_nan() {
        ROUNDING_FLOOR
    } else {
        bound.clamp(ROUNDING_FLOOR, FLOOR_CAP)
    }
}

/// What [`estimate`] of `full` is at least, whatever its partner and next-order fits: its own standard
/// error and step-doubling parts, and its floor (the comparisons only add, and a check only raises).
fn estimate_at_least(full: &GainStats) -> f64 {
    let statistical = STATISTICAL_FACTOR * full.std / relative(&full.k);
    (SAFETY * (statistical + discretization_of(full))).max(floor_of(full))
}

/// The drift order of the fits.
fn order(opts: &FitOptions) -> usize {
    opts.order
}

fn solve(rows: &Rows, q: &DMatrix<f64>, r: &DMatrix<f64>, k0: &DMatrix<f64>, opts: &FitOptions) -> Result<PiResult> {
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
    opts: &FitOptions,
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
    opts: &FitOptions,
    known: Option<Result<PiResult>>,
) -> Result<Partner> {
    let mut last = None;
    for (i, (num, den)) in PARTNER_FRACTIONS.into_iter().enumerate() {
        let size = rows.len() * num / den;
        let res = match (i, &known) {
            (0, Some(k)) => k.clone(),
            _ => solve(&rows.prefix(size), q, r, k0, opts),
        };
        match res {
            Ok(pi) => return Ok(Partner { fraction: size as f64 / rows.len() as f64, pi }),
            Err(SprlError::Interrupted) => return Err(SprlError::Interrupted),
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
    opts: &FitOptions,
) -> Result<Learned> {
    Ok(fit_window(rows, q, r, k0, opts)?.swap_remove(0))
}

/// [`learn_window`] and, when the window identifies its pair, the
/// certainty-equivalent gain of the same window with its estimate.
pub fn fit_window(
    rows: &Rows,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k0: &DMatrix<f64>,
    opts: &FitOptions,
) -> Result<Vec<Learned>> {
    let full = solve(rows, q, r, k0, opts)?;
    let shorter = partner(rows, q, r, k0, opts, None)?;
    finish(rows, full, &shorter, q, r, opts)
}

fn finish(
    rows: &Rows,
    full: PiResult,
    half: &Partner,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    opts: &FitOptions,
) -> Result<Vec<Learned>> {
    let window = Window::new(rows);
    // The next drift order on the same window shows a bias the halving may miss.
    let higher = match solve_order(rows, order(opts) + 1, q, r, &full.k, opts) {
        Ok(pi) => Some(pi),
        Err(SprlError::Interrupted) => return Err(SprlError::Interrupted),
        Err(_) => None,
    };
    let stats = |r: &PiResult| GainStats { discretization_factor: rows.refined_factor, ..GainStats::from(r) };
    let d = order(opts);
    let pair = window.frozen_pair(d);
    let ce = certainty(rows, &full.k, q, r, d, None).filter(|(_, e)| sees_bias(e, rows.len(), rows.n, rows.m, d));
    let pi = Learned {
        estimate: estimate(
            &stats(&full),
            &stats(&half.pi),
            half.fraction,
            higher.as_ref().map(stats).as_ref(),
            d,
            rows.noise_free(),
        ),
        rows: rows.len(),
        window: window.length(),
        drift: d > 0,
        pair: pair.clone(),
        method: Method::PolicyIteration,
        pi: full.clone(),
    };
    let mut out = vec![pi];
    if let Some((ce, estimate)) = ce {
        out.push(ce_learned(rows, ce, estimate, d, &full));
    }
    Ok(out)
}

/// A certainty-equivalent fit as a [`Learned`]: its gain, Riccati root, standard
/// errors and pair-regression diagnostics in `pi`, the rest from `like`.
fn ce_learned(
    rows: &Rows,
    ce: super::certainty::CertaintyEquivalent,
    estimate: ErrorEstimate,
    order: usize,
    like: &PiResult,
) -> Learned {
    let window = Window::new(rows);
    let pi = PiResult {
        k: ce.stats.k.clone(),
        p: ce.p,
        k_std_error: ce.se_iid,
        k_std_error_batch: ce.se_batch,
        condition: ce.stats.condition,
        relative_residual: ce.stats.relative_residual,
        k_discretization: ce.stats.discretization,
        ..like.clone()
    };
    Learned {
        pi,
        method: Method::CertaintyEquivalence,
        estimate,
        rows: rows.len(),
        window: window.length(),
        drift: order > 0,
        pair: window.frozen_pair(order),
    }
}

/// `K_i`'s relative distance from `K_j`, and `K_j`'s estimate `e_j` on `K_i`'s scale: when the distance
/// exceeds `e_i` plus that, one of the two estimates does not cover, and `K_i`'s is raised to
/// distance + e_j ([`contradicted`]).
pub(crate) fn distance(ki: &DMatrix<f64>, kj: &DMatrix<f64>, ej: f64) -> (f64, f64) {
    let scale = |k: &DMatrix<f64>| k.abs().max().max(f64::MIN_POSITIVE);
    ((ki - kj).abs().max() / scale(ki), ej * scale(kj) / scale(ki))
}

/// `e` raised to a contradicting fit's bound (its `disagreement` part, and the total when larger).
pub(crate) fn contradicted(e: &mut ErrorEstimate, bound: f64) {
    e.disagreement = e.disagreement.max(bound);
    if bound > e.total {
        e.total = bound;
        e.limited_by = Limit::Disagreement;
    }
}

/// Certainty equivalence alone on a window where policy iteration could not
/// be learned (too few rows for its quadratic unknowns, or rows it cannot fit):
/// the pair regression needs only `(n + m)(d + 1)` of them. `window` is the prefix of `rows` fitted.
///
/// With no policy-iteration sibling to check it, it is confirmed by the CE gain of
/// the window twice as long (when the data have it): a difference beyond both
/// estimates raises its estimate to `|K_w − K_2w| + e_2w`, and a longer window
/// with no CE gain at all refuses it (a 0.32 s window's pair, near-singular in the
/// same direction as its half, gave K 101 % off with an estimate of 9.9e-3; its
/// doubled window's estimate was above 0.1). Kept only when its estimate is then at
/// most [`ALONE_LIMIT`], the reach of its first-order propagation.
///
/// `doubled` holds the previous window's doubled fit, keyed by its rows: the window's own when the sizes
/// double; it is left holding this window's doubled fit for the next.
#[allow(clippy::too_many_arguments)]
fn certainty_alone(
    rows: &Rows,
    window: &Rows,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k0: &DMatrix<f64>,
    order: usize,
    doubled: &mut Option<(usize, Certain)>,
) -> Result<Learned> {
    let size = window.len();
    let known = doubled.take().filter(|(rows, _)| *rows == size).map(|(_, fit)| fit);
    let (ce, mut estimate) = match known {
        Some(fit) => fit,
        None => certainty(window, k0, q, r, order, None).ok_or_else(|| certainty_failure(window, q, r, order))?,
    };
    if !sees_bias(&estimate, size, rows.n, rows.m, order) {
        let needed = next_order_unknowns(rows.n, rows.m, order);
        return Err(invalid(
            "window",
            format!(
                "certainty equivalence alone: the window's {} rows are too few for its error estimate to see \
                 the model's bias (the next drift order, {needed} unknowns, could not be fitted, and the halving \
                 alone needs {} rows); use a longer window",
                window.len(),
                2 * HALVING_SEES_BIAS * needed
            ),
        ));
    }
    let longer = (2 * size).min(rows.len());
    if longer > window.len() {
        let longer_rows = rows.pair_prefix(longer);
        let (other, other_estimate) = certainty(&longer_rows, k0, q, r, order, Some((size, &ce.stats)))
            .ok_or_else(|| certainty_failure(&longer_rows, q, r, order))?;
        let (d, e_other) = distance(&ce.stats.k, &other.stats.k, other_estimate.total);
        if d > estimate.total + e_other {
            contradicted(&mut estimate, d + e_other);
        }
        *doubled = Some((longer_rows.len(), (other, other_estimate)));
    }
    if estimate.total.is_nan() || estimate.total > ALONE_LIMIT {
        let length = Window::new(window).length();
        return Err(SprlError::Accuracy { estimate, max_error: ALONE_LIMIT, window: length });
    }
    let rows = window;
    let (m, n) = k0.shape();
    let like = PiResult {
        k: ce.stats.k.clone(),
        p: ce.p.clone(),
        iterations: 0,
        history: Vec::new(),
        rank: (n + m) * (order + 1),
        condition: f64::NAN,
        effective_tol: 0.0,
        k_std_error: DMatrix::zeros(m, n),
        k_std_error_batch: DMatrix::zeros(m, n),
        relative_residual: f64::NAN,
        rows: rows.len(),
        unknowns: (n + m) * (order + 1),
        excitation_sv: Vec::new(),
        k_discretization: None,
    };
    Ok(ce_learned(rows, ce, estimate, order, &like))
}

/// A window's certainty-equivalent fit and its estimate, as [`certainty`] returns them.
type Certain = (super::certainty::CertaintyEquivalent, ErrorEstimate);

/// Whether a certainty-equivalent estimate of `rows` at drift `order` sees the model's bias: it has the
/// next drift order's comparison, or the window is long enough for its halving to (each half holds
/// [`HALVING_SEES_BIAS`] times the next order's unknowns, so where that order is not identified it is the
/// drift model's identifiability, not the window's length). On a few rows both halves share the bias: a
/// 3-row window of the paper example gave K 2.7e-4 off with an estimate of 1.2e-5. On 432-1 200 rows of
/// COMPleib's AC7, AC8 and ROC2 (nearly defective loop modes, three within 0.004-0.009) the linear drift
/// is not identified; their halving-only estimates cover (AC8: 1.1e-6 against 9.6e-6). (Policy
/// iteration's next order needs twice its unknowns, so its estimate makes do with the halving,
/// extrapolated more cautiously.)
fn sees_bias(estimate: &ErrorEstimate, rows: usize, n: usize, m: usize, order: usize) -> bool {
    !estimate.embedded.is_nan() || rows >= 2 * HALVING_SEES_BIAS * next_order_unknowns(n, m, order)
}

/// The unknowns of a certainty-equivalent fit's next drift order: (n + m)(d + 2).
fn next_order_unknowns(n: usize, m: usize, order: usize) -> usize {
    (n + m) * (order + 2)
}

/// Rows per unknown of the next drift order in each half of a window whose halving alone may see the
/// model's bias.
const HALVING_SEES_BIAS: usize = 4;

/// Why certainty equivalence could not fit `rows`: the pair's regressor is short
/// (its rank and the combination never moved), the fitted pair has no stabilizing
/// root, or no shorter part of the window, which its estimate needs, fits the pair.
fn certainty_failure(rows: &Rows, q: &DMatrix<f64>, r: &DMatrix<f64>, order: usize) -> SprlError {
    let root = super::policy::pair_root(rows, q, r, order, |detail| {
        format!(
            "certainty equivalence: the window's estimated frozen pair has no stabilizing Riccati root \
             ({detail}); excite the plant better or use a longer window"
        )
    });
    if let Err(e @ (SprlError::RankDeficient { .. } | SprlError::Divergence { .. })) = root {
        return e;
    }
    let (num, den) = PARTNER_FRACTIONS[0];
    match super::policy::estimated_pair(&rows.pair_prefix(rows.len() * num / den), order) {
        Err(e) => e,
        Ok(_) => SprlError::Divergence {
            iteration: 0,
            reason: "certainty equivalence: no shorter part of the window fits a pair with a stabilizing root, \
                     and the gain's error estimate needs one; use a longer window"
                .into(),
        },
    }
}

/// The certainty-equivalent gain of the window with its estimate, built as
/// policy iteration's: a shorter part of the window and the next drift order.
/// `half` is the CE fit of the window's first half (its rows and stats) when it is at hand.
fn certainty(
    rows: &Rows,
    k_start: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    order: usize,
    half: Option<(usize, &GainStats)>,
) -> Option<(super::certainty::CertaintyEquivalent, ErrorEstimate)> {
    use super::certainty::{certainty_equivalent, certainty_equivalent_on};
    // The fit and its next order's comparison share one factorization of the window (and of its refined
    // twin's).
    let window = Window::nested(rows, order + 1);
    let refined = rows.refined.as_deref().map(|fine| Window::nested(fine, order + 1));
    let ce = certainty_equivalent_on(&window, refined.as_ref(), q, r, k_start, order)?;
    // Its own shorter window: the pair regression has fewer unknowns than policy
    // iteration, so it often fits the half that policy iteration cannot. A half already fitted (the
    // window before a doubled one) is not fitted again.
    let (num, den) = PARTNER_FRACTIONS[0];
    let known = half.filter(|(size, _)| *size == rows.len() * num / den).map(|(size, h)| (size, h.clone()));
    let (size, ce_half) = known.or_else(|| {
        PARTNER_FRACTIONS.iter().find_map(|&(num, den)| {
            let size = rows.len() * num / den;
            certainty_equivalent(&rows.pair_prefix(size), q, r, &ce.stats.k, order).map(|h| (size, h.stats))
        })
    })?;
    let fraction = size as f64 / rows.len() as f64;
    let ce_higher = certainty_equivalent_on(&window, refined.as_ref(), q, r, &ce.stats.k, order + 1);
    let est = estimate(&ce.stats, &ce_half, fraction, ce_higher.as_ref().map(|h| &h.stats), order, rows.noise_free());
    Some((ce, est))
}

/// The window sizes of the automatic window: `min_rows · 2^j` up to
/// `max_rows`, and `max_rows` itself (all the data).
pub fn auto_sizes(min_rows: usize, max_rows: usize) -> Result<Vec<usize>> {
    if min_rows < 2 || min_rows > max_rows {
        return Err(invalid(
            "window",
            format!("the automatic window needs 2 <= min_rows <= max_rows, got {min_rows} and {max_rows}"),
        ));
    }
    let mut sizes = vec![min_rows];
    while sizes[sizes.len() - 1] * 2 <= max_rows {
        sizes.push(sizes[sizes.len() - 1] * 2);
    }
    if sizes[sizes.len() - 1] < max_rows {
        sizes.push(max_rows); // all the data, too
    }
    Ok(sizes)
}

/// Learns from the prefixes of `rows` of the given sizes (ascending), each
/// with its estimate: longer windows average out row-to-row errors, until
/// the plant's drift across them makes the estimate rise again (the paper's
/// Algorithm 1 grows its data window the same way, but stops at the rank
/// condition). A window's halving partner is the previous one when the
/// sizes double. Windows of fewer than `pi_rows` rows, too few for policy
/// iteration's estimate, are fitted by certainty equivalence alone, and so are
/// the windows after policy iteration trails hopelessly
/// ([`FitOptions::pi_hopeless`]). After each window, `settled` is shown the
/// previous window's fits and its own; when it answers true, no longer window
/// is fitted. Returns every fit and every trial (with its failure).
#[allow(clippy::too_many_arguments)]
pub fn fit_windows(
    rows: &Rows,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k0: &DMatrix<f64>,
    opts: &FitOptions,
    sizes: &[usize],
    pi_rows: usize,
    settled: &mut dyn FnMut(&[Learned], &[Learned]) -> bool,
) -> Result<(Vec<Learned>, Vec<Trial>)> {
    let mut previous: Option<(usize, Result<PiResult>)> = None;
    // Certainty equivalence alone fits each window's doubled window, the next window when the sizes double.
    let mut doubled: Option<(usize, Certain)> = None;
    let (mut fits, mut trials): (Vec<Learned>, Vec<Trial>) = (Vec::new(), Vec::new());
    // Where the last window's fits start, and the one's before it.
    let (mut before, mut last) = (0, 0);
    // Policy iteration's windows fitted, its latest estimate, and the best certainty-equivalent one; and
    // whether PI's own fit on a window already trailed hopelessly.
    let (mut pi_windows, mut pi_latest, mut ce_best) = (0usize, f64::INFINITY, opts.pi_bar);
    let mut pi_dropped = false;
    for (i, &size) in sizes.iter().enumerate() {
        if fits.len() > last && settled(&fits[before..last], &fits[last..]) {
            break;
        }
        for l in &fits[last..] {
            match l.method {
                Method::PolicyIteration => (pi_windows, pi_latest) = (pi_windows + 1, l.estimate.total),
                Method::CertaintyEquivalence => ce_best = ce_best.min(l.estimate.total),
            }
        }
        (before, last) = (last, fits.len());
        let needed = if pi_windows >= 2 { opts.pi_hopeless } else { PI_FIRST_GAIN * opts.pi_hopeless };
        let hopeless = pi_dropped || (pi_windows >= 1 && pi_latest > needed * ce_best);
        let fits_pi = size.min(rows.len()) >= pi_rows && !hopeless;
        // A window certainty equivalence alone fits needs only the pair's part of the rows.
        let window = if fits_pi { rows.prefix(size) } else { rows.pair_prefix(size) };
        let mut current = fits_pi.then(|| solve(&window, q, r, k0, opts));
        if matches!(current, Some(Err(SprlError::Interrupted))) {
            return Err(SprlError::Interrupted);
        }
        // PI's own fit on the window trails hopelessly already: its estimate, to which the partner and
        // next-order fits only add, is at least that fit's part, so neither is made (at n = 20, 5 280 rows,
        // the next order's 990 unknowns were 1.5 s of a 4.7 s search) and the window is CE's alone.
        // On the last window it cannot be chosen unless that part is within PI_LAST_MARGIN of CE's best.
        let last_window = i + 1 == sizes.len() && opts.pi_hopeless.is_finite();
        if let Some(Ok(full)) = &current {
            let stats = GainStats { discretization_factor: window.refined_factor, ..GainStats::from(full) };
            let needed = if last_window { needed.min(PI_LAST_MARGIN) } else { needed };
            if estimate_at_least(&stats) > needed * ce_best {
                (pi_dropped, current) = (true, None);
            }
        }
        let Some(current) = current else {
            let ce = certainty_alone(rows, &window, q, r, k0, opts.order, &mut doubled);
            trials.push(Trial {
                rows: window.len(),
                window: Window::new(&window).length(),
                drift: opts.order > 0,
                method: Method::CertaintyEquivalence,
                outcome: ce.as_ref().map(|l| l.estimate).map_err(Clone::clone),
            });
            fits.extend(ce);
            crate::interrupt::poll()?;
            continue;
        };
        // The previous window is this one's half when the sizes double.
        let known = previous.take().filter(|(s, _)| *s == size / 2).map(|(_, res)| res);
        let length = Window::new(&window).length();
        let trial =
            |method, outcome| Trial { rows: window.len(), window: length, drift: opts.order > 0, method, outcome };
        let outcome = match &current {
            Ok(full) => partner(&window, q, r, k0, opts, known)
                .and_then(|half| finish(&window, full.clone(), &half, q, r, opts)),
            Err(e) => Err(e.clone()),
        };
        match outcome {
            Ok(learned) => {
                trials.extend(learned.iter().map(|l| trial(l.method, Ok(l.estimate))));
                fits.extend(learned);
            }
            Err(SprlError::Interrupted) => return Err(SprlError::Interrupted),
            Err(e) => {
                trials.push(trial(Method::PolicyIteration, Err(e)));
                let ce = certainty_alone(rows, &window, q, r, k0, opts.order, &mut doubled);
                trials.push(trial(Method::CertaintyEquivalence, ce.as_ref().map(|l| l.estimate).map_err(Clone::clone)));
                fits.extend(ce);
            }
        }
        crate::interrupt::poll()?;
        previous = Some((size, current));
    }
    Ok((fits, trials))
}

/// Singular values of the excitation matrix below this many times the fit's
/// relative residual are indistinguishable from the data's own errors.
pub const RANK_NOISE_FACTOR: f64 = 10.0;

/// `learned` if its estimated error is within `opts.max_error`. Otherwise,
/// when weak excitation limited it and the excitation matrix is rank
/// deficient at `rank_rtol` (Assumption 3 fails in the data themselves), the
/// `RankDeficient` error; else an `Accuracy` error naming what limited it and
/// what to change. Directions weaker than the fit's own residual, but not
/// missing, are an accuracy failure: on a drifting plant that residual is the
/// drift, and the remedy a shorter window, not more rows (a tolerance raised to
/// the residual reported rank 0 of 20 from 6000 rows).
pub fn accept(learned: Learned, max_error: f64, rank_rtol: f64) -> Result<Learned> {
    let e = learned.estimate;
    if e.total <= max_error {
        return Ok(learned);
    }
    if e.limited_by == Limit::Excitation {
        let sv = &learned.pi.excitation_sv;
        let top = sv.first().copied().unwrap_or(0.0);
        let rank = sv.iter().filter(|&&s| s > rank_rtol * top).count();
        if rank < sv.len() {
            return Err(SprlError::RankDeficient {
                rank,
                needed: sv.len(),
                rows: learned.rows,
                rtol: rank_rtol,
                regressor: crate::error::Regressor::PolicyIteration,
                unexcited: None,
            });
        }
    }
    Err(SprlError::Accuracy { estimate: e, max_error, window: learned.window })
}
