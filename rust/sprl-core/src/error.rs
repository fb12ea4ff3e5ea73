//! Typed errors of the numerical core. User input never panics: every
//! failure that data can cause is one of these variants, and each maps to
//! one Python exception class in the bindings.
use nalgebra::DMatrix;
use std::fmt;

/// Every way a core computation can fail.
#[derive(Debug, Clone, PartialEq)]
pub enum SprlError {
    /// An array has the wrong shape.
    DimensionMismatch { what: String, expected: String, found: String },
    /// An input holds NaN or infinity, or a simulation left the finite numbers.
    NonFinite { what: String },
    /// A scalar option is out of range (a zero substep count, a negative interval, ...).
    InvalidArgument { what: String, reason: String },
    /// A standing assumption of the method fails for these data: a boundary
    /// layer that does not decay, a frozen pair with no stabilizing root.
    Assumption { what: String, detail: String },
    /// A matrix that must be symmetric positive definite (R) is not.
    NotPositiveDefinite { what: String, detail: String },
    /// The excitation is not rich enough: Assumption 3 fails for policy
    /// iteration's regressor, or the frozen pair's regressor is short.
    RankDeficient {
        rank: usize,
        needed: usize,
        rows: usize,
        rtol: f64,
        regressor: Regressor,
        /// For the pair's regressor: the combination `w'x + v'u` of state and input, `(w, v)` with
        /// largest entry 1, that stays zero on every row (its regressor's null direction).
        unexcited: Option<(Vec<f64>, Vec<f64>)>,
    },
    /// Policy iteration left the set of stabilizing gains.
    Divergence { iteration: usize, reason: String },
    /// Policy iteration did not meet its tolerance within `max_iter`.
    NoConvergence { iterations: usize, last_change: f64, tol: f64 },
    /// A learned gain's estimated relative error exceeds what was asked for.
    Accuracy { estimate: crate::learn::ErrorEstimate, max_error: f64, window: f64 },
    /// The host asked to stop (Ctrl-C), see [`crate::interrupt`].
    Interrupted,
    /// A buffer could not be allocated (an allocation failure would abort the process), or, with
    /// `available`, would not fit in what the machine has left ([`crate::memory::headroom`]).
    /// `advice` says what to change.
    OutOfMemory { what: String, bytes: usize, available: Option<usize>, advice: String },
}

/// Which regression a `RankDeficient` error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Regressor {
    /// Policy iteration's `[Ixx, Ixu]` (Assumption 3).
    PolicyIteration,
    /// The frozen pair's `[∫x, ∫u]` (certainty equivalence, K0 from the data, the check of a learned gain).
    Pair,
}

impl Regressor {
    /// The name Python's `ExcitationError.regressor` carries.
    pub fn name(self) -> &'static str {
        match self {
            Regressor::PolicyIteration => "policy iteration",
            Regressor::Pair => "pair",
        }
    }
}

/// `w'x + v'u` as text, its terms above 1e-3 of the largest (at most 8 shown).
fn combination(w: &[f64], v: &[f64]) -> String {
    let terms: Vec<(f64, String)> = w
        .iter()
        .enumerate()
        .map(|(i, &c)| (c, format!("x[{i}]")))
        .chain(v.iter().enumerate().map(|(i, &c)| (c, format!("u[{i}]"))))
        .filter(|(c, _)| c.abs() > 1e-3)
        .collect();
    let mut out = String::new();
    for (k, (c, name)) in terms.iter().take(8).enumerate() {
        let sign = if *c < 0.0 {
            "-"
        } else if k > 0 {
            "+"
        } else {
            ""
        };
        let sep = if k > 0 { " " } else { "" };
        let magnitude = if (c.abs() - 1.0).abs() < 5e-4 { String::new() } else { format!("{:.3} ", c.abs()) };
        out.push_str(&format!("{sep}{sign}{}{magnitude}{name}", if k > 0 { " " } else { "" }));
    }
    if terms.len() > 8 {
        out.push_str(&format!(" ... ({} more terms)", terms.len() - 8));
    }
    out
}

