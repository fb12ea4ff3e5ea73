//! Thin pyo3 bindings: convert numpy arrays, call sprl-core with the GIL
//! released, map each core error variant to one `sprl.errors` class.
//! No numerics live here.
use std::panic::{catch_unwind, AssertUnwindSafe};

use numpy::ndarray::{Array1, Array2, ArrayView2};
use numpy::{
    AllowTypeChange, IntoPyArray, PyArrayLike1, PyArrayLike2, PyArrayLike3, PyArrayLike4,
    PyArrayLikeDyn,
};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use sprl_core::nalgebra::DMatrix;
use sprl_core::{
    Coefficient, Exploration, Layer, PiOptions, Plant, Rows, Sampling, SprlError,
};

type Arr1<'py> = PyArrayLike1<'py, f64, AllowTypeChange>;
type Arr2<'py> = PyArrayLike2<'py, f64, AllowTypeChange>;
/// One exosystem layer from Python: (F, E_half, w_start, backward).
type LayerSpec<'py> = (Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>, bool);

fn error_class(err: &SprlError) -> &'static str {
    match err {
        SprlError::DimensionMismatch { .. } => "ShapeError",
        SprlError::NonFinite { .. } => "NonFiniteError",
        SprlError::InvalidArgument { .. } => "InvalidArgumentError",
        SprlError::NotPositiveDefinite { .. } => "NotPositiveDefiniteError",
        SprlError::RankDeficient { .. } => "ExcitationError",
        SprlError::Divergence { .. } => "DivergenceError",
        SprlError::NoConvergence { .. } => "NoConvergenceError",
    }
}

/// Raises the `sprl.errors` class of `err`, with structured fields attached.
fn to_py(py: Python<'_>, err: SprlError) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let module = py.import("sprl.errors")?;
        let cls = module.getattr(error_class(&err))?;
        let exc = cls.call1((err.to_string(),))?;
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
            _ => {}
        }
        Ok(PyErr::from_value(exc))
    };
    build().unwrap_or_else(|e| e)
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
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py(py, e)),
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            let cls = py.import("sprl.errors")?.getattr("InternalError")?;
            Err(PyErr::from_value(cls.call1((format!(
                "internal error in the Rust core ({msg}); please report this with the input that caused it"
            ),))?))
        }
    }
}

fn shape_error(py: Python<'_>, name: &str, expected: &str, found: &Bound<'_, PyAny>) -> PyErr {
    let found = found
        .getattr("shape")
        .and_then(|s| s.str().map(|s| s.to_string()))
        .unwrap_or_else(|_| found.get_type().name().map(|n| n.to_string()).unwrap_or_default());
    to_py(
        py,
        SprlError::DimensionMismatch { what: name.into(), expected: expected.into(), found: format!("{found} (or not real numbers)") },
    )
}

/// Extracts a real array of fixed dimension, converting dtypes; anything
/// else (strings, objects, complex, wrong dimension) is a typed ShapeError.
fn arr1<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Arr1<'py>> {
    let obj = real_array(py, obj, name, "a 1-D array of real numbers")?;
    obj.extract().map_err(|_| shape_error(py, name, "a 1-D array of real numbers", &obj))
}

fn arr2<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Arr2<'py>> {
    let obj = real_array(py, obj, name, "a 2-D array of real numbers")?;
    obj.extract().map_err(|_| shape_error(py, name, "a 2-D array of real numbers", &obj))
}

/// `numpy.asarray(obj)`, refusing complex, object, string and time dtypes:
/// numpy's forced cast would silently drop an imaginary part.
fn real_array<'py>(py: Python<'py>, obj: &Bound<'py, PyAny>, name: &str, expected: &str) -> PyResult<Bound<'py, PyAny>> {
    // Fast path: already a float64 ndarray (the common case from sprl itself).
    if obj.cast::<numpy::PyArrayDyn<f64>>().is_ok() {
        return Ok(obj.clone());
    }
    let arr = py
        .import("numpy")?
        .call_method1("asarray", (obj,))
        .map_err(|_| shape_error(py, name, expected, obj))?;
    let kind: String = arr.getattr("dtype")?.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "f" | "i" | "u" | "b") {
        return Err(shape_error(py, name, expected, obj));
    }
    Ok(arr)
}

