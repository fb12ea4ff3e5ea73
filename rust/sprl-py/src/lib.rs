//! Thin pyo3 bindings of sprl-core, imported as `sprl._core`: convert numpy
//! arrays, call the core with the GIL released, map each core error variant
//! to one `sprl.errors` class. No numerics live here.
//!
//! The model crosses once, as a frozen [`PyLqProblem`] that Python keeps on
//! its `Problem`; results come back as frozen classes with named fields.
use std::borrow::Cow;
use std::panic::{catch_unwind, AssertUnwindSafe};

use numpy::ndarray::{Array1, Array2, Array3, ArrayView2};
use numpy::{
    AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArrayLike1, PyArrayLike2, PyArrayLike3, PyArrayLike4,
    PyArrayLikeDyn,
};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyTuple, PyType};
use sprl_core::nalgebra::DMatrix;
use sprl_core::{
    Coefficient, CompositeGains, ErrorEstimate, Exploration, Form, Integrals, LearnOptions, Learned, LqProblem,
    PiOptions, PiResult, Plant, Regressors, RowIntegrals, Rows, Sampling, SimGrid, SprlError, Trial,
};

type Arr1<'py> = PyArrayLike1<'py, f64, AllowTypeChange>;
type Arr2<'py> = PyArrayLike2<'py, f64, AllowTypeChange>;
/// A pair of vectors handed back to Python, e.g. the layer split (a, b).
type VectorPair = (Py<PyArray1<f64>>, Py<PyArray1<f64>>);
/// A pair of matrices handed back to Python, e.g. a frozen pair (A, B).
type MatrixPair = (Py<PyArray2<f64>>, Py<PyArray2<f64>>);
/// One window tried: rows, length, estimate or None, error message or None.
type TrialTuple = (usize, f64, Option<Py<PyErrorEstimate>>, Option<String>);

/// The `sprl.errors` classes, looked up once at module init.
struct ErrorTypes {
    shape: Py<PyType>,
    non_finite: Py<PyType>,
    invalid_argument: Py<PyType>,
    not_positive_definite: Py<PyType>,
    excitation: Py<PyType>,
    divergence: Py<PyType>,
    no_convergence: Py<PyType>,
    accuracy: Py<PyType>,
    internal: Py<PyType>,
}

static ERRORS: PyOnceLock<ErrorTypes> = PyOnceLock::new();

fn error_types(py: Python<'_>) -> PyResult<&'static ErrorTypes> {
    ERRORS.get_or_try_init(py, || {
        let module = py.import("sprl.errors")?;
        let get = |name: &str| -> PyResult<Py<PyType>> { Ok(module.getattr(name)?.cast_into::<PyType>()?.unbind()) };
        Ok(ErrorTypes {
            shape: get("ShapeError")?,
            non_finite: get("NonFiniteError")?,
            invalid_argument: get("InvalidArgumentError")?,
            not_positive_definite: get("NotPositiveDefiniteError")?,
            excitation: get("ExcitationError")?,
            divergence: get("DivergenceError")?,
            no_convergence: get("NoConvergenceError")?,
            accuracy: get("AccuracyError")?,
            internal: get("InternalError")?,
        })
    })
}

/// Whether Python has a pending signal (Ctrl-C): briefly takes the GIL to run the handlers.
fn signals_pending() -> bool {
    Python::attach(|py| py.check_signals().is_err())
}

/// The `sprl.errors` instance for `err`, with its structured fields attached.
fn to_py(py: Python<'_>, err: SprlError) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let types = error_types(py)?;
        let cls = match &err {
            SprlError::DimensionMismatch { .. } => &types.shape,
            SprlError::NonFinite { .. } => &types.non_finite,
            SprlError::InvalidArgument { .. } => &types.invalid_argument,
            SprlError::NotPositiveDefinite { .. } => &types.not_positive_definite,
            SprlError::RankDeficient { .. } => &types.excitation,
            SprlError::Divergence { .. } => &types.divergence,
            SprlError::NoConvergence { .. } => &types.no_convergence,
            SprlError::Accuracy { .. } => &types.accuracy,
            SprlError::Interrupted => return Ok(PyErr::new::<pyo3::exceptions::PyKeyboardInterrupt, _>(())),
        };
        let exc = cls.bind(py).call1((err.to_string(),))?;
        match &err {
            SprlError::RankDeficient { rank, needed, rows, rtol } => {
                exc.setattr("rank", *rank)?;
                exc.setattr("needed", *needed)?;
                exc.setattr("rows", *rows)?;
                exc.setattr("rtol", *rtol)?;
            }
            SprlError::Divergence { iteration, .. } => exc.setattr("iteration", *iteration)?,
            SprlError::NoConvergence { iterations, last_change, tol } => {
                exc.setattr("iterations", *iterations)?;
                exc.setattr("last_change", *last_change)?;
                exc.setattr("tol", *tol)?;
            }
            SprlError::Accuracy { estimate, max_error, window } => {
                exc.setattr("estimate", PyErrorEstimate::from(*estimate))?;
                exc.setattr("max_error", *max_error)?;
                exc.setattr("window", *window)?;
            }
            _ => {}
        }
        Ok(PyErr::from_value(exc))
    };
    build().unwrap_or_else(|e| e)
}

trait OrRaise<T> {
    fn or_raise(self, py: Python<'_>) -> PyResult<T>;
}

impl<T> OrRaise<T> for Result<T, SprlError> {
    fn or_raise(self, py: Python<'_>) -> PyResult<T> {
        self.map_err(|e| to_py(py, e))
    }
}

/// Runs `f` without the GIL; a panic becomes `sprl.errors.InternalError`
/// instead of a `PanicException`.
fn run<T: Send, F: FnOnce() -> Result<T, SprlError> + Send>(py: Python<'_>, f: F) -> PyResult<T> {
    let out = py.detach(|| {
        let out = catch_unwind(AssertUnwindSafe(f));
        // Whatever path the core returned by, leave no dirty AVX state for
        // the interpreter and numpy (see sprl_core::simd).
        sprl_core::simd::clear_upper_state();
        out
    });
    match out {
        Ok(result) => result.or_raise(py),
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            let cls = error_types(py)?.internal.bind(py);
            Err(PyErr::from_value(cls.call1((format!(
                "internal error in the Rust core ({msg}); please report this with the input that caused it"
            ),))?))
        }
    }
}

// ---------------------------------------------------------------- arrays in

