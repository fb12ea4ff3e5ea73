//! The learning policy: which drift models and windows are fitted, the
//! checks every learned gain passes, and which fit is returned.
//!
//! For each drift model (the frozen pair and a linear drift, or one of them)
//! the windows are fitted with their estimates (`accuracy.rs`), from a K0 that
//! is given or designed from the data's frozen pair (the Riccati root of the
//! estimated pair, `riccati::care`). Then:
//!
//! * **stability**: a fit whose gain does not make its window's estimated loop
//!   `Â − B̂K` Hurwitz is refused (policy iteration from a K0 that does not
//!   stabilize converges, when it converges, to a root that does not either;
//!   a given K0 is checked the same way before it is used);
//! * **consistency**: a fit of the frozen model is checked against the drift
//!   model's fits of the same data, as the next drift order checks a fit's
//!   bias on its own window (the embedded pair): when they disagree by more
//!   than the sum of their estimates, the frozen fit's estimate is wrong or the
//!   truth lies within `e_j` of the drift fit, so it is raised to
//!   `|K_i − K_j| + e_j`. Fits whose estimates cover their truth never
//!   trigger it. Policy iteration and certainty equivalence on the same rows
//!   check each other the same way, and a PI gain farther from the CE gain than
//!   its own estimate counts as contradicted (CE's regression is linear in the
//!   noise, PI's quadratic). This is what catches a frozen fit on a window too short for
//!   the embedded pair, whose drift the regressor absorbs and whose halving
//!   partner is biased alike (issue 25: K_b 103 % off with an estimate of
//!   0.7 %, on a weakly controllable reversed pair);
//! * **choice**: among the fits within `max_error` (else all), the one with
//!   the smallest estimate; with `Drift::Auto` the drift model unless the
//!   frozen one's estimate is below [`FROZEN_PREFERENCE`] of it.
use super::accuracy::{
    accept, auto_sizes, contradicted, distance, fit_windows, FitOptions, Learned, Method, Trial, PI_HOPELESS,
    ROUNDING_FLOOR,
};
use super::excitation::rank_of;
use super::normalize_columns;
use super::policy_iteration::PiOptions;
use super::window::Window;
use crate::error::{invalid, Result, SprlError};
use crate::explore::Rows;
use crate::linalg::unknowns;
use crate::riccati::{care, max_real_part};
use faer::Mat;
use nalgebra::DMatrix;

/// What the regression models of the plant across a window.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Drift {
    /// The frozen pair (A, B).
    Frozen,
    /// A linear drift `A(s) = A_0 + s A_1`, `B(s) = B_0 + s B_1`.
    Linear,
    /// Both, the drift model kept unless the frozen one is clearly better.
    Auto,
}

impl Drift {
    /// The drift orders fitted.
    fn orders(self) -> &'static [usize] {
        match self {
            Drift::Frozen => &[0],
            Drift::Linear => &[1],
            Drift::Auto => &[1, 0],
        }
    }
}

/// How long the data window is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WindowChoice {
    /// The first `length` time units of the rows.
    Fixed(f64),
    /// Windows of `row_margin` × the unknowns (in each half) doubled up to
    /// `max` time units (all the rows when `None`), and `max` itself.
    Auto { max: Option<f64> },
}

/// Which gain is returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GainChoice {
    /// Policy iteration's (the paper's).
    Pi,
    /// The certainty-equivalent gain of the same rows.
    Ce,
    /// The one with the smaller estimate.
    Auto,
}

impl GainChoice {
    fn allows(self, method: Method) -> bool {
        match self {
            GainChoice::Pi => method == Method::PolicyIteration,
            GainChoice::Ce => method == Method::CertaintyEquivalence,
            GainChoice::Auto => true,
        }
    }
}

/// Options of [`learn_regulator`], with their defaults in one place.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnOptions {
    pub pi: PiOptions,
    pub drift: Drift,
    /// Which estimator's gain is returned (both are computed: each checks the other).
    pub gain: GainChoice,
    pub window: WindowChoice,
    /// The largest acceptable estimated relative gain error (`inf` accepts any).
    pub max_error: f64,
    /// The shortest automatic window has this many rows per unknown, in each half.
    pub row_margin: f64,
}

/// Default bound on the estimated relative gain error.
pub const DEFAULT_MAX_ERROR: f64 = 1e-2;

