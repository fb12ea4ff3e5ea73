//! The core's Riccati root checks for the Python `lqr`: scipy finds a root, the
//! core polishes it by Newton–Kleinman steps and judges it (one owner of the check).
use numpy::PyArray2;
use pyo3::prelude::*;

use crate::convert::{mat, npm};
use crate::errors::run;

/// A polished root as Python receives it.
type Root = (Py<PyArray2<f64>>, Py<PyArray2<f64>>, f64, f64);

/// ``(K, P, largest closed-loop Re λ, relative residual)`` of the stabilizing
/// root polished from ``p0``; ``AssumptionError`` when there is none to rounding.
#[pyfunction]
pub(crate) fn polish_care<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    r: &Bound<'py, PyAny>,
    p0: &Bound<'py, PyAny>,
) -> PyResult<Root> {
    let (a, b, q, r, p0) = (mat(py, a, "A")?, mat(py, b, "B")?, mat(py, q, "Q")?, mat(py, r, "R")?, mat(py, p0, "P")?);
    let root = run(py, || sprl_core::riccati::polish_root(&a, &b, &q, &r, &p0))?;
    Ok((npm(py, &root.k), npm(py, &root.p), root.closed_loop_re, root.residual))
}