fn shape_error(py: Python<'_>, name: &str, expected: &str, found: &Bound<'_, PyAny>) -> PyErr {
    let found = found
        .getattr("shape")
        .and_then(|s| s.str().map(|s| s.to_string()))
        .unwrap_or_else(|_| found.get_type().name().map(|n| n.to_string()).unwrap_or_default());
    to_py(
        py,
        SprlError::DimensionMismatch {
            what: name.into(),
            expected: expected.into(),
            found: format!("{found} (or not real numbers)"),
        },
    )
}

/// `numpy.asarray(obj)`, refusing complex, object, string and time dtypes:
/// numpy's forced cast would silently drop an imaginary part.
fn real_array<'py>(
    py: Python<'py>,
    obj: &Bound<'py, PyAny>,
    name: &str,
    expected: &str,
) -> PyResult<Bound<'py, PyAny>> {
    // Fast path: already a float64 ndarray (the common case from sprl itself).
    if obj.cast::<numpy::PyArrayDyn<f64>>().is_ok() {
        return Ok(obj.clone());
    }
    let arr = py.import("numpy")?.call_method1("asarray", (obj,)).map_err(|_| shape_error(py, name, expected, obj))?;
    let kind: String = arr.getattr("dtype")?.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "f" | "i" | "u" | "b") {
        return Err(shape_error(py, name, expected, obj));
    }
    Ok(arr)
}

/// A real array of fixed dimension, dtype converted; anything else
/// (strings, objects, complex, wrong dimension) is a typed `ShapeError`.
fn array<'py, T: FromPyObjectOwned<'py>>(
    py: Python<'py>,
    obj: &Bound<'py, PyAny>,
    name: &str,
    expected: &str,
) -> PyResult<T> {
    let arr = real_array(py, obj, name, expected)?;
    arr.extract::<T>().map_err(|_| shape_error(py, name, expected, &arr))
}

fn arr1<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Arr1<'py>> {
    array(py, obj, name, "a 1-D array of real numbers")
}

fn arr2<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Arr2<'py>> {
    array(py, obj, name, "a 2-D array of real numbers")
}

fn dmatrix(view: ArrayView2<'_, f64>) -> DMatrix<f64> {
    let (r, c) = view.dim();
    DMatrix::from_fn(r, c, |i, j| view[(i, j)])
}

fn mat<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>, name: &str) -> PyResult<DMatrix<f64>> {
    Ok(dmatrix(arr2(py, obj, name)?.as_array()))
}

fn vector<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Vec<f64>> {
    Ok(arr1(py, obj, name)?.as_array().iter().copied().collect())
}

/// The row-major values of a 2-D array, borrowed when it is C-contiguous.
fn rows_of<'a>(a: &'a Arr2<'_>) -> (Cow<'a, [f64]>, usize, usize) {
    let (r, c) = a.as_array().dim();
    let data = match a.as_slice() {
        Ok(s) => Cow::Borrowed(s),
        Err(_) => Cow::Owned(a.as_array().iter().copied().collect()),
    };
    (data, r, c)
}

/// A count option: negative values become 0, which the core refuses by name.
fn count(v: i64) -> usize {
    usize::try_from(v).unwrap_or(0)
}

// --------------------------------------------------------------- arrays out

fn to_array(m: &DMatrix<f64>) -> Array2<f64> {
    Array2::from_shape_fn(m.shape(), |(i, j)| m[(i, j)])
}

fn np1(py: Python<'_>, v: Vec<f64>) -> Py<PyArray1<f64>> {
    Array1::from_vec(v).into_pyarray(py).unbind()
}

fn np2(py: Python<'_>, v: Vec<f64>, rows: usize, cols: usize) -> Py<PyArray2<f64>> {
    // The core always returns rows × cols values; a mismatch is a bug.
    Array2::from_shape_vec((rows, cols), v).expect("core result has its documented shape").into_pyarray(py).unbind()
}

fn npm(py: Python<'_>, m: &DMatrix<f64>) -> Py<PyArray2<f64>> {
    to_array(m).into_pyarray(py).unbind()
}

// ------------------------------------------------------------ coefficients

/// A matrix function of normalized time τ ∈ [0, 1], evaluated in Rust.
///
/// Build one with :func:`sprl.as_coefficient` (or the static constructors);
/// call it with a scalar τ for an ``(rows, cols)`` array, with an array of
/// τ for ``(k, rows, cols)``.
#[pyclass(frozen, module = "sprl._core", name = "Coefficient")]
struct PyCoefficient(Coefficient);

#[pymethods]
impl PyCoefficient {
    /// The same matrix at every τ.
    #[staticmethod]
    fn constant(py: Python<'_>, m: &Bound<'_, PyAny>) -> PyResult<Self> {
        Ok(PyCoefficient(Coefficient::constant(mat(py, m, "constant coefficient")?).or_raise(py)?))
    }

    /// ``Σ_k C_k τ^k`` from ``terms`` of shape ``(degree + 1, rows, cols)``.
    #[staticmethod]
    fn polynomial(py: Python<'_>, terms: &Bound<'_, PyAny>) -> PyResult<Self> {
        let expected = "a (degree + 1, rows, cols) real array";
        let c: PyArrayLike3<'_, f64, AllowTypeChange> = array(py, terms, "polynomial coefficient", expected)?;
        let c = c.as_array();
        let terms = (0..c.dim().0).map(|k| dmatrix(c.index_axis(numpy::ndarray::Axis(0), k))).collect();
        Ok(PyCoefficient(Coefficient::polynomial(terms).or_raise(py)?))
    }

    /// A piecewise cubic in scipy's ``PPoly`` layout: ``breaks`` of shape
    /// ``(p + 1,)`` and ``coeffs`` of shape ``(4, p, rows, cols)``.
    #[staticmethod]
    fn piecewise_cubic(py: Python<'_>, breaks: &Bound<'_, PyAny>, coeffs: &Bound<'_, PyAny>) -> PyResult<Self> {
        let breaks = vector(py, breaks, "piecewise cubic breakpoints")?;
        let expected = "a (4, pieces, rows, cols) real array";
        let c: PyArrayLike4<'_, f64, AllowTypeChange> = array(py, coeffs, "piecewise cubic coefficients", expected)?;
        let c = c.as_array();
        let (deg, pieces, rows, cols) = c.dim();
        if deg != 4 {
            let found = format!("{:?}", c.dim());
            return Err(to_py(
                py,
                SprlError::DimensionMismatch {
                    what: "piecewise cubic coefficients".into(),
                    expected: expected.into(),
                    found,
                },
            ));
        }
        let mut flat = Vec::with_capacity(deg * pieces * rows * cols);
        for i in 0..pieces {
            for d in 0..4 {
                for col in 0..cols {
                    for row in 0..rows {
                        flat.push(c[(d, i, row, col)]);
                    }
                }
            }
        }
        Ok(PyCoefficient(Coefficient::piecewise_cubic(breaks, flat, rows, cols).or_raise(py)?))
    }