fn dmatrix(view: ArrayView2<'_, f64>) -> DMatrix<f64> {
    let (r, c) = view.dim();
    DMatrix::from_fn(r, c, |i, j| view[(i, j)])
}

fn mat2(a: &Arr2<'_>) -> DMatrix<f64> {
    dmatrix(a.as_array())
}

fn vec1(a: &Arr1<'_>) -> Vec<f64> {
    a.as_array().iter().copied().collect()
}

/// Parses a coefficient spec `(kind, *arrays)`:
/// `("constant", M)`, `("polynomial", C[k, r, c])`,
/// `("piecewise_cubic", breaks[p+1], C[4, p, r, c])`.
fn coefficient(py: Python<'_>, spec: &Bound<'_, PyAny>) -> PyResult<Coefficient> {
    let bad_spec = || {
        to_py(py, SprlError::InvalidArgument {
            what: "coefficient spec".into(),
            reason: "must be a tuple (kind, *arrays) with kind 'constant', 'polynomial' or 'piecewise_cubic'".into(),
        })
    };
    let tuple = spec.cast::<PyTuple>().map_err(|_| bad_spec())?;
    let needed = if tuple.len() > 0 && tuple.get_item(0)?.extract::<String>().ok().as_deref() == Some("piecewise_cubic") { 3 } else { 2 };
    if tuple.len() != needed {
        return Err(bad_spec());
    }
    let kind: String = tuple.get_item(0)?.extract().map_err(|_| bad_spec())?;
    let result = match kind.as_str() {
        "constant" => {
            let m = arr2(py, &tuple.get_item(1)?, "constant coefficient")?;
            Coefficient::constant(mat2(&m))
        }
        "polynomial" => {
            let item = tuple.get_item(1)?;
            let c: PyArrayLike3<'_, f64, AllowTypeChange> = item
                .extract()
                .map_err(|_| shape_error(py, "polynomial coefficient", "(degree + 1, rows, cols) real array", &item))?;
            let c = c.as_array();
            let terms = (0..c.dim().0)
                .map(|k| dmatrix(c.index_axis(numpy::ndarray::Axis(0), k)))
                .collect();
            Coefficient::polynomial(terms)
        }
        "piecewise_cubic" => {
            let breaks = arr1(py, &tuple.get_item(1)?, "piecewise cubic breakpoints")?;
            let item = tuple.get_item(2)?;
            let c: PyArrayLike4<'_, f64, AllowTypeChange> = item
                .extract()
                .map_err(|_| shape_error(py, "piecewise cubic coefficients", "(4, pieces, rows, cols) real array", &item))?;
            let c = c.as_array();
            let (deg, pieces, rows, cols) = c.dim();
            if deg != 4 {
                return Err(to_py(
                    py,
                    SprlError::DimensionMismatch {
                        what: "piecewise cubic coefficients".into(),
                        expected: "(4, pieces, rows, cols)".into(),
                        found: format!("{:?}", c.dim()),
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
            Coefficient::piecewise_cubic(vec1(&breaks), flat, rows, cols)
        }
        other => {
            return Err(to_py(
                py,
                SprlError::InvalidArgument {
                    what: "coefficient kind".into(),
                    reason: format!(
                        "unknown kind {other:?}; use 'constant', 'polynomial' or 'piecewise_cubic'"
                    ),
                },
            ))
        }
    };
    result.map_err(|e| to_py(py, e))
}

fn plant(py: Python<'_>, a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>, horizon: f64) -> PyResult<Plant> {
    let a = coefficient(py, a)?;
    let b = coefficient(py, b)?;
    Plant::new(a, b, horizon).map_err(|e| to_py(py, e))
}

fn rows_dict<'py>(py: Python<'py>, rows: Rows) -> PyResult<Bound<'py, PyDict>> {
    let (n, m) = (rows.n, rows.m);
    let nr = rows.len();
    let nv = sprl_core::vech_len(n);
    let d = PyDict::new(py);
    let shaped = |v: Vec<f64>, r: usize, c: usize| Array2::from_shape_vec((r, c), v).map(|a| a.into_pyarray(py));
    let err = |e: numpy::ndarray::ShapeError| PyTypeError::new_err(e.to_string());
    d.set_item("t", Array1::from_vec(rows.t).into_pyarray(py))?;
    d.set_item("x", shaped(rows.x, nr + 1, n).map_err(err)?)?;
    d.set_item("u", shaped(rows.u, nr + 1, m).map_err(err)?)?;
    d.set_item("dxx", shaped(rows.dxx, nr, nv).map_err(err)?)?;
    d.set_item("ixx", shaped(rows.ixx, nr, nv).map_err(err)?)?;
    d.set_item("ixu", shaped(rows.ixu, nr, n * m).map_err(err)?)?;
    d.set_item("ix", shaped(rows.ix, nr, n).map_err(err)?)?;
    d.set_item("iu", shaped(rows.iu, nr, m).map_err(err)?)?;
    Ok(d)
}

fn flat_rows(a: &Arr2<'_>) -> (Vec<f64>, usize, usize) {
    let v = a.as_array();
    let (r, c) = v.dim();
    (v.iter().copied().collect(), r, c)
}

/// Simulates one exploration episode under `u = -K0 x + e(t)` and returns its data rows.
#[pyfunction]
#[pyo3(signature = (a, b, horizon, x0, t0, t1, interval, substeps, k0, frequencies, phases, amplitude))]
#[allow(clippy::too_many_arguments)]
fn collect<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    horizon: f64,
    x0: &Bound<'py, PyAny>,
    t0: f64,
    t1: f64,
    interval: f64,
    substeps: i64,
    k0: &Bound<'py, PyAny>,
    frequencies: &Bound<'py, PyAny>,
    phases: &Bound<'py, PyAny>,
    amplitude: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyDict>> {
    let x0 = arr1(py, x0, "x0")?;
    let k0 = arr2(py, k0, "k0")?;
    let frequencies = arr2(py, frequencies, "frequencies")?;
    let phases = arr2(py, phases, "phases")?;
    let amplitude = arr1(py, amplitude, "amplitude")?;
    let plant = plant(py, a, b, horizon)?;
    let substeps = usize::try_from(substeps).unwrap_or(0);
    let sampling = Sampling::over(t0, t1, interval, substeps).map_err(|e| to_py(py, e))?;
    let exploration = Exploration::new(mat2(&k0), mat2(&frequencies), mat2(&phases), vec1(&amplitude))
        .map_err(|e| to_py(py, e))?;
    let x0 = vec1(&x0);
    let rows = run(py, || sprl_core::collect(&plant, &exploration, &x0, &sampling))?;
    rows_dict(py, rows)
}

/// Converts recorded arrays into core rows (checking them), optionally read backwards.
#[allow(clippy::too_many_arguments)]
fn rows_from_arrays<'py>(
    py: Python<'py>,
    arrays: [&Bound<'py, PyAny>; 7],
    reverse: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let [t, x, u, ixx, ixu, ix, iu] = arrays;
    let t = vec1(&arr1(py, t, "t")?);
    let (x, _, n) = flat_rows(&arr2(py, x, "x")?);
    let (u, _, m) = flat_rows(&arr2(py, u, "u")?);
    let [ixx, ixu, ix, iu] = [(ixx, "ixx"), (ixu, "ixu"), (ix, "ix"), (iu, "iu")]
        .map(|(a, name)| arr2(py, a, name).map(|v| flat_rows(&v).0));
    let (ixx, ixu, ix, iu) = (ixx?, ixu?, ix?, iu?);
    let rows = run(py, move || {
        let rows = Rows::from_parts(n, m, t, x, u, ixx, ixu, ix, iu)?;
        Ok(match reverse {
            Some(horizon) => rows.reversed(horizon),
            None => rows,
        })
    })?;
    rows_dict(py, rows)
}

/// Builds rows from recorded boundary states and interval integrals (computes δxx).
#[pyfunction]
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
) -> PyResult<Bound<'py, PyDict>> {
    rows_from_arrays(py, [t, x, u, ixx, ixu, ix, iu], None)
}