/// `Drift::Auto` keeps the frozen model only when its estimate is below this
/// fraction of the drift model's: picking the smaller of two estimates favours
/// an underestimate, and the drift model is the one whose bias is smaller.
pub const FROZEN_PREFERENCE: f64 = 0.25;

impl Default for LearnOptions {
    fn default() -> Self {
        LearnOptions {
            pi: PiOptions::default(),
            drift: Drift::Auto,
            gain: GainChoice::Auto,
            window: WindowChoice::Auto { max: None },
            max_error: DEFAULT_MAX_ERROR,
            row_margin: 2.0,
        }
    }
}

impl LearnOptions {
    /// Every field in range, or `InvalidArgument` naming the first that is not.
    pub fn validate(&self) -> Result<()> {
        self.pi.validate()?;
        if self.max_error.is_nan() || self.max_error <= 0.0 {
            return Err(invalid("max_error", format!("must be > 0 (inf accepts any gain), got {}", self.max_error)));
        }
        if !(self.row_margin.is_finite() && self.row_margin >= 1.0) {
            return Err(invalid("row_margin", format!("must be >= 1 (rows per unknown), got {}", self.row_margin)));
        }
        let length = match self.window {
            WindowChoice::Fixed(w) => Some(("window", w)),
            WindowChoice::Auto { max } => max.map(|w| ("max_window", w)),
        };
        if let Some((what, w)) = length {
            crate::error::check_positive(what, w)?;
        }
        Ok(())
    }
}

/// Where the first policy's gain came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GainSource {
    Given,
    Data,
}

impl GainSource {
    pub fn name(self) -> &'static str {
        match self {
            GainSource::Given => "given",
            GainSource::Data => "data",
        }
    }
}

/// A learned regulator: the fit returned, every window and model tried, and
/// the first policy of the returned fit's model.
#[derive(Debug, Clone)]
pub struct Learning {
    pub best: Learned,
    /// The estimates of both methods on the returned fit's window and model.
    pub alternatives: Vec<(Method, super::ErrorEstimate)>,
    pub trials: Vec<Trial>,
    pub initial_gain: DMatrix<f64>,
    pub initial_gain_source: GainSource,
    /// The pair and its drift rates at the endpoint, with bounds, on the window
    /// best for the rates (`None` when no window identifies a quadratic drift).
    pub rates: Option<super::PairRates>,
}

/// A candidate fit, the first policy of its model and where that came from.
type Fit = (Learned, DMatrix<f64>, GainSource);

/// Learning's own peak memory beyond the rows it is given, in bytes of its longest window's rows
/// ([`Rows::bytes`], the twin included) where policy iteration may be fitted: PI's windows and partners,
/// their drift blocks and PI's regressor (CE's windows copy the pair's part alone). Measured up to 2.2
/// (n = 30, the auto window), and against the process's peak by `tests/test_resources.py`. Where PI is
/// not fitted, in bytes of the window's pair part and its regressions' `[Z ΔX]` (a peak of 0.52 of the
/// budget at n = 30, 4 000 rows).
pub const LEARNING_PEAK: f64 = 3.0;

/// The number of rows whose end lies within `length` of the rows' origin
/// (the endpoint): the one rule for "rows in a window" (the rows' own times,
/// so a record whose length is one row short is not rounded up).
pub fn rows_within(rows: &Rows, length: f64) -> usize {
    let t0 = rows.origin;
    let tol = 1e-9 * length.abs().max(f64::MIN_POSITIVE);
    rows.t.iter().skip(1).take_while(|&&t| t - t0 <= length + tol).count()
}

