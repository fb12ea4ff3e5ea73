//! Coefficient functions of τ, built and evaluated in the core.
use numpy::ndarray::Array3;
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLike3, PyArrayLike4, PyArrayLikeDyn};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use sprl_core::{Coefficient, SprlError};

use crate::convert::{array, dmatrix, mat, np1, npm, vector};
use crate::errors::{to_py, OrRaise};

// ------------------------------------------------------------ coefficients

/// A matrix function of normalized time τ ∈ [0, 1], evaluated in Rust.
///
/// Build one with :func:`sprl.as_coefficient` (or the static constructors);
/// call it with a scalar τ for an ``(rows, cols)`` array, with an array of
/// τ for ``(k, rows, cols)``.
#[pyclass(frozen, module = "sprl._core", name = "Coefficient")]
pub(crate) struct PyCoefficient(pub(crate) Coefficient);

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