/// The rows read backwards in time (β = T - t): the data of (-A, -B).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn reverse_rows<'py>(
    py: Python<'py>,
    t: &Bound<'py, PyAny>,
    x: &Bound<'py, PyAny>,
    u: &Bound<'py, PyAny>,
    ixx: &Bound<'py, PyAny>,
    ixu: &Bound<'py, PyAny>,
    ix: &Bound<'py, PyAny>,
    iu: &Bound<'py, PyAny>,
    horizon: f64,
) -> PyResult<Bound<'py, PyDict>> {
    rows_from_arrays(py, [t, x, u, ixx, ixu, ix, iu], Some(horizon))
}

fn rows_for_learning(dxx: &Arr2<'_>, ixx: &Arr2<'_>, ixu: &Arr2<'_>, n: usize, m: usize) -> Result<Rows, SprlError> {
    let (dxx, nr, nv) = flat_rows(dxx);
    let (ixx, nr2, nv2) = flat_rows(ixx);
    let (ixu, nr3, nm) = flat_rows(ixu);
    if nv != sprl_core::vech_len(n) || nv2 != nv || nm != n * m || nr2 != nr || nr3 != nr || n == 0 || m == 0 {
        return Err(SprlError::DimensionMismatch {
            what: "dxx, ixx, ixu".into(),
            expected: format!("(N, {}), (N, {}), (N, {}) for n = {n}, m = {m}", sprl_core::vech_len(n), sprl_core::vech_len(n), n * m),
            found: format!("({nr}, {nv}), ({nr2}, {nv2}), ({nr3}, {nm})"),
        });
    }
    Ok(Rows { n, m, t: vec![0.0; nr + 1], x: vec![], u: vec![], dxx, ixx, ixu, ix: vec![], iu: vec![] })
}