    /// Rebuilds a coefficient from :meth:`spec` (pickling).
    #[staticmethod]
    fn from_spec(py: Python<'_>, spec: &Bound<'_, PyTuple>) -> PyResult<Self> {
        let kind: String = spec.get_item(0)?.extract()?;
        match kind.as_str() {
            "constant" => Self::constant(py, &spec.get_item(1)?),
            "polynomial" => Self::polynomial(py, &spec.get_item(1)?),
            "piecewise_cubic" => Self::piecewise_cubic(py, &spec.get_item(1)?, &spec.get_item(2)?),
            other => Err(to_py(
                py,
                SprlError::InvalidArgument {
                    what: "coefficient kind".into(),
                    reason: format!("unknown kind {other:?}"),
                },
            )),
        }
    }

    /// ``"constant"``, ``"polynomial"`` or ``"piecewise_cubic"``.
    #[getter]
    fn kind(&self) -> &'static str {
        match self.0 {
            Coefficient::Constant(_) => "constant",
            Coefficient::Polynomial(_) => "polynomial",
            Coefficient::PiecewiseCubic { .. } => "piecewise_cubic",
        }
    }

    /// ``(rows, cols)``.
    #[getter]
    fn shape(&self) -> (usize, usize) {
        self.0.shape()
    }

    #[getter]
    fn is_constant(&self) -> bool {
        self.0.is_constant()
    }

    /// The representation as ``(kind, *arrays)``.
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let (rows, cols) = self.0.shape();
        match &self.0 {
            Coefficient::Constant(m) => {
                PyTuple::new(py, [self.kind().into_pyobject(py)?.into_any(), npm(py, m).into_bound(py).into_any()])
            }
            Coefficient::Polynomial(terms) => {
                let arr = Array3::from_shape_fn((terms.len(), rows, cols), |(k, i, j)| terms[k][(i, j)]);
                PyTuple::new(py, [self.kind().into_pyobject(py)?.into_any(), arr.into_pyarray(py).into_any()])
            }
            Coefficient::PiecewiseCubic { breaks, coeffs, .. } => {
                let len = rows * cols;
                let pieces = breaks.len() - 1;
                let arr = numpy::ndarray::Array4::from_shape_fn((4, pieces, rows, cols), |(d, i, r, c)| {
                    coeffs[(i * 4 + d) * len + c * rows + r]
                });
                PyTuple::new(
                    py,
                    [
                        self.kind().into_pyobject(py)?.into_any(),
                        np1(py, breaks.clone()).into_bound(py).into_any(),
                        arr.into_pyarray(py).into_any(),
                    ],
                )
            }
        }
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyTuple>,))> {
        let py = slf.py();
        Ok((py.get_type::<PyCoefficient>().getattr("from_spec")?, (slf.get().spec(py)?,)))
    }

    /// The value at ``tau``: ``(rows, cols)`` for a scalar, ``(k, rows, cols)`` for an array.
    fn __call__<'py>(
        &self,
        py: Python<'py>,
        tau: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let view = tau.as_array();
        let scalar = view.ndim() == 0;
        let taus: Vec<f64> = view.iter().copied().collect();
        let (r, cols) = self.0.shape();
        let mut out = Array3::<f64>::zeros((taus.len(), r, cols));
        let mut buf = vec![0.0; r * cols];
        for (k, &t) in taus.iter().enumerate() {
            self.0.eval_into(t, &mut buf);
            for j in 0..cols {
                for i in 0..r {
                    out[(k, i, j)] = buf[j * r + i];
                }
            }
        }
        if scalar {
            Ok(out.index_axis(numpy::ndarray::Axis(0), 0).to_owned().into_pyarray(py).into_any())
        } else {
            Ok(out.into_pyarray(py).into_any())
        }
    }

    fn __repr__(&self) -> String {
        format!("Coefficient(kind={:?}, shape={:?})", self.kind(), self.0.shape())
    }
}

/// `(t, x, u)` samples as numpy arrays.
type SampleArrays = (Py<PyArray1<f64>>, Py<PyArray2<f64>>, Py<PyArray2<f64>>);

// ----------------------------------------------------------------- results

/// Recorded exploration rows (row k covers ``[t[k], t[k+1]]``), in the
/// core; each field reads out as a new array.
#[pyclass(frozen, module = "sprl._core", name = "Rows")]
struct PyRows(Rows);

impl PyRows {
    fn width(&self, which: &str) -> usize {
        let (n, m) = (self.0.n, self.0.m);
        match which {
            "nv" => sprl_core::vech_len(n),
            "nm" => n * m,
            "n" => n,
            _ => m,
        }
    }

    fn block(&self, py: Python<'_>, v: &[f64], width: usize) -> Py<PyArray2<f64>> {
        np2(py, v.to_vec(), self.0.len(), width)
    }
}

#[pymethods]
impl PyRows {
    #[getter]
    fn t(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        np1(py, self.0.t.clone())
    }

    #[getter]
    fn x(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        np2(py, self.0.x.clone(), self.0.len() + 1, self.0.n)
    }

    #[getter]
    fn u(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        np2(py, self.0.u.clone(), self.0.len() + 1, self.0.m)
    }

    #[getter]
    fn dxx(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.block(py, &self.0.dxx, self.width("nv"))
    }

    #[getter]
    fn ixx(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.block(py, &self.0.ixx, self.width("nv"))
    }

    #[getter]
    fn ixu(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.block(py, &self.0.ixu, self.width("nm"))
    }

    #[getter]
    fn ix(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.block(py, &self.0.ix, self.width("n"))
    }

    #[getter]
    fn iu(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.block(py, &self.0.iu, self.width("m"))
    }

    #[getter]
    fn jxx(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.block(py, &self.0.jxx, self.width("nv"))
    }

    #[getter]
    fn jxu(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.block(py, &self.0.jxu, self.width("nm"))
    }