impl fmt::Display for SprlError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SprlError::DimensionMismatch { what, expected, found } => {
                write!(f, "{what} has shape {found}, expected {expected}")
            }
            SprlError::NonFinite { what } => {
                write!(f, "{what} contains NaN or infinity; pass finite values only")
            }
            SprlError::InvalidArgument { what, reason } => write!(f, "{what}: {reason}"),
            SprlError::Assumption { what, detail } => write!(f, "{what}: {detail}"),
            SprlError::Interrupted => write!(f, "interrupted"),
            SprlError::OutOfMemory { what, bytes, available: None, advice } => write!(
                f,
                "out of memory: a {:.3} GB buffer for {what} could not be allocated; {advice}",
                *bytes as f64 / 1e9
            ),
            SprlError::OutOfMemory { what, bytes, available: Some(room), advice } => write!(
                f,
                "out of memory: {what} would take {:.3} GB, and the machine has {:.3} GB left for it (its available \
                 memory, a cgroup's limit or this process's address-space limit, less a reserve); {advice}",
                *bytes as f64 / 1e9,
                *room as f64 / 1e9
            ),
            SprlError::NotPositiveDefinite { what, detail } => write!(
                f,
                "{what} must be symmetric positive definite ({detail}); use a symmetric matrix with positive eigenvalues"
            ),
            SprlError::RankDeficient { rank, needed, rows, rtol, regressor: Regressor::PolicyIteration, .. } => write!(
                f,
                "insufficient excitation: rank[Ixx, Ixu] = {rank} from {rows} data rows, \
                 but {needed} is needed (Assumption 3: n(n+1)/2 + mn, twice that when the drift \
                 across the window is modelled; relative singular-value tolerance {rtol:.1e}); use a \
                 longer window, more sinusoids, more distinct frequencies or a larger exploration amplitude \
                 (a mode the input cannot move, an uncontrollable one, is excited only by the initial \
                 state: no probe reaches it)"
            ),
            SprlError::RankDeficient { rank, needed, rows, rtol, regressor: Regressor::Pair, unexcited } => {
                write!(
                    f,
                    "insufficient excitation: rank[∫x, ∫u] = {rank} from {rows} data rows, but {needed} is needed \
                     to estimate the frozen pair (A, B) (n + m for each drift order; relative singular-value \
                     tolerance {rtol:.1e})"
                )?;
                match unexcited {
                    Some((w, v)) => write!(
                        f,
                        ": the rows never leave {} = 0. If the input cannot move that direction (an \
                         uncontrollable mode, which stays where x0 put it), no probe will: learn the part of the \
                         plant the input moves; otherwise excite it more (a larger amplitude, more sinusoids, a \
                         longer window)",
                        combination(w, v)
                    ),
                    None => write!(
                        f,
                        ": some state or input direction never moves; use a larger exploration amplitude, more \
                         sinusoids or a longer window (an input that never moves leaves B unidentifiable)"
                    ),
                }
            }
            SprlError::Divergence { iteration, reason } => write!(
                f,
                "policy iteration diverged at iteration {iteration}: {reason}; \
                 the initial gain K0 must stabilize the frozen plant (for the terminal \
                 regulator, the reversed pair (-A(1), -B(1)))"
            ),
            SprlError::NoConvergence { iterations, last_change, tol } => write!(
                f,
                "policy iteration did not converge in {iterations} iterations: last relative \
                 change |P_k - P_(k-1)|/|P_k| = {last_change:.3e} > tol = {tol:.1e}; raise max_iter \
                 or loosen tol"
            ),
            // A certainty-equivalent fit alone is refused at ALONE_LIMIT whatever max_error is.
            SprlError::Accuracy { estimate, max_error, window } if *max_error == crate::learn::ALONE_LIMIT => write!(
                f,
                "the certainty-equivalent gain's estimated relative error {:.2e} exceeds {max_error:.1e}, the \
                 reach of its first-order estimate on a window too short for policy iteration (window of \
                 {window:.4} time units; limited by {}); {}",
                estimate.total,
                estimate.limited_by.name(),
                estimate.limited_by.advice()
            ),
            SprlError::Accuracy { estimate, max_error, window } => write!(
                f,
                "the learned gain's estimated relative error {:.2e} exceeds max_error = {max_error:.1e} \
                 (window of {window:.4} time units; limited by {}); {}, or raise max_error",
                estimate.total,
                estimate.limited_by.name(),
                estimate.limited_by.advice()
            ),
        }
    }
}

impl std::error::Error for SprlError {}

pub type Result<T> = std::result::Result<T, SprlError>;

/// `InvalidArgument` with the given field and reason.
pub(crate) fn invalid(what: &str, reason: impl Into<String>) -> SprlError {
    SprlError::InvalidArgument { what: what.to_string(), reason: reason.into() }
}

pub(crate) fn check_finite(what: &str, values: &[f64]) -> Result<()> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(SprlError::NonFinite { what: what.to_string() })
    }
}

pub(crate) fn check_len(what: &str, values: &[f64], expected: usize) -> Result<()> {
    if values.len() == expected {
        Ok(())
    } else {
        Err(SprlError::DimensionMismatch {
            what: what.to_string(),
            expected: format!("({expected},)"),
            found: format!("({},)", values.len()),
        })
    }
}

/// A finite vector of length `len`.
pub(crate) fn check_vector(what: &str, values: &[f64], len: usize) -> Result<()> {
    check_len(what, values, len)?;
    check_finite(what, values)
}

/// A finite `rows × cols` matrix.
pub(crate) fn check_matrix(what: &str, m: &DMatrix<f64>, rows: usize, cols: usize) -> Result<()> {
    if m.shape() != (rows, cols) {
        return Err(SprlError::DimensionMismatch {
            what: what.into(),
            expected: format!("({rows}, {cols})"),
            found: format!("{:?}", m.shape()),
        });
    }
    check_finite(what, m.as_slice())
}

/// A finite number strictly above `lower` (and finite).
pub fn check_positive(what: &str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(invalid(what, format!("must be finite and > 0, got {value}")))
    }
}

/// A zeroed buffer of `len` values for `what`, or [`SprlError::OutOfMemory`]: a failed
/// allocation would abort the host process (Python) instead of raising.
pub fn try_zeros(what: &str, len: usize) -> Result<Vec<f64>> {
    let mut v = try_with_capacity(what, len)?;
    v.resize(len, 0.0);
    Ok(v)
}

/// An empty buffer with room for `len` values for `what`, or [`SprlError::OutOfMemory`].
pub fn try_with_capacity(what: &str, len: usize) -> Result<Vec<f64>> {
    let mut v = Vec::new();
    v.try_reserve_exact(len).map_err(|_| SprlError::OutOfMemory {
        what: what.to_string(),
        bytes: len.saturating_mul(8),
        available: None,
        advice: "use fewer rows (a shorter window or a longer interval) or a machine with more memory".into(),
    })?;
    Ok(v)
}