/// Off-policy policy iteration on data rows. Returns K, P, iterations, history, rank, condition.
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
) -> PyResult<Bound<'py, PyDict>> {
    let dxx = arr2(py, dxx, "dxx")?;
    let ixx = arr2(py, ixx, "ixx")?;
    let ixu = arr2(py, ixu, "ixu")?;
    let q = arr2(py, q, "q")?;
    let r = arr2(py, r, "r")?;
    let k0 = arr2(py, k0, "k0")?;
    let (q, r, k0) = (mat2(&q), mat2(&r), mat2(&k0));
    let (n, m) = (q.nrows(), r.nrows());
    let rows = rows_for_learning(&dxx, &ixx, &ixu, n, m).map_err(|e| to_py(py, e))?;
    let opts = PiOptions { tol, max_iter: usize::try_from(max_iter).unwrap_or(0), rank_rtol };
    let res = run(py, || sprl_core::policy_iteration(&rows, &q, &r, &k0, &opts))?;
    let d = PyDict::new(py);
    d.set_item("K", to_array(&res.k).into_pyarray(py))?;
    d.set_item("P", to_array(&res.p).into_pyarray(py))?;
    d.set_item("iterations", res.iterations)?;
    d.set_item("history", Array1::from_vec(res.history).into_pyarray(py))?;
    d.set_item("rank", res.rank)?;
    d.set_item("condition", res.condition)?;
    d.set_item("effective_tol", res.effective_tol)?;
    Ok(d)
}

/// Numerical rank of the column-normalized [Ixx, Ixu] and its singular values.
#[pyfunction]
#[pyo3(signature = (ixx, ixu, n, m, *, rtol))]
fn excitation_rank<'py>(
    py: Python<'py>,
    ixx: &Bound<'py, PyAny>,
    ixu: &Bound<'py, PyAny>,
    n: usize,
    m: usize,
    rtol: f64,
) -> PyResult<(usize, Bound<'py, numpy::PyArray1<f64>>)> {
    let ixx = arr2(py, ixx, "ixx")?;
    let ixu = arr2(py, ixu, "ixu")?;
    let rows = rows_for_learning(&ixx, &ixx, &ixu, n, m).map_err(|e| to_py(py, e))?;
    let (rank, sv) = run(py, || sprl_core::excitation_rank(&rows, rtol))?;
    Ok((rank, Array1::from_vec(sv).into_pyarray(py)))
}