    #[getter]
    fn jx(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.block(py, &self.0.jx, self.width("n"))
    }

    #[getter]
    fn ju(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.block(py, &self.0.ju, self.width("m"))
    }

    #[getter]
    fn j2xx(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.block(py, &self.0.j2xx, self.width("nv"))
    }

    #[getter]
    fn j2xu(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.block(py, &self.0.j2xu, self.width("nm"))
    }

    #[getter]
    fn j2x(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.block(py, &self.0.j2x, self.width("n"))
    }

    #[getter]
    fn j2u(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.block(py, &self.0.j2u, self.width("m"))
    }

    /// ``{name: array}`` of the per-row blocks: dxx, ixx, ixu, ix, iu, jxx, jxu, jx, ju, j2xx, j2xu, j2x, j2u.
    fn blocks<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let r = &self.0;
        let (n, m, nr) = (r.n, r.m, r.len());
        let nv = sprl_core::vech_len(n);
        let d = pyo3::types::PyDict::new(py);
        for (name, v, w) in [
            ("dxx", &r.dxx, nv),
            ("ixx", &r.ixx, nv),
            ("ixu", &r.ixu, n * m),
            ("ix", &r.ix, n),
            ("iu", &r.iu, m),
            ("jxx", &r.jxx, nv),
            ("jxu", &r.jxu, n * m),
            ("jx", &r.jx, n),
            ("ju", &r.ju, m),
            ("j2xx", &r.j2xx, nv),
            ("j2xu", &r.j2xu, n * m),
            ("j2x", &r.j2x, n),
            ("j2u", &r.j2u, m),
        ] {
            d.set_item(name, np2(py, v.clone(), nr, w))?;
        }
        Ok(d)
    }

    fn __len__(&self) -> usize {
        self.0.len()
    }

    /// Rows ``start:stop``.
    fn select(&self, start: usize, stop: usize) -> PyRows {
        PyRows(self.0.select(start, stop))
    }

    /// The rows read backwards in time, β = T − t: the data of (−A, −B).
    fn reversed(&self, horizon: f64) -> PyRows {
        PyRows(self.0.reversed(horizon))
    }

    /// ``"iv"`` for noise-robust rows with instruments, else ``"ls"``.
    #[getter]
    fn estimator(&self) -> &'static str {
        self.0.estimator()
    }

    /// Estimated measurement-noise standard deviation per state (rows from samples), else None.
    #[getter]
    fn noise(&self, py: Python<'_>) -> Option<Py<PyArray1<f64>>> {
        self.0.sampled.as_ref().map(|s| np1(py, s.noise.clone()))
    }

    /// Predicted relative bias of plain least squares on the samples (rows from samples), else None.
    #[getter]
    fn ls_bias(&self) -> Option<f64> {
        self.0.sampled.as_ref().map(|s| s.ls_bias)
    }

    /// The simulator's integrator, "rk4" or "exponential" (simulated rows), else None.
    #[getter]
    fn integrator(&self) -> Option<&'static str> {
        self.0.simulated.as_ref().map(|s| s.integrator)
    }

    /// RK4 steps per interval used (simulated rows), else None.
    #[getter]
    fn substeps(&self) -> Option<usize> {
        self.0.simulated.as_ref().map(|s| s.substeps)
    }

    /// The behaviour loop's largest spectral radius over the episode (simulated rows), else None.
    #[getter]
    fn spectral_radius(&self) -> Option<f64> {
        self.0.simulated.as_ref().map(|s| s.spectral_radius)
    }

    /// Samples each row's weight ramps over at a boundary (rows from samples), else None.
    #[getter]
    fn ramp(&self) -> Option<usize> {
        self.0.sampled.as_ref().map(|s| s.ramp)
    }
}

/// What policy iteration learned.
#[pyclass(frozen, get_all, module = "sprl._core", name = "PiResult")]
struct PyPiResult {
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

/// The exact optimum at the recorded grid points.
#[pyclass(frozen, get_all, module = "sprl._core", name = "ExactTrajectory")]
struct PyExactTrajectory {
    t: Py<PyArray1<f64>>,
    x: Py<PyArray2<f64>>,
    p: Py<PyArray2<f64>>,
    u: Py<PyArray2<f64>>,
    a: Py<PyArray1<f64>>,
    b: Py<PyArray1<f64>>,
    cost: f64,
}

/// A closed-loop run.
#[pyclass(frozen, get_all, module = "sprl._core", name = "Trajectory")]
struct PyTrajectory {
    t: Py<PyArray1<f64>>,
    x: Py<PyArray2<f64>>,
    u: Py<PyArray2<f64>>,
    cost: f64,
}

// ------------------------------------------------------------- the problem

/// Gains and layer matrices of a composite controller (checked: shapes, finite).
#[pyclass(frozen, module = "sprl._core", name = "CompositeGains")]
struct PyCompositeGains(CompositeGains);

#[pymethods]
impl PyCompositeGains {
    #[new]
    fn new(
        py: Python<'_>,
        ka: &Bound<'_, PyAny>,
        kb: &Bound<'_, PyAny>,
        ma: &Bound<'_, PyAny>,
        mb: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let g = CompositeGains::new(mat(py, ka, "Ka")?, mat(py, kb, "Kb")?, mat(py, ma, "Ma")?, mat(py, mb, "Mb")?);
        Ok(PyCompositeGains(g.or_raise(py)?))
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyType>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let g = &slf.get().0;
        let args = (npm(py, &g.ka), npm(py, &g.kb), npm(py, &g.ma), npm(py, &g.mb)).into_pyobject(py)?;
        Ok((py.get_type::<PyCompositeGains>(), args))
    }

    /// ``(a, b) = (x_a(0), x_b(T))`` splitting ``x0`` and ``xT`` over ``horizon``.
    fn layer_split<'py>(
        &self,
        py: Python<'py>,
        horizon: f64,
        x0: &Bound<'py, PyAny>,
        xt: &Bound<'py, PyAny>,
    ) -> PyResult<VectorPair> {
        let (x0, xt) = (vector(py, x0, "x0")?, vector(py, xt, "xT")?);
        let (a, b) = run(py, || sprl_core::layer_split(&self.0, horizon, &x0, &xt))?;
        Ok((np1(py, a), np1(py, b)))
    }