/// Learns a regulator from `rows` (in the regulator's own time, starting at
/// its endpoint): every drift model and window of `opts`, checked and
/// chosen as the module docs say, then accepted by `max_error`.
pub fn learn_regulator(
    rows: &Rows,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    k0: Option<&DMatrix<f64>>,
    opts: &LearnOptions,
) -> Result<Learning> {
    opts.validate()?;
    check_signal(rows)?;
    let max_rows = match opts.window {
        WindowChoice::Fixed(length) => {
            let have = rows_within(rows, length);
            let span = rows.t.last().copied().unwrap_or(rows.origin) - rows.origin;
            // A window up to one row longer than the data takes them all: rows from noisy samples lose half
            // a ramp at each end of the record (a 5 s episode has 499 rows of 0.01 s).
            let row = span / rows.len().max(1) as f64;
            if length > span + 1.5 * row || have == 0 {
                return Err(invalid(
                    "window",
                    format!(
                        "window = {length} is longer than the data ({} rows over {span:.6}); use a shorter window \
                         (or 'auto')",
                        rows.len()
                    ),
                ));
            }
            have
        }
        WindowChoice::Auto { max } => max.map_or(rows.len(), |w| rows_within(rows, w).min(rows.len())),
    };
    // What learning holds beyond the rows it is given, before any of it is made: the window's copy (when
    // shorter than the rows) and its own peak, of the pair's part alone where PI is not fitted (CE's
    // windows copy that part only).
    let copy = if max_rows < rows.len() { rows.bytes_of(max_rows) } else { 0.0 };
    let windows = if rows.has_quadratic() && fits_policy_iteration(rows.n, rows.m, max_rows, opts) {
        rows.bytes_of(max_rows)
    } else {
        // With the pair regressions' [Z ΔX] of the next drift order, the window's and its twin's: at
        // n = 30 they are as large as the rows' pair part, and the peak was 1.03 times a budget without them.
        let (n, m) = (rows.n, rows.m);
        let cols = (crate::explore::MAX_DRIFT_ORDER + 1) * (n + m) + n;
        rows.pair_bytes_of(max_rows) + (2 * max_rows.min(rows.len()) * cols) as f64 * 8.0
    };
    crate::memory::check_headroom(
        copy + LEARNING_PEAK * windows,
        "learning from these rows",
        "use a shorter max_window or a longer interval, or free memory",
    )?;
    let data = rows.prefix(max_rows);
    let (n, m) = (rows.n, rows.m);
    let quadratic = rows.has_quadratic();
    if !quadratic && opts.gain == GainChoice::Pi {
        return Err(invalid(
            "gain",
            "these rows carry the pair's moments alone (an episode explored for certainty equivalence, where \
             policy iteration cannot be fitted), so gain = 'pi' cannot be learned from them; explore with \
             sprl.explore and learn with gain = 'pi'",
        ));
    }
    let (mut fits, mut trials): (Vec<Fit>, Vec<Trial>) = (Vec::new(), Vec::new());
    let mut failures: Vec<(usize, SprlError)> = Vec::new();
    for &order in opts.drift.orders() {
        if order == 0 && drift_settles(&fits, opts) {
            // The frozen model could not be chosen (`choose`): skip its windows (issue 21).
            continue;
        }
        // Certainty equivalence may stand in for a hopeless policy iteration unless PI's gain is asked for.
        let pi_hopeless = if opts.gain == GainChoice::Pi { f64::INFINITY } else { PI_HOPELESS };
        // A frozen fit is chosen only below FROZEN_PREFERENCE of the drift model's best (`choose`).
        let drift_best = fits
            .iter()
            .filter(|(l, _, _)| l.drift && opts.gain.allows(l.method) && l.estimate.total <= opts.max_error)
            .map(|(l, _, _)| l.estimate.total)
            .fold(f64::INFINITY, f64::min);
        let pi_bar =
            if order == 0 && opts.drift == Drift::Auto { FROZEN_PREFERENCE * drift_best } else { f64::INFINITY };
        let fit = FitOptions { pi: opts.pi, order, pi_hopeless, pi_bar };
        // Policy iteration's doubling windows from the shortest its unknowns fit in (row_margin rows each,
        // in each half), and below it the windows certainty equivalence alone can fit ((n + m)(d + 2)
        // unknowns for its next-order comparison): short windows suit a drifting plant.
        // Rows of the pair's moments alone (an episode explored for CE alone) fit no PI.
        let pi_fits = |first: usize| if quadratic { first } else { usize::MAX };
        let (sizes, pi_rows) = match opts.window {
            WindowChoice::Fixed(_) => (vec![max_rows], pi_fits(0)),
            WindowChoice::Auto { .. } => {
                let ce_rows = (2.0 * opts.row_margin * ((n + m) * (2 + order)) as f64).ceil() as usize;
                let first = pi_first_window(n, m, order, opts);
                let pi_rows = first.min(max_rows).max(2);
                let mut sizes: Vec<usize> =
                    std::iter::successors(Some(ce_rows.max(2)), |s| Some(s * 2)).take_while(|&s| s < pi_rows).collect();
                sizes.extend(auto_sizes(pi_rows, max_rows.max(2))?);
                let fitted = pi_fitted(first, max_rows, opts);
                (sizes, if fitted { pi_fits(pi_rows) } else { usize::MAX })
            }
        };
        let start = match k0 {
            Some(k) => check_given_gain(&data, k, order).map(|()| (k.clone(), GainSource::Given)),
            None => derive_gain(&data, &sizes, q, r, order).map(|k| (k, GainSource::Data)),
        };
        let (k_start, source) = match start {
            Ok(s) => s,
            Err(SprlError::Interrupted) => return Err(SprlError::Interrupted),
            Err(e) => {
                failures.push((order, e));
                continue;
            }
        };
        let noisy = data.instruments.is_some();
        let mut settles = |before: &[Learned], latest: &[Learned]| settled(&fits, before, latest, opts, noisy);
        let (found, tried) = fit_windows(&data, q, r, &k_start, &fit, &sizes, pi_rows, &mut settles)?;
        let before = trials.len();
        trials.extend(tried);
        let mut kept = 0;
        for learned in found {
            match check_stable(&learned) {
                Ok(()) => {
                    fits.push((learned, k_start.clone(), source));
                    kept += 1;
                }
                Err(e) => {
                    // Mark the trial refused by the check.
                    let tried =
                        trials[before..].iter_mut().find(|t| t.rows == learned.rows && t.method == learned.method);
                    if let Some(t) = tried {
                        t.outcome = Err(e.clone());
                    }
                    failures.push((order, e));
                }
            }
        }
        if kept == 0 {
            if let Some(e) = failure_of(&trials[before..], opts.gain) {
                failures.push((order, e));
            }
        }
    }
    if fits.is_empty() {
        // The frozen model's failure when both were tried: it needs the fewest rows.
        let e = failures
            .iter()
            .rev()
            .find(|(order, _)| *order == 0)
            .or(failures.last())
            .map(|(_, e)| e.clone())
            .unwrap_or_else(|| invalid("window", "no window could be fitted"));
        return Err(e);
    }
    reconcile(&mut fits, data.instruments.is_some());
    // The trials report the estimates the choice saw.
    for (l, _, _) in &fits {
        let same = |t: &&mut Trial| t.rows == l.rows && t.drift == l.drift && t.method == l.method;
        if let Some(t) = trials.iter_mut().find(|t| same(t) && t.outcome.is_ok()) {
            t.outcome = Ok(l.estimate);
        }
    }
    let Some(chosen) = choose(&fits, opts) else {
        // Why the chosen estimator could not fit: its last window's failure.
        let failed = failure_of(&trials, opts.gain);
        return Err(failed.unwrap_or_else(|| {
            invalid(
                "gain",
                "no fit of the chosen estimator could be made (certainty equivalence needs a window that fits the \
                 next drift order, (n + m)(d + 2) unknowns); use a longer window or gain = 'auto'",
            )
        }));
    };
    let (rows_used, drift_used) = (fits[chosen].0.rows, fits[chosen].0.drift);
    let alternatives = fits
        .iter()
        .filter(|(l, _, _)| l.rows == rows_used && l.drift == drift_used)
        .map(|(l, _, _)| (l.method, l.estimate))
        .collect();
    let (best, initial_gain, initial_gain_source) = fits.swap_remove(chosen);
    let best = accept(best, opts.max_error, opts.pi.rank_rtol)?;
    crate::interrupt::poll()?;
    let rates = super::pair_rates(&data);
    Ok(Learning { best, alternatives, trials, initial_gain, initial_gain_source, rates })
}

