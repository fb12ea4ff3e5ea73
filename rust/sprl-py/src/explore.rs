//! Exploration: the plant, episodes (simulated, called back, or from recorded
//! samples) and their rows.
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyTuple, PyType};
use sprl_core::explore::Moments;
use sprl_core::{Exploration, Plant, Rows, Sampling, SprlError};

use crate::coefficient::PyCoefficient;
use crate::convert::{arr2, count, mat, np1, np2, rows_of, vector};
use crate::errors::{run, to_py, OrRaise};

/// `(t, x, u)` samples as numpy arrays.
type SampleArrays = (Py<PyArray1<f64>>, Py<PyArray2<f64>>, Py<PyArray2<f64>>);

// ----------------------------------------------------------------- results

/// Recorded exploration rows (row k covers ``[t[k], t[k+1]]``), in the
/// core; each field reads out as a new array.
#[pyclass(frozen, module = "sprl._core", name = "Rows")]
pub(crate) struct PyRows(pub(crate) Rows);

impl PyRows {
    /// A block's width: zero for the quadratic ones of rows that carry the pair's moments alone.
    fn width(&self, which: &str) -> usize {
        let (n, m) = (self.0.n, self.0.m);
        let quadratic = self.0.has_quadratic();
        match which {
            "nv" if quadratic => sprl_core::vech_len(n),
            "nm" if quadratic => n * m,
            "nv" | "nm" => 0,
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
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (Bound<'py, PyBytes>,))> {
        let py = slf.py();
        let rebuild = py.get_type::<PyRows>().getattr("_from_bytes")?;
        Ok((rebuild, (PyBytes::new(py, &slf.get().0.to_bytes()),)))
    }

    /// Rows from their pickled bytes.
    #[staticmethod]
    fn _from_bytes(py: Python<'_>, data: &[u8]) -> PyResult<PyRows> {
        Rows::from_bytes(data).map(PyRows).or_raise(py)
    }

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
        let (nv, nm) = (self.width("nv"), self.width("nm"));
        let d = pyo3::types::PyDict::new(py);
        for (name, v, w) in [
            ("dxx", &r.dxx, nv),
            ("ixx", &r.ixx, nv),
            ("ixu", &r.ixu, nm),
            ("ix", &r.ix, n),
            ("iu", &r.iu, m),
            ("jxx", &r.jxx, nv),
            ("jxu", &r.jxu, nm),
            ("jx", &r.jx, n),
            ("ju", &r.ju, m),
            ("j2xx", &r.j2xx, nv),
            ("j2xu", &r.j2xu, nm),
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

    /// n.
    #[getter]
    fn states(&self) -> usize {
        self.0.n
    }

    /// m.
    #[getter]
    fn inputs(&self) -> usize {
        self.0.m
    }

    /// Rows ``start:stop``.
    fn select(&self, start: usize, stop: usize) -> PyRows {
        PyRows(self.0.select(start, stop))
    }

    /// The rows read backwards in time, β = T − t: the data of (−A, −B); with ``within``, only the rows
    /// that start within it of T.
    #[pyo3(signature = (horizon, within=None))]
    fn reversed(&self, py: Python<'_>, horizon: f64, within: Option<f64>) -> PyResult<PyRows> {
        self.0.reversed_checked(horizon, within).map(PyRows).or_raise(py)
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
pub(crate) struct PyPlant(pub(crate) Plant);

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

    /// One exploration episode under ``u = -K0 x + e(t)`` from ``x0`` over ``[t0, t1]``; with
    /// ``pair_only``, rows of the pair regression's moments alone (for certainty equivalence).
    #[pyo3(signature = (x0, t0, t1, *, interval, substeps, k0, frequencies, phases, amplitude, pair_only=false))]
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
        pair_only: bool,
    ) -> PyResult<PyRows> {
        let x0 = vector(py, x0, "x0")?;
        let exploration = exploration_from(py, k0, frequencies, phases, amplitude)?;
        let sampling = Sampling::over(t0, t1, interval, count(substeps)).or_raise(py)?;
        let moments = if pair_only { Moments::Pair } else { Moments::All };
        Ok(PyRows(run(py, || sprl_core::explore::collect_moments(&self.0, &exploration, &x0, &sampling, moments))?))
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
pub(crate) fn collect_function(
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
pub(crate) fn rows_from_samples<'py>(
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