    /// The paper's switching time ``t_c`` with ``x_a(t_c) = x_b(t_c)`` (n = 1 only).
    fn switching_time(
        &self,
        py: Python<'_>,
        horizon: f64,
        x0: &Bound<'_, PyAny>,
        xt: &Bound<'_, PyAny>,
    ) -> PyResult<f64> {
        let (x0, xt) = (vector(py, x0, "x0")?, vector(py, xt, "xT")?);
        run(py, || sprl_core::switching_time(&self.0, horizon, &x0, &xt))
    }
}

/// The validated fixed-endpoint LQ problem, built once and kept by
/// :class:`sprl.Problem`.
#[pyclass(frozen, module = "sprl._core", name = "LqProblem")]
struct PyLqProblem(LqProblem);

#[pymethods]
impl PyLqProblem {
    #[new]
    #[pyo3(signature = (a, b, q, r, horizon, x0, xt))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        a: &PyCoefficient,
        b: &PyCoefficient,
        q: &PyCoefficient,
        r: &PyCoefficient,
        horizon: f64,
        x0: &Bound<'_, PyAny>,
        xt: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let (x0, xt) = (vector(py, x0, "x0")?, vector(py, xt, "xT")?);
        let (a, b, q, r) = (a.0.clone(), b.0.clone(), q.0.clone(), r.0.clone());
        let problem = run(py, move || LqProblem::new(Plant::new(a, b, horizon)?, q, r, x0, xt))?;
        Ok(PyLqProblem(problem))
    }

    #[getter]
    fn states(&self) -> usize {
        self.0.states()
    }

    #[getter]
    fn inputs(&self) -> usize {
        self.0.inputs()
    }

    #[getter]
    fn horizon(&self) -> f64 {
        self.0.horizon()
    }

    #[getter]
    fn x0(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        np1(py, self.0.x0.clone())
    }

    #[getter(xT)]
    fn xt(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        np1(py, self.0.xt.clone())
    }

    /// The coefficients as validated: A, B and the symmetric parts of Q, R.
    #[getter]
    fn coefficients(&self) -> (PyCoefficient, PyCoefficient, PyCoefficient, PyCoefficient) {
        let p = &self.0;
        (
            PyCoefficient(p.plant.a.clone()),
            PyCoefficient(p.plant.b.clone()),
            PyCoefficient(p.q.clone()),
            PyCoefficient(p.r.clone()),
        )
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyType>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let p = &slf.get().0;
        let (a, b, q, r) = slf.get().coefficients();
        let args = (a, b, q, r, p.horizon(), np1(py, p.x0.clone()), np1(py, p.xt.clone())).into_pyobject(py)?;
        Ok((py.get_type::<PyLqProblem>(), args))
    }

    /// The plant (A, B and the horizon), the thing exploration runs on.
    #[getter]
    fn plant(&self) -> PyPlant {
        PyPlant(self.0.plant.clone())
    }

    /// The exact optimum on ``grid`` from ``P_a(T)`` and ``P_b(0)``.
    fn solve_dichotomy(
        &self,
        py: Python<'_>,
        pa_end: &Bound<'_, PyAny>,
        pb_start: &Bound<'_, PyAny>,
        grid: &Bound<'_, PyAny>,
        record_every: i64,
    ) -> PyResult<PyExactTrajectory> {
        let (pa, pb) = (mat(py, pa_end, "pa_end")?, mat(py, pb_start, "pb_start")?);
        let grid = vector(py, grid, "grid")?;
        let res = run(py, || sprl_core::solve_dichotomy(&self.0, &pa, &pb, &grid, count(record_every)))?;
        let (len, n, m) = (res.t.len(), self.0.states(), self.0.inputs());
        Ok(PyExactTrajectory {
            t: np1(py, res.t),
            x: np2(py, res.x, len, n),
            p: np2(py, res.p, len, n),
            u: np2(py, res.u, len, m),
            a: np1(py, res.a),
            b: np1(py, res.b),
            cost: res.cost,
        })
    }

    /// A composite controller in closed loop on this plant, RK4 step ``h``.
    #[pyo3(signature = (gains, form, *, h, steps, record_every, replan_every = 1, stop_before = None))]
    #[allow(clippy::too_many_arguments)]
    fn simulate_composite(
        &self,
        py: Python<'_>,
        gains: &PyCompositeGains,
        form: &str,
        h: f64,
        steps: i64,
        record_every: i64,
        replan_every: i64,
        stop_before: Option<f64>,
    ) -> PyResult<PyTrajectory> {
        let form = match form {
            "additive" => Form::Additive,
            "feedback" => Form::Feedback,
            "switching" => Form::Switching,
            "replanned" => Form::Replanned { every: count(replan_every), stop_before },
            other => {
                let reason = format!("unknown form {other:?}; use 'additive', 'feedback', 'switching' or 'replanned'");
                return Err(to_py(py, SprlError::InvalidArgument { what: "form".into(), reason }));
            }
        };
        let grid = SimGrid { h, steps: count(steps), record_every: count(record_every) };
        let traj = run(py, || sprl_core::simulate_composite(&self.0, &gains.0, form, &grid))?;
        let (len, n, m) = (traj.t.len(), self.0.states(), self.0.inputs());
        Ok(PyTrajectory { t: np1(py, traj.t), x: np2(py, traj.x, len, n), u: np2(py, traj.u, len, m), cost: traj.cost })
    }
}

// --------------------------------------------------------------- learning