/// The shortest window policy iteration is fitted on at drift `order` in the automatic search: `row_margin`
/// rows per unknown in each half.
fn pi_first_window(n: usize, m: usize, order: usize, opts: &LearnOptions) -> usize {
    (2.0 * opts.row_margin * (unknowns(n, m) * (1 + order)) as f64).ceil() as usize
}

/// Whether the automatic search fits policy iteration, whose first window is `first` rows, on `max_rows`.
/// Data too short for PI's row margin (n = 50: 15 400 rows for its 3 850 unknowns, against 10 000) leave
/// it barely identified, at the cost of a minute's fit: CE alone, unless PI is asked for. So do data
/// without one doubling beyond the margin: on its first window PI trailed CE by 1e7–5e8 (n = 5–20) and
/// gained at most 1 860× in a doubling ([`super::accuracy::PI_FIRST_GAIN`]), so with no window twice the
/// first it cannot be chosen (n = 50, frozen: 7 700 rows for 1 925 unknowns, of 10 000, was 45 s of a
/// 61 s run, and diverged).
fn pi_fitted(first: usize, max_rows: usize, opts: &LearnOptions) -> bool {
    2 * first <= max_rows || opts.gain == GainChoice::Pi
}

/// Whether learning with `opts` from at most `max_rows` rows of an n-state, m-input plant may fit policy
/// iteration, so that the rows must carry its quadratic moments: where it cannot, an episode of the
/// pair's moments alone ([`crate::explore::Moments::Pair`]) learns the same (n = 50: 2.3 GB of rows
/// not made).
pub fn fits_policy_iteration(n: usize, m: usize, max_rows: usize, opts: &LearnOptions) -> bool {
    match opts.window {
        WindowChoice::Fixed(_) => true,
        WindowChoice::Auto { .. } => {
            opts.drift.orders().iter().any(|&order| pi_fitted(pi_first_window(n, m, order, opts), max_rows, opts))
        }
    }
}

