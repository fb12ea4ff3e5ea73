//! The core's option structs as frozen classes: one home for each option's
//! default and range (`sprl.LearningOptions` composes them).
use pyo3::prelude::*;
use pyo3::types::PyBool;
use sprl_core::{Drift, GainChoice, LearnOptions, SprlError, WindowChoice};

use crate::convert::count;
use crate::errors::{to_py, OrRaise};

/// The learning policy's options (`sprl_core::LearnOptions`), validated by
/// the core; a keyword left out takes the core's default.
#[pyclass(frozen, skip_from_py_object, module = "sprl._core", name = "LearnOptions")]
pub(crate) struct PyLearnOptions(pub(crate) LearnOptions);

fn drift_from(py: Python<'_>, value: &Bound<'_, PyAny>) -> PyResult<Drift> {
    if let Ok(b) = value.cast::<PyBool>() {
        return Ok(if b.is_true() { Drift::Linear } else { Drift::Frozen });
    }
    match value.extract::<String>() {
        Ok(s) if s == "auto" => Ok(Drift::Auto),
        _ => Err(to_py(
            py,
            SprlError::InvalidArgument {
                what: "drift".into(),
                reason: format!(
                    "must be true, false or 'auto', got {}",
                    value.repr().map(|r| r.to_string()).unwrap_or_default()
                ),
            },
        )),
    }
}

#[pymethods]
impl PyLearnOptions {
    #[new]
    #[pyo3(signature = (*, tol = None, max_iter = None, rank_rtol = None, drift = None, max_error = None,
                        window = None, max_window = None, row_margin = None, gain = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        tol: Option<f64>,
        max_iter: Option<i64>,
        rank_rtol: Option<f64>,
        drift: Option<&Bound<'_, PyAny>>,
        max_error: Option<f64>,
        window: Option<f64>,
        max_window: Option<f64>,
        row_margin: Option<f64>,
        gain: Option<&str>,
    ) -> PyResult<Self> {
        let d = LearnOptions::default();
        let mut o = d;
        o.pi.tol = tol.unwrap_or(d.pi.tol);
        o.pi.max_iter = max_iter.map_or(d.pi.max_iter, count);
        o.pi.rank_rtol = rank_rtol.unwrap_or(d.pi.rank_rtol);
        if let Some(v) = drift {
            o.drift = drift_from(py, v)?;
        }
        o.max_error = max_error.unwrap_or(d.max_error);
        o.window = match window {
            Some(w) => WindowChoice::Fixed(w),
            None => WindowChoice::Auto { max: max_window },
        };
        o.row_margin = row_margin.unwrap_or(d.row_margin);
        if let Some(g) = gain {
            o.gain = match g {
                "pi" => GainChoice::Pi,
                "ce" => GainChoice::Ce,
                "auto" => GainChoice::Auto,
                other => {
                    let reason = format!("must be 'pi', 'ce' or 'auto', got {other:?}");
                    return Err(to_py(py, SprlError::InvalidArgument { what: "gain".into(), reason }));
                }
            };
        }
        o.validate().or_raise(py)?;
        Ok(PyLearnOptions(o))
    }

    #[getter]
    fn tol(&self) -> f64 {
        self.0.pi.tol
    }

    #[getter]
    fn max_iter(&self) -> usize {
        self.0.pi.max_iter
    }

    #[getter]
    fn rank_rtol(&self) -> f64 {
        self.0.pi.rank_rtol
    }

    /// ``"auto"``, ``True`` (linear drift) or ``False`` (frozen pair).
    #[getter]
    fn drift<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(match self.0.drift {
            Drift::Auto => "auto".into_pyobject(py)?.into_any(),
            Drift::Linear => PyBool::new(py, true).to_owned().into_any(),
            Drift::Frozen => PyBool::new(py, false).to_owned().into_any(),
        })
    }

    #[getter]
    fn max_error(&self) -> f64 {
        self.0.max_error
    }

    /// The fixed window's length, or None for the automatic window.
    #[getter]
    fn window(&self) -> Option<f64> {
        match self.0.window {
            WindowChoice::Fixed(w) => Some(w),
            WindowChoice::Auto { .. } => None,
        }
    }

    /// The automatic window's longest length, or None (all the data).
    #[getter]
    fn max_window(&self) -> Option<f64> {
        match self.0.window {
            WindowChoice::Auto { max } => max,
            WindowChoice::Fixed(_) => None,
        }
    }

    #[getter]
    fn row_margin(&self) -> f64 {
        self.0.row_margin
    }

    /// ``"pi"``, ``"ce"`` or ``"auto"``.
    #[getter]
    fn gain(&self) -> &'static str {
        match self.0.gain {
            GainChoice::Pi => "pi",
            GainChoice::Ce => "ce",
            GainChoice::Auto => "auto",
        }
    }

    /// Whether learning with these options from at most ``max_rows`` rows of an n-state, m-input plant may
    /// fit policy iteration (so that the rows must carry its quadratic moments).
    fn fits_policy_iteration(&self, n: usize, m: usize, max_rows: usize) -> bool {
        sprl_core::learn::fits_policy_iteration(n, m, max_rows, &self.0)
    }

    fn __repr__(&self) -> String {
        format!("{:?}", self.0)
    }
}