/// Rows from recorded boundary states and interval integrals (δxx computed).
#[pyfunction]
#[pyo3(signature = (t, x, u, *, ixx, ixu, ix, iu, jxx, jxu, jx, ju, j2xx, j2xu, j2x, j2u))]
#[allow(clippy::too_many_arguments)]
fn rows_from_parts<'py>(
    py: Python<'py>,
    t: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
    ixx: &Bound<'py, PyAny>,
    ixu: &Bound<'py, PyAny>,
    ix: &Bound<'py, PyAny>,
    iu: &Bound<'py, PyAny>,
    jxx: &Bound<'py, PyAny>,
    jxu: &Bound<'py, PyAny>,
    jx: &Bound<'py, PyAny>,
    ju: &Bound<'py, PyAny>,
    j2xx: &Bound<'py, PyAny>,
    j2xu: &Bound<'py, PyAny>,
    j2x: &Bound<'py, PyAny>,
    j2u: &Bound<'py, PyAny>,
) -> PyResult<PyRows> {
    let t = vector(py, t, "t")?;
    let (xa, ua) = (arr2(py, x, "x")?, arr2(py, u, "u")?);
    let ((x, _, n), (u, _, m)) = (rows_of(&xa), rows_of(&ua));
    let named = [
        (ixx, "ixx"),
        (ixu, "ixu"),
        (ix, "ix"),
        (iu, "iu"),
        (jxx, "jxx"),
        (jxu, "jxu"),
        (jx, "jx"),
        (ju, "ju"),
        (j2xx, "j2xx"),
        (j2xu, "j2xu"),
        (j2x, "j2x"),
        (j2u, "j2u"),
    ];
    let mut parts = Vec::with_capacity(named.len());
    for (a, name) in named {
        parts.push(rows_of(&arr2(py, a, name)?).0.into_owned());
    }
    let [ixx, ixu, ix, iu, jxx, jxu, jx, ju, j2xx, j2xu, j2x, j2u]: [Vec<f64>; 12] =
        parts.try_into().expect("twelve blocks");
    let integrals = RowIntegrals { ixx, ixu, ix, iu, jxx, jxu, jx, ju, j2xx, j2xu, j2x, j2u };
    let (x, u) = (x.into_owned(), u.into_owned());
    Ok(PyRows(run(py, move || Rows::from_parts(n, m, t, x, u, integrals))?))
}

/// The exploration input ``-K0 x + Σ amplitude sin(ω t + φ)`` from numpy arrays.
fn exploration_from(
    py: Python<'_>,
    k0: &Bound<'_, PyAny>,
    frequencies: &Bound<'_, PyAny>,
    phases: &Bound<'_, PyAny>,
    amplitude: &Bound<'_, PyAny>,
) -> PyResult<Exploration> {
    Exploration::new(
        mat(py, k0, "k0")?,
        mat(py, frequencies, "frequencies")?,
        mat(py, phases, "phases")?,
        vector(py, amplitude, "amplitude")?,
    )
    .or_raise(py)
}

/// A linear plant ``dx/dt = A(τ) x + B(τ) u`` on ``[0, T]``: what exploration
/// runs on (the learner reads only its rows).
#[pyclass(frozen, module = "sprl._core", name = "Plant")]
struct PyPlant(Plant);

#[pymethods]
impl PyPlant {
    #[new]
    fn new(py: Python<'_>, a: &PyCoefficient, b: &PyCoefficient, horizon: f64) -> PyResult<Self> {
        let (a, b) = (a.0.clone(), b.0.clone());
        Ok(PyPlant(run(py, move || Plant::new(a, b, horizon))?))
    }

    #[getter]
    fn states(&self) -> usize {
        self.0.states()
    }

    #[getter]
    fn inputs(&self) -> usize {
        self.0.inputs()
    }

    #[getter]
    fn horizon(&self) -> f64 {
        self.0.horizon
    }

    /// The largest spectral radius of ``A(τ) − B(τ) K`` over ``t ∈ [t0, t1]``.
    fn loop_spectral_radius(&self, py: Python<'_>, k: &Bound<'_, PyAny>, t0: f64, t1: f64) -> PyResult<f64> {
        let k = mat(py, k, "K")?;
        if k.shape() != (self.0.inputs(), self.0.states()) {
            return Err(to_py(
                py,
                SprlError::DimensionMismatch {
                    what: "K".into(),
                    expected: format!("({}, {})", self.0.inputs(), self.0.states()),
                    found: format!("{:?}", k.shape()),
                },
            ));
        }
        Ok(py.detach(|| self.0.loop_spectral_radius(&k, t0, t1)))
    }

    #[getter]
    fn is_time_invariant(&self) -> bool {
        self.0.is_time_invariant()
    }

    /// ``(A, B)`` as coefficients of τ.
    #[getter]
    fn coefficients(&self) -> (PyCoefficient, PyCoefficient) {
        (PyCoefficient(self.0.a.clone()), PyCoefficient(self.0.b.clone()))
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyType>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let (a, b) = slf.get().coefficients();
        let args = (a, b, slf.get().0.horizon).into_pyobject(py)?;
        Ok((py.get_type::<PyPlant>(), args))
    }

    /// One exploration episode under ``u = -K0 x + e(t)`` from ``x0`` over ``[t0, t1]``.
    #[pyo3(signature = (x0, t0, t1, *, interval, substeps, k0, frequencies, phases, amplitude))]
    #[allow(clippy::too_many_arguments)]
    fn collect(
        &self,
        py: Python<'_>,
        x0: &Bound<'_, PyAny>,
        t0: f64,
        t1: f64,
        interval: f64,
        substeps: i64,
        k0: &Bound<'_, PyAny>,
        frequencies: &Bound<'_, PyAny>,
        phases: &Bound<'_, PyAny>,
        amplitude: &Bound<'_, PyAny>,
    ) -> PyResult<PyRows> {
        let x0 = vector(py, x0, "x0")?;
        let exploration = exploration_from(py, k0, frequencies, phases, amplitude)?;
        let sampling = Sampling::over(t0, t1, interval, count(substeps)).or_raise(py)?;
        Ok(PyRows(run(py, || sprl_core::collect(&self.0, &exploration, &x0, &sampling))?))
    }

    /// The states and behaviour inputs of an exploration episode at every
    /// RK4 step: ``(t (k,), x (k, n), u (k, m))`` with ``k = rows·substeps + 1``.
    #[pyo3(signature = (x0, t0, t1, *, interval, substeps, k0, frequencies, phases, amplitude))]
    #[allow(clippy::too_many_arguments)]
    fn collect_samples(
        &self,
        py: Python<'_>,
        x0: &Bound<'_, PyAny>,
        t0: f64,
        t1: f64,
        interval: f64,
        substeps: i64,
        k0: &Bound<'_, PyAny>,
        frequencies: &Bound<'_, PyAny>,
        phases: &Bound<'_, PyAny>,
        amplitude: &Bound<'_, PyAny>,
    ) -> PyResult<SampleArrays> {
        let x0 = vector(py, x0, "x0")?;
        let exploration = exploration_from(py, k0, frequencies, phases, amplitude)?;
        let sampling = Sampling::over(t0, t1, interval, count(substeps)).or_raise(py)?;
        let (t, x, u) = run(py, || sprl_core::collect_samples(&self.0, &exploration, &x0, &sampling))?;
        let (k, n, m) = (t.len(), self.0.states(), self.0.inputs());
        Ok((np1(py, t), np2(py, x, k, n), np2(py, u, k, m)))
    }
}

