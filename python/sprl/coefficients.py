"""Coefficient functions A(τ), B(τ), Q(τ), R(τ) of normalized time τ = t/T.

Any of these is accepted wherever sprl takes a coefficient:

* a constant array (scalar, vector as a column, or matrix);
* a Python callable ``f(tau) -> array`` (evaluated on :data:`DEFAULT_GRID`);
* an expression string (see :mod:`sprl.expr`), tabulated on the same grid;
* ``{"polynomial": [C0, C1, ...]}`` for ``Σ C_k τ^k``, evaluated exactly in Rust;
* ``{"tau": [...], "values": [...]}``, a user table.

Callables, expressions and tables are turned into a not-a-knot cubic spline
(:class:`scipy.interpolate.CubicSpline`) that the Rust core evaluates. On the
default grid of 257 points (h = 1/256) the interpolation error of a smooth
coefficient is about ``(5/384) h⁴ max|f''''| ≈ 3e-12 max|f''''|``;
``tests/test_coefficients.py`` measures it on ``exp(sin(3τ))``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from . import _core
from .errors import NonFiniteError, ShapeError
from .expr import compile_expression

__all__ = ["Coefficient", "as_coefficient", "DEFAULT_GRID"]

#: Default τ grid on which callables and expressions are tabulated.
DEFAULT_GRID = np.linspace(0.0, 1.0, 257)


@dataclass(frozen=True, eq=False)
class Coefficient:
    """A matrix function of τ, evaluable in Python and in the Rust core.

    Attributes
    ----------
    kind : {"constant", "polynomial", "piecewise_cubic"}
    shape : tuple of int
        ``(rows, cols)``.
    spec : tuple
        The form handed to ``sprl._core``.
    """

    kind: str
    shape: tuple[int, int]
    spec: tuple

    def __call__(self, tau: Any) -> np.ndarray:
        """Evaluates at ``tau``: a scalar gives ``(rows, cols)``, an array ``(k, rows, cols)``."""
        t = np.asarray(tau, dtype=float)
        out = _core.evaluate_coefficient(self.spec, np.atleast_1d(t).ravel())
        return out[0] if t.ndim == 0 else out

    @property
    def is_constant(self) -> bool:
        return self.kind == "constant"


def _matrix(value: Any, name: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(f"{name}: cannot read {value!r} as a numeric matrix") from None
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2 or arr.size == 0:
        raise ShapeError(f"{name}: expected a non-empty matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} contains NaN or infinity; pass finite values only")
    return arr


def _spline(tau: np.ndarray, values: np.ndarray, name: str) -> Coefficient:
    tau = np.asarray(tau, dtype=float)
    if tau.ndim != 1 or tau.size < 2 or values.shape[0] != tau.size:
        raise ShapeError(f"{name}: a table needs a 1-D tau grid of >= 2 points and one matrix per point")
    if not np.all(np.isfinite(values)):
        bad = tau[~np.all(np.isfinite(values.reshape(tau.size, -1)), axis=1)]
        raise NonFiniteError(f"{name} is NaN or infinite at tau = {bad[:3].tolist()}; it must be finite on [0, 1]")
    if np.any(np.diff(tau) <= 0):
        raise ShapeError(f"{name}: table tau values must be strictly increasing")
    rows, cols = values.shape[1:]
    if tau.size < 4:
        spline = CubicSpline(tau, values, axis=0, bc_type="natural")
    else:
        spline = CubicSpline(tau, values, axis=0)
    return Coefficient("piecewise_cubic", (rows, cols), ("piecewise_cubic", spline.x, spline.c))


def as_coefficient(value: Any, *, name: str = "coefficient", horizon: float | None = None,
                   time: str = "normalized", grid: np.ndarray | None = None) -> Coefficient:
    """Normalizes any supported form into a :class:`Coefficient` of τ.

    Parameters
    ----------
    value
        Constant, callable, expression string, ``{"polynomial": [...]}`` or
        ``{"tau": [...], "values": [...]}``.
    name : str
        Used in error messages.
    horizon : float, optional
        T; needed when ``time="physical"``.
    time : {"normalized", "physical"}
        ``"normalized"`` (default): ``value`` is a function of τ ∈ [0, 1].
        ``"physical"``: a function of t ∈ [0, T]; then ``A(τ) = A_phys(τ T)``.
    grid : array, optional
        τ grid for callables and expressions (default :data:`DEFAULT_GRID`).
    """
    if isinstance(value, Coefficient):
        return value
    if time not in ("normalized", "physical"):
        raise ShapeError(f"time must be 'normalized' or 'physical', got {time!r}")
    scale = 1.0
    if time == "physical":
        if horizon is None:
            raise ShapeError("time='physical' needs the horizon T")
        scale = float(horizon)
    grid = DEFAULT_GRID if grid is None else np.asarray(grid, dtype=float)

    if isinstance(value, str):
        f = compile_expression(value)
        vals = f(grid * scale)
        return _spline(grid, vals, name) if not _is_flat(vals) else _constant(vals[0], name)
    if isinstance(value, dict):
        if set(value) == {"polynomial"}:
            terms = np.array([_matrix(c, f"{name} polynomial term {k}") for k, c in enumerate(value["polynomial"])])
            terms = terms * (scale ** np.arange(len(terms)))[:, None, None]
            return Coefficient("polynomial", terms.shape[1:], ("polynomial", terms))
        if set(value) == {"tau", "values"}:
            tau = np.asarray(value["tau"], dtype=float) / scale
            vals = np.array([_matrix(v, f"{name} table entry") for v in value["values"]])
            return _spline(tau, vals, name)
        raise ShapeError(f"{name}: a dict coefficient has keys {{'polynomial'}} or {{'tau', 'values'}}, got {sorted(value)}")
    if callable(value):
        try:
            vals = np.array([_matrix(value(t * scale), name) for t in grid])
        except (ShapeError, NonFiniteError):
            raise
        except ValueError as exc:  # matrices of different shapes cannot stack
            raise ShapeError(f"{name}: the function returns different shapes at different tau ({exc})") from None
        except Exception as exc:  # user code failed: say where
            raise ShapeError(f"{name}: calling the coefficient function failed: {exc!r}") from None
        shapes = {v.shape for v in vals}
        if len(shapes) != 1:
            raise ShapeError(f"{name}: the function returns different shapes at different tau: {shapes}")
        return _constant(vals[0], name) if _is_flat(vals) else _spline(grid, vals, name)
    return _constant(_matrix(value, name), name)


def _is_flat(vals: np.ndarray) -> bool:
    return bool(np.all(vals == vals[0]))


def _constant(m: np.ndarray, name: str) -> Coefficient:
    m = _matrix(m, name)
    return Coefficient("constant", m.shape, ("constant", m))
