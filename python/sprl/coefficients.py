"""Coefficient functions A(τ), B(τ), Q(τ), R(τ) of normalized time τ = t/T.

Any of these is accepted wherever sprl takes a coefficient:

* a constant array (scalar, vector as a column, or matrix);
* a Python callable ``f(tau) -> array`` (tabulated on :data:`DEFAULT_GRID`);
* an expression string (see :mod:`sprl.expr`), tabulated on the same grid;
* ``{"polynomial": [C0, C1, ...]}`` for ``Σ C_k τ^k``, evaluated exactly in Rust;
* ``{"tau": [...], "values": [...]}``, a user table.

Callables, expressions and tables are turned into a not-a-knot cubic spline
(:class:`scipy.interpolate.CubicSpline`) that the Rust core evaluates. On the
default grid of 257 points (h = 1/256) the interpolation error of a smooth
coefficient is about ``(5/384) h⁴ max|f''''| ≈ 3e-12 max|f''''|``;
``tests/test_coefficients.py`` measures it on ``exp(sin(3τ))``.

:class:`Coefficient` is the Rust core's type: it is evaluated by the same
code the integrators use, and it pickles.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _core
from ._arrays import as_matrix, as_real_array
from .errors import NonFiniteError, ShapeError
from .expr import compile_expression

__all__ = ["Coefficient", "as_coefficient", "DEFAULT_GRID"]

#: Default τ grid on which callables and expressions are tabulated.
DEFAULT_GRID = np.linspace(0.0, 1.0, 257)

Coefficient = _core.Coefficient


def _spline(tau: np.ndarray, values: np.ndarray, name: str) -> Coefficient:
    if tau.ndim != 1 or tau.size < 2 or values.shape[0] != tau.size:
        raise ShapeError(f"{name}: a table needs a 1-D tau grid of >= 2 points and one matrix per point")
    if not np.all(np.isfinite(values)):
        bad = tau[~np.all(np.isfinite(values.reshape(tau.size, -1)), axis=1)]
        raise NonFiniteError(f"{name} is NaN or infinite at tau = {bad[:3].tolist()}; it must be finite on [0, 1]")
    if np.any(np.diff(tau) <= 0):
        raise ShapeError(f"{name}: table tau values must be strictly increasing")
    from scipy.interpolate import CubicSpline  # on first use: it is most of `import sprl`'s time

    spline = CubicSpline(tau, values, axis=0, bc_type="natural" if tau.size < 4 else "not-a-knot")
    return Coefficient.piecewise_cubic(spline.x, spline.c)


def _tabulated(values: np.ndarray, grid: np.ndarray, name: str) -> Coefficient:
    """A constant when every tabulated value is the same, else a spline."""
    if np.all(values == values[0]) and np.all(np.isfinite(values)):
        return Coefficient.constant(values[0])
    return _spline(grid, values, name)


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

    Raises
    ------
    ShapeError, NonFiniteError, ExpressionError
        Input that is not a coefficient, with the reason.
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
        return _tabulated(compile_expression(value)(grid * scale), grid, name)
    if isinstance(value, dict):
        if set(value) == {"polynomial"}:
            terms = value["polynomial"]
            if not isinstance(terms, (list, tuple, np.ndarray)) or len(terms) == 0:
                raise ShapeError(f"{name}: 'polynomial' needs a non-empty list of matrices [C0, C1, ...]")
            mats = [as_matrix(c, f"{name} polynomial term {k}") for k, c in enumerate(terms)]
            if len({m.shape for m in mats}) != 1:
                raise ShapeError(f"{name}: polynomial terms have different shapes {[m.shape for m in mats]}")
            stacked = np.array(mats) * (scale ** np.arange(len(mats)))[:, None, None]
            return Coefficient.polynomial(stacked)
        if set(value) == {"tau", "values"}:
            tau = as_real_array(value["tau"], f"{name} table tau") / scale
            vals = value["values"]
            if not isinstance(vals, (list, tuple, np.ndarray)):
                raise ShapeError(f"{name}: table 'values' must be a list of matrices, one per tau")
            mats = [as_matrix(v, f"{name} table entry") for v in vals]
            if len({m.shape for m in mats}) > 1:
                raise ShapeError(f"{name}: table entries have different shapes {sorted({m.shape for m in mats})}")
            return _spline(tau, np.array(mats), name)
        raise ShapeError(f"{name}: a dict coefficient has keys {{'polynomial'}} or {{'tau', 'values'}}, got {sorted(value)}")
    if callable(value):
        try:
            mats = [as_matrix(value(t * scale), name) for t in grid]
        except (ShapeError, NonFiniteError):
            raise
        except Exception as exc:  # user code failed: say where
            raise ShapeError(f"{name}: calling the coefficient function failed: {exc!r}") from None
        shapes = {m.shape for m in mats}
        if len(shapes) != 1:
            raise ShapeError(f"{name}: the function returns different shapes at different tau: {sorted(shapes)}")
        return _tabulated(np.array(mats), grid, name)
    return Coefficient.constant(as_matrix(value, name))