/// One exploration episode of a black-box plant ``f(t, x, u) -> dx/dt`` (a
/// Python callable, called back at every RK4 stage with the GIL held), with
/// the same episode at half the step attached for the error estimate. An
/// exception raised by ``f`` propagates unchanged.
#[pyfunction]
#[pyo3(signature = (f, n, m, x0, t0, t1, *, interval, substeps, k0, frequencies, phases, amplitude))]
#[allow(clippy::too_many_arguments)]
fn collect_function(
    py: Python<'_>,
    f: &Bound<'_, PyAny>,
    n: usize,
    m: usize,
    x0: &Bound<'_, PyAny>,
    t0: f64,
    t1: f64,
    interval: f64,
    substeps: i64,
    k0: &Bound<'_, PyAny>,
    frequencies: &Bound<'_, PyAny>,
    phases: &Bound<'_, PyAny>,
    amplitude: &Bound<'_, PyAny>,
) -> PyResult<PyRows> {
    let x0 = vector(py, x0, "x0")?;
    let exploration = exploration_from(py, k0, frequencies, phases, amplitude)?;
    let sampling = Sampling::over(t0, t1, interval, count(substeps)).or_raise(py)?;
    let mut raised: Option<PyErr> = None;
    let mut call = |t: f64, x: &[f64], u: &[f64], dx: &mut [f64]| -> Result<(), SprlError> {
        let result = (|| -> PyResult<()> {
            let out = f.call1((t, PyArray1::from_slice(py, x), PyArray1::from_slice(py, u)))?;
            let v = vector(py, &out, "the plant function's dx/dt")?;
            if v.len() != dx.len() {
                return Err(to_py(
                    py,
                    SprlError::DimensionMismatch {
                        what: "the plant function's dx/dt".into(),
                        expected: format!("{} values (states)", dx.len()),
                        found: format!("{}", v.len()),
                    },
                ));
            }
            dx.copy_from_slice(&v);
            Ok(())
        })();
        result.map_err(|e| {
            raised = Some(e);
            SprlError::InvalidArgument { what: "plant function".into(), reason: "raised an exception".into() }
        })
    };
    let rows = sprl_core::collect_function_refined((n, m), &mut call, &exploration, &x0, &sampling);
    if let Some(e) = raised {
        return Err(e);
    }
    Ok(PyRows(rows.or_raise(py)?))
}

/// Rows of ``per`` sample steps from uniform samples ``x`` (k, n) and ``u`` (k, m)
/// starting at ``t0``, ``h`` apart (see ``sprl.rows_from_samples``).
#[pyfunction]
#[pyo3(signature = (x, u, *, t0, h, per, estimator))]
fn rows_from_samples<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
    t0: f64,
    h: f64,
    per: usize,
    estimator: &str,
) -> PyResult<PyRows> {
    let estimator = sprl_core::Estimator::parse(estimator).map_err(|e| to_py(py, e))?;
    let (xa, ua) = (arr2(py, x, "x")?, arr2(py, u, "u")?);
    let ((x, kx, n), (u, ku, m)) = (rows_of(&xa), rows_of(&ua));
    if kx != ku {
        return Err(to_py(
            py,
            SprlError::DimensionMismatch {
                what: "x, u".into(),
                expected: "the same number of samples".into(),
                found: format!("{kx} and {ku}"),
            },
        ));
    }
    let (x, u) = (x.into_owned(), u.into_owned());
    Ok(PyRows(run(py, move || sprl_core::rows_from_samples(t0, h, (n, m), &x, &u, per, estimator))?))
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
fn policy_iteration<'py>(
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
struct PyErrorEstimate {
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
            limited_by: e.limited_by.name(),
            advice: e.limited_by.advice(),
        }
    }
}

#[pymethods]
impl PyErrorEstimate {
    fn __repr__(&self) -> String {
        format!(
            "ErrorEstimate(total={:.3e}, statistical={:.3e}, drift={:.3e}, limited_by={:?})",
            self.total, self.statistical, self.drift, self.limited_by
        )
    }
}

/// A gain learned from one window, with its error estimate.
#[pyclass(frozen, get_all, module = "sprl._core", name = "Learned")]
struct PyLearned {
    pi: Py<PyPiResult>,
    estimate: Py<PyErrorEstimate>,
    rows: usize,
    window: f64,
    drift: bool,
    /// ``(A0, B0)`` at the window's start, or None if the data do not identify it.
    pair: Option<MatrixPair>,
    /// Windows tried: ``(rows, length, estimate or None, error message or None)``.
    trials: Vec<TrialTuple>,
}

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

fn learned(py: Python<'_>, l: &Learned, trials: &[Trial]) -> PyResult<PyLearned> {
    let trials = trials
        .iter()
        .map(|t| {
            let (est, err) = match &t.outcome {
                Ok(e) => (Some(Py::new(py, PyErrorEstimate::from(*e))?), None),
                Err(e) => (None, Some(e.to_string())),
            };
            Ok((t.rows, t.window, est, err))
        })
        .collect::<PyResult<Vec<_>>>()?;
    Ok(PyLearned {
        pi: Py::new(py, pi_result(py, &l.pi))?,
        estimate: Py::new(py, PyErrorEstimate::from(l.estimate))?,
        rows: l.rows,
        window: l.window,
        drift: l.drift,
        pair: l.pair.as_ref().map(|(a, b)| (npm(py, a), npm(py, b))),
        trials,
    })
}

/// Learns a regulator from ``rows`` (a window in the regulator's own time,
/// starting at its endpoint): from all rows, or, with ``min_rows`` and
/// ``max_rows``, from the prefix of ``min_rows · 2^j`` rows whose estimated
/// error is smallest. Raises ``AccuracyError`` when the estimate exceeds
/// ``max_error``.
#[pyfunction]
#[pyo3(signature = (rows, q, r, k0, *, tol, max_iter, rank_rtol, drift, max_error, min_rows = None, max_rows = None))]
#[allow(clippy::too_many_arguments)]
fn learn<'py>(
    py: Python<'py>,
    rows: &PyRows,
    q: &Bound<'py, PyAny>,
    r: &Bound<'py, PyAny>,
    k0: &Bound<'py, PyAny>,
    tol: f64,
    max_iter: i64,
    rank_rtol: f64,
    drift: bool,
    max_error: f64,
    min_rows: Option<usize>,
    max_rows: Option<usize>,
) -> PyResult<PyLearned> {
    let (q, r, k0) = (mat(py, q, "q")?, mat(py, r, "r")?, mat(py, k0, "k0")?);
    if max_error.is_nan() || max_error <= 0.0 {
        return Err(to_py(
            py,
            SprlError::InvalidArgument { what: "max_error".into(), reason: format!("must be > 0, got {max_error}") },
        ));
    }
    let opts = LearnOptions { pi: PiOptions { tol, max_iter: count(max_iter), rank_rtol }, drift, max_error };
    let data = &rows.0;
    let (best, trials) = run(py, || match (min_rows, max_rows) {
        (Some(lo), Some(hi)) => sprl_core::learn_auto(data, &q, &r, &k0, &opts, lo, hi),
        _ => sprl_core::learn_window(data, &q, &r, &k0, &opts).map(|l| (l, Vec::new())),
    })?;
    let out = learned(py, &best, &trials)?;
    run(py, || sprl_core::accept(best, &opts))?;
    Ok(out)
}

