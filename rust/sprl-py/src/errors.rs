//! Each core error variant as one `sprl.errors` class (looked up once at
//! module init), and [`run`]: the core called without the GIL, panics caught.
use std::panic::{catch_unwind, AssertUnwindSafe};

use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::PyType;
use sprl_core::SprlError;

use crate::learn::PyErrorEstimate;

/// The `sprl.errors` classes, looked up once at module init.
struct ErrorTypes {
    shape: Py<PyType>,
    non_finite: Py<PyType>,
    invalid_argument: Py<PyType>,
    assumption: Py<PyType>,
    not_positive_definite: Py<PyType>,
    excitation: Py<PyType>,
    divergence: Py<PyType>,
    no_convergence: Py<PyType>,
    accuracy: Py<PyType>,
    out_of_memory: Py<PyType>,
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
            assumption: get("AssumptionError")?,
            not_positive_definite: get("NotPositiveDefiniteError")?,
            excitation: get("ExcitationError")?,
            divergence: get("DivergenceError")?,
            no_convergence: get("NoConvergenceError")?,
            accuracy: get("AccuracyError")?,
            out_of_memory: get("OutOfMemoryError")?,
            internal: get("InternalError")?,
        })
    })
}

/// Resolves the error classes once, at module init.
pub(crate) fn init(py: Python<'_>) -> PyResult<()> {
    error_types(py).map(|_| ())
}

/// Whether Python has a pending signal (Ctrl-C): briefly takes the GIL to run the handlers.
pub(crate) fn signals_pending() -> bool {
    Python::attach(|py| py.check_signals().is_err())
}

/// The `sprl.errors` instance for `err`, with its structured fields attached.
pub(crate) fn to_py(py: Python<'_>, err: SprlError) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let types = error_types(py)?;
        let cls = match &err {
            SprlError::DimensionMismatch { .. } => &types.shape,
            SprlError::NonFinite { .. } => &types.non_finite,
            SprlError::InvalidArgument { .. } => &types.invalid_argument,
            SprlError::Assumption { .. } => &types.assumption,
            SprlError::NotPositiveDefinite { .. } => &types.not_positive_definite,
            SprlError::RankDeficient { .. } => &types.excitation,
            SprlError::Divergence { .. } => &types.divergence,
            SprlError::NoConvergence { .. } => &types.no_convergence,
            SprlError::Accuracy { .. } => &types.accuracy,
            SprlError::OutOfMemory { .. } => &types.out_of_memory,
            SprlError::Interrupted => return Ok(PyErr::new::<pyo3::exceptions::PyKeyboardInterrupt, _>(())),
        };
        let exc = cls.bind(py).call1((err.to_string(),))?;
        match &err {
            SprlError::RankDeficient { rank, needed, rows, rtol, regressor, unexcited } => {
                exc.setattr("regressor", regressor.name())?;
                // Otherwise the class's None.
                if let Some((w, v)) = unexcited {
                    exc.setattr("unexcited", (w.clone().into_pyarray(py), v.clone().into_pyarray(py)))?;
                }
                exc.setattr("rank", *rank)?;
                exc.setattr("needed", *needed)?;
                exc.setattr("rows", *rows)?;
                exc.setattr("rtol", *rtol)?;
            }
            SprlError::Divergence { iteration, .. } => exc.setattr("iteration", *iteration)?,
            SprlError::OutOfMemory { bytes, available, .. } => {
                exc.setattr("bytes", *bytes)?;
                exc.setattr("available", *available)?;
            }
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

pub(crate) trait OrRaise<T> {
    fn or_raise(self, py: Python<'_>) -> PyResult<T>;
}

impl<T> OrRaise<T> for Result<T, SprlError> {
    fn or_raise(self, py: Python<'_>) -> PyResult<T> {
        self.map_err(|e| to_py(py, e))
    }
}

/// Runs `f` without the GIL; a panic becomes `sprl.errors.InternalError`
/// instead of a `PanicException`.
pub(crate) fn run<T: Send, F: FnOnce() -> Result<T, SprlError> + Send>(py: Python<'_>, f: F) -> PyResult<T> {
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
