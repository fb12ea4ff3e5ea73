//! Composite controllers: gains and layer matrices, the layer split, and the
//! deployable controller (the core's control law, the one the simulator runs).
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyTuple, PyType};
use sprl_core::sim::{default_step, Controller};
use sprl_core::{CompositeGains, ControlLaw, EndCoefficients, Form, SprlError};

use crate::convert::{count, mat, np1, np2, npm, vector, MatrixPair, VectorPair};
use crate::errors::{run, to_py, OrRaise};

/// The form named ``name`` (one of ``FORMS``), with the re-planned options.
pub(crate) fn form_from(py: Python<'_>, name: &str, replan_every: i64, stop_before: Option<f64>) -> PyResult<Form> {
    Ok(match name {
        "additive" => Form::Additive,
        "feedback" => Form::Feedback,
        "switching" => Form::Switching,
        "replanned" => Form::Replanned { every: count(replan_every), stop_before },
        other => {
            let reason = format!("unknown form {other:?}; use one of {:?}", Form::NAMES);
            return Err(to_py(py, SprlError::InvalidArgument { what: "form".into(), reason }));
        }
    })
}

/// Gains and layer matrices of a composite controller (checked: shapes, finite).
#[pyclass(frozen, module = "sprl._core", name = "CompositeGains")]
pub(crate) struct PyCompositeGains(pub(crate) CompositeGains);

#[pymethods]
impl PyCompositeGains {
    /// ``ends``: None (first order) or the two ends' ``(A, B, Q, R, A_rate,
    /// B_rate, Q_rate, R_rate)`` for the second-order composite.
    #[new]
    #[pyo3(signature = (ka, kb, ma, mb, ends = None))]
    fn new(
        py: Python<'_>,
        ka: &Bound<'_, PyAny>,
        kb: &Bound<'_, PyAny>,
        ma: &Bound<'_, PyAny>,
        mb: &Bound<'_, PyAny>,
        ends: Option<(Bound<'_, PyAny>, Bound<'_, PyAny>)>,
    ) -> PyResult<Self> {
        let g = CompositeGains::new(mat(py, ka, "Ka")?, mat(py, kb, "Kb")?, mat(py, ma, "Ma")?, mat(py, mb, "Mb")?);
        let g = g.or_raise(py)?;
        let Some((initial, terminal)) = ends else { return Ok(PyCompositeGains(g)) };
        let (initial, terminal) =
            (end_coefficients(py, &initial, "the initial end")?, end_coefficients(py, &terminal, "the terminal end")?);
        Ok(PyCompositeGains(run(py, || g.second_order(&initial, &terminal))?))
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyType>, Bound<'py, PyTuple>)> {
        let py = slf.py();
        let g = &slf.get().0;
        let ends = slf.get().ends(py);
        let args = (npm(py, &g.ka), npm(py, &g.kb), npm(py, &g.ma), npm(py, &g.mb), ends).into_pyobject(py)?;
        Ok((py.get_type::<PyCompositeGains>(), args))
    }

    /// 1, or 2 for a second-order composite.
    #[getter]
    fn order(&self) -> usize {
        self.0.order()
    }

