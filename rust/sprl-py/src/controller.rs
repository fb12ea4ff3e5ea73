//! Composite controllers: gains and layer matrices, and the layer split.
use pyo3::prelude::*;
use pyo3::types::{PyTuple, PyType};
use sprl_core::CompositeGains;

use crate::convert::{mat, np1, npm, vector, VectorPair};
use crate::errors::{run, OrRaise};

/// Gains and layer matrices of a composite controller (checked: shapes, finite).
#[pyclass(frozen, module = "sprl._core", name = "CompositeGains")]
pub(crate) struct PyCompositeGains(pub(crate) CompositeGains);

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

/// Solves the layer split ``[[I, Ψ], [Φ, I]] [a; b] = [x0; xT]``.
#[pyfunction]
pub(crate) fn solve_split<'py>(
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