/// Least-squares frozen pair (A, B) from x (N+1, n), ∫x (N, n), ∫u (N, m); None if unidentifiable.
#[pyfunction]
#[pyo3(signature = (x, ix, iu))]
#[allow(clippy::type_complexity)]
fn frozen_pair<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    ix: &Bound<'py, PyAny>,
    iu: &Bound<'py, PyAny>,
) -> PyResult<Option<(Bound<'py, numpy::PyArray2<f64>>, Bound<'py, numpy::PyArray2<f64>>)>> {
    let (x, nx1, n) = flat_rows(&arr2(py, x, "x")?);
    let (ix, nr, n2) = flat_rows(&arr2(py, ix, "ix")?);
    let (iu, nr2, m) = flat_rows(&arr2(py, iu, "iu")?);
    if n2 != n || nr2 != nr || nx1 != nr + 1 {
        return Err(to_py(
            py,
            SprlError::DimensionMismatch {
                what: "x, ix, iu".into(),
                expected: "(N+1, n), (N, n), (N, m)".into(),
                found: format!("({nx1}, {n}), ({nr}, {n2}), ({nr2}, {m})"),
            },
        ));
    }
    let pair = run(py, || sprl_core::frozen_pair(n, m, &x, &ix, &iu))?;
    Ok(pair.map(|(a, b)| (to_array(&a).into_pyarray(py), to_array(&b).into_pyarray(py))))
}

fn to_array(m: &DMatrix<f64>) -> Array2<f64> {
    Array2::from_shape_fn(m.shape(), |(i, j)| m[(i, j)])
}

/// Closed-loop RK4 simulation of `u = -K x + Σ F_l w_l(t)` with the running cost.
#[pyfunction]
#[pyo3(signature = (a, b, q, r, horizon, gain, layers, x0, t0, h, steps, record_every))]
#[allow(clippy::too_many_arguments)]
fn simulate_feedback<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    r: &Bound<'py, PyAny>,
    horizon: f64,
    gain: &Bound<'py, PyAny>,
    layers: Vec<LayerSpec<'py>>,
    x0: &Bound<'py, PyAny>,
    t0: f64,
    h: f64,
    steps: i64,
    record_every: i64,
) -> PyResult<Bound<'py, PyDict>> {
    let gain = arr2(py, gain, "gain")?;
    let x0 = arr1(py, x0, "x0")?;
    let plant = plant(py, a, b, horizon)?;
    let (q, r) = (coefficient(py, q)?, coefficient(py, r)?);
    let gain = mat2(&gain);
    let mut converted = Vec::with_capacity(layers.len());
    for (f, e, w, backward) in &layers {
        converted.push(Layer {
            f: mat2(&arr2(py, f, "layer F")?),
            e_half: mat2(&arr2(py, e, "layer E")?),
            w_start: vec1(&arr1(py, w, "layer w")?),
            backward: *backward,
        });
    }
    let layers = converted;
    let x0 = vec1(&x0);
    let steps = usize::try_from(steps).unwrap_or(0);
    let record_every = usize::try_from(record_every).unwrap_or(0);
    let n = plant.states();
    let m = plant.inputs();
    let traj = run(py, || {
        sprl_core::simulate_feedback(&plant, &q, &r, &gain, &layers, &x0, t0, h, steps, record_every)
    })?;
    let d = PyDict::new(py);
    let len = traj.t.len();
    let err = |e: numpy::ndarray::ShapeError| PyTypeError::new_err(e.to_string());
    d.set_item("t", Array1::from_vec(traj.t).into_pyarray(py))?;
    d.set_item("x", Array2::from_shape_vec((len, n), traj.x).map_err(err)?.into_pyarray(py))?;
    d.set_item("u", Array2::from_shape_vec((len, m), traj.u).map_err(err)?.into_pyarray(py))?;
    d.set_item("cost", traj.cost)?;
    Ok(d)
}