    /// The ends a second-order composite was corrected from, as given (None at first order).
    #[getter]
    fn ends(&self, py: Python<'_>) -> Option<(EndTuple, EndTuple)> {
        self.0.ends.as_ref().map(|e| (end_tuple(py, &e.0), end_tuple(py, &e.1)))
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

/// An end's eight matrices, in `EndCoefficients`'s order.
pub(crate) type EndTuple = (
    Py<PyArray2<f64>>,
    Py<PyArray2<f64>>,
    Py<PyArray2<f64>>,
    Py<PyArray2<f64>>,
    Py<PyArray2<f64>>,
    Py<PyArray2<f64>>,
    Py<PyArray2<f64>>,
    Py<PyArray2<f64>>,
);

pub(crate) fn end_tuple(py: Python<'_>, e: &EndCoefficients) -> EndTuple {
    let m = |x: &sprl_core::nalgebra::DMatrix<f64>| npm(py, x);
    (m(&e.a), m(&e.b), m(&e.q), m(&e.r), m(&e.a_rate), m(&e.b_rate), m(&e.q_rate), m(&e.r_rate))
}

/// An `EndCoefficients` from a sequence of its eight matrices.
fn end_coefficients(py: Python<'_>, obj: &Bound<'_, PyAny>, what: &str) -> PyResult<EndCoefficients> {
    let names = ["A", "B", "Q", "R", "A_rate", "B_rate", "Q_rate", "R_rate"];
    let items: Vec<Bound<'_, PyAny>> = obj.try_iter()?.collect::<PyResult<_>>()?;
    if items.len() != names.len() {
        let reason = format!("needs the eight matrices {names:?}, got {} items", items.len());
        return Err(to_py(py, SprlError::InvalidArgument { what: what.into(), reason }));
    }
    let m: Vec<_> =
        items.iter().zip(names).map(|(x, n)| mat(py, x, &format!("{what}'s {n}"))).collect::<PyResult<_>>()?;
    let mut m = m.into_iter();
    let mut next = || m.next().expect("eight matrices");
    Ok(EndCoefficients {
        a: next(),
        b: next(),
        q: next(),
        r: next(),
        a_rate: next(),
        b_rate: next(),
        q_rate: next(),
        r_rate: next(),
    })
}

type Correction5 = (Py<PyArray2<f64>>, Py<PyArray2<f64>>, Py<PyArray2<f64>>, Py<PyArray2<f64>>, Py<PyArray2<f64>>);

/// One layer's second-order correction from its end's eight matrices:
/// ``(P0, P_rate, P1, K_rate, K1)``, side ``"initial"`` (the stabilizing root)
/// or ``"terminal"`` (the anti-stabilizing one).
#[pyfunction]
pub(crate) fn layer_correction(py: Python<'_>, end: &Bound<'_, PyAny>, side: &str) -> PyResult<Correction5> {
    let sign = match side {
        "initial" => 1.0,
        "terminal" => -1.0,
        other => {
            let reason = format!("side must be 'initial' or 'terminal', got {other:?}");
            return Err(to_py(py, SprlError::InvalidArgument { what: "layer correction".into(), reason }));
        }
    };
    let end = end_coefficients(py, end, &format!("the {side} end"))?;
    let c = run(py, || {
        let p0 = sprl_core::second_order::frozen_root(&end, sign)?;
        sprl_core::second_order::correction(&end, &p0)
    })?;
    Ok((npm(py, &c.p0), npm(py, &c.p_rate), npm(py, &c.p1), npm(py, &c.k_rate), npm(py, &c.k1)))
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

/// ``u = controller(t, x)``: the composite control law for one horizon and
/// pair of endpoints, on ``[t0, t0 + T]``; the re-planned form re-splits at
/// samples (calls with ``sample=True``) ``sample_time`` apart.
#[pyclass(module = "sprl._core", name = "Controller")]
pub(crate) struct PyController(Controller);

#[pymethods]
impl PyController {
    #[new]
    #[pyo3(signature = (gains, form, horizon, x0, xt, *, replan_every = 1, stop_before = None, sample_time = None, t0 = 0.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        gains: &PyCompositeGains,
        form: &str,
        horizon: f64,
        x0: &Bound<'_, PyAny>,
        xt: &Bound<'_, PyAny>,
        replan_every: i64,
        stop_before: Option<f64>,
        sample_time: Option<f64>,
        t0: f64,
    ) -> PyResult<Self> {
        let form = form_from(py, form, replan_every, stop_before)?;
        let (x0, xt) = (vector(py, x0, "x0")?, vector(py, xt, "xT")?);
        let g = &gains.0;
        let ctrl = run(py, || {
            sprl_core::error::check_positive("horizon", horizon)?;
            let law =
                ControlLaw::new(g, form, horizon, &x0, &xt, sample_time.unwrap_or_else(|| default_step(horizon)))?;
            Controller::new(law, sample_time, t0)
        })?;
        Ok(PyController(ctrl))
    }

    /// What calls changed: ``(next sample, last sample, b, samples seen, switched)``.
    fn run_state(&self, py: Python<'_>) -> (f64, f64, Py<PyArray1<f64>>, usize, Option<bool>) {
        let s = self.0.run_state();
        (s.next, s.last, np1(py, s.b), s.samples, s.switched)
    }

    /// Continues a run from :meth:`run_state`'s tuple.
    fn set_run_state(
        &mut self,
        py: Python<'_>,
        next: f64,
        last: f64,
        b: &Bound<'_, PyAny>,
        samples: usize,
        switched: Option<bool>,
    ) -> PyResult<()> {
        let state = sprl_core::sim::RunState { next, last, b: vector(py, b, "b")?, samples, switched };
        self.0.set_run_state(&state).or_raise(py)
    }

    /// The control ``u`` (m,) at time ``t`` for the measured state ``x`` (n,);
    /// ``sample=False`` for an integrator's intermediate stages (no re-split).
    #[pyo3(signature = (t, x, sample = true))]
    fn __call__(&mut self, py: Python<'_>, t: f64, x: &Bound<'_, PyAny>, sample: bool) -> PyResult<Py<PyArray1<f64>>> {
        let x = vector(py, x, "x")?;
        let mut u = vec![0.0; self.0.law.gains.ka.nrows()];
        self.0.control(t, &x, sample, &mut u).or_raise(py)?;
        Ok(np1(py, u))
    }

    /// Starts a new run (the re-planned form's split and sample clock).
    fn reset(&mut self) {
        self.0.reset();
    }

    /// The initial layer ``e^{M_a (t - t0)} a``.
    fn x_a(&self, py: Python<'_>, t: f64) -> PyResult<Py<PyArray1<f64>>> {
        sprl_core::sim::check_time(&self.0.law, t - self.0.t0).or_raise(py)?;
        Ok(np1(py, self.0.law.x_a(t - self.0.t0)))
    }

    /// The terminal layer ``e^{-M_b (T - (t - t0))} b`` with the latest split ``b``.
    fn x_b(&self, py: Python<'_>, t: f64) -> PyResult<Py<PyArray1<f64>>> {
        sprl_core::sim::check_time(&self.0.law, t - self.0.t0).or_raise(py)?;
        Ok(np1(py, self.0.law.x_b(t - self.0.t0)))
    }

    /// The composite's prediction at the times ``ts`` (k,): the states
    /// ``x̂ = x_a + x_b`` (k, n) and the controls ``û`` (k, m) along them.
    fn predict<'py>(&self, py: Python<'py>, ts: &Bound<'py, PyAny>) -> PyResult<MatrixPair> {
        let ts = vector(py, ts, "ts")?;
        let law = &self.0.law;
        let (n, m) = (law.a.len(), law.gains.ka.nrows());
        let t0 = self.0.t0;
        for &t in &ts {
            sprl_core::sim::check_time(law, t - t0).or_raise(py)?;
        }
        let (x, u) = py.detach(|| {
            let (mut x, mut u) = (vec![0.0; ts.len() * n], vec![0.0; ts.len() * m]);
            for (k, &t) in ts.iter().enumerate() {
                law.predicted(t - t0, &mut x[k * n..(k + 1) * n], &mut u[k * m..(k + 1) * m]);
            }
            (x, u)
        });
        Ok((np2(py, x, ts.len(), n), np2(py, u, ts.len(), m)))
    }

    /// ``x_a(0)`` of the split of the endpoints.
    #[getter]
    fn a(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        np1(py, self.0.law.a.clone())
    }

    /// The current ``x_b(T)`` (re-split by the re-planned form).
    #[getter]
    fn b(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        np1(py, self.0.law.b().to_vec())
    }

    #[getter]
    fn switching_time(&self) -> Option<f64> {
        self.0.law.switching_time
    }

    /// The re-planned form's stop: no re-split within this time of T.
    #[getter]
    fn stop_before(&self) -> f64 {
        self.0.law.stop_before
    }

    #[getter]
    fn sample_time(&self) -> f64 {
        self.0.sample_time
    }

    #[getter]
    fn t0(&self) -> f64 {
        self.0.t0
    }

    #[getter]
    fn horizon(&self) -> f64 {
        self.0.law.horizon
    }

    #[getter]
    fn x0(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        np1(py, self.0.law.x0.clone())
    }

    #[getter(xT)]
    fn xt(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        np1(py, self.0.law.xt.clone())
    }

    #[getter]
    fn form(&self) -> &'static str {
        self.0.law.form.name()
    }
}
