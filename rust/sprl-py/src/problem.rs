//! The validated LQ problem, its exact optimum and closed-loop runs.
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyTuple, PyType};
use sprl_core::{LqProblem, Plant};

use crate::coefficient::PyCoefficient;
use crate::controller::{form_from, PyCompositeGains};
use crate::convert::{count, mat, np1, np2, npm, vector};
use crate::errors::run;
use crate::explore::PyPlant;

/// The exact optimum at the recorded grid points.
#[pyclass(frozen, get_all, module = "sprl._core", name = "ExactTrajectory")]
pub(crate) struct PyExactTrajectory {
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
pub(crate) struct PyTrajectory {
    t: Py<PyArray1<f64>>,
    x: Py<PyArray2<f64>>,
    u: Py<PyArray2<f64>>,
    cost: f64,
}

/// The validated fixed-endpoint LQ problem, built once and kept by
/// :class:`sprl.Problem`.
#[pyclass(frozen, module = "sprl._core", name = "LqProblem")]
pub(crate) struct PyLqProblem(pub(crate) LqProblem);

impl PyLqProblem {
    fn exact_trajectory(&self, py: Python<'_>, res: sprl_core::ExactTrajectory) -> PyExactTrajectory {
        let (len, n, m) = (res.t.len(), self.0.states(), self.0.inputs());
        PyExactTrajectory {
            t: np1(py, res.t),
            x: np2(py, res.x, len, n),
            p: np2(py, res.p, len, n),
            u: np2(py, res.u, len, m),
            a: np1(py, res.a),
            b: np1(py, res.b),
            cost: res.cost,
        }
    }
}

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
        Ok(self.exact_trajectory(py, res))
    }

    /// ``(P_a(T), P_b(0), K_a, K_b)``: the dichotomy's end values and the layer
    /// gains, by the core's checked ARE solver.
    #[allow(clippy::type_complexity)]
    fn endpoint_roots(
        &self,
        py: Python<'_>,
    ) -> PyResult<(Py<PyArray2<f64>>, Py<PyArray2<f64>>, Py<PyArray2<f64>>, Py<PyArray2<f64>>)> {
        let r = run(py, || sprl_core::endpoint_roots(&self.0))?;
        Ok((npm(py, &r.pa_end), npm(py, &r.pb_start), npm(py, &r.ka), npm(py, &r.kb)))
    }

    /// The exact optimum on the core's own grid from ``P_a(T)`` and ``P_b(0)``:
    /// on long horizons the middle is carried by the frozen ARE roots, so its
    /// cost does not grow with T; the layer gains ``K_a``, ``K_b`` size the layers.
    fn solve_layered(
        &self,
        py: Python<'_>,
        pa_end: &Bound<'_, PyAny>,
        pb_start: &Bound<'_, PyAny>,
        ka: &Bound<'_, PyAny>,
        kb: &Bound<'_, PyAny>,
        record_every: i64,
    ) -> PyResult<PyExactTrajectory> {
        let roots = sprl_core::EndpointRoots {
            pa_end: mat(py, pa_end, "pa_end")?,
            pb_start: mat(py, pb_start, "pb_start")?,
            ka: mat(py, ka, "ka")?,
            kb: mat(py, kb, "kb")?,
        };
        let res = run(py, || sprl_core::solve_layered(&self.0, &roots, count(record_every)))?;
        Ok(self.exact_trajectory(py, res))
    }

    /// The exact optimum of a constant-coefficient problem at the times ``ts``
    /// in closed form, from the ARE roots ``P_a(T)`` and ``P_b(0)``.
    fn solve_constant(
        &self,
        py: Python<'_>,
        pa_end: &Bound<'_, PyAny>,
        pb_start: &Bound<'_, PyAny>,
        ts: &Bound<'_, PyAny>,
    ) -> PyResult<PyExactTrajectory> {
        let (pa, pb) = (mat(py, pa_end, "pa_end")?, mat(py, pb_start, "pb_start")?);
        let ts = vector(py, ts, "ts")?;
        let res = run(py, || sprl_core::solve_constant(&self.0, &pa, &pb, &ts))?;
        Ok(self.exact_trajectory(py, res))
    }

    /// The coefficients at ``tau`` and their rates in physical time
    /// ``(A, B, Q, R, dA/dt, dB/dt, dQ/dt, dR/dt)``, ``d/dt = (1/T) d/dτ``: an end of
    /// the second-order composite.
    fn end_coefficients(&self, py: Python<'_>, tau: f64) -> PyResult<crate::controller::EndTuple> {
        if !(0.0..=1.0).contains(&tau) {
            let reason = format!("tau must be in [0, 1], got {tau}");
            return Err(crate::errors::to_py(
                py,
                sprl_core::SprlError::InvalidArgument { what: "end coefficients".into(), reason },
            ));
        }
        Ok(crate::controller::end_tuple(py, &self.0.end_coefficients(tau)))
    }

    /// The exact solver's RK4 grid (step control in the core) for the layer
    /// gains ``K_a`` and ``K_b``, or ``step``'s uniform grid.
    #[pyo3(signature = (ka, kb, *, step = None))]
    fn exact_grid(
        &self,
        py: Python<'_>,
        ka: &Bound<'_, PyAny>,
        kb: &Bound<'_, PyAny>,
        step: Option<f64>,
    ) -> PyResult<Py<PyArray1<f64>>> {
        let (ka, kb) = (mat(py, ka, "ka")?, mat(py, kb, "kb")?);
        let grid = run(py, || {
            let mu = sprl_core::layer_decay(&self.0, &ka, &kb)?;
            sprl_core::exact_grid(&self.0, mu, step)
        })?;
        Ok(np1(py, grid))
    }

    /// The closed loop's RK4 grid for ``gains`` in ``form`` (step control in the
    /// core): ``[(t0, h, steps, record_every), ...]``, segments of equal steps.
    #[pyo3(signature = (gains, form = "feedback", *, step = None, points = 2001))]
    fn closed_loop_grid(
        &self,
        py: Python<'_>,
        gains: &PyCompositeGains,
        form: &str,
        step: Option<f64>,
        points: i64,
    ) -> PyResult<Vec<(f64, f64, usize, usize)>> {
        let form = form_from(py, form, 1, None)?;
        let grid = run(py, || sprl_core::composite_grid(&self.0, &gains.0, form, step, count(points)))?;
        Ok(grid.segments.iter().map(|s| (s.t0, s.h, s.steps, s.record_every)).collect())
    }

    /// A composite controller in closed loop on this plant, on the core's grid
    /// (:meth:`closed_loop_grid`).
    #[pyo3(signature = (gains, form, *, step = None, points = 2001, replan_every = 1, stop_before = None))]
    #[allow(clippy::too_many_arguments)]
    fn simulate_composite(
        &self,
        py: Python<'_>,
        gains: &PyCompositeGains,
        form: &str,
        step: Option<f64>,
        points: i64,
        replan_every: i64,
        stop_before: Option<f64>,
    ) -> PyResult<PyTrajectory> {
        let form = form_from(py, form, replan_every, stop_before)?;
        let traj = run(py, || {
            let grid = sprl_core::composite_grid(&self.0, &gains.0, form, step, count(points))?;
            sprl_core::simulate_composite(&self.0, &gains.0, form, &grid)
        })?;
        let (len, n, m) = (traj.t.len(), self.0.states(), self.0.inputs());
        Ok(PyTrajectory { t: np1(py, traj.t), x: np2(py, traj.x, len, n), u: np2(py, traj.u, len, m), cost: traj.cost })
    }
}