/// Rows whose measurement noise is at least their signal in some product `x_i x_j` (the least-squares bias
/// predicted from the noise is unbounded, [`crate::explore::SampledBy::ls_bias`]) identify nothing, and no
/// estimate of them is evidence: at 1e4 times the paper example's state a 16-row fit gave K = −1.0 (true
/// 0.414) with an estimate of 5.7e-3, each fit's first-order error propagation being blind to it.
fn check_signal(rows: &Rows) -> Result<()> {
    let Some(s) = rows.sampled.as_ref().filter(|s| !s.ls_bias.is_finite()) else { return Ok(()) };
    let sigma = s.noise.iter().copied().fold(0.0f64, f64::max);
    Err(SprlError::Assumption {
        what: "measurement noise".into(),
        detail: format!(
            "the rows' estimated noise (σ up to {sigma:.3e}) is at least their signal: some product x_i x_j \
             changes over a row by no more than its noise, so no estimator can identify the plant from them; \
             excite the plant more (a larger exploration amplitude), use a longer interval, or measure with \
             less noise"
        ),
    })
}

/// Why the `gain` chosen could not be had: the last failure of its own estimator's trials (policy
/// iteration's for `"auto"`, which a certainty-equivalent fit alone only backs up), else the last of any.
fn failure_of(trials: &[Trial], gain: GainChoice) -> Option<SprlError> {
    let own = if gain == GainChoice::Ce { Method::CertaintyEquivalence } else { Method::PolicyIteration };
    let last = |own_only: bool| {
        trials.iter().rev().filter(|t| !own_only || t.method == own).find_map(|t| t.outcome.clone().err())
    };
    last(true).or_else(|| last(false))
}

/// The estimated pair of `rows` at `order`, or `RankDeficient` with the
/// regressor's rank when the data do not identify it.
pub(super) fn estimated_pair(rows: &Rows, order: usize) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    Window::new(rows).frozen_pair(order).ok_or_else(|| {
        let (n, m) = (rows.n, rows.m);
        let mut z = Mat::<f64>::from_fn(rows.len(), n + m, |row, c| {
            if c < n {
                rows.ix[row * n + c]
            } else {
                rows.iu[row * m + (c - n)]
            }
        });
        let scales = normalize_columns(&mut z);
        // The small triangle has z's singular values and right singular vectors.
        let r = if z.nrows() > z.ncols() { z.qr().thin_R().to_owned() } else { z };
        crate::simd::clear_upper_state();
        // The rank of [∫x, ∫u]; when it is full, the drift columns are what is missing.
        let rank = rank_of(r.as_ref(), 1e-12).map(|(k, _)| k).unwrap_or(0);
        let needed = if rank < n + m { n + m } else { (n + m) * (order + 1) };
        let unexcited = if rank < n + m { null_direction(r, &scales, n) } else { None };
        SprlError::RankDeficient {
            rank,
            needed,
            rows: rows.len(),
            rtol: 1e-12,
            regressor: crate::error::Regressor::Pair,
            unexcited,
        }
    })
}

/// The combination `(w, v)` of the raw columns `[∫x, ∫u]` that the column-scaled
/// regressor (scales `scales`, triangle or rows `r`) maps closest to zero: its last
/// right singular vector, unscaled, largest entry 1 (what the rows never move,
/// named in the error).
fn null_direction(r: Mat<f64>, scales: &[f64], n: usize) -> Option<(Vec<f64>, Vec<f64>)> {
    let cols = r.ncols();
    let svd = r.svd();
    crate::simd::clear_upper_state();
    let v = svd.ok()?.V().col(cols - 1).to_owned();
    let raw: Vec<f64> = (0..cols).map(|c| v[c] / scales[c]).collect();
    let top = raw.iter().copied().fold(0.0f64, |a, b| if b.abs() > a.abs() { b } else { a });
    if !(top.is_finite() && top != 0.0) {
        return None;
    }
    let unit: Vec<f64> = raw.iter().map(|c| c / top).collect();
    Some((unit[..n].to_vec(), unit[n..].to_vec()))
}