/// The frozen pair ``(A0, B0)`` at the start of ``rows`` (with ``drift``:
/// corrected for a linear drift across them); None if unidentifiable.
#[pyfunction]
#[allow(clippy::type_complexity)]
fn window_pair(py: Python<'_>, rows: &PyRows, drift: bool) -> Option<MatrixPair> {
    let pair = py.detach(|| sprl_core::Window::new(&rows.0).frozen_pair(usize::from(drift)));
    pair.map(|(a, b)| (npm(py, &a), npm(py, &b)))
}

/// Numerical rank of the column-normalized ``[Ixx, Ixu]`` and its singular values.
#[pyfunction]
#[pyo3(signature = (ixx, ixu, n, m, *, rtol))]
fn excitation_rank<'py>(
    py: Python<'py>,
    ixx: &Bound<'py, PyAny>,
    ixu: &Bound<'py, PyAny>,
    n: usize,
    m: usize,
    rtol: f64,
) -> PyResult<(usize, Py<PyArray1<f64>>)> {
    let (rank, sv) = excitation(py, ixx, ixu, n, m, |data| sprl_core::excitation_rank(data, rtol))?;
    Ok((rank, np1(py, sv)))
}

/// The rank of ``[Ixx, Ixu]``; raises ``ExcitationError`` (with ``rank``,
/// ``needed``, ``rows``, ``rtol``) when it is below ``n(n+1)/2 + mn``.
#[pyfunction]
#[pyo3(signature = (ixx, ixu, n, m, *, rtol))]
fn require_excitation<'py>(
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
fn frozen_pair<'py>(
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

/// Solves the layer split ``[[I, Ψ], [Φ, I]] [a; b] = [x0; xT]``.
#[pyfunction]
fn solve_split<'py>(
    py: Python<'py>,
    phi: &Bound<'py, PyAny>,
    psi: &Bound<'py, PyAny>,
    x0: &Bound<'py, PyAny>,
    xt: &Bound<'py, PyAny>,
) -> PyResult<VectorPair> {
    let (phi, psi) = (mat(py, phi, "phi")?, mat(py, psi, "psi")?);
    let (x0, xt) = (vector(py, x0, "x0")?, vector(py, xt, "xT")?);
    let (a, b) = run(py, || sprl_core::solve_split(&phi, &psi, &x0, &xt))?;
    Ok((np1(py, a), np1(py, b)))
}

/// Checks the numeric learning options; raises ``InvalidArgumentError`` naming the first bad one.
#[pyfunction]
#[pyo3(signature = (*, interval, substeps, tol, max_iter, rank_rtol))]
fn check_learning_options(
    py: Python<'_>,
    interval: f64,
    substeps: i64,
    tol: f64,
    max_iter: i64,
    rank_rtol: f64,
) -> PyResult<()> {
    Sampling::check(interval, count(substeps)).or_raise(py)?;
    PiOptions { tol, max_iter: count(max_iter), rank_rtol }.validate().or_raise(py)
}

/// ``n(n+1)/2 + mn``: the unknowns of one policy-iteration solve, and the
/// rank Assumption 3 asks of ``[Ixx, Ixu]``.
#[pyfunction]
fn unknowns(n: usize, m: usize) -> usize {
    sprl_core::unknowns(n, m)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    error_types(m.py())?;
    m.add_class::<PyCoefficient>()?;
    m.add_class::<PyLqProblem>()?;
    m.add_class::<PyCompositeGains>()?;
    m.add_class::<PyRows>()?;
    m.add_class::<PyPiResult>()?;
    m.add_class::<PyExactTrajectory>()?;
    m.add_class::<PyTrajectory>()?;
    m.add_class::<PyErrorEstimate>()?;
    m.add_class::<PyLearned>()?;
    m.add_function(wrap_pyfunction!(learn, m)?)?;
    m.add_function(wrap_pyfunction!(window_pair, m)?)?;
    m.add_function(wrap_pyfunction!(rows_from_parts, m)?)?;
    m.add_function(wrap_pyfunction!(rows_from_samples, m)?)?;
    m.add_function(wrap_pyfunction!(collect_function, m)?)?;
    m.add_class::<PyPlant>()?;
    m.add_function(wrap_pyfunction!(policy_iteration, m)?)?;
    m.add_function(wrap_pyfunction!(excitation_rank, m)?)?;
    m.add_function(wrap_pyfunction!(require_excitation, m)?)?;
    m.add_function(wrap_pyfunction!(frozen_pair, m)?)?;
    m.add_function(wrap_pyfunction!(solve_split, m)?)?;
    m.add_function(wrap_pyfunction!(check_learning_options, m)?)?;
    m.add_function(wrap_pyfunction!(unknowns, m)?)?;
    m.add("DEFAULT_RANK_RTOL", sprl_core::DEFAULT_RANK_RTOL)?;
    m.add("LAYER_CUTOFF", sprl_core::LAYER_CUTOFF)?;
    m.add("MAX_SPLIT_GAIN", sprl_core::sim::MAX_SPLIT_GAIN)?;
    m.add("RHO_STEP", sprl_core::plant::RHO_STEP)?;
    // Long core loops poll for Ctrl-C (with the GIL released they cannot see it otherwise).
    sprl_core::interrupt::set_check(signals_pending);
    m.add("MAX_STEPS", sprl_core::plant::MAX_STEPS)?;
    m.add("MAX_SINES", sprl_core::explore::MAX_SINES)?;
    m.add("VERSION", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
