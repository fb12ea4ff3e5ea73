//! Learning: policy iteration, the error estimate, the frozen pair, the
//! rank test and the option checks the core owns.
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use sprl_core::learn::Limit;
use sprl_core::{ErrorEstimate, Integrals, Learning, PiOptions, PiResult, Regressors, Sampling, SprlError};

use crate::convert::{arr2, count, mat, np1, npm, rows_of, MatrixPair};
use crate::errors::{run, to_py, OrRaise};
use crate::explore::PyRows;
use crate::options::PyLearnOptions;

/// One window tried: rows, length, drift, method, estimate or None, error message or None.
type TrialTuple = (usize, f64, bool, &'static str, Option<Py<PyErrorEstimate>>, Option<String>);

/// What policy iteration learned.
#[pyclass(frozen, get_all, module = "sprl._core", name = "PiResult")]
pub(crate) struct PyPiResult {
    #[pyo3(name = "K")]
    k: Py<PyArray2<f64>>,
    #[pyo3(name = "P")]
    p: Py<PyArray2<f64>>,
    iterations: usize,
    history: Py<PyArray1<f64>>,
    rank: usize,
    condition: f64,
    effective_tol: f64,
    /// Least-squares standard errors of K's entries at the last solve.
    k_std_error: Py<PyArray2<f64>>,
    /// The same by batch means (correlated row errors).
    k_std_error_batch: Py<PyArray2<f64>>,
    /// ``‖Θz − Γ‖/‖Γ‖`` at the last solve.
    relative_residual: f64,
}

/// Runs `f` on the regressor view of three borrowed numpy blocks.
fn with_regressors<'py, T: Send>(
    py: Python<'py>,
    blocks: [(&Bound<'py, PyAny>, &str); 3],
    n: usize,
    m: usize,
    f: impl FnOnce(&Regressors<'_>) -> Result<T, SprlError> + Send,
) -> PyResult<T> {
    let [dxx, ixx, ixu] = blocks.map(|(a, name)| arr2(py, a, name));
    let (dxx, ixx, ixu) = (dxx?, ixx?, ixu?);
    let ((dxx, ..), (ixx, ..), (ixu, ..)) = (rows_of(&dxx), rows_of(&ixx), rows_of(&ixu));
    let (dxx, ixx, ixu) = (&*dxx, &*ixx, &*ixu);
    run(py, move || f(&Regressors::new(n, m, dxx, ixx, ixu)?))
}

/// Off-policy policy iteration on data rows.
#[pyfunction]
#[pyo3(signature = (dxx, ixx, ixu, q, r, k0, *, tol, max_iter, rank_rtol))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn policy_iteration<'py>(
    py: Python<'py>,
    dxx: &Bound<'py, PyAny>,
    ixx: &Bound<'py, PyAny>,
    ixu: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    r: &Bound<'py, PyAny>,
    k0: &Bound<'py, PyAny>,
    tol: f64,
    max_iter: i64,
    rank_rtol: f64,
) -> PyResult<PyPiResult> {
    let (q, r, k0) = (mat(py, q, "q")?, mat(py, r, "r")?, mat(py, k0, "k0")?);
    let (n, m) = (q.nrows(), r.nrows());
    let opts = PiOptions { tol, max_iter: count(max_iter), rank_rtol };
    let res = with_regressors(py, [(dxx, "dxx"), (ixx, "ixx"), (ixu, "ixu")], n, m, |data| {
        sprl_core::policy_iteration(data, &q, &r, &k0, &opts)
    })?;
    Ok(pi_result(py, &res))
}

/// An estimate of a learned gain's relative error ``max|K̂ − K|/max|K|``.
#[pyclass(frozen, get_all, skip_from_py_object, module = "sprl._core", name = "ErrorEstimate")]
#[derive(Clone)]
pub(crate) struct PyErrorEstimate {
    total: f64,
    statistical: f64,
    drift: f64,
    halving: f64,
    halving_noise: f64,
    /// The shorter window's fraction of the window (1/2 unless that could not be learned).
    halving_fraction: f64,
    embedded: f64,
    embedded_noise: f64,
    /// Simulated data: the step-doubling estimate of the simulator's discretization error.
    discretization: f64,
    /// ``|K − K_j| + e_j`` of another fit of the same data that contradicts this estimate, else 0.
    disagreement: f64,
    /// ``"noise"``, ``"excitation"``, ``"drift"`` or ``"step"``.
    limited_by: &'static str,
    /// What to change to improve it.
    advice: &'static str,
}

impl From<ErrorEstimate> for PyErrorEstimate {
    fn from(e: ErrorEstimate) -> Self {
        PyErrorEstimate {
            total: e.total,
            statistical: e.statistical,
            drift: e.drift,
            halving: e.halving,
            halving_noise: e.halving_noise,
            halving_fraction: e.halving_fraction,
            embedded: e.embedded,
            embedded_noise: e.embedded_noise,
            discretization: e.discretization,
            disagreement: e.disagreement,
            limited_by: e.limited_by.name(),
            advice: e.limited_by.advice(),
        }
    }
}

impl PyErrorEstimate {
    /// The numeric parts in the constructor's order.
    fn numbers(&self) -> [f64; 10] {
        [
            self.total,
            self.statistical,
            self.drift,
            self.halving,
            self.halving_noise,
            self.halving_fraction,
            self.embedded,
            self.embedded_noise,
            self.discretization,
            self.disagreement,
        ]
    }

    /// The constructor's arguments (the pickled form).
    fn args(&self) -> EstimateArgs {
        let [a, b, c, d, e, f, g, h, i, j] = self.numbers();
        (a, b, c, d, e, f, g, h, i, j, self.limited_by)
    }
}

/// The fields of an estimate in the constructor's order (its pickled form).
type EstimateArgs = (f64, f64, f64, f64, f64, f64, f64, f64, f64, f64, &'static str);

#[pymethods]
impl PyErrorEstimate {
    /// An estimate from its parts (as pickling restores it); ``advice`` follows from ``limited_by``.
    #[new]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        total: f64,
        statistical: f64,
        drift: f64,
        halving: f64,
        halving_noise: f64,
        halving_fraction: f64,
        embedded: f64,
        embedded_noise: f64,
        discretization: f64,
        disagreement: f64,
        limited_by: &str,
    ) -> PyResult<Self> {
        let limit = Limit::from_name(limited_by).ok_or_else(|| {
            to_py(
                py,
                SprlError::InvalidArgument {
                    what: "limited_by".into(),
                    reason: format!(
                        "must be one of {:?}, got {limited_by:?}",
                        Limit::ALL.iter().map(|l| l.name()).collect::<Vec<_>>()
                    ),
                },
            )
        })?;
        Ok(PyErrorEstimate {
            total,
            statistical,
            drift,
            halving,
            halving_noise,
            halving_fraction,
            embedded,
            embedded_noise,
            discretization,
            disagreement,
            limited_by: limit.name(),
            advice: limit.advice(),
        })
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> (Bound<'py, pyo3::types::PyType>, EstimateArgs) {
        (slf.get_type(), slf.get().args())
    }

    /// Equal parts, bit for bit (NaN parts compare equal to themselves, as a restored estimate must).
    fn __eq__(&self, other: &Self) -> bool {
        let (a, b) = (self.numbers(), other.numbers());
        a.map(f64::to_bits) == b.map(f64::to_bits) && self.limited_by == other.limited_by
    }

    fn __repr__(&self) -> String {
        format!(
            "ErrorEstimate(total={:.3e}, statistical={:.3e}, drift={:.3e}, limited_by={:?})",
            self.total, self.statistical, self.drift, self.limited_by
        )
    }

    /// A one-row Markdown table of every part (a notebook's display; rendered by ``sprl.display``).
    fn _repr_markdown_(slf: &Bound<'_, Self>) -> PyResult<String> {
        table(slf, "markdown")
    }

    /// A one-row HTML table of every part, as ``_repr_markdown_``.
    fn _repr_html_(slf: &Bound<'_, Self>) -> PyResult<String> {
        table(slf, "html")
    }
}

/// The Python package renders every result's table: one owner of the parts and of the cells' format.
fn table(slf: &Bound<'_, PyErrorEstimate>, how: &str) -> PyResult<String> {
    let render = slf.py().import("sprl.learning.regulator")?.getattr("estimate_table")?;
    render.call1((slf, how))?.extract()
}

/// A gain learned from one window, with its error estimate.
#[pyclass(frozen, get_all, module = "sprl._core", name = "Learned")]
pub(crate) struct PyLearned {
    pi: Py<PyPiResult>,
    estimate: Py<PyErrorEstimate>,
    rows: usize,
    window: f64,
    drift: bool,
    /// ``(A0, B0)`` at the window's start, or None if the data do not identify it.
    pair: Option<MatrixPair>,
    /// Windows tried: ``(rows, length, drift, estimate or None, error message or None)``.
    trials: Vec<TrialTuple>,
    /// K0 of the returned fit's model, and ``"given"`` or ``"data"``.
    initial_gain: Py<PyArray2<f64>>,
    initial_gain_source: &'static str,
    /// ``"pi"`` (policy iteration) or ``"ce"`` (certainty equivalence).
    method: &'static str,
    /// Both methods' estimates on the returned window and model: ``{"pi": ..., "ce": ...}``.
    alternatives: Vec<(&'static str, Py<PyErrorEstimate>)>,
    /// ``(A0, B0, A1, B1, pair_error, rate_error, rows, window)``: the pair and its drift rates at the
    /// endpoint on the window best for the rates, or None.
    rates: Option<RatesTuple>,
}

type RatesTuple = (Py<PyArray2<f64>>, Py<PyArray2<f64>>, Py<PyArray2<f64>>, Py<PyArray2<f64>>, f64, f64, usize, f64);

fn pi_result(py: Python<'_>, res: &PiResult) -> PyPiResult {
    PyPiResult {
        k: npm(py, &res.k),
        p: npm(py, &res.p),
        iterations: res.iterations,
        history: np1(py, res.history.clone()),
        rank: res.rank,
        condition: res.condition,
        effective_tol: res.effective_tol,
        k_std_error: npm(py, &res.k_std_error),
        k_std_error_batch: npm(py, &res.k_std_error_batch),
        relative_residual: res.relative_residual,
    }
}

fn learned(py: Python<'_>, res: &Learning) -> PyResult<PyLearned> {
    let l = &res.best;
    let trials = res
        .trials
        .iter()
        .map(|t| {
            let (est, err) = match &t.outcome {
                Ok(e) => (Some(Py::new(py, PyErrorEstimate::from(*e))?), None),
                Err(e) => (None, Some(e.to_string())),
            };
            Ok((t.rows, t.window, t.drift, t.method.name(), est, err))
        })
        .collect::<PyResult<Vec<_>>>()?;
    let alternatives = res
        .alternatives
        .iter()
        .map(|(m, e)| Ok((m.name(), Py::new(py, PyErrorEstimate::from(*e))?)))
        .collect::<PyResult<Vec<_>>>()?;
    Ok(PyLearned {
        method: l.method.name(),
        alternatives,
        initial_gain: npm(py, &res.initial_gain),
        initial_gain_source: res.initial_gain_source.name(),
        pi: Py::new(py, pi_result(py, &l.pi))?,
        estimate: Py::new(py, PyErrorEstimate::from(l.estimate))?,
        rows: l.rows,
        window: l.window,
        drift: l.drift,
        pair: l.pair.as_ref().map(|(a, b)| (npm(py, a), npm(py, b))),
        trials,
        rates: res.rates.as_ref().map(|r| {
            let (a, b, ar, br) = (npm(py, &r.a), npm(py, &r.b), npm(py, &r.a_rate), npm(py, &r.b_rate));
            (a, b, ar, br, r.pair_error, r.rate_error, r.rows, r.window)
        }),
    })
}

/// Learns a regulator from ``rows`` (a window in the regulator's own time,
/// starting at its endpoint) by the core's policy (``options``): the drift
/// models and windows, the stability and consistency checks, the choice and
/// the acceptance by ``max_error`` (``AccuracyError``). ``k0`` None derives
/// the first policy from the data's estimated pair.
#[pyfunction]
#[pyo3(signature = (rows, q, r, k0, options))]
pub(crate) fn learn_regulator<'py>(
    py: Python<'py>,
    rows: &PyRows,
    q: &Bound<'py, PyAny>,
    r: &Bound<'py, PyAny>,
    k0: Option<&Bound<'py, PyAny>>,
    options: &PyLearnOptions,
) -> PyResult<PyLearned> {
    let (q, r) = (mat(py, q, "Q")?, mat(py, r, "R")?);
    let k0 = k0.map(|k| mat(py, k, "initial gain K0")).transpose()?;
    let opts = options.0;
    let data = &rows.0;
    let res = run(py, || sprl_core::learn_regulator(data, &q, &r, k0.as_ref(), &opts))?;
    learned(py, &res)
}

/// The frozen pair ``(A0, B0)`` at the start of ``rows`` (with ``drift``:
/// corrected for a linear drift across them); None if unidentifiable.
#[pyfunction]
#[allow(clippy::type_complexity)]
pub(crate) fn window_pair(py: Python<'_>, rows: &PyRows, drift: bool) -> Option<MatrixPair> {
    let pair = py.detach(|| sprl_core::Window::new(&rows.0).frozen_pair(usize::from(drift)));
    pair.map(|(a, b)| (npm(py, &a), npm(py, &b)))
}

/// The rank of ``[Ixx, Ixu]``; raises ``ExcitationError`` (with ``rank``,
/// ``needed``, ``rows``, ``rtol``) when it is below ``n(n+1)/2 + mn``.
#[pyfunction]
#[pyo3(signature = (ixx, ixu, n, m, *, rtol))]
pub(crate) fn require_excitation<'py>(
    py: Python<'py>,
    ixx: &Bound<'py, PyAny>,
    ixu: &Bound<'py, PyAny>,
    n: usize,
    m: usize,
    rtol: f64,
) -> PyResult<usize> {
    excitation(py, ixx, ixu, n, m, |data| sprl_core::require_excitation(data, rtol))
}

/// Runs `f` on the integral view of two borrowed numpy blocks.
fn excitation<'py, T: Send>(
    py: Python<'py>,
    ixx: &Bound<'py, PyAny>,
    ixu: &Bound<'py, PyAny>,
    n: usize,
    m: usize,
    f: impl FnOnce(&Integrals<'_>) -> Result<T, SprlError> + Send,
) -> PyResult<T> {
    let (ixx_a, ixu_a) = (arr2(py, ixx, "ixx")?, arr2(py, ixu, "ixu")?);
    let ((ixx, ..), (ixu, ..)) = (rows_of(&ixx_a), rows_of(&ixu_a));
    let (ixx, ixu) = (&*ixx, &*ixu);
    run(py, move || f(&Integrals::new(n, m, ixx, ixu)?))
}

/// Least-squares frozen pair (A, B) from x (N+1, n), ∫x (N, n), ∫u (N, m); None if unidentifiable.
#[pyfunction]
#[allow(clippy::type_complexity)]
pub(crate) fn frozen_pair<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    ix: &Bound<'py, PyAny>,
    iu: &Bound<'py, PyAny>,
) -> PyResult<Option<(Py<PyArray2<f64>>, Py<PyArray2<f64>>)>> {
    let (xa, ixa, iua) = (arr2(py, x, "x")?, arr2(py, ix, "ix")?, arr2(py, iu, "iu")?);
    let ((x, nx1, n), (ix, nr, n2), (iu, nr2, m)) = (rows_of(&xa), rows_of(&ixa), rows_of(&iua));
    if n2 != n || nr2 != nr || nx1 != nr + 1 {
        let found = format!("({nx1}, {n}), ({nr}, {n2}), ({nr2}, {m})");
        return Err(to_py(
            py,
            SprlError::DimensionMismatch {
                what: "x, ix, iu".into(),
                expected: "(N+1, n), (N, n), (N, m)".into(),
                found,
            },
        ));
    }
    let (x, ix, iu) = (&*x, &*ix, &*iu);
    let pair = run(py, move || sprl_core::frozen_pair(n, m, x, ix, iu))?;
    Ok(pair.map(|(a, b)| (npm(py, &a), npm(py, &b))))
}

/// Checks the sampling options the core consumes; raises ``InvalidArgumentError`` naming the bad one.
#[pyfunction]
#[pyo3(signature = (*, interval, substeps))]
pub(crate) fn check_sampling(py: Python<'_>, interval: f64, substeps: i64) -> PyResult<()> {
    Sampling::check(interval, count(substeps)).or_raise(py)
}

/// ``n(n+1)/2 + mn``: the unknowns of one policy-iteration solve, and the
/// rank Assumption 3 asks of ``[Ixx, Ixu]``.
#[pyfunction]
pub(crate) fn unknowns(n: usize, m: usize) -> usize {
    sprl_core::unknowns(n, m)
}