/// K0 from the data: the stabilizing root of the estimated pair's Riccati
/// equation (after the rank test, which names a shortfall of excitation), from
/// all of `rows` or else the longest of the window `sizes` that has one.
fn derive_gain(rows: &Rows, sizes: &[usize], q: &DMatrix<f64>, r: &DMatrix<f64>, order: usize) -> Result<DMatrix<f64>> {
    // All the rows first, then ever shorter windows: on a drifting plant the whole record's frozen
    // pair is a smear of the plant over its span, which need not be stabilizable.
    let mut first = None;
    for &size in std::iter::once(&rows.len()).chain(sizes.iter().rev().filter(|&&s| s < rows.len())) {
        match derive_gain_from(&rows.pair_prefix(size), q, r, order) {
            Ok(k) => return Ok(k),
            Err(SprlError::Interrupted) => return Err(SprlError::Interrupted),
            Err(e) => {
                first.get_or_insert(e);
            }
        }
    }
    Err(first.unwrap_or_else(|| invalid("window", "no window could be fitted")))
}

/// The stabilizing root of `rows`' estimated pair.
fn derive_gain_from(rows: &Rows, q: &DMatrix<f64>, r: &DMatrix<f64>, order: usize) -> Result<DMatrix<f64>> {
    // Only the pair's regressor [∫x, ∫u] must have full rank here: policy iteration's quadratic one is
    // tested by its own fit, and certainty equivalence may deliver where it falls short.
    pair_root(rows, q, r, order, |detail| {
        format!(
            "no stabilizing K0 could be derived from the data's estimated frozen pair ({detail}); pass one \
             (initial_gain, or terminal_gain for the terminal regulator)"
        )
    })
    .map(|root| root.k)
}

/// The stabilizing Riccati root of `rows`' estimated pair at drift `order`, or why there is none: the
/// pair's regressor short of rank ([`estimated_pair`]'s `RankDeficient`), or no stabilizing root, a
/// `Divergence` at iteration 0 whose reason `advise` words from the Riccati solver's detail (each caller
/// says what to change in its own terms).
pub(super) fn pair_root(
    rows: &Rows,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    order: usize,
    advise: impl FnOnce(&str) -> String,
) -> Result<crate::riccati::Care> {
    let (a, b) = estimated_pair(rows, order)?;
    care(&a, &b, q, r).map_err(|e| match e {
        SprlError::Assumption { detail, .. } => SprlError::Divergence { iteration: 0, reason: advise(&detail) },
        e => e,
    })
}

/// A given K0 must stabilize the data's estimated pair: policy iteration
/// from one that does not converges, if at all, to a root that does not.
fn check_given_gain(rows: &Rows, k0: &DMatrix<f64>, order: usize) -> Result<()> {
    let Ok((a, b)) = estimated_pair(rows, order) else { return Ok(()) };
    if k0.shape() != (b.ncols(), a.nrows()) {
        return Ok(()); // policy iteration names the shape
    }
    let re = max_real_part(&(&a - &b * k0));
    if re < 0.0 {
        return Ok(());
    }
    Err(SprlError::Divergence {
        iteration: 0,
        reason: format!(
            "the given K0 does not stabilize the frozen pair the data estimate: the loop A - B K0 has an \
             eigenvalue with Re λ = {re:.3e} >= 0; pass a stabilizing K0 (for the terminal regulator one that \
             stabilizes -A(1) + B(1) K0), or none to derive it from the data"
        ),
    })
}