/// The exact optimum by the Riccati dichotomy on a uniform RK4 grid.
#[pyfunction]
#[pyo3(signature = (a, b, q, r, horizon, pa_end, pb_start, x0, xt, grid, record_every))]
#[allow(clippy::too_many_arguments)]
fn solve_dichotomy<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    r: &Bound<'py, PyAny>,
    horizon: f64,
    pa_end: &Bound<'py, PyAny>,
    pb_start: &Bound<'py, PyAny>,
    x0: &Bound<'py, PyAny>,
    xt: &Bound<'py, PyAny>,
    grid: &Bound<'py, PyAny>,
    record_every: i64,
) -> PyResult<Bound<'py, PyDict>> {
    let grid = vec1(&arr1(py, grid, "grid")?);
    let pa_end = mat2(&arr2(py, pa_end, "pa_end")?);
    let pb_start = mat2(&arr2(py, pb_start, "pb_start")?);
    let x0 = vec1(&arr1(py, x0, "x0")?);
    let xt = vec1(&arr1(py, xt, "xT")?);
    let plant = plant(py, a, b, horizon)?;
    let (q, r) = (coefficient(py, q)?, coefficient(py, r)?);
    let (n, m) = (plant.states(), plant.inputs());
    let record_every = usize::try_from(record_every).unwrap_or(0);
    let res = run(py, || {
        sprl_core::solve_dichotomy(&plant, &q, &r, &pa_end, &pb_start, &x0, &xt, &grid, record_every)
    })?;
    let len = res.t.len();
    let err = |e: numpy::ndarray::ShapeError| PyTypeError::new_err(e.to_string());
    let d = PyDict::new(py);
    d.set_item("t", Array1::from_vec(res.t).into_pyarray(py))?;
    d.set_item("x", Array2::from_shape_vec((len, n), res.x).map_err(err)?.into_pyarray(py))?;
    d.set_item("p", Array2::from_shape_vec((len, n), res.p).map_err(err)?.into_pyarray(py))?;
    d.set_item("u", Array2::from_shape_vec((len, m), res.u).map_err(err)?.into_pyarray(py))?;
    d.set_item("a", Array1::from_vec(res.a).into_pyarray(py))?;
    d.set_item("b", Array1::from_vec(res.b).into_pyarray(py))?;
    d.set_item("cost", res.cost)?;
    Ok(d)
}

/// Evaluates a coefficient spec at each τ (for tests and plots): shape (len(tau), r, c).
#[pyfunction]
fn evaluate_coefficient<'py>(
    py: Python<'py>,
    spec: &Bound<'py, PyAny>,
    tau: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
) -> PyResult<Bound<'py, numpy::PyArray3<f64>>> {
    let c = coefficient(py, spec)?;
    let taus: Vec<f64> = tau.as_array().iter().copied().collect();
    let (r, cols) = c.shape();
    let mut out = numpy::ndarray::Array3::<f64>::zeros((taus.len(), r, cols));
    let mut buf = vec![0.0; r * cols];
    for (k, &tau) in taus.iter().enumerate() {
        // One evaluation per τ (column-major buffer), not one per entry.
        c.eval_into(tau, &mut buf);
        for j in 0..cols {
            for i in 0..r {
                out[(k, i, j)] = buf[j * r + i];
            }
        }
    }
    Ok(out.into_pyarray(py))
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(collect, m)?)?;
    m.add_function(wrap_pyfunction!(rows_from_parts, m)?)?;
    m.add_function(wrap_pyfunction!(reverse_rows, m)?)?;
    m.add_function(wrap_pyfunction!(policy_iteration, m)?)?;
    m.add_function(wrap_pyfunction!(excitation_rank, m)?)?;
    m.add_function(wrap_pyfunction!(frozen_pair, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_feedback, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate_coefficient, m)?)?;
    m.add_function(wrap_pyfunction!(solve_dichotomy, m)?)?;
    m.add("DEFAULT_RANK_RTOL", sprl_core::DEFAULT_RANK_RTOL)?;
    Ok(())
}
