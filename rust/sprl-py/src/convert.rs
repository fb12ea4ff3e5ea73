//! Arrays in and out: the one conversion rule for every array that enters the
//! core (real dtypes only, any memory order, copied into row-major order when
//! not C-ordered) and the numpy arrays results come back as.
use std::borrow::Cow;

use numpy::ndarray::{Array1, Array2, ArrayView2};
use numpy::{AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArrayLike1, PyArrayLike2};
use pyo3::prelude::*;
use sprl_core::nalgebra::DMatrix;
use sprl_core::SprlError;

use crate::errors::to_py;

pub(crate) type Arr1<'py> = PyArrayLike1<'py, f64, AllowTypeChange>;
pub(crate) type Arr2<'py> = PyArrayLike2<'py, f64, AllowTypeChange>;
/// A pair of vectors handed back to Python, e.g. the layer split (a, b).
pub(crate) type VectorPair = (Py<PyArray1<f64>>, Py<PyArray1<f64>>);
/// A pair of matrices handed back to Python, e.g. a frozen pair (A, B).
pub(crate) type MatrixPair = (Py<PyArray2<f64>>, Py<PyArray2<f64>>);

// ---------------------------------------------------------------- arrays in

pub(crate) fn shape_error(py: Python<'_>, name: &str, expected: &str, found: &Bound<'_, PyAny>) -> PyErr {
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

/// `numpy.asarray(obj)`, refusing boolean, complex, object, string and time
/// dtypes: numpy's forced cast would silently drop an imaginary part.
pub(crate) fn real_array<'py>(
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
    // Booleans are not numbers (the Python side's rule too: `_arrays.as_real_array`).
    if !matches!(kind.as_str(), "f" | "i" | "u") {
        return Err(shape_error(py, name, expected, obj));
    }
    Ok(arr)
}

/// A real array of fixed dimension, dtype converted; anything else
/// (strings, objects, complex, wrong dimension) is a typed `ShapeError`.
pub(crate) fn array<'py, T: FromPyObjectOwned<'py>>(
    py: Python<'py>,
    obj: &Bound<'py, PyAny>,
    name: &str,
    expected: &str,
) -> PyResult<T> {
    let arr = real_array(py, obj, name, expected)?;
    arr.extract::<T>().map_err(|_| shape_error(py, name, expected, &arr))
}

pub(crate) fn arr1<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Arr1<'py>> {
    array(py, obj, name, "a 1-D array of real numbers")
}

pub(crate) fn arr2<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Arr2<'py>> {
    array(py, obj, name, "a 2-D array of real numbers")
}

pub(crate) fn dmatrix(view: ArrayView2<'_, f64>) -> DMatrix<f64> {
    let (r, c) = view.dim();
    DMatrix::from_fn(r, c, |i, j| view[(i, j)])
}

pub(crate) fn mat<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>, name: &str) -> PyResult<DMatrix<f64>> {
    Ok(dmatrix(arr2(py, obj, name)?.as_array()))
}

pub(crate) fn vector<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Vec<f64>> {
    Ok(arr1(py, obj, name)?.as_array().iter().copied().collect())
}

/// The row-major values of a 2-D array: borrowed when it is C-ordered, else
/// copied in logical (row-major) order. The one layout rule for every array
/// handed to the core as a flat slice: rust-numpy's `as_slice` also succeeds
/// on Fortran-ordered arrays, whose memory is column-major.
pub(crate) fn rows_of<'a>(a: &'a Arr2<'_>) -> (Cow<'a, [f64]>, usize, usize) {
    let view = a.as_array();
    let (r, c) = view.dim();
    let data = match view.to_slice() {
        Some(s) => Cow::Borrowed(s),
        None => Cow::Owned(view.iter().copied().collect()),
    };
    (data, r, c)
}

/// A count option: negative values become 0, which the core refuses by name.
pub(crate) fn count(v: i64) -> usize {
    usize::try_from(v).unwrap_or(0)
}

// --------------------------------------------------------------- arrays out

pub(crate) fn to_array(m: &DMatrix<f64>) -> Array2<f64> {
    Array2::from_shape_fn(m.shape(), |(i, j)| m[(i, j)])
}

pub(crate) fn np1(py: Python<'_>, v: Vec<f64>) -> Py<PyArray1<f64>> {
    Array1::from_vec(v).into_pyarray(py).unbind()
}

pub(crate) fn np2(py: Python<'_>, v: Vec<f64>, rows: usize, cols: usize) -> Py<PyArray2<f64>> {
    // The core always returns rows × cols values; a mismatch is a bug.
    Array2::from_shape_vec((rows, cols), v).expect("core result has its documented shape").into_pyarray(py).unbind()
}

pub(crate) fn npm(py: Python<'_>, m: &DMatrix<f64>) -> Py<PyArray2<f64>> {
    to_array(m).into_pyarray(py).unbind()
}