/// The learned gain must make its window's estimated loop Hurwitz.
fn check_stable(learned: &Learned) -> Result<()> {
    let Some((a, b)) = &learned.pair else {
        return Err(SprlError::RankDeficient {
            rank: 0,
            needed: a_b_unknowns(learned),
            rows: learned.rows,
            rtol: 1e-12,
            regressor: crate::error::Regressor::Pair,
            unexcited: None,
        });
    };
    let f = a - b * &learned.pi.k;
    let eig = crate::riccati::eigenvalues(&f).unwrap_or_else(|| vec![nalgebra::Complex::new(f64::NAN, f64::NAN)]);
    let worst = eig.iter().copied().max_by(|x, y| x.re.total_cmp(&y.re));
    match worst {
        Some(z) if z.re < 0.0 => Ok(()),
        Some(z) => Err(SprlError::Divergence {
            iteration: learned.pi.iterations,
            reason: format!(
                "the learned gain does not stabilize the window's estimated frozen pair: A - B K has the \
                 eigenvalue {:.4e}{:+.4e}i (policy iteration reached a Riccati root that is not the stabilizing \
                 one, from a K0 that did not stabilize, or the data do not determine the unstable mode); pass a \
                 stabilizing K0 or excite the plant better",
                z.re, z.im
            ),
        }),
        None => Ok(()),
    }
}

fn a_b_unknowns(learned: &Learned) -> usize {
    let (m, n) = learned.pi.k.shape();
    (n + m) * (1 + usize::from(learned.drift))
}

/// The consistency pass (module docs): each fit's estimate is raised to
/// `|K_i − K_j| + e_j` for every arbiter j that it contradicts: a frozen
/// fit's arbiters are the drift model's fits, and policy iteration and
/// certainty equivalence on the same window and model are each other's
/// (a policy-iteration gain farther than its own estimate from the CE gain
/// counts as contradicted, and on rows with instruments, noisy rows, every
/// one is held to cover the CE gain's region).
fn reconcile(fits: &mut [Fit], noisy: bool) {
    let arbiters: Vec<Arbiter> = fits.iter().map(|(l, _, _)| Arbiter::of(l)).collect();
    for (learned, _, _) in fits.iter_mut() {
        raise(learned, &arbiters, noisy);
    }
}

/// What [`reconcile`] reads of a fit, as it was before the pass.
struct Arbiter {
    k: DMatrix<f64>,
    estimate: f64,
    drift: bool,
    rows: usize,
    method: Method,
}

impl Arbiter {
    fn of(l: &Learned) -> Arbiter {
        Arbiter { k: l.pi.k.clone(), estimate: l.estimate.total, drift: l.drift, rows: l.rows, method: l.method }
    }
}

/// `learned`'s estimate raised by the arbiters it contradicts ([`reconcile`]).
fn raise(learned: &mut Learned, arbiters: &[Arbiter], noisy: bool) {
    let (ki, ei) = (&learned.pi.k, learned.estimate.total);
    let mut bound = 0.0f64;
    for j in arbiters {
        let sibling = j.drift == learned.drift && j.rows == learned.rows && j.method != learned.method;
        if !(sibling || (!learned.drift && j.drift)) {
            continue;
        }
        let (d, ej) = distance(ki, &j.k, j.estimate);
        // Certainty equivalence arbitrates policy iteration on the same rows: its regression is linear
        // in the noise, policy iteration's quadratic, and under noise the instrumental-variable fit keeps
        // a bias that no shorter window or richer model shows (seen: 1.5e-2 on every window from 10 s to
        // 99 s at 10 % noise, estimate 7e-3 to 1.2e-2). So a policy-iteration gain farther than its own
        // estimate from the CE gain, or any on noisy rows, gets an estimate that covers the CE gain's region.
        let pi_checked = sibling && learned.method == Method::PolicyIteration;
        if d > ei + ej || (pi_checked && (noisy || d > ei)) {
            bound = bound.max(d + ej);
        }
    }
    contradicted(&mut learned.estimate, bound);
}

/// Whether a window's fits `latest` settle the choice within their drift
/// model, so that no longer window need be fitted (issue 21): the best of
/// them of an allowed method, stable and checked as [`reconcile`] will check
/// it, is within `max_error` and either
///
/// * at [`ROUNDING_FLOOR`]: no estimate is below it, a tie goes to the shorter
///   window (`choose`), and a longer window never enters its checks (those
///   compare fits of one window, or a frozen fit with the drift model's, which
///   are all in `fits`, fitted first), so the choice is the full search's; or
/// * at its own floor, at most [`FLOOR_SETTLE`], and the floor has stopped
///   falling (issue 24): its scatter, comparison and step parts are under
///   [`FLOOR_SHARE`] of it, so that it is the first-order bound (the fit's
///   relative residual times its condition) which longer windows do not
///   average down, and the previous window's best estimate (of an allowed
///   method) was under [`FLOOR_STALL`] times it. A longer window could lower
///   that bound only through its residual and conditioning: at n = 10 the
///   windows past such a stall (2720 rows to 10 000) took two thirds of the
///   search for an estimate of 2.5e-12 instead of 3.3e-12, the true errors
///   1e-14 in both.
///
/// `before` is the previous window's fits (empty for the first).
fn settled(fits: &[Fit], before: &[Learned], latest: &[Learned], opts: &LearnOptions, noisy: bool) -> bool {
    let floor = ROUNDING_FLOOR.min(opts.max_error);
    let allowed = |l: &Learned| opts.gain.allows(l.method);
    let stable: Vec<&Learned> = latest.iter().filter(|l| check_stable(l).is_ok()).collect();
    if !stable.iter().any(|l| allowed(l) && l.estimate.total <= opts.max_error) {
        return false; // a check only raises an estimate
    }
    let arbiters: Vec<Arbiter> =
        fits.iter().map(|(l, _, _)| Arbiter::of(l)).chain(stable.iter().map(|l| Arbiter::of(l))).collect();
    // The window's best checked estimate of an allowed method, the one `choose` would weigh.
    let best = stable
        .iter()
        .filter(|l| allowed(l))
        .map(|l| {
            let mut checked = (*l).clone();
            raise(&mut checked, &arbiters, noisy);
            checked.estimate
        })
        .min_by(|a, b| a.total.total_cmp(&b.total));
    let Some(e) = best else { return false };
    let previous = before.iter().filter(|l| allowed(l)).map(|l| l.estimate.total).fold(f64::INFINITY, f64::min);
    let at_floor = e.statistical + e.drift + e.discretization + e.disagreement <= FLOOR_SHARE * e.total;
    e.total <= floor || (e.total <= FLOOR_SETTLE.min(opts.max_error) && at_floor && previous < FLOOR_STALL * e.total)
}

/// The largest estimate a stalled floor settles the search at ([`settled`]): the first-order bound reaches
/// [`super::accuracy::FLOOR_CAP`], and above this a longer window's better conditioning still paid (a stop
/// at any floor-bound estimate made the clean suite's worst estimate 590 times its truth, against 240).
pub const FLOOR_SETTLE: f64 = 100.0 * ROUNDING_FLOOR;

/// The share of an estimate below which its scatter, comparison and step parts leave it at its floor
/// ([`settled`]).
pub const FLOOR_SHARE: f64 = 0.25;

/// How much a window's floor-bound estimate must have fallen from the previous window's for the search to
/// go on ([`settled`]).
pub const FLOOR_STALL: f64 = 2.0;

/// Whether the drift model's fits already settle the choice against the frozen
/// model that `Drift::Auto` fits next: a frozen fit is chosen only with an
/// estimate below [`FROZEN_PREFERENCE`] of the drift model's best, and no
/// estimate is below [`ROUNDING_FLOOR`], so a best drift estimate (of an
/// allowed method, within `max_error`) at or below `ROUNDING_FLOOR /
/// FROZEN_PREFERENCE` is final. The frozen fits do not enter the drift fits'
/// checks (`reconcile`), so the result is the same without them.
fn drift_settles(fits: &[Fit], opts: &LearnOptions) -> bool {
    fits.iter()
        .filter(|(l, _, _)| l.drift && opts.gain.allows(l.method) && l.estimate.total <= opts.max_error)
        .any(|(l, _, _)| l.estimate.total <= ROUNDING_FLOOR / FROZEN_PREFERENCE)
}

/// The index of the fit to return (module docs).
fn choose(fits: &[Fit], opts: &LearnOptions) -> Option<usize> {
    let allowed: Vec<usize> = (0..fits.len()).filter(|&i| opts.gain.allows(fits[i].0.method)).collect();
    let within: Vec<usize> = allowed.iter().copied().filter(|&i| fits[i].0.estimate.total <= opts.max_error).collect();
    let pool: Vec<usize> = if within.is_empty() { allowed } else { within };
    let best_of = |drift: bool| {
        pool.iter()
            .copied()
            .filter(|&i| fits[i].0.drift == drift)
            .min_by(|&a, &b| fits[a].0.estimate.total.total_cmp(&fits[b].0.estimate.total))
    };
    match (best_of(true), best_of(false)) {
        (Some(d), Some(f)) if fits[f].0.estimate.total < FROZEN_PREFERENCE * fits[d].0.estimate.total => Some(f),
        (Some(d), _) => Some(d),
        (None, f) => f,
    }
}
